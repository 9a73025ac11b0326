"""The HDF5 side of ACRONYM grasp files: their keys and limits, and the checked reading of an untrusted one.

Grasp files are untrusted input. They are read through :mod:`sixdtg.untrusted`, the package's one
reader of untrusted HDF5, which supplies the path check (a FIFO, a device or a folder is refused before
it is opened), the link refusals (external and soft links are never followed), the storage refusals
(external raw storage, virtual datasets, filters other than HDF5's built-in ones), the decoding check
(a corrupt chunk is a clean error) and the root-attribute checks. On top of them :class:`GraspFile`
checks every dataset's kind, dtype and shape before its data is read. Every failure is an
:class:`~sixdtg.errors.InputError` whose message starts with the file path and names the HDF5 key.
See ``docs/acronym.md``.
"""

from __future__ import annotations

import contextlib
import posixpath
import sys
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path, PurePosixPath, PureWindowsPath

import h5py
import numpy as np

from sixdtg.errors import FormatVersionError, InputError
from sixdtg.gripper import MAX_WIDTH as GRIPPER_WIDTH
from sixdtg.gripper import is_rigid
from sixdtg.problems import ValidationError
from sixdtg.untrusted import all_datasets, member, open_file, read_attrs, read_data, storage_problem

FORMAT = "acronym"
FORMAT_VERSION = 1
"""Root attributes ``sixdtg_format`` / ``sixdtg_format_version`` written by
:func:`sixdtg.assets.acronym_writer.write_acronym_file`."""
FORMAT_ATTRS = ("sixdtg_format", "sixdtg_format_version")

GRIPPER_TYPE = "panda"
GRIPPER_CONFIGURATION = 0.04
"""ACRONYM's ``gripper/configuration``: half the constant 0.08 m opening."""

MAX_ROWS = 1_000_000
"""Largest number of grasp rows (per array or task set) accepted from a file."""
MAX_FACES = 20_000_000
MAX_PARTS = 4096
MAX_STRING_BYTES = 4096
NO_SIZE_LIMIT = sys.maxsize
"""Grasp files have no size limit: the shapes (and :data:`MAX_ROWS`) bound what is read."""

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
OBJECT_FLOATS = ("mass", "friction", "density", "volume")
STANDARD_KEYS = frozenset(
    {
        K_TRANSFORMS,
        K_SUCCESS,
        K_QUALITY,
        K_WIDTH,
        K_GRIPPER_TYPE,
        K_GRIPPER_CONF,
        K_FILE,
        K_SCALE,
        K_FACE_PARTS,
        K_PART_NAMES,
        "object/com",
        "object/inertia",
        *(f"object/{k}" for k in OBJECT_FLOATS),
    }
)
"""The keys the writer writes itself (its ``extra`` datasets may not overwrite them)."""
REQUIRED_KEYS = (K_TRANSFORMS, K_SUCCESS, K_GRIPPER_TYPE, K_FILE)
"""Keys every grasp file holds (plus ``object/scale`` when the file name gives no scale)."""


def safe_relpath(rel: str, label, key: str = K_FILE) -> str:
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


def refusal(label, problems) -> InputError:
    """One InputError ``"<label>: <what was refused>"`` from :mod:`sixdtg.untrusted` problems."""
    return InputError(f"{label}: " + "; ".join(p.message for p in problems))


@contextlib.contextmanager
def open_grasp_file(path, label: str | None = None) -> Iterator[GraspFile]:
    """The grasp file at ``path``, opened read-only after the path check, its format attributes checked."""
    path = Path(path)
    label = str(path) if label is None else label
    try:
        f, size = open_file(path, NO_SIZE_LIMIT)
    except ValidationError as exc:
        raise refusal(label, exc.problems) from None
    with f:
        g = GraspFile(f, label, size)
        g.check_format()
        yield g


class GraspFile:
    """Checked access to an open, untrusted grasp file: every read names the file and the key."""

    def __init__(self, f: h5py.File, label: str, size: int):
        self.f = f
        self.label = label
        self.size = size

    def err(self, key: str, msg: str) -> InputError:
        """``InputError("<file>: /<key> <msg>")``."""
        return InputError(f"{self.label}: /{key} {msg}")

    def shape_error(self, key: str, ds: h5py.Dataset, expected: str) -> InputError:
        """The error for a dataset of the wrong shape: what it has and what was ``expected``."""
        return self.err(key, f"has shape {ds.shape}, expected {expected}")

    def check_format(self) -> None:
        """Refuse a file whose ``sixdtg_format`` is not ours or whose ``sixdtg_format_version`` is not 1."""
        problems: list = []
        datasets = all_datasets(self.f) if any(k in self.f.attrs for k in FORMAT_ATTRS) else {}
        fmt, ver = read_attrs(self.f, FORMAT_ATTRS, self.size, datasets, problems).values()
        if problems:
            raise refusal(self.label, problems)
        if fmt is not None and str(fmt) != FORMAT:
            raise InputError(f"{self.label}: root attribute sixdtg_format is {str(fmt)!r}, expected {FORMAT!r}")
        if ver is not None:
            try:
                ver = int(ver)
            except (TypeError, ValueError, OverflowError):
                raise InputError(f"{self.label}: root attribute sixdtg_format_version is not an integer") from None
            if ver != FORMAT_VERSION:
                raise FormatVersionError(
                    f"{self.label}: root attribute sixdtg_format_version is {ver}; "
                    f"this sixdtg reads version {FORMAT_VERSION}"
                )

    def node(self, key: str):
        """The object at ``key`` or None; refuses external and soft links on the way."""
        cur = self.f
        walked = []
        for part in key.split("/"):
            walked.append(part)
            if not isinstance(cur, h5py.Group):
                return None
            problems: list = []
            cur = member(cur, part, "/".join(walked), problems)
            if problems:
                raise refusal(self.label, problems)
            if cur is None:
                return None
        return cur

    def require(self, keys) -> None:
        """Refuse a file that lacks any of ``keys``, listing them all."""
        missing = [k for k in keys if self.node(k) is None]
        if missing:
            raise InputError(f"{self.label}: missing key(s) {', '.join('/' + k for k in missing)}")

    def dataset(self, key: str, required: bool = True) -> h5py.Dataset | None:
        """The dataset at ``key`` (None when absent and not required), its storage checked, its data unread."""
        obj = self.node(key)
        if obj is None:
            if required:
                raise self.err(key, "is missing")
            return None
        if not isinstance(obj, h5py.Dataset):
            raise self.err(key, f"is a {type(obj).__name__}, expected a dataset")
        problem = storage_problem(key, obj)
        if problem is not None:
            raise refusal(self.label, [problem])
        return obj

    def read(self, key: str, ds: h5py.Dataset):
        """All of a checked dataset's data; a chunk that cannot be decoded is an InputError."""
        problems: list = []
        data = read_data(key, ds, problems)
        if problems:
            raise refusal(self.label, problems)
        return data

    def numeric(self, key: str, ds: h5py.Dataset, kinds: str, what: str) -> np.ndarray:
        """Read a numeric dataset after checking its dtype kind (shape must be checked by the caller)."""
        dt = ds.dtype
        if dt.kind not in kinds or dt.fields is not None or dt.subdtype is not None:
            raise self.err(key, f"has dtype {dt}, expected {what}")
        return self.read(key, ds)

    def string(self, key: str, required: bool = True) -> str | None:
        """One string of at most MAX_STRING_BYTES, valid UTF-8 (None when absent and not required)."""
        ds = self.dataset(key, required)
        if ds is None:
            return None
        if ds.shape != () and ds.shape != (1,):
            raise self.shape_error(key, ds, "() (one string)")
        self._check_string_dtype(key, ds)
        v = self.read(key, ds)
        return self._decode(key, v if ds.shape == () else v[0])

    def strings(self, key: str, ds: h5py.Dataset) -> list[str]:
        """Every string of a string dataset (shape checked by the caller), each checked like :meth:`string`."""
        self._check_string_dtype(key, ds)
        return [self._decode(key, v) for v in np.asarray(self.read(key, ds)).ravel()]

    def _check_string_dtype(self, key, ds):
        info = h5py.check_string_dtype(ds.dtype)
        if info is None:
            raise self.err(key, f"has dtype {ds.dtype}, expected a string")
        if info.length is not None and info.length > MAX_STRING_BYTES:
            raise self.err(key, f"holds strings of {info.length} bytes, more than {MAX_STRING_BYTES}")

    def _decode(self, key, v) -> str:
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
        """One finite number (positive when asked), None when absent and not required."""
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
        """Finite float64 numbers of exactly ``shape``, None when absent and not required."""
        ds = self.dataset(key, required)
        if ds is None:
            return None
        if ds.shape != shape:
            raise self.shape_error(key, ds, str(shape))
        v = np.asarray(self.numeric(key, ds, "fiu", "numbers"), dtype=np.float64)
        if not np.isfinite(v).all():
            raise self.err(key, "holds non-finite values")
        return v

    def transforms(self, key: str, ds: h5py.Dataset, n: int | None = None) -> np.ndarray:
        """(N, 4, 4) float64 from a float dataset, shape checked before reading; finite."""
        shp = ds.shape
        if len(shp) != 3 or shp[1:] != (4, 4):
            raise self.shape_error(key, ds, "(N, 4, 4)")
        if n is not None and shp[0] != n:
            raise self.shape_error(key, ds, f"({n}, 4, 4) like /{K_TRANSFORMS}")
        if shp[0] > MAX_ROWS:
            raise self.err(key, f"has {shp[0]} rows, more than the {MAX_ROWS} accepted")
        T = np.asarray(self.numeric(key, ds, "f", "floating point"), dtype=np.float64)
        bad = ~np.isfinite(T).all(axis=(1, 2))
        if bad.any():
            raise self.err(
                key,
                f"has non-finite values in {int(bad.sum())} of {len(T)} rows "
                f"(first bad row {int(np.flatnonzero(bad)[0])})",
            )
        return T

    def gripper_type(self) -> str:
        """``gripper/type``, refused unless it is ``panda``."""
        gtype = self.string(K_GRIPPER_TYPE)
        if gtype != GRIPPER_TYPE:
            raise self.err(K_GRIPPER_TYPE, f"is {gtype!r}; only {GRIPPER_TYPE!r} grasps are supported")
        return gtype

    def mesh_path(self, mesh_root) -> tuple[str, Path]:
        """``(object/file as written, its path under mesh_root)``; a path leaving the root is refused."""
        rel = self.string(K_FILE)
        return rel, Path(mesh_root) / safe_relpath(rel, self.label)

    def grasp_set(self, key: str) -> h5py.Dataset:
        """A ``grasps/good_*`` dataset: (K, 4, 4) with K <= MAX_ROWS, or of size 0; its data unread."""
        ds = self.dataset(key)
        shp = ds.shape
        if ds.size == 0:
            if len(shp) not in (1, 3) or (len(shp) == 3 and shp[1:] != (4, 4)):
                raise self.shape_error(key, ds, "(K, 4, 4) or (0,)")
        else:
            if len(shp) != 3 or shp[1:] != (4, 4):
                raise self.shape_error(key, ds, "(K, 4, 4) or (0,)")
            if shp[0] > MAX_ROWS:
                raise self.err(key, f"has {shp[0]} rows, more than the {MAX_ROWS} accepted")
        return ds

    def grasp_set_rows(self, key: str, ds: h5py.Dataset) -> np.ndarray:
        """(K, 4, 4) float64 rows of a set checked by :meth:`grasp_set` (an empty set gives (0, 4, 4))."""
        return np.zeros((0, 4, 4)) if ds.size == 0 else self.transforms(key, ds)


@dataclass(frozen=True)
class GraspRows:
    """The checked grasp arrays of a file, all with the file's N rows."""

    n: int
    raw: np.ndarray
    """``grasps/transforms`` (N, 4, 4)."""
    adjusted: np.ndarray | None
    """``grasps/transforms_adjust`` (N, 4, 4) (AGD), else None."""
    success: np.ndarray
    """``object_in_gripper`` as (N,) bool."""
    quality: np.ndarray | None
    width: np.ndarray | None
    used_key: str
    """The key the grasps come from (``transforms_adjust`` when present and wanted)."""

    @property
    def used(self) -> np.ndarray:
        """The (N, 4, 4) rows the grasps come from (those of :attr:`used_key`)."""
        return self.adjusted if self.used_key == K_ADJUST else self.raw

    @property
    def reference_key(self) -> str:
        """The array that ``good_*`` rows are rows of: ``transforms_adjust`` when present."""
        return K_ADJUST if self.adjusted is not None else K_TRANSFORMS

    @property
    def reference(self) -> np.ndarray:
        """The (N, 4, 4) rows of :attr:`reference_key`."""
        return self.adjusted if self.adjusted is not None else self.raw


def _values_in(g: GraspFile, key: str, ds: h5py.Dataset | None, hi: float, unit: str) -> np.ndarray | None:
    """(N,) float64 values of an optional float dataset, refused unless finite and in [0, hi]."""
    if ds is None:
        return None
    v = np.asarray(g.numeric(key, ds, "f", "floating point"), dtype=np.float64)
    bad = ~(np.isfinite(v) & (v >= 0) & (v <= hi))
    if bad.any():
        raise g.err(
            key,
            f"has {int(bad.sum())} values outside [0, {hi}]{unit} or non-finite "
            f"(first bad row {int(np.flatnonzero(bad)[0])})",
        )
    return v


def read_grasp_rows(g: GraspFile, use_adjusted: bool = True) -> GraspRows:
    """The grasp arrays, shapes checked first, then data; the rows in use must be rigid transforms."""
    ds_t = g.dataset(K_TRANSFORMS)
    if len(ds_t.shape) != 3 or ds_t.shape[1:] != (4, 4):
        raise g.shape_error(K_TRANSFORMS, ds_t, "(N, 4, 4)")
    n = ds_t.shape[0]
    ds_s = g.dataset(K_SUCCESS)
    if ds_s.shape != (n,):
        raise g.shape_error(K_SUCCESS, ds_s, f"({n},) like /{K_TRANSFORMS}")
    ds_a = g.dataset(K_ADJUST, required=False)
    ds_q = g.dataset(K_QUALITY, required=False)
    if ds_q is not None and ds_q.shape != (n,):
        raise g.shape_error(K_QUALITY, ds_q, f"({n},) like /{K_TRANSFORMS}")
    ds_w = g.dataset(K_WIDTH, required=False)
    if ds_w is not None and ds_w.shape != (n,):
        raise g.shape_error(K_WIDTH, ds_w, f"({n},) like /{K_TRANSFORMS}")

    raw = g.transforms(K_TRANSFORMS, ds_t)
    adjusted = g.transforms(K_ADJUST, ds_a, n=n) if ds_a is not None else None
    success = g.numeric(K_SUCCESS, ds_s, "iub", "integer or bool (0/1)")
    if success.dtype.kind != "b" and not np.isin(success, (0, 1)).all():
        bad = np.flatnonzero(~np.isin(success, (0, 1)))
        raise g.err(K_SUCCESS, f"holds values other than 0/1 ({len(bad)} rows, first bad row {int(bad[0])})")
    quality = _values_in(g, K_QUALITY, ds_q, 1, "")
    width = _values_in(g, K_WIDTH, ds_w, GRIPPER_WIDTH, " m")
    rows = GraspRows(
        n,
        raw,
        adjusted,
        success.astype(bool),
        quality,
        width,
        K_ADJUST if (adjusted is not None and use_adjusted) else K_TRANSFORMS,
    )
    rigid = is_rigid(rows.used)
    if not rigid.all():
        bad = np.flatnonzero(~rigid)
        raise g.err(
            rows.used_key, f"has {len(bad)} of {n} rows that are not rigid transforms (first bad row {int(bad[0])})"
        )
    return rows


def read_part_labels(g: GraspFile) -> tuple[np.ndarray | None, tuple]:
    """``(face_parts (F,) int16 or None, part_names)``: the two keys come together, values in [-1, P)."""
    fp_node, pn_node = g.node(K_FACE_PARTS), g.node(K_PART_NAMES)
    if (fp_node is None) != (pn_node is None):
        have, lack = (K_FACE_PARTS, K_PART_NAMES) if pn_node is None else (K_PART_NAMES, K_FACE_PARTS)
        raise InputError(f"{g.label}: /{have} is present but /{lack} is missing")
    if fp_node is None:
        return None, ()
    ds_fp = g.dataset(K_FACE_PARTS)
    ds_pn = g.dataset(K_PART_NAMES)
    if len(ds_fp.shape) != 1 or ds_fp.shape[0] > MAX_FACES:
        raise g.shape_error(K_FACE_PARTS, ds_fp, "(F,) with F the mesh face count")
    if len(ds_pn.shape) != 1 or ds_pn.shape[0] > MAX_PARTS:
        raise g.shape_error(K_PART_NAMES, ds_pn, f"(P,) with P <= {MAX_PARTS}")
    fp = g.numeric(K_FACE_PARTS, ds_fp, "iu", "integer")
    part_names = tuple(g.strings(K_PART_NAMES, ds_pn))
    if fp.size and (fp.min() < -1 or fp.max() >= len(part_names)):
        raise g.err(
            K_FACE_PARTS,
            f"holds values outside [-1, {len(part_names) - 1}] (-1 = unlabelled, else an index into /{K_PART_NAMES})",
        )
    return fp.astype(np.int16), part_names
