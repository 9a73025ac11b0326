"""Reading and writing ACRONYM-format grasp files (and AGD's task-labelled variant) as SourceObjects.

This module owns the ACRONYM/AGD file layout: file names ``<Category>_<id>_<scale>.h5``, the HDF5 keys,
which grasps are kept (simulation successes), how AGD ``grasps/good_<name>`` sets become 6DTG task sets
(via :func:`sixdtg.vocab.agd_task_map`), the AGD train/test split files, and our writer of the same
layout. See ``docs/acronym.md``.

Grasp files are untrusted input: they are opened read-only, every dataset's kind, dtype and shape is
checked before its data is read, external links / external storage / virtual datasets are refused,
and ``object/file`` may not leave the mesh root. Every failure is an :class:`~sixdtg.errors.InputError`
whose message starts with the file path and names the HDF5 key.
"""

from __future__ import annotations

import json
import os
import posixpath
import tempfile
import time
from pathlib import Path, PurePosixPath, PureWindowsPath

import h5py
import numpy as np
import trimesh

from sixdtg.assets.source import SourceObject
from sixdtg.errors import FormatVersionError, InputError
from sixdtg.gripper import MAX_WIDTH as GRIPPER_WIDTH
from sixdtg.gripper import is_rigid
from sixdtg.vocab import agd_task_map, vocabulary
from sixdtg.fileio import h5_writing

FORMAT = "acronym"
FORMAT_VERSION = 1
"""Root attributes ``sixdtg_format`` / ``sixdtg_format_version`` written by :func:`write_acronym_file`."""

GRIPPER_TYPE = "panda"
GRIPPER_CONFIGURATION = 0.04
"""ACRONYM's ``gripper/configuration``: half the constant 0.08 m opening."""

MAX_ROWS = 1_000_000
"""Largest number of grasp rows (per array or task set) accepted from a file."""
MAX_FACES = 20_000_000
MAX_PARTS = 4096
MAX_STRING_BYTES = 4096
MAX_SPLIT_FILE_BYTES = 16 * 2**20
MATCH_ATOL = 1e-9
"""Tolerance for matching a ``good_*`` row to a grasp row when the bytes differ (AGD rows are exact)."""

K_TRANSFORMS = "grasps/transforms"
K_ADJUST = "grasps/transforms_adjust"
K_SUCCESS = "grasps/qualities/flex/object_in_gripper"
K_QUALITY = "grasps/qualities/antipodal/quality"
K_WIDTH = "grasps/qualities/antipodal/width"
"""Ours: contact width (m) of each sampled grasp; the pre-grasp opening follows from it."""
K_GRIPPER_TYPE = "gripper/type"
K_GRIPPER_CONF = "gripper/configuration"
K_FILE = "object/file"
K_SCALE = "object/scale"
K_FACE_PARTS = "object/face_parts"
K_PART_NAMES = "object/part_names"
_OBJECT_FLOATS = ("mass", "friction", "density", "volume")
_STANDARD_KEYS = {
    K_TRANSFORMS, K_SUCCESS, K_QUALITY, K_WIDTH, K_GRIPPER_TYPE, K_GRIPPER_CONF, K_FILE, K_SCALE, K_FACE_PARTS,
    K_PART_NAMES, "object/com", "object/inertia", *(f"object/{k}" for k in _OBJECT_FLOATS),
}


MIN_EXTENT = 1e-3
MAX_EXTENT = 10.0
"""Accepted size (m) of a scaled mesh: its largest bounding-box side must lie in [MIN_EXTENT, MAX_EXTENT].

The scale itself is not bounded (AGD meshes are stored in many units; one file's scale is 5e-10): the
check is on what the scale makes of the mesh, so ``1e-300`` (a mesh of no size) and ``1e300`` (one that
overflows) are refused while every real object is kept."""


class UnknownCategoryError(InputError):
    """The file's ACRONYM category has no 6DTG category (e.g. ``Table``)."""


class ScaleError(InputError):
    """The ``<scale>`` part of a grasp file name, or ``object/scale``, is not a positive finite number."""


# --------------------------------------------------------------------------------------------- names


def parse_grasp_filename(name) -> tuple[str, str, float]:
    """``"<Category>_<id>_<scale>.h5"`` (name or path) -> ``(acronym_category, shapenet_id, scale)``.

    The scale is parsed at the full precision written in the name (``object/scale`` is rounded).
    Raises InputError when the name does not follow the pattern or the scale is not a positive number.
    """
    p = Path(str(name))
    stem = p.name[:-3] if p.name.endswith(".h5") else p.name
    parts = stem.rsplit("_", 2)
    if len(parts) != 3 or not all(parts):
        raise InputError(f"{name}: file name does not follow <Category>_<id>_<scale>.h5")
    cat, sid, s = parts
    try:
        scale = float(s)
    except ValueError:
        raise ScaleError(f"{name}: file name scale {s!r} is not a number; expected a positive finite number") from None
    if not np.isfinite(scale) or scale <= 0:
        raise ScaleError(f"{name}: file name scale {s!r} is not a positive finite number")
    return cat, sid, scale


def _category_of(acronym_category: str, label) -> str:
    names = agd_task_map()["acronym_category_names"]
    if acronym_category in names:
        return names[acronym_category]
    if acronym_category in vocabulary().categories:
        return acronym_category
    raise UnknownCategoryError(
        f"{label}: ACRONYM category {acronym_category!r} has no 6DTG category "
        f"(known: {', '.join(sorted(names))})"
    )


def _safe_relpath(rel: str, label, key: str = K_FILE) -> str:
    """Normalised relative POSIX path, or InputError if it is absolute or leaves its root."""
    if not rel or "\x00" in rel:
        raise InputError(f"{label}: /{key} is empty or holds a NUL byte")
    unified = rel.replace("\\", "/")
    if PurePosixPath(unified).is_absolute() or PureWindowsPath(rel).drive or PureWindowsPath(rel).root:
        raise InputError(f"{label}: /{key} = {rel!r} is an absolute path; it must be relative to the mesh root")
    norm = posixpath.normpath(unified)
    if norm == ".." or norm.startswith("../") or norm == ".":
        raise InputError(f"{label}: /{key} = {rel!r} resolves outside the mesh root")
    return norm


# ----------------------------------------------------------------------------------------- h5 reading


class _Reader:
    """Checked access to an untrusted HDF5 file: every read names the file and the key."""

    def __init__(self, f: h5py.File, label: str):
        self.f = f
        self.label = label

    def err(self, key: str, msg: str) -> InputError:
        return InputError(f"{self.label}: /{key} {msg}")

    def node(self, key: str):
        """The object at ``key`` or None; refuses external links on the way."""
        cur = self.f
        walked = []
        for part in key.split("/"):
            walked.append(part)
            if not isinstance(cur, h5py.Group):
                return None
            link = cur.get(part, getlink=True)
            if link is None:
                return None
            if isinstance(link, h5py.ExternalLink):
                raise self.err("/".join(walked), "is an external link to another file; refused")
            try:
                cur = cur[part]
            except KeyError:  # dangling soft link
                return None
        return cur

    def dataset(self, key: str, required: bool = True) -> h5py.Dataset | None:
        obj = self.node(key)
        if obj is None:
            if required:
                raise self.err(key, "is missing")
            return None
        if not isinstance(obj, h5py.Dataset):
            raise self.err(key, f"is a {type(obj).__name__}, expected a dataset")
        if obj.is_virtual:
            raise self.err(key, "is a virtual dataset; refused")
        if obj.external:
            raise self.err(key, "stores its data in external files; refused")
        return obj

    def numeric(self, key: str, ds: h5py.Dataset, kinds: str, what: str) -> np.ndarray:
        """Read a numeric dataset after checking its dtype kind (shape must be checked by the caller)."""
        dt = ds.dtype
        if dt.kind not in kinds or dt.fields is not None or dt.subdtype is not None:
            raise self.err(key, f"has dtype {dt}, expected {what}")
        return ds[()]

    def shape_error(self, key: str, ds: h5py.Dataset, expected: str) -> InputError:
        return self.err(key, f"has shape {ds.shape}, expected {expected}")

    def string(self, key: str, required: bool = True) -> str | None:
        ds = self.dataset(key, required)
        if ds is None:
            return None
        if ds.shape != () and ds.shape != (1,):
            raise self.shape_error(key, ds, "() (one string)")
        self._check_string_dtype(key, ds)
        return self._decode(key, ds, ds[()] if ds.shape == () else ds[0])

    def strings(self, key: str, ds: h5py.Dataset) -> list[str]:
        self._check_string_dtype(key, ds)
        vals = ds[()]
        return [self._decode(key, ds, v) for v in np.asarray(vals).ravel()]

    def _check_string_dtype(self, key, ds):
        if h5py.check_string_dtype(ds.dtype) is None:
            raise self.err(key, f"has dtype {ds.dtype}, expected a string")
        info = h5py.check_string_dtype(ds.dtype)
        if info.length is not None and info.length > MAX_STRING_BYTES:
            raise self.err(key, f"holds strings of {info.length} bytes, more than {MAX_STRING_BYTES}")

    def _decode(self, key, ds, v) -> str:
        if isinstance(v, np.ndarray):
            v = v.item()
        if isinstance(v, bytes):
            if len(v) > MAX_STRING_BYTES:
                raise self.err(key, f"is a string of {len(v)} bytes, more than {MAX_STRING_BYTES}")
            try:
                v = v.decode("utf-8")
            except UnicodeDecodeError:
                raise self.err(key, "is not valid UTF-8") from None
        if not isinstance(v, str):
            raise self.err(key, f"holds {type(v).__name__}, expected a string")
        if len(v) > MAX_STRING_BYTES:
            raise self.err(key, f"is a string of {len(v)} characters, more than {MAX_STRING_BYTES}")
        return v

    def scalar(self, key: str, required: bool = True, positive: bool = False) -> float | None:
        ds = self.dataset(key, required)
        if ds is None:
            return None
        if ds.shape not in ((), (1,)):
            raise self.shape_error(key, ds, "() (a scalar)")
        v = float(np.asarray(self.numeric(key, ds, "fiu", "a number")).reshape(()))
        if not np.isfinite(v):
            raise self.err(key, f"is {v}, expected a finite number")
        if positive and v <= 0:
            raise self.err(key, f"is {v}, expected a positive number")
        return v

    def vector(self, key: str, shape: tuple, required: bool = False) -> np.ndarray | None:
        ds = self.dataset(key, required)
        if ds is None:
            return None
        if ds.shape != shape:
            raise self.shape_error(key, ds, str(shape))
        v = np.asarray(self.numeric(key, ds, "fiu", "numbers"), dtype=np.float64)
        if not np.isfinite(v).all():
            raise self.err(key, "holds non-finite values")
        return v

    def transforms(self, key: str, ds: h5py.Dataset, n: int | None = None, allow_empty: bool = False) -> np.ndarray:
        """(N, 4, 4) float64 from a float dataset, shape checked before reading; finite."""
        shp = ds.shape
        if allow_empty and ds.size == 0 and len(shp) in (1, 3) and (len(shp) == 1 or shp[1:] == (4, 4)):
            return np.zeros((0, 4, 4))
        if len(shp) != 3 or shp[1:] != (4, 4):
            raise self.shape_error(key, ds, "(N, 4, 4)" + (" or (0,)" if allow_empty else ""))
        if n is not None and shp[0] != n:
            raise self.shape_error(key, ds, f"({n}, 4, 4) like /{K_TRANSFORMS}")
        if shp[0] > MAX_ROWS:
            raise self.err(key, f"has {shp[0]} rows, more than the {MAX_ROWS} accepted")
        T = np.asarray(self.numeric(key, ds, "f", "floating point"), dtype=np.float64)
        bad = ~np.isfinite(T).all(axis=(1, 2))
        if bad.any():
            raise self.err(key, f"has non-finite values in {int(bad.sum())} of {len(T)} rows "
                                f"(first bad row {int(np.flatnonzero(bad)[0])})")
        return T


def _open(path: Path, label: str) -> h5py.File:
    if not path.exists():
        raise InputError(f"{label}: file not found")
    if not path.is_file():
        raise InputError(f"{label}: not a regular file (a folder, FIFO or device); expected an HDF5 grasp file")
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise InputError(f"{label}: not a readable HDF5 file ({exc})") from None


def _small_attr(r: _Reader, name: str):
    """A root attribute, or None; refuses large or non-scalar ones before reading them."""
    attrs = r.f.attrs
    if name not in attrs:
        return None
    aid = attrs.get_id(name)
    if aid.get_storage_size() > MAX_STRING_BYTES or aid.shape not in ((), (1,)):
        raise InputError(f"{r.label}: root attribute {name} is not a small scalar")
    return attrs[name]


def _check_format_attrs(r: _Reader) -> None:
    fmt = _small_attr(r, "sixdtg_format")
    ver = _small_attr(r, "sixdtg_format_version")
    if fmt is not None:
        fmt = fmt.decode() if isinstance(fmt, bytes) else str(fmt)
        if fmt != FORMAT:
            raise InputError(f"{r.label}: root attribute sixdtg_format is {fmt!r}, expected {FORMAT!r}")
    if ver is not None:
        try:
            ver = int(np.asarray(ver).reshape(()))
        except (TypeError, ValueError):
            raise InputError(f"{r.label}: root attribute sixdtg_format_version is not an integer") from None
        if ver != FORMAT_VERSION:
            raise FormatVersionError(
                f"{r.label}: root attribute sixdtg_format_version is {ver}; this sixdtg reads version {FORMAT_VERSION}"
            )


def _mesh_path(r: _Reader, mesh_root: Path) -> tuple[str, Path]:
    rel = r.string(K_FILE)
    norm = _safe_relpath(rel, r.label)
    return rel, mesh_root / norm


def check_mesh_file(mesh_file: Path, mesh_root: Path, rel: str, label: str) -> Path:
    """The mesh file's real path, after checking that it is a regular file inside the mesh root.

    A link (the file or a folder on its way) that leads out of the mesh root is refused: a grasp file
    must not make the toolkit read what its folder does not hold.
    """
    if not mesh_file.exists():
        raise InputError(f"{label}: /{K_FILE} = {rel!r}: mesh not found under the mesh root ({mesh_file})")
    real, root = mesh_file.resolve(), Path(mesh_root).resolve()
    if not real.is_relative_to(root):
        raise InputError(f"{label}: /{K_FILE} = {rel!r}: mesh {mesh_file} resolves outside the mesh root "
                         f"{mesh_root} (through a link); only files inside the asset folder are read")
    if not real.is_file():
        raise InputError(f"{label}: /{K_FILE} = {rel!r}: mesh {mesh_file} is not a regular file")
    return real


def parse_mesh(mesh_file: Path, label: str, rel: str | None = None) -> trimesh.Trimesh:
    """The unscaled mesh as stored (no vertex merging), or InputError "cannot parse mesh FILE (why)".

    The one mesh loader of the toolkit: ACRONYM/AGD files and user meshes both come through it.
    """
    where = f"{label}: /{K_FILE} = {rel!r}: " if rel is not None else ""
    what = f"{where}cannot parse mesh {mesh_file}"
    try:
        raw = trimesh.load(mesh_file, force="mesh", process=False)
    except ImportError:  # trimesh guessing a text encoding of random bytes
        raise InputError(f"{what} (not a mesh in a format trimesh reads)") from None
    except Exception as exc:  # trimesh raises many types on malformed meshes
        raise InputError(f"{what} ({type(exc).__name__}: {str(exc)[:200]})") from None
    if not isinstance(raw, trimesh.Trimesh) or len(raw.faces) == 0:
        raise InputError(f"{what} (no triangles)")
    if len(raw.faces) > MAX_FACES:
        raise InputError(f"{what} ({len(raw.faces)} faces, more than {MAX_FACES})")
    if not np.isfinite(raw.vertices).all():
        raise InputError(f"{what} (non-finite vertices)")
    return raw


def check_scaled_extent(mesh: trimesh.Trimesh, scale: float, label: str, mesh_name) -> None:
    """Refuse a scale that makes the unscaled ``mesh`` non-finite or outside [MIN_EXTENT, MAX_EXTENT] m across."""
    v = mesh.vertices
    ext = float(np.max(v.max(0) - v.min(0))) * float(scale)  # a Python float: overflow gives inf, no warning
    if not np.isfinite(ext):
        raise ScaleError(f"{label}: scale {scale!r} makes mesh {mesh_name} non-finite (overflow); "
                         f"expected a scale that gives an object {MIN_EXTENT} to {MAX_EXTENT} m across")
    if not MIN_EXTENT <= ext <= MAX_EXTENT:
        raise ScaleError(f"{label}: scale {scale!r} makes mesh {mesh_name} {ext:.3g} m across; expected "
                         f"{MIN_EXTENT} to {MAX_EXTENT} m (is the scale in the file name right?)")


def _load_mesh(mesh_file: Path, rel: str, label: str, scale: float, cache: dict | None,
               mesh_root: Path | None = None) -> trimesh.Trimesh:
    real = check_mesh_file(mesh_file, mesh_root if mesh_root is not None else mesh_file.parent, rel, label)
    raw = cache.get(real) if cache is not None else None
    if raw is None:
        raw = parse_mesh(real, label, rel)
        if cache is not None:
            cache[real] = raw
    check_scaled_extent(raw, scale, label, mesh_file)
    mesh = raw.copy()
    mesh.apply_scale(scale)
    return mesh


# ------------------------------------------------------------------------------------------ matching


def _row_keys(A: np.ndarray) -> np.ndarray:
    """One hashable/sortable void value per (4,4) float64 row; -0.0 and 0.0 map to the same key."""
    flat = np.ascontiguousarray(A.reshape(len(A), 16) + 0.0, dtype=np.float64)
    return flat.view(np.dtype((np.void, 16 * 8))).ravel()


def _match_rows(good: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """(K,) int64: row of ``ref`` (N,4,4) equal to each ``good`` row (first such row), -1 where none.

    Exact byte matching (vectorised through np.unique); rows left over are compared with a
    ``MATCH_ATOL`` max-abs tolerance.
    """
    n, k = len(ref), len(good)
    out = np.full(k, -1, np.int64)
    if n == 0 or k == 0:
        return out
    keys, inv = np.unique(np.concatenate([_row_keys(ref), _row_keys(good)]), return_inverse=True)
    inv = inv.ravel()
    first = np.full(len(keys), -1, np.int64)
    first[inv[:n][::-1]] = np.arange(n)[::-1]
    out[:] = first[inv[n:]]
    miss = np.flatnonzero(out < 0)
    if miss.size:
        R = ref.reshape(n, 16)
        G = good.reshape(k, 16)
        step = max(1, 4_000_000 // (16 * n))
        for s in range(0, miss.size, step):
            idx = miss[s:s + step]
            d = np.abs(G[idx][:, None, :] - R[None]).max(-1)
            j = d.argmin(1)
            ok = d[np.arange(len(idx)), j] <= MATCH_ATOL
            out[idx[ok]] = j[ok]
    return out


# ------------------------------------------------------------------------------------------- loading


def load_acronym_file(h5_path, mesh_root=None, *, use_adjusted: bool = True, split: str | None = None,
                      category: str | None = None) -> SourceObject:
    """Read one ACRONYM/AGD grasp file and its mesh as a :class:`SourceObject`.

    h5_path : ``<Category>_<id>_<scale>.h5``; mesh_root : folder that ``object/file`` is relative to
    (default: the parent of the file's ``grasps/`` folder). ``use_adjusted`` takes the grasps from
    ``grasps/transforms_adjust`` when present (AGD), else ``grasps/transforms``. ``split`` is stored in
    the metadata when given. ``category`` (ACRONYM or 6DTG name) is needed only when the file name does
    not follow the ACRONYM pattern.

    Keeps the rows with ``object_in_gripper == 1``; AGD ``good_<name>`` sets become task sets through
    :func:`sixdtg.vocab.agd_task_map`. Raises InputError (UnknownCategoryError for e.g. ``Table``).
    """
    return _load_file(Path(h5_path), mesh_root, use_adjusted=use_adjusted, split=split, category=category)


def _load_file(h5_path: Path, mesh_root, *, use_adjusted=True, split=None, category=None,
               mesh_cache: dict | None = None) -> SourceObject:
    label = str(h5_path)
    name = h5_path.name
    try:
        acr_cat, shapenet_id, name_scale = parse_grasp_filename(name)
    except ScaleError:
        raise
    except InputError:
        if category is None:
            raise InputError(f"{label}: file name does not follow <Category>_<id>_<scale>.h5; "
                             "pass category= to read it") from None
        acr_cat, shapenet_id, name_scale = category, h5_path.stem, None
    cat = _category_of(acr_cat, label)
    mesh_root = Path(mesh_root) if mesh_root is not None else h5_path.resolve().parent.parent

    with _open(h5_path, label) as f:
        r = _Reader(f, label)
        _check_format_attrs(r)
        required = [K_TRANSFORMS, K_SUCCESS, K_GRIPPER_TYPE, K_FILE] + ([K_SCALE] if name_scale is None else [])
        missing = [k for k in required if r.node(k) is None]
        if missing:
            raise InputError(f"{label}: missing key(s) {', '.join('/' + k for k in missing)}")

        gtype = r.string(K_GRIPPER_TYPE)
        if gtype != GRIPPER_TYPE:
            raise r.err(K_GRIPPER_TYPE, f"is {gtype!r}; only {GRIPPER_TYPE!r} grasps are supported")
        rel, mesh_file = _mesh_path(r, mesh_root)
        file_scale = r.scalar(K_SCALE, required=name_scale is None, positive=True)
        scale = name_scale if name_scale is not None else file_scale

        # --- shapes first, then data
        ds_t = r.dataset(K_TRANSFORMS)
        if len(ds_t.shape) != 3 or ds_t.shape[1:] != (4, 4):
            raise r.shape_error(K_TRANSFORMS, ds_t, "(N, 4, 4)")
        n = ds_t.shape[0]
        ds_s = r.dataset(K_SUCCESS)
        if ds_s.shape != (n,):
            raise r.shape_error(K_SUCCESS, ds_s, f"({n},) like /{K_TRANSFORMS}")
        ds_a = r.dataset(K_ADJUST, required=False)
        ds_q = r.dataset(K_QUALITY, required=False)
        if ds_q is not None and ds_q.shape != (n,):
            raise r.shape_error(K_QUALITY, ds_q, f"({n},) like /{K_TRANSFORMS}")
        ds_w = r.dataset(K_WIDTH, required=False)
        if ds_w is not None and ds_w.shape != (n,):
            raise r.shape_error(K_WIDTH, ds_w, f"({n},) like /{K_TRANSFORMS}")

        T_raw = r.transforms(K_TRANSFORMS, ds_t)
        T_adj = r.transforms(K_ADJUST, ds_a, n=n) if ds_a is not None else None
        success = r.numeric(K_SUCCESS, ds_s, "iub", "integer or bool (0/1)")
        if success.dtype.kind != "b" and not np.isin(success, (0, 1)).all():
            bad = np.flatnonzero(~np.isin(success, (0, 1)))
            raise r.err(K_SUCCESS, f"holds values other than 0/1 ({len(bad)} rows, first bad row {int(bad[0])})")
        success = success.astype(bool)
        quality_all = None
        if ds_q is not None:
            quality_all = np.asarray(r.numeric(K_QUALITY, ds_q, "f", "floating point"), dtype=np.float64)
            bad = ~(np.isfinite(quality_all) & (quality_all >= 0) & (quality_all <= 1))
            if bad.any():
                raise r.err(K_QUALITY, f"has {int(bad.sum())} values outside [0, 1] or non-finite "
                                       f"(first bad row {int(np.flatnonzero(bad)[0])})")

        width_all = None
        if ds_w is not None:
            width_all = np.asarray(r.numeric(K_WIDTH, ds_w, "f", "floating point"), dtype=np.float64)
            bad = ~(np.isfinite(width_all) & (width_all >= 0) & (width_all <= GRIPPER_WIDTH))
            if bad.any():
                raise r.err(K_WIDTH, f"has {int(bad.sum())} values outside [0, {GRIPPER_WIDTH}] m or non-finite "
                                     f"(first bad row {int(np.flatnonzero(bad)[0])})")

        use_key = K_ADJUST if (T_adj is not None and use_adjusted) else K_TRANSFORMS
        T_use = T_adj if use_key == K_ADJUST else T_raw
        rigid = is_rigid(T_use)
        if not rigid.all():
            bad = np.flatnonzero(~rigid)
            raise r.err(use_key, f"has {len(bad)} of {n} rows that are not rigid transforms "
                                 f"(first bad row {int(bad[0])})")

        rows = np.flatnonzero(success).astype(np.int64)
        pos_of_row = np.full(n, -1, np.int64)
        pos_of_row[rows] = np.arange(len(rows))
        # AGD good_* rows are rows of transforms_adjust; row i there is the adjusted version of
        # transforms[i], so the row index carries the label whichever array the grasps come from.
        T_ref = T_adj if T_adj is not None else T_raw
        ref_key = K_ADJUST if T_adj is not None else K_TRANSFORMS

        tmap = agd_task_map()
        set_map = tmap["sets"].get(cat, {})
        ignored_names = set(tmap.get("ignored_sets", {}).get(cat, []))
        task_idx: dict[str, list[np.ndarray]] = {}
        task_rows: dict[str, int] = {}
        task_sources: dict[str, list[str]] = {}
        unmatched: dict[str, int] = {}
        unmatched_detail: dict[str, dict] = {}
        duplicates: dict[str, int] = {}
        ignored: dict[str, int] = {}
        other_sets: dict[str, list] = {}
        grasps_group = r.node("grasps")
        set_names = sorted(grasps_group.keys()) if isinstance(grasps_group, h5py.Group) else []
        for sname in set_names:
            key = f"grasps/{sname}"
            if key in (K_TRANSFORMS, K_ADJUST):
                continue
            obj = r.node(key)
            if not sname.startswith("good_"):
                if isinstance(obj, h5py.Dataset):
                    other_sets[sname] = list(obj.shape)
                continue
            ds = r.dataset(key)
            if ds.size == 0:
                if len(ds.shape) not in (1, 3) or (len(ds.shape) == 3 and ds.shape[1:] != (4, 4)):
                    raise r.shape_error(key, ds, "(K, 4, 4) or (0,)")
                G = np.zeros((0, 4, 4))
            else:
                if len(ds.shape) != 3 or ds.shape[1:] != (4, 4):
                    raise r.shape_error(key, ds, "(K, 4, 4) or (0,)")
                if ds.shape[0] > MAX_ROWS:
                    raise r.err(key, f"has {ds.shape[0]} rows, more than the {MAX_ROWS} accepted")
                G = None
            if sname in ignored_names or sname not in set_map:
                ignored[sname] = int(ds.shape[0]) if ds.size else 0
                continue
            if G is None:
                G = r.transforms(key, ds)
            task = set_map[sname]
            ref_row = _match_rows(G, T_ref)
            pos = np.where(ref_row >= 0, pos_of_row[np.maximum(ref_row, 0)], -1)
            ok = pos >= 0
            n_un = int((~ok).sum())
            task_idx.setdefault(task, []).append(pos[ok])
            task_rows[task] = task_rows.get(task, 0) + len(G)
            task_sources.setdefault(task, []).append(sname)
            unmatched[task] = unmatched.get(task, 0) + n_un
            if n_un:
                unmatched_detail[sname] = {"failed_row": int(((ref_row >= 0) & ~ok).sum()),
                                           "no_row": int((ref_row < 0).sum())}
            uniq = np.unique(pos[ok])
            if len(uniq) != int(ok.sum()):
                duplicates[task] = duplicates.get(task, 0) + int(ok.sum()) - len(uniq)
        task_sets = {t: np.unique(np.concatenate(v)).astype(np.int64) for t, v in task_idx.items()}
        missing_sets = sorted(s for s in set_map if s not in set_names)

        # --- part labels
        face_parts = None
        part_names: tuple = ()
        fp_node, pn_node = r.node(K_FACE_PARTS), r.node(K_PART_NAMES)
        if (fp_node is None) != (pn_node is None):
            have, lack = (K_FACE_PARTS, K_PART_NAMES) if pn_node is None else (K_PART_NAMES, K_FACE_PARTS)
            raise InputError(f"{label}: /{have} is present but /{lack} is missing")
        if fp_node is not None:
            ds_fp = r.dataset(K_FACE_PARTS)
            ds_pn = r.dataset(K_PART_NAMES)
            if len(ds_fp.shape) != 1 or ds_fp.shape[0] > MAX_FACES:
                raise r.shape_error(K_FACE_PARTS, ds_fp, "(F,) with F the mesh face count")
            if len(ds_pn.shape) != 1 or ds_pn.shape[0] > MAX_PARTS:
                raise r.shape_error(K_PART_NAMES, ds_pn, f"(P,) with P <= {MAX_PARTS}")
            fp = r.numeric(K_FACE_PARTS, ds_fp, "iu", "integer")
            part_names = tuple(r.strings(K_PART_NAMES, ds_pn))
            if fp.size and (fp.min() < -1 or fp.max() >= len(part_names)):
                raise r.err(K_FACE_PARTS, f"holds values outside [-1, {len(part_names) - 1}] "
                                          f"(-1 = unlabelled, else an index into /{K_PART_NAMES})")
            face_parts = fp.astype(np.int16)

        meta_obj = {k: r.scalar(f"object/{k}", required=False) for k in _OBJECT_FLOATS}
        com = r.vector("object/com", (3,))

    mesh = _load_mesh(mesh_file, rel, label, scale, mesh_cache, mesh_root)
    if face_parts is not None and len(face_parts) != len(mesh.faces):
        raise InputError(f"{label}: /{K_FACE_PARTS} has {len(face_parts)} entries but the mesh "
                         f"{rel!r} has {len(mesh.faces)} faces")

    quality = quality_all[rows] if quality_all is not None else np.ones(len(rows))
    metadata = {
        "source": "acronym",
        "acronym_category": acr_cat,
        "shapenet_id": shapenet_id,
        "scale": float(scale),
        "file_scale": file_scale,
        "mass": meta_obj["mass"],
        "com": None if com is None else [float(c) for c in com],
        "friction": meta_obj["friction"],
        "density": meta_obj["density"],
        "volume": meta_obj["volume"],
        "mesh_file": rel,
        "grasp_file": name,
        "n_rows": int(n),
        "n_success": int(len(rows)),
        "gripper_type": gtype,
        "grasps_from": use_key,
        "task_sets_matched_on": ref_key,
        "task_set_sources": task_sources,
        "task_set_rows": task_rows,
        "unmatched_task_grasps": unmatched,
        "ignored_sets": ignored,
        "missing_sets": missing_sets,
        "other_grasp_sets": other_sets,
    }
    if unmatched_detail:
        metadata["unmatched_detail"] = unmatched_detail
    if duplicates:
        metadata["duplicate_task_grasps"] = duplicates
    if split is not None:
        metadata["split"] = split
    return SourceObject(
        asset_id=h5_path.stem,
        category=cat,
        mesh=mesh,
        grasps=np.ascontiguousarray(T_use[rows]),
        grasp_index=rows,
        quality=np.ascontiguousarray(quality, dtype=np.float64),
        widths=None if width_all is None else np.ascontiguousarray(width_all[rows]),
        task_sets=task_sets,
        face_parts=face_parts,
        part_names=part_names,
        metadata=metadata,
    )


# ---------------------------------------------------------------------------------------- directories


def _layout(root: Path) -> tuple[Path, Path]:
    """``(grasp folder, data root)``: ``root`` holds ``grasps/``, or ``root`` is the grasp folder itself.

    The data root is the mesh root (``object/file`` is relative to it) and holds ``splits/``.
    """
    if (root / "grasps").is_dir():
        return root / "grasps", root
    return root, root.parent


def scan_acronym_dir(root) -> list[tuple[Path, str | None]]:
    """Sorted ``(h5_path, acronym_category)`` for every ``*.h5`` in ``root/grasps`` (or ``root``).

    The category is None where the file name does not follow ``<Category>_<id>_<scale>.h5``.
    """
    root = Path(root)
    gdir, _ = _layout(root)
    if not gdir.is_dir():
        raise InputError(f"{root}: not a folder of ACRONYM grasp files")
    out = []
    for p in sorted(gdir.glob("*.h5")):
        try:
            cat = parse_grasp_filename(p.name)[0]
        except ScaleError:  # the name has its three parts: the category is known, the scale is refused later
            cat = p.name[:-3].rsplit("_", 2)[0]
        except InputError:
            cat = None
        out.append((p, cat))
    return out


def preflight_file(h5_path, mesh_root) -> None:
    """The cheap checks of one grasp file, run on every file before a build writes anything.

    The name's scale, that it is a readable HDF5 file of this layout with the required keys, and that
    ``object/file`` names a regular file inside ``mesh_root``. The mesh itself is parsed by the build.
    """
    h5_path = Path(h5_path)
    label = str(h5_path)
    _, _, name_scale = parse_grasp_filename(h5_path.name)
    with _open(h5_path, label) as f:
        r = _Reader(f, label)
        _check_format_attrs(r)
        missing = [k for k in (K_TRANSFORMS, K_SUCCESS, K_GRIPPER_TYPE, K_FILE) if r.node(k) is None]
        if missing:
            raise InputError(f"{label}: missing key(s) {', '.join('/' + k for k in missing)}")
        rel, mesh_file = _mesh_path(r, Path(mesh_root))
    check_mesh_file(mesh_file, Path(mesh_root), rel, label)


def read_agd_splits(root) -> tuple[dict[str, str], list[dict]]:
    """AGD's split lists: ``(split_of, conflicts)``.

    Reads every ``root/splits/*.json`` (``{"train": [names], "test": [names]}``; the per-category files
    such as ``Knife.json`` or ``mug.json`` and the cross-category ``test.json``). ``split_of`` maps a
    file stem to ``"train"`` or ``"test"``. A file listed as test anywhere is test: ``conflicts`` lists
    the files that some list calls train and another test. Missing folder -> ``({}, [])``.
    """
    sdir = Path(root) / "splits"
    if not sdir.is_dir():
        return {}, []
    seen: dict[str, dict[str, list[str]]] = {}
    for p in sorted(sdir.glob("*.json"), key=lambda q: q.name.lower()):
        if p.stat().st_size > MAX_SPLIT_FILE_BYTES:
            raise InputError(f"{p}: split file is larger than {MAX_SPLIT_FILE_BYTES} bytes")
        try:
            data = json.loads(p.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise InputError(f"{p}: cannot read split file: {exc}") from None
        if not isinstance(data, dict):
            raise InputError(f"{p}: expected an object {{\"train\": [...], \"test\": [...]}}")
        for split, names in data.items():
            if split not in ("train", "test"):
                raise InputError(f"{p}: key {split!r} is not 'train' or 'test'")
            if not isinstance(names, list) or not all(isinstance(x, str) for x in names):
                raise InputError(f"{p}: {split!r} must be a list of grasp file names")
            for x in names:
                if "/" in x or "\\" in x:
                    raise InputError(f"{p}: {split!r} entry {x!r} is not a plain file name")
                stem = x[:-3] if x.endswith(".h5") else x
                seen.setdefault(stem, {}).setdefault(split, []).append(p.name)
    split_of, conflicts = {}, []
    for stem, by in sorted(seen.items()):
        split_of[stem] = "test" if "test" in by else "train"
        if len(by) > 1:
            conflicts.append({"asset_id": stem, **{k: sorted(v) for k, v in by.items()}})
    return split_of, conflicts


def load_acronym_dir(root, *, categories=None, progress: bool = False, use_adjusted: bool = True,
                     on_error: str = "raise") -> tuple[list[SourceObject], dict]:
    """Load every grasp file of an ACRONYM/AGD folder (``root/grasps``, ``root/meshes``, ``root/splits``).

    categories : iterable of 6DTG or ACRONYM category names to keep (default all 6DTG categories).
    on_error : ``"raise"`` (default) or ``"skip"``: a file failing validation is listed in the report.
    Returns ``(objects, report)``; objects are in file-name order, each with ``metadata["split"]`` in
    ``train``/``test``/``unknown``. The report holds ``n_files``, ``n_loaded``, ``skipped``
    (``[{"file", "reason"}]``: unknown categories such as the Table, bad names, failed files),
    ``filtered`` (files of unrequested categories), ``objects_per_category``,
    ``task_grasps``/``unmatched_task_grasps`` (category -> task -> count), ``without_task_sets``
    (category -> objects whose file has no mapped ``good_*`` set: plain ACRONYM files, stable grasps
    only), ``ignored_sets``
    (category -> set -> rows), ``splits`` (counts), ``split_conflicts`` and ``seconds``.
    """
    if on_error not in ("raise", "skip"):
        raise InputError(f"on_error must be 'raise' or 'skip', got {on_error!r}")
    t0 = time.perf_counter()
    root = Path(root)
    files = scan_acronym_dir(root)
    _, mesh_root = _layout(root)
    split_of, conflicts = read_agd_splits(mesh_root)
    wanted = None
    if categories is not None:
        names = agd_task_map()["acronym_category_names"]
        wanted = set()
        for c in categories:
            if c in names:
                wanted.add(names[c])
            else:
                vocabulary().category_id(c)
                wanted.add(c)
    it = files
    if progress:
        from tqdm import tqdm

        it = tqdm(files, desc="ACRONYM files", unit="file")
    objects, skipped, filtered = [], [], 0
    cache: dict = {}
    for path, acr in it:
        if acr is None:
            skipped.append({"file": path.name, "reason": "file name does not follow <Category>_<id>_<scale>.h5"})
            continue
        try:
            cat = _category_of(acr, path.name)
        except UnknownCategoryError:
            skipped.append({"file": path.name, "reason": f"unknown category {acr!r} (no 6DTG category)"})
            continue
        if wanted is not None and cat not in wanted:
            filtered += 1
            continue
        try:
            obj = _load_file(path, mesh_root, use_adjusted=use_adjusted,
                             split=split_of.get(path.stem, "unknown"), mesh_cache=cache)
        except InputError as exc:
            if on_error == "raise":
                raise
            skipped.append({"file": path.name, "reason": str(exc)})
            continue
        objects.append(obj)

    per_cat: dict[str, int] = {}
    task_grasps: dict[str, dict[str, int]] = {}
    unmatched: dict[str, dict[str, int]] = {}
    ignored: dict[str, dict[str, int]] = {}
    without: dict[str, int] = {}
    splits = {"train": 0, "test": 0, "unknown": 0}
    for o in objects:
        per_cat[o.category] = per_cat.get(o.category, 0) + 1
        if not o.task_sets:
            without[o.category] = without.get(o.category, 0) + 1
        tg = task_grasps.setdefault(o.category, {})
        um = unmatched.setdefault(o.category, {})
        for t, idx in o.task_sets.items():
            tg[t] = tg.get(t, 0) + len(idx)
        for t, k in o.metadata["unmatched_task_grasps"].items():
            um[t] = um.get(t, 0) + k
        for s, k in o.metadata["ignored_sets"].items():
            ig = ignored.setdefault(o.category, {})
            ig[s] = ig.get(s, 0) + k
        splits[o.metadata["split"]] = splits.get(o.metadata["split"], 0) + 1
    loaded = {o.asset_id for o in objects}
    report = {
        "root": str(root),
        "n_files": len(files),
        "n_loaded": len(objects),
        "skipped": skipped,
        "filtered": filtered,
        "objects_per_category": per_cat,
        "task_grasps": task_grasps,
        "unmatched_task_grasps": unmatched,
        "without_task_sets": without,
        "ignored_sets": ignored,
        "splits": splits,
        "split_conflicts": [c for c in conflicts if c["asset_id"] in loaded],
        "split_entries_without_file": sorted(set(split_of) - {p.stem for p, _ in files}),
        "seconds": round(time.perf_counter() - t0, 3),
    }
    return objects, report


def load_table_mesh(root) -> trimesh.Trimesh | None:
    """The scaled mesh of the folder's ``Table_*.h5`` grasp file (first in name order), or None."""
    root = Path(root)
    tables = [p for p, c in scan_acronym_dir(root) if c == "Table"]
    if not tables:
        return None
    path = tables[0]
    label = str(path)
    _, _, name_scale = parse_grasp_filename(path.name)
    _, mesh_root = _layout(root)
    with _open(path, label) as f:
        r = _Reader(f, label)
        _check_format_attrs(r)
        rel, mesh_file = _mesh_path(r, mesh_root)
    return _load_mesh(mesh_file, rel, label, name_scale, None, mesh_root)


# -------------------------------------------------------------------------------------------- writing


def _as_str_list(values, what: str) -> list[str]:
    out = []
    for v in values:
        if isinstance(v, bytes):
            v = v.decode("utf-8")
        if not isinstance(v, str):
            raise InputError(f"{what}: {v!r} is not a string")
        out.append(v)
    return out


def write_acronym_file(path, *, mesh_file: str, scale: float, transforms, success, quality=None, widths=None,
                       mass: float = 0.0, com=(0.0, 0.0, 0.0), volume: float = 0.0, density: float = 150.0,
                       friction: float = 1.0, inertia=None, face_parts=None, part_names=None,
                       extra: dict | None = None) -> Path:
    """Write an ACRONYM-layout grasp file atomically (temp file in the same folder, then os.replace).

    Keys: ``grasps/transforms`` (N,4,4) f64, ``grasps/qualities/flex/object_in_gripper`` (N,) int64,
    ``gripper/type`` = b"panda", ``gripper/configuration`` = [0.04], ``object/file`` (relative to the
    mesh root), ``object/scale`` (full precision), ``object/mass|com|volume|density|friction|inertia``;
    and ours: ``grasps/qualities/antipodal/quality`` (N,) f64 when ``quality`` is given,
    ``object/face_parts`` (F,) int16 with ``object/part_names`` when given, root attributes
    ``sixdtg_format = "acronym"`` and ``sixdtg_format_version = 1``. ``extra`` maps further HDF5 keys
    (e.g. ``"grasps/good_grasp"``) to arrays; it may not overwrite the keys above.
    """
    path = Path(path)
    label = str(path)
    rel = _safe_relpath(str(mesh_file), label)
    scale = float(scale)
    if not np.isfinite(scale) or scale <= 0:
        raise InputError(f"{label}: scale {scale} must be a positive finite number")
    T = np.asarray(transforms, dtype=np.float64)
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise InputError(f"{label}: transforms have shape {T.shape}, expected (N, 4, 4)")
    if not np.isfinite(T).all():
        raise InputError(f"{label}: transforms hold non-finite values")
    if not is_rigid(T).all():
        bad = np.flatnonzero(~is_rigid(T))
        raise InputError(f"{label}: transforms: {len(bad)} rows are not rigid (first bad row {int(bad[0])})")
    n = len(T)
    s = np.asarray(success)
    if s.shape != (n,) or s.dtype.kind not in "iub" or not np.isin(s, (0, 1)).all():
        raise InputError(f"{label}: success must be ({n},) integers 0/1, got shape {s.shape} dtype {s.dtype}")
    q = None
    if quality is not None:
        q = np.asarray(quality, dtype=np.float64)
        if q.shape != (n,) or not (np.isfinite(q) & (q >= 0) & (q <= 1)).all():
            raise InputError(f"{label}: quality must be ({n},) floats in [0, 1]")
    w = None
    if widths is not None:
        w = np.asarray(widths, dtype=np.float64)
        if w.shape != (n,) or not (np.isfinite(w) & (w >= 0) & (w <= GRIPPER_WIDTH)).all():
            raise InputError(f"{label}: widths must be ({n},) floats in [0, {GRIPPER_WIDTH}] m")
    com = np.asarray(com, dtype=np.float64)
    if com.shape != (3,):
        raise InputError(f"{label}: com has shape {com.shape}, expected (3,)")
    inertia = np.zeros((3, 3)) if inertia is None else np.asarray(inertia, dtype=np.float64)
    if inertia.shape != (3, 3):
        raise InputError(f"{label}: inertia has shape {inertia.shape}, expected (3, 3)")
    scalars = {"mass": mass, "volume": volume, "density": density, "friction": friction}
    for k, v in scalars.items():
        if not np.isfinite(float(v)):
            raise InputError(f"{label}: {k} = {v} is not finite")
    if (face_parts is None) != (part_names is None):
        raise InputError(f"{label}: face_parts and part_names go together")
    fp = names = None
    if face_parts is not None:
        fp = np.asarray(face_parts)
        names = _as_str_list(part_names, f"{label}: part_names")
        if fp.ndim != 1 or fp.dtype.kind not in "iu":
            raise InputError(f"{label}: face_parts must be (F,) integers, got shape {fp.shape} dtype {fp.dtype}")
        if fp.size and (fp.min() < -1 or fp.max() >= len(names)):
            raise InputError(f"{label}: face_parts values must lie in [-1, {len(names) - 1}]")
        fp = fp.astype(np.int16)
    extra = dict(extra or {})
    for k in extra:
        if k.strip("/") in _STANDARD_KEYS or k.strip("/") in ("grasps", "object", "gripper"):
            raise InputError(f"{label}: extra key {k!r} would overwrite a standard key")

    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    str_dt = h5py.string_dtype("utf-8")
    try:
        with h5_writing(tmp) as f:
            f.attrs["sixdtg_format"] = FORMAT
            f.attrs["sixdtg_format_version"] = FORMAT_VERSION
            f.create_dataset(K_TRANSFORMS, data=T)
            f.create_dataset(K_SUCCESS, data=s.astype(np.int64))
            if q is not None:
                f.create_dataset(K_QUALITY, data=q)
            if w is not None:
                f.create_dataset(K_WIDTH, data=w)
            f.create_dataset(K_GRIPPER_TYPE, data=GRIPPER_TYPE.encode(), dtype=str_dt)
            f.create_dataset(K_GRIPPER_CONF, data=np.array([GRIPPER_CONFIGURATION]))
            f.create_dataset(K_FILE, data=rel.encode("utf-8"), dtype=str_dt)
            f.create_dataset(K_SCALE, data=np.float64(scale))
            f.create_dataset("object/com", data=com)
            f.create_dataset("object/inertia", data=inertia)
            for k, v in scalars.items():
                f.create_dataset(f"object/{k}", data=np.float64(v))
            if fp is not None:
                f.create_dataset(K_FACE_PARTS, data=fp)
                f.create_dataset(K_PART_NAMES, data=[x.encode("utf-8") for x in names], dtype=str_dt)
            for k, v in extra.items():
                v = np.asarray(v)
                if v.dtype.kind in "US":
                    f.create_dataset(k.strip("/"), data=np.char.encode(v.astype(str), "utf-8"), dtype=str_dt)
                elif v.dtype.kind in "fiub":
                    f.create_dataset(k.strip("/"), data=v)
                else:
                    raise InputError(f"{label}: extra key {k!r} has dtype {v.dtype}; use numbers or strings")
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path
