"""The procedural object library: seeded, part-labelled, watertight meshes built with manifold3d.

This module owns the embedded default asset source: for every category of
``annotations/procedural_parts.json`` it builds objects of several shape *families* from a
``(category, index, seed)`` triple, labels every mesh face with one part of that category and
returns a :class:`ProceduralObject`. The families and their part rules are in
:mod:`sixdtg.assets.procedural_families`, the geometry they are built from in
:mod:`sixdtg.assets.procedural_geometry`.

Conventions
-----------
* Units are metres, z is up. Each mesh rests with its lowest point at z = 0 and the centre of its
  bounding box at x = y = 0. Meshes are closed 2-manifolds (``is_watertight`` and ``is_volume``),
  300 to 8000 faces, built in a few tens of milliseconds.
* Every task region is sized for a parallel gripper of ``sixdtg.gripper.MAX_WIDTH`` = 0.08 m:
  each part has places where two roughly antipodal surface points are less than 0.075 m apart
  (thin walls, handles, necks, brims, blades ...).
* Determinism: all randomness comes from ``np.random.default_rng([seed, category_id, index])``
  with ``category_id = vocabulary().category_id(category)``; the family is
  ``families(category)[index % len(families(category))]``, so any 33 consecutive indices show
  every family. Same arguments give a bit-identical mesh.
* Category and part names are read from ``annotations/procedural_parts.json`` (via
  :func:`sixdtg.vocab.procedural_parts`); the families are keyed by category and checked
  against that file before use.

Public API: :class:`ProceduralObject`, :func:`make_object`, :func:`families`, :func:`catalog`.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import trimesh

from sixdtg.assets.procedural_families import BUILDERS, FAMILIES, OPTIONAL_PARTS, PARTS_USED
from sixdtg.assets.procedural_geometry import Draw, export_groups, split_z
from sixdtg.errors import ConfigError, InputError
from sixdtg.vocab import procedural_parts, vocabulary


@dataclass(frozen=True)
class ProceduralObject:
    """One procedural object.

    asset_id : ``f"proc_{category}_{index:03d}"``.
    category : 6DTG category name.
    family : shape variant name, one of :func:`families`.
    mesh : trimesh.Trimesh in metres, z up, lowest point at z = 0, bounding-box centre at x = y = 0;
        watertight and a positive volume.
    face_parts : (F,) int16, index into ``part_names`` for every mesh face.
    part_names : ``tuple(procedural_parts()[category]["parts"])`` in that order.
    params : JSON-able dict: the drawn parameters (floats, metres / degrees, a few strings),
        plus ``"seed"`` and ``"index"`` (int).
    """

    asset_id: str
    category: str
    family: str
    mesh: trimesh.Trimesh
    face_parts: np.ndarray
    part_names: tuple[str, ...]
    params: dict


# ----------------------------------------------------------------------------------------------
# public API


def families(category: str) -> tuple[str, ...]:
    """Shape family names of ``category`` (tuple of str, at least 3)."""
    _check_category(category)
    return FAMILIES[category]


def make_object(category: str, index: int, seed: int = 0) -> ProceduralObject:
    """Build object ``index`` of ``category`` for library ``seed``.

    category : a category of ``annotations/procedural_parts.json``.
    index : int >= 0; the family is ``families(category)[index % n_families]``.
    seed : int >= 0, the library seed.

    Raises InputError for an unknown category or a bad index/seed, ConfigError when the
    annotation file and this module disagree on the part names.
    """
    _check_category(category)
    index = _check_int("index", index)
    seed = _check_int("seed", seed)
    part_names = tuple(procedural_parts()[category]["parts"].keys())
    pid = {n: i for i, n in enumerate(part_names)}

    cid = vocabulary().category_id(category)
    rng = np.random.default_rng([seed, cid, index])
    fams = FAMILIES[category]
    family = fams[index % len(fams)]
    params: dict = {}
    draw = Draw(rng, params)

    shape = BUILDERS[category](family, draw)
    V, F, g = export_groups(shape.manifold, shape.groups)
    for level in shape.levels:
        V, F, g = split_z(V, F, g, level)
    tri = V[F]
    centroids = tri.mean(axis=1)
    normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    nlen = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = normals / np.where(nlen > 0, nlen, 1.0)
    labels = shape.label(g, centroids, normals)
    face_parts = np.array([pid[n] for n in shape.names], dtype=np.int16)[labels]

    lo, hi = V.min(axis=0), V.max(axis=0)
    shift = np.array([-(lo[0] + hi[0]) / 2.0, -(lo[1] + hi[1]) / 2.0, -lo[2]])
    V = V + shift
    V[:, 2] -= V[:, 2].min()
    params["origin_shift"] = [float(s) for s in shift]
    params["seed"] = seed
    params["index"] = index
    mesh = trimesh.Trimesh(vertices=V, faces=F, process=False)
    return ProceduralObject(
        asset_id=f"proc_{category}_{index:03d}",
        category=category,
        family=family,
        mesh=mesh,
        face_parts=face_parts,
        part_names=part_names,
        params=params,
    )


# ----------------------------------------------------------------------------------------------
# validation


@functools.cache
def catalog() -> tuple[str, ...]:
    """Categories that have both a part list in the annotations and families here."""
    parts = procedural_parts()
    voc = vocabulary()
    unknown = sorted(set(FAMILIES) - set(voc.categories))
    if unknown:
        raise ConfigError(f"procedural families for categories missing from vocabulary.json: {unknown}")
    missing = sorted(set(parts) - set(FAMILIES))
    if missing:
        raise ConfigError(f"procedural_parts.json lists categories without procedural families: {missing}")
    for cat, used in PARTS_USED.items():
        if cat in parts and set(parts[cat]["parts"]) != set(used):
            raise ConfigError(
                f"procedural_parts.json: {cat} parts {sorted(parts[cat]['parts'])} differ from the "
                f"parts the procedural geometry assigns {sorted(used)}"
            )
    for cat, opt in OPTIONAL_PARTS.items():
        if cat in parts and not opt <= set(parts[cat]["parts"]):
            raise ConfigError(f"procedural_parts.json: {cat} lacks the parts {sorted(opt)}")
    return tuple(c for c in voc.categories if c in parts and c in FAMILIES)


def _check_category(category) -> None:
    cats = catalog()
    if not isinstance(category, str) or category not in cats:
        raise InputError(f"unknown procedural category {category!r}; valid categories: {', '.join(cats)}")


def _check_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputError(f"{name} must be a non-negative integer, got {value!r}")
    if value < 0:
        raise InputError(f"{name} must be a non-negative integer, got {value}")
    return int(value)
