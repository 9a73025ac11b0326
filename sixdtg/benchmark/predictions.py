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

import hashlib
import os
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from sixdtg import format as fmt
from sixdtg import gripper
from sixdtg import untrusted
from sixdtg.problems import Problem, ValidationError
from sixdtg.errors import InputError
from sixdtg.fileio import h5_writing, temp_beside

CODES = {
    "E001": "file cannot be read as HDF5",
    "E002": "missing or wrong root attribute (format, format_version, dataset_hash, split, method)",
    "E003": "file (or its data once decompressed) larger than the limit",
    "E010": "triplet ids of the split missing from the file",
    "E011": "triplet ids not in the split",
    "E012": "duplicate triplet ids",
    "E020": "missing dataset or wrong shape",
    "E021": "wrong dtype",
    "E030": "NaN or inf values",
    "E031": "non-rigid rotation (not orthonormal with det +1, or last row not [0, 0, 0, 1])",
    "E040": "offsets not monotone, not starting at 0, or not ending at M",
    "E050": "more grasps for a triplet than the cap",
    "E060": "dataset hash differs from the dataset's benchmark hash",
    "E061": "split is not one of the dataset's splits",
}
CODES.update(untrusted.CODES)
CODES.update({
    "E013": f"triplet ids longer than {untrusted.MAX_ID_BYTES} bytes",
    "E051": f"more rows than the split allows (one per triplet; {fmt.MAX_GRASPS_PER_TRIPLET} grasps per triplet)",
})
CODES = dict(sorted(CODES.items()))


@dataclass(frozen=True)
class Predictions:
    """A read predictions file. transforms (M,4,4) as stored (float32 or float64: a paper-scale file is
    400 MB in float32; the scorer converts one triplet at a time), scores (M,) f64, widths (M,) or None."""

    path: str
    method: str
    split: str
    dataset_hash: str
    triplet_ids: list
    offsets: np.ndarray
    transforms: np.ndarray
    scores: np.ndarray
    widths: np.ndarray | None
    sha256: str

    def of(self, i: int) -> slice:
        return slice(int(self.offsets[i]), int(self.offsets[i + 1]))


def write_predictions(path, *, triplet_ids, transforms, scores, dataset_hash: str, split: str, method: str,
                      widths=None) -> Path:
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
    T = np.concatenate([np.asarray(t, np.float64).reshape(-1, 4, 4) for t in transforms]) if ids else np.zeros((0, 4, 4))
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
            f.create_dataset("widths", data=np.concatenate([np.asarray(w, np.float64).reshape(-1) for w in widths]) if ids else np.zeros(0))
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


def _attr(f, name):
    v = f.attrs.get(name)
    if isinstance(v, bytes):
        v = v.decode("utf-8", "replace")
    if isinstance(v, np.generic):
        v = v.item()
    return v


def read_checked(path, names: tuple, checks_of, *, max_bytes: int, max_rows=None, problems: list, header: dict,
                 min_itemsize: int = 1) -> tuple[dict, dict]:
    """The shared, checked read of a submission file (both tracks): ``(root attributes, arrays)``.

    names : the datasets of the format, in order; the last ones may be optional (``checks_of`` says).
    checks_of(found) : ``{name: (shape with None for any, dtype kinds, required)}`` from the found datasets.
    max_rows : ``{name: largest first dimension}``, checked on the declared shapes before any data is read.
    header : keyword arguments of :func:`check_root_attrs` (format name, version, splits, dataset hash).
    min_itemsize : bytes per element counted for the size limit (what the reader converts to).
    Problems are appended to ``problems``; datasets with a problem are left out of the arrays.
    """
    f, size = untrusted.open_file(Path(path), max_bytes)
    with f:
        members = untrusted.root_members(f, problems)
        datasets = {k: v for k, v in members.items() if isinstance(v, h5py.Dataset)}
        attrs = untrusted.read_attrs(f, fmt.PREDICTION_ATTRS, size, datasets, problems)
        check_root_attrs(attrs, problems, **header)
        found = {}
        for name in names:
            if name in members and not isinstance(members[name], h5py.Dataset):
                problems.append(Problem("E020", f"/{name} is a group, expected a dataset"))
            elif name in datasets:
                found[name] = datasets[name]
        refused = {n for n in names if any(p.message.startswith(f"/{n} ") for p in problems)}
        checks = checks_of(found)
        for name in names:
            if name not in found and name not in refused and checks[name][2]:
                problems.append(Problem("E020", f"/{name} is missing"))
        ok = {}
        for name, d in found.items():
            shape, kinds, _ = checks[name]
            exp = "(" + ", ".join("N" if x is None else str(x) for x in shape) + ("," if len(shape) == 1 else "") + ")"
            if d.ndim != len(shape) or any(x is not None and x != a for x, a in zip(shape, d.shape)):
                problems.append(Problem("E020", f"/{name} has shape {d.shape}, expected {exp}"))
                continue
            dt = d.dtype
            if dt.kind not in kinds or dt.fields is not None or dt.subdtype is not None:
                want = {"S": "fixed-length ASCII bytes", "iu": "integer", "f": "float"}[kinds]
                problems.append(Problem("E021", f"/{name} has dtype {dt}, expected {want}"))
                continue
            if kinds == "S" and dt.itemsize > untrusted.MAX_ID_BYTES:
                problems.append(Problem("E013", f"/{name} holds ids of {dt.itemsize} bytes, the limit is {untrusted.MAX_ID_BYTES}"))
                continue
            cap = (max_rows or {}).get(name)
            if cap is not None and d.ndim and d.shape[0] > cap:
                problems.append(Problem("E051", f"/{name} has {d.shape[0]} rows, the split allows at most {cap}"))
                continue
            bad = untrusted.storage_problem(name, d)
            if bad is not None:
                problems.append(bad)
                continue
            ok[name] = d
        # compressed data can expand: bound what reading would allocate, before reading it
        declared = sum(int(d.size) * max(min_itemsize, d.dtype.itemsize) for d in ok.values())
        if declared > max_bytes:
            problems.append(Problem("E003", f"datasets would take {declared} bytes once read, the limit is {max_bytes}"))
            ok = {}
        if any(p.code in ("E003", "E051") for p in problems):
            ok = {}  # refused on its sizes: read nothing
        data = {}
        for name, d in ok.items():
            v = untrusted.read_data(name, d, problems)
            if v is not None:
                data[name] = v
    return attrs, data


def row_caps(n_triplets: int | None, rows: tuple) -> dict | None:
    """Largest first dimensions the format allows for a split of ``n_triplets``: the id and offset
    arrays one row per triplet (plus one), the grasp arrays MAX_GRASPS_PER_TRIPLET per triplet."""
    if n_triplets is None:
        return None
    n = max(int(n_triplets), 1)
    caps = {"triplet_ids": n, "offsets": n + 1}
    caps.update({r: n * fmt.MAX_GRASPS_PER_TRIPLET for r in rows})
    return caps


def check_root_attrs(attrs: dict, problems: list, *, fmt_name: str, version: int, splits, dataset_hash) -> None:
    """E002 / E060 / E061 checks of the root attributes (both tracks)."""
    if attrs["format"] != fmt_name:
        problems.append(Problem("E002", f"attribute format is {_short(attrs['format'])}, expected {fmt_name!r}"))
    if attrs["format_version"] != version:
        problems.append(Problem("E002", f"attribute format_version is {_short(attrs['format_version'])}, expected {version}"))
    for k in ("dataset_hash", "split", "method"):
        if not isinstance(attrs[k], str) or not attrs[k]:
            if not any(p.message.startswith(f"attribute {k} ") for p in problems):
                problems.append(Problem("E002", f"attribute {k} is missing or not a string"))
    if isinstance(attrs["split"], str) and attrs["split"] and attrs["split"] not in splits:
        problems.append(Problem("E061", f"split {_short(attrs['split'])} is not one of {', '.join(splits)}"))
    if dataset_hash is not None and isinstance(attrs["dataset_hash"], str) and attrs["dataset_hash"] != dataset_hash:
        problems.append(Problem("E060", f"dataset_hash {attrs['dataset_hash'][:16]!r}... was made for another dataset "
                                        f"(this one is {dataset_hash[:16]}...)"))


def _short(v, n: int = 64) -> str:
    r = repr(v)
    return r if len(r) <= n else r[:n] + "..."


def check_ids(data: dict, attrs: dict, problems: list, expected_ids, known_ids) -> list | None:
    """The ids as str, after E012 (duplicates), E010/E011 against the split's ids, or, when the file names
    no valid split, E011 against every id of the dataset (``known_ids``)."""
    if "triplet_ids" not in data:
        return None
    ids = [b.decode("ascii", "replace") for b in data["triplet_ids"].tolist()]
    u, c = np.unique(np.array(ids, dtype=object), return_counts=True)
    dup = u[c > 1].tolist()
    if dup:
        problems.append(Problem("E012", "duplicate triplet ids", [_short(d) for d in dup[:5]], len(dup)))
    if expected_ids is not None:
        exp = set(expected_ids)
        got = set(ids)
        missing = sorted(exp - got)
        extra = sorted(got - exp)
        if missing:
            problems.append(Problem("E010", f"triplet ids of split {attrs['split']!r} missing from the file", missing[:5], len(missing)))
        if extra:
            problems.append(Problem("E011", f"triplet ids not in split {attrs['split']!r}", [_short(e) for e in extra[:5]], len(extra)))
    elif known_ids is not None:
        extra = sorted(set(ids) - set(known_ids))
        if extra:
            problems.append(Problem("E011", "triplet ids not in the dataset (the file names no valid split)",
                                    [_short(e) for e in extra[:5]], len(extra)))
    return ids


def read_predictions(path, *, expected_ids=None, dataset_hash: str | None = None, splits=fmt.SPLITS,
                     known_ids=None) -> Predictions:
    """Read and validate a predictions file; raises :class:`ValidationError` listing every problem.

    expected_ids : the triplet ids of the split (for missing/extra ids), or None to skip that check.
    dataset_hash : the dataset's benchmark hash, or None to skip that check.
    known_ids : every triplet id of the dataset: when ``expected_ids`` is None (the file names no valid
        split), ids are still checked against them, and row counts are capped by their number.
    """
    path = Path(path)
    problems: list[Problem] = []
    n_cap = len(expected_ids) if expected_ids is not None else (len(known_ids) if known_ids is not None else None)

    def checks_of(found):
        T_n = found["triplet_ids"].shape[0] if "triplet_ids" in found and found["triplet_ids"].ndim == 1 else None
        M = found["scores"].shape[0] if "scores" in found and found["scores"].ndim == 1 else None
        if M is None and "transforms" in found and found["transforms"].ndim == 3:
            M = found["transforms"].shape[0]
        return {"triplet_ids": ((T_n,), "S", True), "offsets": (((T_n + 1) if T_n is not None else None,), "iu", True),
                "transforms": ((M, 4, 4), "f", True), "scores": ((M,), "f", True), "widths": ((M,), "f", False)}

    names = ("triplet_ids", "offsets", "transforms", "scores", "widths")
    attrs, data = read_checked(path, names, checks_of, max_bytes=fmt.MAX_PREDICTIONS_BYTES,
                               max_rows=row_caps(n_cap, ("transforms", "scores", "widths")), problems=problems,
                               header=dict(fmt_name=fmt.PREDICTIONS_FORMAT, version=fmt.PREDICTIONS_VERSION, splits=splits,
                                           dataset_hash=dataset_hash))
    M = len(data["scores"]) if "scores" in data else (len(data["transforms"]) if "transforms" in data else None)
    if len([n for n in names[:4] if n in data]) < 4 and not problems:
        problems.append(Problem("E020", "required datasets are missing"))
    ids = check_ids(data, attrs, problems, expected_ids, known_ids)
    check_values(data, ids, M, problems)
    if problems:
        raise ValidationError(path, problems)
    return Predictions(str(path), attrs["method"], attrs["split"], attrs["dataset_hash"], ids, data["offsets"].astype(np.int64),
                       data["transforms"], data["scores"].astype(np.float64),
                       data["widths"].astype(np.float64) if "widths" in data else None, file_sha256(path))


def check_values(data: dict, ids, M, problems: list) -> None:
    """E030 / E031 / E040 / E050: the values of the arrays (a file's, or an in-memory submission's:
    :class:`sixdtg.benchmark.evaluator.Evaluator` applies the same rules)."""
    finite_t = rigid = None
    if "transforms" in data:
        # in blocks of (16, b) contiguous rows in the stored dtype: a paper-scale file has millions of rows
        T = data["transforms"]
        step = 1 << 15
        finite_t, rigid = np.ones(len(T), bool), np.ones(len(T), bool)
        for s in range(0, len(T), step):
            rows = np.ascontiguousarray(np.asarray(T[s:s + step]).reshape(-1, 16).T)
            if rows.dtype.kind != "f":
                rows = rows.astype(np.float64)
            finite_t[s:s + step] = np.isfinite(rows).all(axis=0)
            rigid[s:s + step] = gripper.rigid_columns(rows, atol=1e-3)
    for name in ("transforms", "scores", "widths"):
        if name in data:
            a = data[name]
            if name == "transforms":
                bad = ~finite_t
            else:
                bad = ~np.isfinite(a).all(axis=tuple(range(1, a.ndim))) if a.ndim > 1 else ~np.isfinite(a)
            if bad.any():
                problems.append(Problem("E030", f"/{name} has NaN or inf values", np.nonzero(bad)[0][:5].tolist(), int(bad.sum())))
    if rigid is not None:
        rigid |= ~finite_t  # a row with NaN is reported once, as E030
        if not rigid.all():
            bad = np.nonzero(~rigid)[0]
            problems.append(Problem("E031", "/transforms rows are not rigid", bad[:5].tolist(), len(bad)))
    n = check_offsets(data, M, problems)
    if n is not None:
        over = np.nonzero(n > fmt.MAX_GRASPS_PER_TRIPLET)[0]
        if len(over):
            ex = [f"{ids[i] if ids else i}: {int(n[i])}" for i in over[:5]]
            problems.append(Problem("E050", f"more than {fmt.MAX_GRASPS_PER_TRIPLET} grasps for a triplet", ex, len(over)))


def check_offsets(data: dict, M, problems: list):
    """E040 on ``data["offsets"]`` (both tracks' files): it must start at 0, never decrease and end at
    ``M``, the row count (unchecked when None). Returns the rows per triplet when it is valid, else None
    (also when there is no ``offsets``)."""
    if "offsets" not in data:
        return None
    o = data["offsets"].astype(np.int64)
    m = M if M is not None else -1
    if len(o) == 0 or o[0] != 0 or (np.diff(o) < 0).any() or (m >= 0 and o[-1] != m):
        where = np.nonzero(np.diff(o) < 0)[0][:5].tolist() if len(o) else []
        problems.append(Problem("E040", f"/offsets must start at 0, never decrease and end at M = {m}", where,
                                max(1, len(where))))
        return None
    return np.diff(o)


def file_sha256(path) -> str:
    """The SHA-256 of a file's bytes, read in 1 MiB chunks (a submission's ``submission_sha256``)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def expected_input_format() -> str:
    """The submission format, as printed by ``sixdtg score --print-format``."""
    lines = [f"{fmt.PREDICTIONS_FORMAT} version {fmt.PREDICTIONS_VERSION} (HDF5)", "", "root attributes:"]
    lines += [f"  {a}" for a in fmt.PREDICTION_ATTRS]
    lines += ["", "datasets:"]
    for a in fmt.PREDICTION_ARRAYS:
        lines.append(f"  /{a.path:<12} {a.shape:<10} {a.dtype:<26} {a.doc}")
    lines += ["", f"at most {fmt.MAX_GRASPS_PER_TRIPLET} grasps per triplet; every triplet of the split must be listed",
              "(with zero grasps if you predict none). Write one from Python with",
              "  sixdtg.benchmark.write_predictions(path, triplet_ids=..., transforms=[...], scores=[...],",
              "                                     dataset_hash=ds.benchmark_hash, split='test', method='mine')",
              "", "error codes:"] + [f"  {k} {v}" for k, v in CODES.items()]
    return "\n".join(lines)
