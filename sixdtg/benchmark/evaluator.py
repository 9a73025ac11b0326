"""An in-memory evaluator of the one-stage track, for validation inside a training loop (no HDF5 file).

    >>> ev = sixdtg.Evaluator("out/dataset", "val")
    >>> print(ev.expected_input())
    >>> result = ev.eval({tid: {"transforms": T, "scores": s} for tid, T, s in my_predictions})
    >>> result["metrics"]["success_rate@1"]["mean"]

It applies the rules of a predictions file (``docs/benchmark.md``: finite rigid ``T_cam_gripper``, at
most ``MAX_GRASPS_PER_TRIPLET`` grasps a triplet, ids of the split) and returns the result dict of
``sixdtg score`` for the same predictions, metric for metric: transforms are rounded to float32 as a
predictions file stores them, and the scoring is the scorer's own (:func:`sixdtg.benchmark.one_stage_track.score_predictions`).
"""

from __future__ import annotations

import hashlib

import numpy as np

from sixdtg import format as fmt
from sixdtg.benchmark.one_stage_track import IN_MEMORY, score_predictions
from sixdtg.benchmark.predictions import Predictions, check_values
from sixdtg.benchmark.submission import check_ids
from sixdtg.benchmark.truth import dataset_hash
from sixdtg.dataset import Dataset, open_dataset
from sixdtg.errors import InputError
from sixdtg.problems import Problem, ValidationError


class Evaluator:
    """Scores one-stage predictions held in memory against one split of a dataset.

    dataset : a dataset folder or :class:`sixdtg.dataset.Dataset`; split : one of ``format.SPLITS``.
    ``bootstrap`` resamples for the 95% intervals (0: means only, the fastest inside a training loop).
    ``workers`` > 1 scores in forked processes (Linux).
    """

    def __init__(self, dataset, split: str = "test", *, bootstrap: int = 0, workers: int = 1):
        self.ds = dataset if isinstance(dataset, Dataset) else open_dataset(dataset)
        if split not in fmt.SPLITS:
            raise InputError(f"Evaluator: unknown split {split!r}; valid splits: {', '.join(fmt.SPLITS)}")
        if isinstance(bootstrap, bool) or not isinstance(bootstrap, int) or bootstrap < 0:
            raise InputError(f"Evaluator: bootstrap must be an integer >= 0, got {bootstrap!r}")
        self.split = split
        self.bootstrap = bootstrap
        self.workers = workers
        ids = self.ds.ids
        self.triplet_ids = [ids[i] for i in self.ds.split_indices(split)]
        """The ids a complete submission holds, in dataset order."""

    def __len__(self) -> int:
        return len(self.triplet_ids)

    @staticmethod
    def expected_input() -> str:
        """What :meth:`eval` takes, in words."""
        return (
            "Evaluator.eval(predictions): predictions maps each triplet id of the split (str, as in\n"
            "Dataset.ids / Triplet.id) to either a dict {'transforms': (n, 4, 4), 'scores': (n,)} (optional\n"
            "'widths': (n,)) or a tuple (transforms, scores). transforms are T_cam_gripper in the view's camera\n"
            "frame (ACRONYM Panda convention, metres), rigid and finite; scores rank the grasps (higher first);\n"
            f"n may be 0 and at most {fmt.MAX_GRASPS_PER_TRIPLET}. By default every id of the split must be present\n"
            "(as in a predictions file); eval(..., complete=False) scores a subset, whose metrics are then over\n"
            "that subset only. The result is the dict that 'sixdtg score' writes (metrics, breakdowns)."
        )

    def eval(self, predictions, *, complete: bool = True, method: str = "in-memory") -> dict:
        """The one-stage result dict (``track``, ``metrics`` with ``mean`` and, with bootstrap, ``ci95``: the
        physical metrics and the paper's pose metrics; ``physical``; ``breakdowns`` per task, category and
        split) of ``predictions`` (see :meth:`expected_input`)."""
        pred = self.predictions(predictions, complete=complete, method=method)
        return score_predictions(pred, self.ds, bootstrap=self.bootstrap, workers=self.workers)

    def predictions(self, predictions, *, complete: bool = True, method: str = "in-memory") -> Predictions:
        """The validated :class:`~sixdtg.benchmark.predictions.Predictions` of an in-memory submission."""
        label = f"{IN_MEMORY} predictions for {self.split}"
        if not isinstance(predictions, dict):
            raise InputError(f"{label}: expected a dict triplet id -> predictions, got {type(predictions).__name__}")
        problems: list = []
        ids, T, S, W, counts = [], [], [], [], []
        with_widths = None
        for tid, p in predictions.items():
            if not isinstance(tid, str):
                raise InputError(f"{label}: triplet ids are strings, got {tid!r:.60}")
            t, s, w = _unpack(tid, p, label)
            if with_widths is None:
                with_widths = w is not None
            elif with_widths != (w is not None):
                raise InputError(f"{label}: {tid}: 'widths' must be given for every triplet or for none")
            ids.append(tid)
            T.append(t)
            S.append(s)
            W.append(w)
            counts.append(len(s))
        offsets = np.zeros(len(ids) + 1, np.int64)
        offsets[1:] = np.cumsum(counts)
        data = {
            "triplet_ids": np.array([i.encode("ascii", "replace") for i in ids] or [b""])[: len(ids)],
            "offsets": offsets,
            "transforms": (np.concatenate(T) if T else np.zeros((0, 4, 4))).astype(np.float32),
            "scores": np.concatenate(S) if S else np.zeros(0),
        }
        if with_widths:
            data["widths"] = np.concatenate(W)
        attrs = {"split": self.split}
        got = check_ids(data, attrs, problems, self.triplet_ids if complete else None, None) or []
        if not complete:
            extra = sorted(set(got) - set(self.triplet_ids))
            if extra:
                problems.append(Problem("E011", f"triplet ids not in split {self.split!r}", extra[:5], len(extra)))
        check_values(data, got, int(offsets[-1]), problems)
        if problems:
            raise ValidationError(label, problems)
        h = hashlib.sha256()
        for k in sorted(data):
            h.update(k.encode())
            h.update(np.ascontiguousarray(data[k]).tobytes())
        return Predictions(
            path=f"{IN_MEMORY}:{id(data)}",
            method=method,
            split=self.split,
            dataset_hash=dataset_hash(self.ds),
            triplet_ids=got,
            offsets=offsets,
            sha256=h.hexdigest(),
            transforms=data["transforms"],
            scores=data["scores"].astype(np.float64),
            widths=data["widths"].astype(np.float64) if with_widths else None,
        )


def _unpack(tid: str, p, label: str):
    """(transforms (n, 4, 4) f64, scores (n,) f64, widths (n,) or None) of one triplet's entry."""
    if isinstance(p, dict):
        unknown = set(p) - {"transforms", "scores", "widths"}
        if unknown or "transforms" not in p or "scores" not in p:
            raise InputError(
                f"{label}: {tid}: expected keys 'transforms', 'scores' (and optionally 'widths'), got {sorted(p)}"
            )
        t, s, w = p["transforms"], p["scores"], p.get("widths")
    elif isinstance(p, (tuple, list)) and len(p) == 2:
        (t, s), w = p, None
    else:
        raise InputError(f"{label}: {tid}: expected a dict or a (transforms, scores) tuple, got {type(p).__name__}")
    try:
        t = np.asarray(t, dtype=np.float64)
        s = np.asarray(s, dtype=np.float64)
        w = None if w is None else np.asarray(w, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{label}: {tid}: not numeric arrays ({exc})") from None
    if t.ndim != 3 or t.shape[1:] != (4, 4) or s.shape != (len(t),):
        raise InputError(
            f"{label}: {tid}: transforms has shape {t.shape} and scores {s.shape}; expected (n, 4, 4) and (n,)"
        )
    if w is not None and w.shape != (len(t),):
        raise InputError(f"{label}: {tid}: widths has shape {w.shape}, expected ({len(t)},)")
    return t, s, w


__all__ = ["Evaluator"]
