"""Our writer of ACRONYM-layout grasp files: inputs validated the way the loader checks them, written atomically.

See ``docs/acronym.md`` (section Writer); the keys are those of :mod:`sixdtg.assets.acronym_h5`.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import h5py
import numpy as np

from sixdtg.assets.acronym_h5 import (
    FORMAT,
    FORMAT_VERSION,
    GRIPPER_CONFIGURATION,
    GRIPPER_TYPE,
    K_FACE_PARTS,
    K_FILE,
    K_GRIPPER_CONF,
    K_GRIPPER_TYPE,
    K_PART_NAMES,
    K_QUALITY,
    K_SCALE,
    K_SUCCESS,
    K_TRANSFORMS,
    K_WIDTH,
    STANDARD_KEYS,
    safe_relpath,
)
from sixdtg.errors import InputError
from sixdtg.fileio import h5_writing
from sixdtg.gripper import MAX_WIDTH as GRIPPER_WIDTH
from sixdtg.gripper import is_rigid

_STR = h5py.string_dtype("utf-8")


def write_acronym_file(
    path,
    *,
    mesh_file: str,
    scale: float,
    transforms,
    success,
    quality=None,
    widths=None,
    mass: float = 0.0,
    com=(0.0, 0.0, 0.0),
    volume: float = 0.0,
    density: float = 150.0,
    friction: float = 1.0,
    inertia=None,
    face_parts=None,
    part_names=None,
    extra: dict | None = None,
) -> Path:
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
    rel = safe_relpath(str(mesh_file), label)
    scale = float(scale)
    if not np.isfinite(scale) or scale <= 0:
        raise InputError(f"{label}: scale {scale} must be a positive finite number")
    datasets = _grasp_datasets(label, transforms, success, quality, widths)
    datasets += [
        (K_GRIPPER_TYPE, GRIPPER_TYPE.encode(), _STR),
        (K_GRIPPER_CONF, np.array([GRIPPER_CONFIGURATION]), None),
        (K_FILE, rel.encode("utf-8"), _STR),
        (K_SCALE, np.float64(scale), None),
    ]
    datasets += _object_datasets(
        label,
        com,
        inertia,
        {"mass": mass, "volume": volume, "density": density, "friction": friction},
        face_parts,
        part_names,
    )
    extra = dict(extra or {})
    for k in extra:
        if k.strip("/") in STANDARD_KEYS or k.strip("/") in ("grasps", "object", "gripper"):
            raise InputError(f"{label}: extra key {k!r} would overwrite a standard key")
    _write_atomically(path, datasets, extra)
    return path


def _grasp_datasets(label: str, transforms, success, quality, widths) -> list:
    """``[(key, data, dtype)]`` of the grasp arrays, checked: rigid finite (N,4,4), 0/1 success, ranges."""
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
    out = [(K_TRANSFORMS, T, None), (K_SUCCESS, s.astype(np.int64), None)]
    if quality is not None:
        q = np.asarray(quality, dtype=np.float64)
        if q.shape != (n,) or not (np.isfinite(q) & (q >= 0) & (q <= 1)).all():
            raise InputError(f"{label}: quality must be ({n},) floats in [0, 1]")
        out.append((K_QUALITY, q, None))
    if widths is not None:
        w = np.asarray(widths, dtype=np.float64)
        if w.shape != (n,) or not (np.isfinite(w) & (w >= 0) & (w <= GRIPPER_WIDTH)).all():
            raise InputError(f"{label}: widths must be ({n},) floats in [0, {GRIPPER_WIDTH}] m")
        out.append((K_WIDTH, w, None))
    return out


def _object_datasets(label: str, com, inertia, scalars: dict, face_parts, part_names) -> list:
    """``[(key, data, dtype)]`` of the ``object/`` keys after ``object/scale``, checked."""
    com = np.asarray(com, dtype=np.float64)
    if com.shape != (3,):
        raise InputError(f"{label}: com has shape {com.shape}, expected (3,)")
    inertia = np.zeros((3, 3)) if inertia is None else np.asarray(inertia, dtype=np.float64)
    if inertia.shape != (3, 3):
        raise InputError(f"{label}: inertia has shape {inertia.shape}, expected (3, 3)")
    for k, v in scalars.items():
        if not np.isfinite(float(v)):
            raise InputError(f"{label}: {k} = {v} is not finite")
    if (face_parts is None) != (part_names is None):
        raise InputError(f"{label}: face_parts and part_names go together")
    out = [("object/com", com, None), ("object/inertia", inertia, None)]
    out += [(f"object/{k}", np.float64(v), None) for k, v in scalars.items()]
    if face_parts is not None:
        fp = np.asarray(face_parts)
        names = _as_str_list(part_names, f"{label}: part_names")
        if fp.ndim != 1 or fp.dtype.kind not in "iu":
            raise InputError(f"{label}: face_parts must be (F,) integers, got shape {fp.shape} dtype {fp.dtype}")
        if fp.size and (fp.min() < -1 or fp.max() >= len(names)):
            raise InputError(f"{label}: face_parts values must lie in [-1, {len(names) - 1}]")
        out += [(K_FACE_PARTS, fp.astype(np.int16), None), (K_PART_NAMES, [x.encode("utf-8") for x in names], _STR)]
    return out


def _as_str_list(values, what: str) -> list[str]:
    out = []
    for v in values:
        if isinstance(v, bytes):
            v = v.decode("utf-8")
        if not isinstance(v, str):
            raise InputError(f"{what}: {v!r} is not a string")
        out.append(v)
    return out


def _write_atomically(path: Path, datasets: list, extra: dict) -> None:
    """Write the attributes, ``datasets`` and ``extra`` to a temp file beside ``path``, fsync, replace."""
    label = str(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        with h5_writing(tmp) as f:
            f.attrs["sixdtg_format"] = FORMAT
            f.attrs["sixdtg_format_version"] = FORMAT_VERSION
            for key, data, dtype in datasets:
                f.create_dataset(key, data=data, dtype=dtype)
            for k, v in extra.items():
                v = np.asarray(v)
                if v.dtype.kind in "US":
                    f.create_dataset(k.strip("/"), data=np.char.encode(v.astype(str), "utf-8"), dtype=_STR)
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
