"""What the two submission formats share: the typed record a read file becomes, the file opened once
through the untrusted-HDF5 reader, and the checks and error codes both formats apply.

A submission file (one-stage ``sixdtg-predictions`` or two-stage ``sixdtg-two-stage``) is opened once by
:func:`open_root`: the path, the root's links and the root attributes go through :mod:`sixdtg.untrusted`,
and :func:`sixdtg.benchmark.scorer.open_submission` reads the ``format`` attribute to pick the track's
reader, which takes the same open :class:`SubmissionRoot` (:func:`read_datasets`). The result is a
:class:`Submission`: :class:`sixdtg.benchmark.predictions.Predictions` or
:class:`sixdtg.benchmark.two_stage_file.TwoStageSubmission`.
"""

from __future__ import annotations

import contextlib
import hashlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import h5py
import numpy as np

from sixdtg import format as fmt
from sixdtg import untrusted
from sixdtg.problems import Problem

COMMON_CODES = {
    "E001": "file cannot be read as HDF5",
    "E002": "missing or wrong root attribute (format, format_version, dataset_hash, split, method)",
    "E003": "file (or its data once decompressed) larger than the limit",
    "E010": "triplet ids of the split missing from the file",
    "E011": "triplet ids not in the split",
    "E012": "duplicate triplet ids",
    "E013": f"triplet ids longer than {untrusted.MAX_ID_BYTES} bytes",
    "E020": "missing dataset or wrong shape",
    "E021": "wrong dtype",
    "E040": "offsets not monotone, not starting at 0, or not ending at M",
    "E060": "dataset hash differs from the dataset's benchmark hash",
    "E061": "split is not one of the dataset's splits",
    **untrusted.CODES,
}
"""Error codes both formats share (each format's ``CODES`` adds its own)."""


def codes(own: dict) -> dict:
    """A format's error-code table: :data:`COMMON_CODES` with its own codes, sorted by code."""
    return dict(sorted({**COMMON_CODES, **own}.items()))


@dataclass(frozen=True)
class Submission:
    """A read and validated submission: the fields both tracks share. ``offsets`` (T+1,) int64 index the
    rows of triplet i (:meth:`of`); ``sha256`` is the file's digest (or the in-memory arrays')."""

    track: ClassVar[str] = ""
    path: str
    method: str
    split: str
    dataset_hash: str
    triplet_ids: list
    offsets: np.ndarray
    sha256: str

    def of(self, i: int) -> slice:
        return slice(int(self.offsets[i]), int(self.offsets[i + 1]))


def record_fields(root: SubmissionRoot, ids: list, data: dict) -> dict:
    """The :class:`Submission` fields of a checked file: its path, root attributes, ids, offsets and digest."""
    a = root.attrs
    return dict(
        path=str(root.path),
        method=a["method"],
        split=a["split"],
        dataset_hash=a["dataset_hash"],
        triplet_ids=ids,
        offsets=data["offsets"].astype(np.int64),
        sha256=file_sha256(root.path),
    )


@dataclass
class SubmissionRoot:
    """A submission file open for reading, after the checks of its root: its size, its hard-linked
    members (external and soft links already refused), its datasets, its root attributes (None where
    absent or refused) and every problem found so far."""

    path: Path
    file: h5py.File
    size: int
    members: dict
    datasets: dict
    attrs: dict
    problems: list


@contextlib.contextmanager
def open_root(path, max_bytes: int) -> Iterator[SubmissionRoot]:
    """Open a submission file once: :func:`sixdtg.untrusted.open_file` (E001, E003, E004 raise at once),
    then its root members and attributes (problems collected, nothing else read)."""
    f, size = untrusted.open_file(Path(path), max_bytes)
    with f:
        problems: list[Problem] = []
        members = untrusted.root_members(f, problems)
        datasets = {k: v for k, v in members.items() if isinstance(v, h5py.Dataset)}
        attrs = untrusted.read_attrs(f, fmt.PREDICTION_ATTRS, size, datasets, problems)
        yield SubmissionRoot(Path(path), f, size, members, datasets, attrs, problems)


def _found(root: SubmissionRoot, names: tuple) -> dict:
    """The format's datasets present in the file (a group in a dataset's place is E020)."""
    found = {}
    for name in names:
        if name in root.members and not isinstance(root.members[name], h5py.Dataset):
            root.problems.append(Problem("E020", f"/{name} is a group, expected a dataset"))
        elif name in root.datasets:
            found[name] = root.datasets[name]
    return found


def _declared_problem(name: str, d: h5py.Dataset, check: tuple, cap) -> Problem | None:
    """Why a dataset's declared shape, dtype, id width, row count or storage is refused, or None."""
    shape, kinds, _ = check
    exp = "(" + ", ".join("N" if x is None else str(x) for x in shape) + ("," if len(shape) == 1 else "") + ")"
    if d.ndim != len(shape) or any(x is not None and x != a for x, a in zip(shape, d.shape)):
        return Problem("E020", f"/{name} has shape {d.shape}, expected {exp}")
    dt = d.dtype
    if dt.kind not in kinds or dt.fields is not None or dt.subdtype is not None:
        want = {"S": "fixed-length ASCII bytes", "iu": "integer", "f": "float"}[kinds]
        return Problem("E021", f"/{name} has dtype {dt}, expected {want}")
    if kinds == "S" and dt.itemsize > untrusted.MAX_ID_BYTES:
        return Problem("E013", f"/{name} holds ids of {dt.itemsize} bytes, the limit is {untrusted.MAX_ID_BYTES}")
    if cap is not None and d.ndim and d.shape[0] > cap:
        return Problem("E051", f"/{name} has {d.shape[0]} rows, the split allows at most {cap}")
    return untrusted.storage_problem(name, d)


def read_datasets(
    root: SubmissionRoot,
    names: tuple,
    checks_of: Callable[[dict], dict],
    *,
    max_bytes: int,
    header: dict,
    max_rows: dict | None = None,
    min_itemsize: int = 1,
) -> dict:
    """The checked read of a format's datasets from an open file: ``{name: array}``.

    names : the datasets of the format, in order; the last ones may be optional (``checks_of`` says).
    checks_of(found) : ``{name: (shape with None for any, dtype kinds, required)}`` from the found datasets.
    max_rows : ``{name: largest first dimension}``, checked on the declared shapes before any data is read.
    header : keyword arguments of :func:`check_root_attrs` (format name, version, splits, dataset hash).
    min_itemsize : bytes per element counted for the size limit (what the reader converts to).
    Problems are appended to ``root.problems``; datasets with a problem are left out of the arrays.
    """
    problems = root.problems
    check_root_attrs(root.attrs, problems, **header)
    found = _found(root, names)
    refused = {n for n in names if any(p.message.startswith(f"/{n} ") for p in problems)}
    checks = checks_of(found)
    for name in names:
        if name not in found and name not in refused and checks[name][2]:
            problems.append(Problem("E020", f"/{name} is missing"))
    ok = {}
    for name, d in found.items():
        bad = _declared_problem(name, d, checks[name], (max_rows or {}).get(name))
        if bad is not None:
            problems.append(bad)
        else:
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
    return data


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
        problems.append(Problem("E002", f"attribute format is {short(attrs['format'])}, expected {fmt_name!r}"))
    if attrs["format_version"] != version:
        problems.append(
            Problem("E002", f"attribute format_version is {short(attrs['format_version'])}, expected {version}")
        )
    for k in ("dataset_hash", "split", "method"):
        if not isinstance(attrs[k], str) or not attrs[k]:
            if not any(p.message.startswith(f"attribute {k} ") for p in problems):
                problems.append(Problem("E002", f"attribute {k} is missing or not a string"))
    if isinstance(attrs["split"], str) and attrs["split"] and attrs["split"] not in splits:
        problems.append(Problem("E061", f"split {short(attrs['split'])} is not one of {', '.join(splits)}"))
    if dataset_hash is not None and isinstance(attrs["dataset_hash"], str) and attrs["dataset_hash"] != dataset_hash:
        problems.append(
            Problem(
                "E060",
                f"dataset_hash {attrs['dataset_hash'][:16]!r}... was made for another dataset "
                f"(this one is {dataset_hash[:16]}...)",
            )
        )


def short(v, n: int = 64) -> str:
    """``repr(v)``, cut to ``n`` characters: a hostile value is never echoed whole."""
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
        problems.append(Problem("E012", "duplicate triplet ids", [short(d) for d in dup[:5]], len(dup)))
    if expected_ids is not None:
        exp = set(expected_ids)
        got = set(ids)
        missing = sorted(exp - got)
        extra = sorted(got - exp)
        if missing:
            problems.append(
                Problem(
                    "E010", f"triplet ids of split {attrs['split']!r} missing from the file", missing[:5], len(missing)
                )
            )
        if extra:
            problems.append(
                Problem(
                    "E011", f"triplet ids not in split {attrs['split']!r}", [short(e) for e in extra[:5]], len(extra)
                )
            )
    elif known_ids is not None:
        extra = sorted(set(ids) - set(known_ids))
        if extra:
            problems.append(
                Problem(
                    "E011",
                    "triplet ids not in the dataset (the file names no valid split)",
                    [short(e) for e in extra[:5]],
                    len(extra),
                )
            )
    return ids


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
        problems.append(
            Problem("E040", f"/offsets must start at 0, never decrease and end at M = {m}", where, max(1, len(where)))
        )
        return None
    return np.diff(o)


def file_sha256(path) -> str:
    """The SHA-256 of a file's bytes, read in 1 MiB chunks (a submission's ``submission_sha256``)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
