"""The dataset store (zarr v3): the only module that touches zarr.

Layout and dtypes are defined in :mod:`sixdtg.format` (``SCENE_ARRAYS`` and friends) and explained in
``docs/formats.md``. Each shard is a zarr group written by exactly one writer: it is built in a
temporary folder next to its final place and renamed into place when complete, so a reader (or a
resumed build) sees either a whole shard or none, and a killed writer leaves only a temporary folder
that the next run deletes.
"""

from __future__ import annotations

import json
import os
import shutil
import uuid
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
import zarr
from zarr.codecs import ZstdCodec

from sixdtg import format as fmt
from sixdtg.errors import InputError

_COMPRESSOR = ZstdCodec(level=3)

StrPath = str | os.PathLike[str]
"""A path argument: a string or a :class:`pathlib.Path`."""


def _clean(obj: Any) -> Any:
    """JSON-able copy (zarr attributes are JSON)."""
    return json.loads(json.dumps(obj, default=lambda o: o.item() if isinstance(o, np.generic) else o.tolist()))


DATASET_ENTRIES = (
    "zarr.json",
    fmt.LOCK,
    fmt.ASSETS_GROUP,
    fmt.SCENES_GROUP,
    fmt.VIEWS_GROUP,
    fmt.TRIPLETS_GROUP,
    fmt.IDENTITY_GROUP,
    fmt.RENDER_PENDING,
)
"""The entries a dataset store holds at its top: nothing else is ever written there, and an output
folder that holds anything else is refused (:func:`sixdtg.fileio.check_output`)."""


def is_dataset_root(zarr_json: StrPath) -> bool:
    """``zarr_json`` is the root metadata of a sixdtg dataset store (format attribute)."""
    try:
        meta = json.loads(Path(zarr_json).read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return (
        isinstance(meta, dict)
        and meta.get("node_type") == "group"
        and isinstance(meta.get("attributes"), dict)
        and meta["attributes"].get("format") == fmt.DATASET_FORMAT
    )


def create_or_open_root(
    path: StrPath,
    attrs: Mapping[str, Any],
    *,
    compare_keys: Sequence[str] = ("format", "format_version", "config"),
    reset_entries: Callable[[dict[str, Any]], Iterable[str] | None] | None = None,
) -> dict[str, Any]:
    """Create the store's root group with ``attrs``, or check that an existing root matches them.

    Returns the root attributes. A store built with another config is refused (name the keys), unless
    ``reset_entries(old_attrs)`` returns the names of this stage's own entries to delete so that the
    store starts again (a store that holds no finished work of the old config). The root is created
    without deleting anything in the folder (the caller has checked that it holds only the store's
    own entries).
    """
    path = Path(path)
    attrs = _clean(attrs)
    if (path / "zarr.json").is_file():
        if not is_dataset_root(path / "zarr.json"):
            raise InputError(f"{path}: zarr.json there is not a sixdtg dataset store; choose a new or empty --out")
        g = zarr.open_group(str(path), mode="r+")
        old = dict(g.attrs)
        differs = [k for k in compare_keys if old.get(k) != attrs.get(k)]
        if not differs:
            return old
        names = reset_entries(old) if reset_entries is not None else None
        if names is None:
            raise InputError(
                f"{path}: existing dataset store has another {differs[0]}; use a new output folder or the same config"
            )
        for n in names:
            p = path / n
            if p.is_dir():
                shutil.rmtree(p)
            elif p.exists():
                p.unlink()
        (path / "zarr.json").unlink()
    path.mkdir(parents=True, exist_ok=True)
    g = zarr.open_group(str(path), mode="a", zarr_format=3)
    g.attrs.update(attrs)
    return attrs


def update_root_attrs(path: StrPath, **attrs: Any) -> None:
    g = zarr.open_group(str(path), mode="r+")
    g.attrs.update(_clean(attrs))


def root_attrs(path: StrPath) -> dict[str, Any]:
    path = Path(path)
    if not (path / "zarr.json").is_file():
        raise InputError(f"{path}: not a sixdtg dataset store (zarr.json missing)")
    return dict(zarr.open_group(str(path), mode="r").attrs)


_ROW_COMPRESSOR = ZstdCodec(level=3)
"""Per-view arrays: Zstd 3 beat Blosc-Zstd with byte shuffle on real int16 views (3.3x vs 3.0x against
raw float32; scripts/perf/bench_dataset.py --backends)."""


def write_group(
    path: StrPath,
    arrays: Mapping[str, Any],
    attrs: Mapping[str, Any] | None = None,
    row_chunked: Sequence[str] = (),
    chunk_rows: Mapping[str, int] | None = None,
) -> None:
    """Write a complete group atomically: every array whole, then rename the folder into place.

    Arrays are one chunk each (Zstd level 3), except those named in ``row_chunked``: one chunk per row
    (first axis), all rows in one zarr shard, so that one row reads alone; and those in ``chunk_rows``
    (name -> rows): chunks of that many rows in one shard, so that a slice reads only its chunks.
    """
    chunk_rows = chunk_rows or {}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".tmp-{path.name}-{uuid.uuid4().hex[:8]}"
    g = zarr.open_group(str(tmp), mode="w", zarr_format=3)
    for name, arr in arrays.items():
        arr = np.ascontiguousarray(arr)
        chunks = tuple(max(1, s) for s in arr.shape) if arr.ndim else ()
        if name in chunk_rows and arr.ndim and arr.shape[0] > chunk_rows[name]:
            r = chunk_rows[name]
            shard = (-(-arr.shape[0] // r) * r,) + chunks[1:]  # a whole number of chunks
            a = g.create_array(
                name,
                shape=arr.shape,
                dtype=arr.dtype,
                chunks=(r,) + chunks[1:],
                shards=shard,
                compressors=[_ROW_COMPRESSOR],
            )
        elif name in row_chunked and arr.ndim and arr.shape[0] > 0:
            a = g.create_array(
                name,
                shape=arr.shape,
                dtype=arr.dtype,
                chunks=(1,) + chunks[1:],
                shards=chunks,
                compressors=[_ROW_COMPRESSOR],
            )
        else:
            a = g.create_array(name, shape=arr.shape, dtype=arr.dtype, chunks=chunks, compressors=[_COMPRESSOR])
        if arr.size:
            a[...] = arr
    if attrs:
        g.attrs.update(_clean(attrs))
    if path.exists():  # an earlier complete copy of the same deterministic content
        shutil.rmtree(path)
    os.replace(tmp, path)


def read_group(path: StrPath, names: Iterable[str] | None = None) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """``(arrays, attrs)`` of a group; a damaged group raises InputError naming it."""
    path = Path(path)
    try:
        g = zarr.open_group(str(path), mode="r")
        keys = names if names is not None else sorted(g.array_keys())
        arrays = {k: cast(np.ndarray, cast(zarr.Array, g[k])[...]) for k in keys}
        return arrays, dict(g.attrs)
    except Exception as exc:  # zarr raises many types for damaged data
        raise InputError(f"{path}: damaged or missing shard ({type(exc).__name__}: {exc})") from exc


def open_arrays(path: StrPath, names: Iterable[str]) -> dict[str, zarr.Array]:
    """Lazy zarr array handles of a group (for row reads); a damaged group raises InputError."""
    path = Path(path)
    try:
        g = zarr.open_group(str(path), mode="r")
        return {k: cast(zarr.Array, g[k]) for k in names}
    except Exception as exc:
        raise InputError(f"{path}: damaged or missing shard ({type(exc).__name__}: {exc})") from exc


def read_row(arr: zarr.Array, i: int, path: StrPath | None = None) -> Any:
    """Row ``i`` of a lazy array; errors name the shard."""
    try:
        return arr[i]
    except Exception as exc:
        raise InputError(f"{path or arr}: damaged shard ({type(exc).__name__}: {exc})") from exc


def complete_groups(parent: StrPath) -> list[str]:
    """Names of the complete groups under ``parent`` (temporary folders excluded), sorted."""
    parent = Path(parent)
    if not parent.is_dir():
        return []
    return sorted(
        p.name for p in parent.iterdir() if p.is_dir() and not p.name.startswith(".") and (p / "zarr.json").is_file()
    )


def remove_partial(parent: StrPath) -> int:
    """Delete temporary folders left by killed writers; returns how many."""
    parent = Path(parent)
    n = 0
    if parent.is_dir():
        for p in parent.iterdir():
            if p.name.startswith(".tmp-"):
                shutil.rmtree(p, ignore_errors=True)
                n += 1
    return n


def shard_name(i: int) -> str:
    return f"{fmt.SHARD_PREFIX}{i:05d}"
