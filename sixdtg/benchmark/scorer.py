"""Scoring a submission against a dataset, ``sixdtg score FILE --dataset D``: the one door.

A submission file is opened once (:func:`open_submission`): its root goes through the untrusted-HDF5
checks (:func:`sixdtg.benchmark.submission.open_root`), its ``format`` attribute picks the track, and
that track's reader turns the same open file into a typed record, a
:class:`~sixdtg.benchmark.predictions.Predictions` (one-stage track) or a
:class:`~sixdtg.benchmark.two_stage_file.TwoStageSubmission` (two-stage track), checked against the
split it names. :func:`score` hands the record to its track: :mod:`sixdtg.benchmark.one_stage_track` or
:mod:`sixdtg.benchmark.two_stage_track`. Results carry :data:`sixdtg.benchmark.results.SCORER_VERSION`;
metric definitions are in :mod:`sixdtg.benchmark.metrics` (``docs/benchmark.md``).
"""

from __future__ import annotations

import numpy as np

from sixdtg import format as fmt
from sixdtg.benchmark import one_stage_track, two_stage_file, two_stage_track
from sixdtg.benchmark import predictions as one_stage_file
from sixdtg.benchmark.results import SCORER_VERSION, check_per_grasp_path, write_result
from sixdtg.benchmark.submission import Submission, open_root
from sixdtg.benchmark.truth import dataset_hash
from sixdtg.dataset import Dataset, open_dataset
from sixdtg.errors import InputError


def _split_ids(ds: Dataset, split) -> list | None:
    """The ids of the split a file names (None when it names no valid split: the reader reports it)."""
    if not isinstance(split, str) or split not in fmt.SPLITS:
        return None
    ids = ds.ids
    return [ids[i] for i in ds.split_indices(split)]


def _open(path, ds: Dataset, *, progress: bool = False) -> tuple[Submission, tuple]:
    """(the validated record, and for a two-stage file (split indices, candidate masks)): one open."""
    with open_root(path, fmt.MAX_PREDICTIONS_BYTES) as root:
        if root.attrs["format"] == fmt.TWO_STAGE_FORMAT:
            expected, idx, masks = two_stage_track.expected_of(ds, root.attrs["split"], progress=progress)
            extra = two_stage_track.whole_dataset(ds) if expected is None else {}
            two = two_stage_file.two_stage_from_root(root, expected=expected, dataset_hash=dataset_hash(ds), **extra)
            return two, (idx, masks)
        one = one_stage_file.predictions_from_root(
            root, expected_ids=_split_ids(ds, root.attrs["split"]), dataset_hash=dataset_hash(ds), known_ids=ds.ids
        )
        return one, ()


def open_submission(path, dataset, *, progress: bool = False) -> Submission:
    """Read and validate a submission of either track against a dataset (the ids of the split it names,
    the benchmark hash; two-stage: the candidate count of every triplet). A file that names no valid
    split still has its ids checked against the whole dataset. Raises
    :class:`sixdtg.problems.ValidationError` listing every problem."""
    ds = dataset if isinstance(dataset, Dataset) else open_dataset(dataset)
    return _open(path, ds, progress=progress)[0]


validate = open_submission
"""``sixdtg validate``: :func:`open_submission` (the record is returned, and every problem raised)."""


def score(
    submission,
    dataset,
    *,
    per_triplet_csv=None,
    per_grasp_csv=None,
    bootstrap: int = 1000,
    workers: int = 2,
    progress: bool = False,
) -> dict:
    """Validate and score a submission file of either track. Returns the result dict
    (``docs/benchmark.md``). ``per_grasp_csv`` (one-stage track): also write the verdict of every judged
    grasp there; the path is checked before the file is opened (:func:`results.check_per_grasp_path`).
    ``progress``: a bar while a two-stage file's candidates are read (one-stage scoring takes seconds)."""
    ds = dataset if isinstance(dataset, Dataset) else open_dataset(dataset)
    if per_grasp_csv:
        check_per_grasp_path(per_grasp_csv, inputs={"dataset": ds.path, "submission": submission})
    sub, candidates = _open(submission, ds, progress=progress)
    if isinstance(sub, two_stage_file.TwoStageSubmission):
        if per_grasp_csv:
            raise InputError(
                f"{submission}: a two-stage file has no grasps to judge; --per-grasp is for the one-stage track"
            )
        idx, masks = candidates
        return two_stage_track.score_two_stage(
            sub, ds, np.asarray(idx), masks, per_triplet_csv=per_triplet_csv, bootstrap=bootstrap
        )
    assert isinstance(sub, one_stage_file.Predictions)  # _open returns one of the two records
    return one_stage_track.score_predictions(
        sub, ds, per_triplet_csv=per_triplet_csv, per_grasp_csv=per_grasp_csv, bootstrap=bootstrap, workers=workers
    )


def format_table(result: dict) -> str:
    """A readable terminal table of a result of either track."""
    if result.get("track") == fmt.TWO_STAGE:
        return two_stage_track.format_table(result)
    return one_stage_track.format_table(result)


def expected_input_format() -> str:
    """Both tracks' submission formats, as printed by ``sixdtg score --print-format``."""
    rule = "=" * 78
    return "\n".join(
        [
            rule,
            "ONE-STAGE TRACK: grasp poses predicted from the cloud",
            rule,
            one_stage_file.expected_input_format(),
            "",
            rule,
            "TWO-STAGE TRACK: a task class for each given candidate (the target's stable grasps)",
            rule,
            two_stage_file.expected_input_format(),
            "",
            f"sixdtg score FILE --dataset D reads the file's 'format' attribute and scores its track "
            f"(scorer {SCORER_VERSION}; definitions: docs/benchmark.md).",
        ]
    )


__all__ = ["expected_input_format", "format_table", "open_submission", "score", "validate", "write_result"]
