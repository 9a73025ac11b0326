"""The two-stage submission file (format ``sixdtg-two-stage`` version 1): writing, reading and
validating it. The one place that defines it; the track's candidates and scoring are in
:mod:`sixdtg.benchmark.two_stage_track`.

Root attributes ``format`` = "sixdtg-two-stage", ``format_version`` = 1, ``dataset_hash`` (the
dataset's benchmark hash), ``split``, ``method``; datasets (:data:`sixdtg.format.TWO_STAGE_ARRAYS`)
``triplet_ids`` (T,) fixed-length ASCII, ``offsets`` (T+1,) integer, ``labels`` (M,) integer: for
candidate j of triplet i (row ``offsets[i] + j``) the task id assigned to it, or -1 for none; optional
``scores`` (M,) float (the confidence of the label; not used by the metrics). Triplet i must have
exactly as many labels as it has candidates. Files are untrusted: they are opened and checked as a
predictions file is (:mod:`sixdtg.benchmark.submission`), and every problem is listed with its code.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from sixdtg import format as fmt
from sixdtg.benchmark.metrics import NONE_LABEL
from sixdtg.benchmark.submission import (
    Submission,
    SubmissionRoot,
    check_ids,
    check_offsets,
    codes,
    open_root,
    read_datasets,
    record_fields,
)
from sixdtg.errors import InputError
from sixdtg.fileio import h5_writing, temp_beside
from sixdtg.problems import Problem, ValidationError
from sixdtg.vocab import vocabulary

FORMAT = fmt.TWO_STAGE_FORMAT
VERSION = fmt.TWO_STAGE_VERSION
ATTRS = fmt.TWO_STAGE_ATTRS
ARRAYS = fmt.TWO_STAGE_ARRAYS
MAX_BYTES = 1024**3
"""Largest two-stage file read (a paper-scale file is a few MB)."""
NONE = NONE_LABEL

CODES = codes(
    {
        "E030": "NaN or inf scores",
        "E032": "label not a task id of the vocabulary nor -1 (none)",
        "E041": "number of labels of a triplet differs from its number of candidates",
        "E051": "more rows than the split allows (one per triplet; labels at most the split's candidates)",
    }
)
"""The two-stage file's error codes (``sixdtg score --print-format`` lists them)."""


@dataclass(frozen=True)
class TwoStageSubmission(Submission):
    """A read two-stage submission. labels (M,) int64 (task id or -1), scores (M,) float64 or None."""

    track: ClassVar[str] = fmt.TWO_STAGE
    labels: np.ndarray
    scores: np.ndarray | None


def write_two_stage(path, *, triplet_ids, labels, dataset_hash: str, split: str, method: str, scores=None) -> Path:
    """Write a two-stage submission in one call. ``labels`` (and ``scores``) are lists, one (S_i,) array
    per triplet in the order of ``triplet_ids``, in candidate order; a label is a task id or -1 (none).
    Written to a temporary name and renamed."""
    path = Path(path)
    ids = [str(t) for t in triplet_ids]
    if len(labels) != len(ids) or (scores is not None and len(scores) != len(ids)):
        raise InputError("write_two_stage: triplet_ids, labels (and scores) need one entry per triplet")
    lab = [np.asarray(x).reshape(-1) for x in labels]
    offsets = np.zeros(len(ids) + 1, np.int64)
    offsets[1:] = np.cumsum([len(x) for x in lab])
    L = np.concatenate(lab).astype(np.int64) if lab else np.zeros(0, np.int64)
    if len(L) and (L.min() < NONE or L.max() > 127):
        raise InputError(
            f"write_two_stage: labels must be task ids or {NONE} (none), found {int(L.min())}..{int(L.max())}"
        )
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_beside(path)  # a fresh name: a file of the user's called NAME.tmp is never touched
    width = max([len(i) for i in ids] + [1])
    with h5_writing(tmp) as f:
        for k, v in (
            ("format", FORMAT),
            ("format_version", VERSION),
            ("dataset_hash", dataset_hash),
            ("split", split),
            ("method", method),
        ):
            f.attrs[k] = v
        f.create_dataset("triplet_ids", data=np.array([i.encode("ascii") for i in ids], dtype=f"S{width}"))
        f.create_dataset("offsets", data=offsets)
        f.create_dataset("labels", data=L.astype(np.int8))
        if scores is not None:
            S = [np.asarray(s, np.float64).reshape(-1) for s in scores]
            if [len(s) for s in S] != [len(x) for x in lab]:
                raise InputError("write_two_stage: each triplet needs as many scores as labels")
            f.create_dataset("scores", data=np.concatenate(S) if S else np.zeros(0))
    os.replace(tmp, path)
    return path


def _label_caps(expected: dict | None, known_ids, max_candidates: int | None) -> dict | None:
    """Largest first dimensions: one id and offset row per triplet; labels at most the candidates."""
    if expected is None and known_ids is None:
        return None
    n = max(len(expected if expected is not None else known_ids), 1)
    total = int(sum(expected.values())) if expected is not None else max_candidates
    caps = {"triplet_ids": n, "offsets": n + 1}
    if total is not None:
        caps.update(labels=max(total, 1), scores=max(total, 1))
    return caps


def _checks_of(found: dict) -> dict:
    """Expected (shape, dtype kinds, required) of each dataset, from the declared shapes found."""
    T_n = found["triplet_ids"].shape[0] if "triplet_ids" in found and found["triplet_ids"].ndim == 1 else None
    M_n = found["labels"].shape[0] if "labels" in found and found["labels"].ndim == 1 else None
    return {
        "triplet_ids": ((T_n,), "S", True),
        "offsets": (((T_n + 1) if T_n is not None else None,), "iu", True),
        "labels": ((M_n,), "iu", True),
        "scores": ((M_n,), "f", False),
    }


def read_two_stage(
    path,
    *,
    expected: dict | None = None,
    dataset_hash: str | None = None,
    n_classes: int | None = None,
    splits=fmt.SPLITS,
    known_ids=None,
    max_candidates: int | None = None,
) -> TwoStageSubmission:
    """Read and validate a two-stage file; raises :class:`ValidationError` listing every problem.

    expected : ``{triplet id: number of candidates}`` of the split (missing/extra ids and label counts),
        or None to skip those checks.
    dataset_hash : the dataset's benchmark hash, or None to skip that check.
    n_classes : labels must lie in [-1, n_classes) (default: the vocabulary's task count).
    known_ids : every triplet id of the dataset: when ``expected`` is None (the file names no valid split),
        ids are still checked against them, and the id rows are capped by their number.
    max_candidates : with ``known_ids``, the most candidate rows the dataset can have (caps the labels).
    """
    with open_root(path, MAX_BYTES) as root:
        return two_stage_from_root(
            root,
            expected=expected,
            dataset_hash=dataset_hash,
            n_classes=n_classes,
            splits=splits,
            known_ids=known_ids,
            max_candidates=max_candidates,
        )


def _check_labels(data: dict, n_classes: int, problems: list) -> None:
    """E032 (a label outside the vocabulary and -1) and E030 (a score that is not finite)."""
    if "labels" in data:
        lab = data["labels"].astype(np.int64)
        bad = np.nonzero((lab < NONE) | (lab >= n_classes))[0]
        if len(bad):
            problems.append(
                Problem(
                    "E032",
                    f"/labels must be task ids 0..{n_classes - 1} or {NONE} (none)",
                    [f"row {int(b)}: {int(lab[b])}" for b in bad[:5]],
                    len(bad),
                )
            )
    if "scores" in data and not np.isfinite(data["scores"]).all():
        bad = np.nonzero(~np.isfinite(data["scores"]))[0]
        problems.append(Problem("E030", "/scores has NaN or inf values", bad[:5].tolist(), len(bad)))


def two_stage_from_root(
    root: SubmissionRoot,
    *,
    expected: dict | None = None,
    dataset_hash: str | None = None,
    n_classes: int | None = None,
    splits=fmt.SPLITS,
    known_ids=None,
    max_candidates: int | None = None,
) -> TwoStageSubmission:
    """:func:`read_two_stage` of a file already open (:func:`sixdtg.benchmark.submission.open_root`)."""
    n_classes = len(vocabulary().tasks) if n_classes is None else n_classes
    problems = root.problems
    if root.size > MAX_BYTES:  # opened under the larger one-stage limit before its format was known
        raise ValidationError(root.path, [Problem("E003", f"file is {root.size} bytes, the limit is {MAX_BYTES}")])
    data = read_datasets(
        root,
        tuple(a.path for a in ARRAYS),
        _checks_of,
        max_bytes=MAX_BYTES,
        max_rows=_label_caps(expected, known_ids, max_candidates),
        min_itemsize=8,
        header=dict(fmt_name=FORMAT, version=VERSION, splits=splits, dataset_hash=dataset_hash),
    )
    M_n = len(data["labels"]) if "labels" in data else None
    ids = check_ids(data, root.attrs, problems, list(expected) if expected is not None else None, known_ids)
    _check_labels(data, n_classes, problems)
    n = check_offsets(data, M_n, problems)
    if n is not None and ids is not None and expected is not None:
        wrong = [(t, int(k), expected[t]) for t, k in zip(ids, n) if t in expected and expected[t] != k]
        if wrong:
            problems.append(
                Problem(
                    "E041",
                    "a triplet needs exactly one label per candidate",
                    [f"{t}: {k} labels, {e} candidates" for t, k, e in wrong[:5]],
                    len(wrong),
                )
            )
    if problems or ids is None:
        raise ValidationError(root.path, problems)
    return TwoStageSubmission(
        **record_fields(root, ids, data),
        labels=data["labels"].astype(np.int64),
        scores=data["scores"].astype(np.float64) if "scores" in data else None,
    )


def expected_input_format() -> str:
    """The two-stage submission format, as printed by ``sixdtg score --print-format``."""
    voc = vocabulary()
    lines = [f"{FORMAT} version {VERSION} (HDF5)", "", "root attributes:"] + [f"  {a}" for a in ATTRS]
    lines += ["", "datasets:"] + [f"  /{a.path:<12} {a.shape:<7} {a.dtype:<26} {a.doc}" for a in ARRAYS]
    lines += [
        "",
        "labels: " + ", ".join(f"{i} {t}" for i, t in enumerate(voc.tasks)) + f", {NONE} none",
        "candidates of a triplet: every scene-level stable grasp of the target, ordered by its row in the",
        "asset's object-level grasps. Get them (with their true task masks) from Python:",
        "  from sixdtg.benchmark.truth import GroundTruth",
        "  from sixdtg.benchmark.two_stage_track import candidates",
        "  from sixdtg.benchmark.two_stage_file import write_two_stage",
        "  c = candidates(GroundTruth(ds), i)     # c.transforms (S,4,4) T_cam_gripper, c.task_mask (S,)",
        "  write_two_stage(path, triplet_ids=..., labels=[...], dataset_hash=ds.benchmark_hash, split='test',",
        "                  method='mine')",
        "",
        "error codes:",
    ] + [f"  {k} {v}" for k, v in CODES.items()]
    return "\n".join(lines)
