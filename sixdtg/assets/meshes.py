"""Mesh files: the one mesh loader of the toolkit, with its checks (inside the mesh root, parsable, sized).

ACRONYM/AGD grasp files (their ``object/file``) and user meshes (``sixdtg assets sample-grasps``) both
come through :func:`parse_mesh`; :func:`check_scaled_extent` is the one check of what a scale makes of
a mesh. See ``docs/acronym.md``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from sixdtg.assets.acronym_h5 import K_FILE, MAX_FACES
from sixdtg.errors import InputError

MIN_EXTENT = 1e-3
MAX_EXTENT = 10.0
"""Accepted size (m) of a scaled mesh: its largest bounding-box side must lie in [MIN_EXTENT, MAX_EXTENT].

The scale itself is not bounded (AGD meshes are stored in many units; one file's scale is 5e-10): the
check is on what the scale makes of the mesh, so ``1e-300`` (a mesh of no size) and ``1e300`` (one that
overflows) are refused while every real object is kept."""


class ScaleError(InputError):
    """The ``<scale>`` part of a grasp file name is not a positive finite number, or a scale makes a mesh
    of no size or of absurd size."""


def check_mesh_file(mesh_file: Path, mesh_root: Path, rel: str, label: str) -> Path:
    """The mesh file's real path, after checking that it is a regular file inside the mesh root.

    A link (the file or a folder on its way) that leads out of the mesh root is refused: a grasp file
    must not make the toolkit read what its folder does not hold.
    """
    if not mesh_file.exists():
        raise InputError(f"{label}: /{K_FILE} = {rel!r}: mesh not found under the mesh root ({mesh_file})")
    real, root = mesh_file.resolve(), Path(mesh_root).resolve()
    if not real.is_relative_to(root):
        raise InputError(
            f"{label}: /{K_FILE} = {rel!r}: mesh {mesh_file} resolves outside the mesh root "
            f"{mesh_root} (through a link); only files inside the asset folder are read"
        )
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
        raise ScaleError(
            f"{label}: scale {scale!r} makes mesh {mesh_name} non-finite (overflow); "
            f"expected a scale that gives an object {MIN_EXTENT} to {MAX_EXTENT} m across"
        )
    if not MIN_EXTENT <= ext <= MAX_EXTENT:
        raise ScaleError(
            f"{label}: scale {scale!r} makes mesh {mesh_name} {ext:.3g} m across; expected "
            f"{MIN_EXTENT} to {MAX_EXTENT} m (is the scale in the file name right?)"
        )


def load_scaled_mesh(
    mesh_file: Path, rel: str, label: str, scale: float, mesh_root: Path, cache: dict | None = None
) -> trimesh.Trimesh:
    """The mesh a grasp file names, checked (:func:`check_mesh_file`), parsed once per ``cache`` and scaled."""
    real = check_mesh_file(mesh_file, mesh_root, rel, label)
    raw = cache.get(real) if cache is not None else None
    if raw is None:
        raw = parse_mesh(real, label, rel)
        if cache is not None:
            cache[real] = raw
    check_scaled_extent(raw, scale, label, mesh_file)
    mesh = raw.copy()
    mesh.apply_scale(scale)
    return mesh
