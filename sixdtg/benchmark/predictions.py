"""The predictions file (a benchmark submission): writing, reading and validating it.

Format version 1 (:data:`sixdtg.format.PREDICTION_ARRAYS`, ``docs/benchmark.md``): an HDF5 file with
root attributes ``format`` = "sixdtg-predictions", ``format_version`` = 1, ``dataset_hash`` (the
dataset's benchmark hash, ``Dataset.benchmark_hash``), ``split`` and ``method``, and flat arrays with offsets: ``triplet_ids``
(T,), ``offsets`` (T+1,), ``transforms`` (M, 4, 4) T_cam_gripper, ``scores`` (M,), optional
``widths`` (M,).

Files are untrusted: shapes, dtypes and sizes are checked before any data is read, only numeric and
fixed-length byte-string datasets are read, and nothing is ever unpickled. Validation collects every
problem (with an error code and a few examples) instead of stopping at the first.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np

from sixdtg import format as fmt
from sixdtg import gripper
from sixdtg.benchmark.submission import (
    Submission,
    SubmissionRoot,
    check_ids,
    check_offsets,
    codes,
    open_root,
    read_datasets,
    record_fields,
    row_caps,
)
from sixdtg.errors import InputError
from sixdtg.fileio import h5_writing, temp_beside
from sixdtg.problems import Problem, ValidationError

CODES = codes(
    {
        "E030": "NaN or inf values",
        "E031": "non-rigid rotation (not orthonormal with det +1, or last row not [0, 0, 0, 1])",
        "E050": "more grasps for a triplet than the cap",
        "E051": f"more rows than the split allows (one per triplet; {fmt.MAX_GRASPS_PER_TRIPLET} grasps per triplet)",
    }
)
"""The one-stage file's error codes (``sixdtg score --print-format`` lists them)."""


@dataclass(frozen=True)
class Predictions(Submission):
    """A read one-stage submission. transforms (M,4,4) T_cam_gripper as stored (float32 or float64: a
    paper-scale file is 400 MB in float32; the scorer converts one triplet at a time), scores (M,) f64,
    widths (M,) f64 or None."""

    track: ClassVar[str] = fmt.ONE_STAGE
    transforms: np.ndarray
    scores: np.ndarray
    widths: np.ndarray | None


def write_predictions(
    path, *, triplet_ids, transforms, scores, dataset_hash: str, split: str, method: str, widths=None
) -> Path:
    """Write a submission in one call.

    ``transforms``/``scores``/``widths`` are lists (one entry per triplet) of (n_i, 4, 4) / (n_i,)
    arrays, in the order of ``triplet_ids``. The file is written to a temporary name and renamed.
    """
    path = Path(path)
    ids = [str(t) for t in triplet_ids]
    if len(transforms) != len(ids) or len(scores) != len(ids) or (widths is not None and len(widths) != len(ids)):
        raise InputError("write_predictions: triplet_ids, transforms, scores (and widths) need one entry per triplet")
    counts = [len(np.asarray(s).reshape(-1)) for s in scores]
    offsets = np.zeros(len(ids) + 1, np.int64)
    offsets[1:] = np.cumsum(counts)
    T = (
        np.concatenate([np.asarray(t, np.float64).reshape(-1, 4, 4) for t in transforms])
        if ids
        else np.zeros((0, 4, 4))
    )
    S = np.concatenate([np.asarray(s, np.float64).reshape(-1) for s in scores]) if ids else np.zeros(0)
    if len(T) != offsets[-1]:
        raise InputError("write_predictions: each triplet needs as many transforms as scores")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_beside(path)  # a fresh name: a file of the user's called NAME.tmp is never touched
    width = max([len(i) for i in ids] + [1])
    with h5_writing(tmp) as f:
        f.attrs["format"] = fmt.PREDICTIONS_FORMAT
        f.attrs["format_version"] = fmt.PREDICTIONS_VERSION
        f.attrs["dataset_hash"] = dataset_hash
        f.attrs["split"] = split
        f.attrs["method"] = method
        f.create_dataset("triplet_ids", data=np.array([i.encode("ascii") for i in ids], dtype=f"S{width}"))
        f.create_dataset("offsets", data=offsets)
        # float32 (micrometre precision at a metre) and uncompressed: pose noise does not compress, and
        # plain float32 reads fastest when the file is scored
        f.create_dataset("transforms", data=T.astype(np.float32))
        f.create_dataset("scores", data=S)
        if widths is not None:
            f.create_dataset(
                "widths",
                data=np.concatenate([np.asarray(w, np.float64).reshape(-1) for w in widths]) if ids else np.zeros(0),
            )
    os.replace(tmp, path)
    return path


def from_graspnet(rows_per_triplet: list, triplet_ids, **kw) -> dict:
    """Arguments for :func:`write_predictions` from GraspNet-1Billion 17-column rows per triplet.

    Each rows array is (n_i, 17) in the view's camera frame; score, width and pose are converted to
    our convention (:func:`sixdtg.gripper.from_graspnet`).
    """
    T, S, W = [], [], []
    for rows in rows_per_triplet:
        g = gripper.from_graspnet(np.asarray(rows, dtype=np.float64).reshape(-1, 17))
        T.append(g["transforms"])
        S.append(g["scores"])
        W.append(g["widths"])
    return dict(triplet_ids=list(triplet_ids), transforms=T, scores=S, widths=W, **kw)


PREDICTION_NAMES = tuple(a.path for a in fmt.PREDICTION_ARRAYS)
"""The datasets of the file, in order (``widths`` last: optional)."""


def _checks_of(found: dict) -> dict:
    """Expected (shape, dtype kinds, required) of each dataset, from the declared shapes found."""
    T_n = found["triplet_ids"].shape[0] if "triplet_ids" in found and found["triplet_ids"].ndim == 1 else None
    M = found["scores"].shape[0] if "scores" in found and found["scores"].ndim == 1 else None
    if M is None and "transforms" in found and found["transforms"].ndim == 3:
        M = found["transforms"].shape[0]
    return {
        "triplet_ids": ((T_n,), "S", True),
        "offsets": (((T_n + 1) if T_n is not None else None,), "iu", True),
        "transforms": ((M, 4, 4), "f", True),
        "scores": ((M,), "f", True),
        "widths": ((M,), "f", False),
    }


def read_predictions(
    path, *, expected_ids=None, dataset_hash: str | None = None, splits=fmt.SPLITS, known_ids=None
) -> Predictions:
    """Read and validate a predictions file; raises :class:`ValidationError` listing every problem.

    expected_ids : the triplet ids of the split (for missing/extra ids), or None to skip that check.
    dataset_hash : the dataset's benchmark hash, or None to skip that check.
    known_ids : every triplet id of the dataset: when ``expected_ids`` is None (the file names no valid
        split), ids are still checked against them, and row counts are capped by their number.
    """
    with open_root(path, fmt.MAX_PREDICTIONS_BYTES) as root:
        return predictions_from_root(
            root, expected_ids=expected_ids, dataset_hash=dataset_hash, splits=splits, known_ids=known_ids
        )


def predictions_from_root(
    root: SubmissionRoot, *, expected_ids=None, dataset_hash: str | None = None, splits=fmt.SPLITS, known_ids=None
) -> Predictions:
    """:func:`read_predictions` of a file already open (:func:`sixdtg.benchmark.submission.open_root`)."""
    problems = root.problems
    n_cap = len(expected_ids) if expected_ids is not None else (len(known_ids) if known_ids is not None else None)
    names = PREDICTION_NAMES
    data = read_datasets(
        root,
        names,
        _checks_of,
        max_bytes=fmt.MAX_PREDICTIONS_BYTES,
        max_rows=row_caps(n_cap, ("transforms", "scores", "widths")),
        header=dict(
            fmt_name=fmt.PREDICTIONS_FORMAT, version=fmt.PREDICTIONS_VERSION, splits=splits, dataset_hash=dataset_hash
        ),
    )
    M = len(data["scores"]) if "scores" in data else (len(data["transforms"]) if "transforms" in data else None)
    if len([n for n in names[:4] if n in data]) < 4 and not problems:
        problems.append(Problem("E020", "required datasets are missing"))
    ids = check_ids(data, root.attrs, problems, expected_ids, known_ids)
    check_values(data, ids, M, problems)
    if problems or ids is None:
        raise ValidationError(root.path, problems)
    return Predictions(
        **record_fields(root, ids, data),
        transforms=data["transforms"],
        scores=data["scores"].astype(np.float64),
        widths=data["widths"].astype(np.float64) if "widths" in data else None,
    )


def check_values(data: dict, ids, M, problems: list) -> None:
    """E030 / E031 / E040 / E050: the values of the arrays (a file's, or an in-memory submission's:
    :class:`sixdtg.benchmark.evaluator.Evaluator` applies the same rules)."""
    finite_t: np.ndarray | None = None
    rigid: np.ndarray | None = None
    if "transforms" in data:
        # in blocks of (16, b) contiguous rows in the stored dtype: a paper-scale file has millions of rows
        T = data["transforms"]
        step = 1 << 15
        finite_t, rigid = np.ones(len(T), bool), np.ones(len(T), bool)
        for s in range(0, len(T), step):
            rows = np.ascontiguousarray(np.asarray(T[s : s + step]).reshape(-1, 16).T)
            if rows.dtype.kind != "f":
                rows = rows.astype(np.float64)
            finite_t[s : s + step] = np.isfinite(rows).all(axis=0)
            rigid[s : s + step] = gripper.rigid_columns(rows, atol=1e-3)
    for name in ("transforms", "scores", "widths"):
        if name in data:
            a = data[name]
            if name == "transforms" and finite_t is not None:
                bad = ~finite_t
            else:
                bad = ~np.isfinite(a).all(axis=tuple(range(1, a.ndim))) if a.ndim > 1 else ~np.isfinite(a)
            if bad.any():
                problems.append(
                    Problem("E030", f"/{name} has NaN or inf values", np.nonzero(bad)[0][:5].tolist(), int(bad.sum()))
                )
    if rigid is not None and finite_t is not None:
        rigid |= ~finite_t  # a row with NaN is reported once, as E030
        if not rigid.all():
            bad = np.nonzero(~rigid)[0]
            problems.append(Problem("E031", "/transforms rows are not rigid", bad[:5].tolist(), len(bad)))
    n = check_offsets(data, M, problems)
    if n is not None:
        over = np.nonzero(n > fmt.MAX_GRASPS_PER_TRIPLET)[0]
        if len(over):
            ex = [f"{ids[i] if ids else i}: {int(n[i])}" for i in over[:5]]
            problems.append(
                Problem("E050", f"more than {fmt.MAX_GRASPS_PER_TRIPLET} grasps for a triplet", ex, len(over))
            )


def expected_input_format() -> str:
    """The submission format, as printed by ``sixdtg score --print-format``."""
    lines = [f"{fmt.PREDICTIONS_FORMAT} version {fmt.PREDICTIONS_VERSION} (HDF5)", "", "root attributes:"]
    lines += [f"  {a}" for a in fmt.PREDICTION_ATTRS]
    lines += ["", "datasets:"]
    for a in fmt.PREDICTION_ARRAYS:
        lines.append(f"  /{a.path:<12} {a.shape:<10} {a.dtype:<26} {a.doc}")
    lines += [
        "",
        f"at most {fmt.MAX_GRASPS_PER_TRIPLET} grasps per triplet; every triplet of the split must be listed",
        "(with zero grasps if you predict none). Write one from Python with",
        "  sixdtg.benchmark.write_predictions(path, triplet_ids=..., transforms=[...], scores=[...],",
        "                                     dataset_hash=ds.benchmark_hash, split='test', method='mine')",
        "",
        "error codes:",
    ] + [f"  {k} {v}" for k, v in CODES.items()]
    return "\n".join(lines)
