"""The procedural object library: seeded, part-labelled, watertight meshes built with manifold3d.

This module owns the embedded default asset source: for every category of
``annotations/procedural_parts.json`` it builds objects of several shape *families* from a
``(category, index, seed)`` triple, labels every mesh face with one part of that category and
returns a :class:`ProceduralObject`.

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
  :func:`sixdtg.vocab.procedural_parts`); the families below are keyed by category and checked
  against that file before use.

Public API: :class:`ProceduralObject`, :func:`make_object`, :func:`families`,
:data:`OPTIONAL_PARTS`, and the band heights ``MUG_RIM_BAND``, ``BOWL_RIM_BAND``,
``BOTTLE_BOTTOM_BAND``.

Part rules (face -> part), per category
---------------------------------------
Faces are tracked back to the manifold3d primitive they came from (``as_original`` ids and the
``run_original_id`` runs of the output mesh) and then split by height bands; band boundaries are
cut into the mesh (edges crossing a band plane are split) so that no face straddles two bands.
The band test uses the face centroid, nudged by 1e-6 m against the face normal, so a horizontal
face lying on a boundary belongs to the band it faces away from.

* mug: ``handle`` = faces of the handle primitive; ``rim`` = every other face within 1.2 cm of the
  top edge (outer side, top annulus and inner side); ``inner`` = cavity surface below the rim band
  (inner wall and cavity floor); ``bottom`` = outer underside and the 2 mm bottom chamfer;
  ``body`` = outer side wall below the rim band.
* bottle: height bands of the face centroid: ``bottom`` below 1.2 cm (underside and the lowest
  band of the side), ``lower_body`` up to half the body height, ``upper_body`` up to the top of the
  body, ``shoulder`` up to the base of the neck, ``neck`` up to the cap, ``cap`` above.
* knife: ``handle`` = handle, bolster-free grip and rounded butt; ``blade`` = blade with its short
  exposed tang.
* hat: ``crown`` = the crown shell; ``brim`` = visor (baseball cap), round brim (brimmed hat) or
  folded cuff (beanie); ``button`` = the button / pom on top (no faces for the brimmed hat, which
  has none).
* bowl: ``rim`` = every face within 1.5 cm of the top edge (both sides and the top annulus);
  ``foot`` = the foot ring plus the outer surface below the foot height (flat base and lowest
  8 mm for bowls without a ring; recessed underside for the footed bowl); ``inner`` = cavity
  surface below the rim band; ``wall`` = remaining outer surface.
* scissors: ``loop`` = finger loops and the shanks joining them to the pivot; ``pivot`` = screw
  head and nut; ``blade`` = the two blades.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import trimesh

from sixdtg import detmath
from sixdtg.errors import ConfigError, InputError
from sixdtg.vocab import procedural_parts, vocabulary

FAMILIES: dict[str, tuple[str, ...]] = {
    "mug": ("cylinder_mug", "conical_mug", "barrel_mug"),
    "bottle": ("round_bottle", "square_bottle", "wine_bottle", "flask_bottle"),
    "knife": ("chef_knife", "bread_knife", "cleaver", "paring_knife"),
    "hat": ("baseball_cap", "brimmed_hat", "beanie"),
    "bowl": ("hemispherical_bowl", "conical_bowl", "footed_bowl"),
    "scissors": ("office_scissors", "long_scissors", "kitchen_scissors"),
}
"""Shape families per category (the order fixes ``index % n`` -> family)."""

_PARTS_USED: dict[str, frozenset[str]] = {
    "mug": frozenset({"handle", "body", "rim", "inner", "bottom"}),
    "bottle": frozenset({"cap", "neck", "shoulder", "upper_body", "lower_body", "bottom"}),
    "knife": frozenset({"handle", "blade"}),
    "hat": frozenset({"brim", "crown", "button"}),
    "bowl": frozenset({"rim", "wall", "inner", "foot"}),
    "scissors": frozenset({"loop", "pivot", "blade"}),
}
"""Part names the geometry code below assigns; checked against ``procedural_parts()``."""

OPTIONAL_PARTS: dict[str, frozenset[str]] = {"hat": frozenset({"button"})}
"""Parts that some families of a category legitimately leave without faces (every other part of
``procedural_parts()`` has faces on every object)."""

_LATHE_SEGS = 64
_SMALL_SEGS = 24

MUG_RIM_BAND = 0.012
"""Height (m) of the mug rim band below the top edge."""
BOWL_RIM_BAND = 0.015
"""Height (m) of the bowl rim band below the top edge."""
BOTTLE_BOTTOM_BAND = 0.012
"""Height (m) of the bottle bottom band."""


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
    draw = _Draw(rng, params)

    shape = _BUILDERS[category](family, draw)
    V, F, g = _export(shape.manifold, shape.groups)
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
    for cat, used in _PARTS_USED.items():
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


# ----------------------------------------------------------------------------------------------
# helpers


class _Draw:
    """Uniform draws recorded into ``params``."""

    def __init__(self, rng: np.random.Generator, params: dict):
        self.rng = rng
        self.params = params

    def u(self, name: str, lo: float, hi: float) -> float:
        v = float(self.rng.uniform(lo, hi))
        self.params[name] = v
        return v

    def choice(self, name: str, options: tuple[str, ...]) -> str:
        v = options[int(self.rng.integers(len(options)))]
        self.params[name] = v
        return v


@dataclass
class _Shape:
    """What a family builder returns.

    manifold : the solid. groups : original id -> group code. names : part name per label value.
    levels : z planes (m, build frame) cut into the mesh. label : (groups (F,), centroids (F,3),
    normals (F,3)) -> (F,) int index into ``names``.
    """

    manifold: object
    groups: dict
    names: tuple[str, ...]
    levels: list
    label: Callable


def _m3d():
    import manifold3d

    return manifold3d


def _tag(man, code: int, groups: dict):
    man = man.as_original()
    groups[int(man.original_id())] = code
    return man


def _clean(points) -> np.ndarray:
    """(N, 2) float64 polygon without consecutive duplicates, counter-clockwise."""
    p = np.asarray(points, dtype=np.float64)
    keep = np.ones(len(p), dtype=bool)
    keep[1:] = np.any(np.abs(np.diff(p, axis=0)) > 1e-9, axis=1)
    p = p[keep]
    if len(p) > 1 and np.all(np.abs(p[0] - p[-1]) <= 1e-9):
        p = p[:-1]
    x, y = p[:, 0], p[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    return p if area > 0 else p[::-1].copy()


def _poly(points):
    m3 = _m3d()
    return m3.CrossSection([_clean(points)])


def _lathe(points_rz, segs: int = _LATHE_SEGS):
    """Revolve a closed (r, z) profile (m) about the z axis."""
    return _poly(points_rz).revolve(segs, 360.0)


def _torus(major: float, tube: float, segs: int = 48, tube_segs: int = 16):
    """Torus about the z axis, centred at the origin."""
    m3 = _m3d()
    return m3.CrossSection.circle(tube, tube_segs).translate((major, 0.0)).revolve(segs, 360.0)


def _export(man, groups: dict):
    """Manifold -> (V (N,3) float64, F (M,3) int64, group code (M,) int64)."""
    mesh = man.to_mesh64() if hasattr(man, "to_mesh64") else man.to_mesh()
    V = np.array(mesh.vert_properties, dtype=np.float64)[:, :3]
    F = np.array(mesh.tri_verts, dtype=np.int64).reshape(-1, 3)
    ri = np.asarray(mesh.run_index, dtype=np.int64) // 3
    ids = np.asarray(mesh.run_original_id, dtype=np.int64)
    g = np.full(len(F), -1, dtype=np.int64)
    for k, oid in enumerate(ids):
        g[ri[k] : ri[k + 1]] = groups.get(int(oid), -1)
    if len(F) == 0 or (g < 0).any():  # pragma: no cover - an internal construction error
        raise RuntimeError("procedural mesh has faces of an untracked primitive")
    return V, F, g


def split_z(V, F, g, level: float, snap: float = 1e-7):
    """Cut the plane z = ``level`` into a closed triangle mesh, keeping it watertight.

    Vertices within ``snap`` of the plane are moved onto it; every edge crossing the plane gets
    one new vertex shared by both neighbouring faces; faces are split in 2 or 3 keeping their
    winding and their group code. Returns new (V, F, g).
    """
    d = V[:, 2] - level
    near = np.abs(d) < snap
    if near.any():
        V = V.copy()
        V[near, 2] = level
        d = np.where(near, 0.0, d)
    s = np.sign(d)
    e0 = F
    e1 = np.roll(F, -1, axis=1)  # edge k = (F[:,k], F[:,k+1])
    cross = s[e0] * s[e1] < 0
    if not cross.any():
        return V, F, g
    a, b = e0[cross], e1[cross]
    key = np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1)
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    da, db = d[uniq[:, 0]], d[uniq[:, 1]]
    t = da / (da - db)
    newV = V[uniq[:, 0]] + t[:, None] * (V[uniq[:, 1]] - V[uniq[:, 0]])
    newV[:, 2] = level
    mid = np.full(F.shape, -1, dtype=np.int64)
    mid[cross] = len(V) + inv
    V = np.vstack([V, newV])

    n = cross.sum(axis=1)
    out_f = [F[n == 0]]
    out_g = [g[n == 0]]
    # two crossing edges: the lone vertex r has edges r and r-1 crossing
    i2 = np.nonzero(n == 2)[0]
    if len(i2):
        c = cross[i2]
        lone = c & np.roll(c, 1, axis=1)
        r = np.argmax(lone, axis=1)
        f = F[i2]
        v0 = f[np.arange(len(i2)), r]
        v1 = f[np.arange(len(i2)), (r + 1) % 3]
        v2 = f[np.arange(len(i2)), (r + 2) % 3]
        p = mid[i2, r]
        q = mid[i2, (r + 2) % 3]
        out_f += [np.stack([v0, p, q], 1), np.stack([p, v1, v2], 1), np.stack([p, v2, q], 1)]
        out_g += [g[i2]] * 3
    # one crossing edge k, the opposite vertex lies on the plane
    i1 = np.nonzero(n == 1)[0]
    if len(i1):
        k = np.argmax(cross[i1], axis=1)
        f = F[i1]
        v0 = f[np.arange(len(i1)), k]
        v1 = f[np.arange(len(i1)), (k + 1) % 3]
        v2 = f[np.arange(len(i1)), (k + 2) % 3]
        p = mid[i1, k]
        out_f += [np.stack([v0, p, v2], 1), np.stack([p, v1, v2], 1)]
        out_g += [g[i1]] * 2
    return V, np.concatenate(out_f).astype(np.int64), np.concatenate(out_g)


def _zeff(centroids, normals):
    """Centroid height nudged against the normal (see the module docstring)."""
    return centroids[:, 2] - 1e-6 * normals[:, 2]


def _superellipse(a: float, b: float, p: float, n: int, z0: float = 0.0) -> np.ndarray:
    """Quarter superellipse from (a, z0) to (0, z0 + b): (n, 2) points (r, z)."""
    th = np.linspace(0.0, np.pi / 2.0, n)
    # transcendental functions from the C library (sixdtg.detmath): numpy's AVX-512 loops round differently
    c, s = detmath.cos(th), detmath.sin(th)
    return np.stack([a * detmath.power(np.abs(c), 2.0 / p), z0 + b * detmath.power(np.abs(s), 2.0 / p)], axis=1)


# ----------------------------------------------------------------------------------------------
# mug


def _build_mug(family: str, d: _Draw) -> _Shape:
    m3 = _m3d()
    H = d.u("height", 0.08, 0.11)
    t = d.u("wall", 0.0032, 0.006)
    base = d.u("base", 0.005, 0.009)
    if family == "cylinder_mug":
        D = d.u("diameter", 0.060, 0.074)

        def ro(z):
            return np.full_like(np.asarray(z, dtype=np.float64), D / 2.0)

    elif family == "conical_mug":
        Dt = d.u("top_diameter", 0.064, 0.074)
        Db = d.u("bottom_diameter", Dt - 0.016, Dt - 0.006)

        def ro(z):
            return Db / 2.0 + (Dt - Db) / 2.0 * np.asarray(z, dtype=np.float64) / H

    else:  # barrel
        De = d.u("end_diameter", 0.056, 0.064)
        bulge = d.u("bulge", 0.002, min(0.005, (0.074 - De) / 2.0))

        def ro(z):
            return De / 2.0 + bulge * detmath.sin(np.pi * np.asarray(z, dtype=np.float64) / H)

    ch = 0.002
    zs = np.linspace(ch, H, 14)
    outer = [(0.0, 0.0), (float(ro(0.0)) - ch, 0.0)] + [(float(ro(z)), z) for z in zs] + [(0.0, H)]
    zi = np.linspace(base, H, 14)
    cavity = (
        [(0.0, base)]
        + [(float(ro(z)) - t, z) for z in zi]
        + [(float(ro(H)) - t, H + 0.01), (0.0, H + 0.01)]
    )
    OUTER, CAVITY, HANDLE = 0, 1, 2
    groups: dict = {}
    solid = _tag(_lathe(outer), OUTER, groups)
    hole = _tag(_lathe(cavity), CAVITY, groups)

    style = d.choice("handle_style", ("torus", "loop"))
    if style == "torus":
        r = d.u("handle_thickness", 0.008, 0.014) / 2.0
        Rm = d.u("handle_radius", 0.021, 0.027)
        zc = H * d.u("handle_height_frac", 0.47, 0.53)
        zc = min(zc, H - 0.005 - Rm - r)
        off = Rm * d.u("handle_offset_frac", 0.25, 0.4)
        xc = float(ro(zc)) + off
        handle = _torus(Rm, r, 48, 16).rotate((90.0, 0.0, 0.0)).translate((xc, 0.0, zc))
    else:
        bt = d.u("handle_thickness", 0.008, 0.014)
        hw = d.u("handle_width", 0.008, 0.014)
        z0 = H * d.u("handle_bottom_frac", 0.12, 0.2)
        z1 = H * d.u("handle_top_frac", 0.82, 0.9)
        hole_w = d.u("handle_hole_width", 0.02, 0.028)
        zz = np.linspace(z0, z1, 16)
        x0 = float(ro(zz).min()) - bt - 0.002
        x1 = float(ro(zz).max()) + hole_w + bt
        rc_out = 0.6 * bt
        rc_in = 0.004
        outer_cs = m3.CrossSection.square((x1 - x0 - 2 * rc_out, z1 - z0 - 2 * rc_out)).translate(
            (x0 + rc_out, z0 + rc_out)
        ).offset(rc_out, m3.JoinType.Round, 2.0, 32)
        wi, hi = x1 - x0 - 2 * bt, z1 - z0 - 2 * bt
        inner_cs = m3.CrossSection.square((wi - 2 * rc_in, hi - 2 * rc_in)).translate(
            (x0 + bt + rc_in, z0 + bt + rc_in)
        ).offset(rc_in, m3.JoinType.Round, 2.0, 32)
        loop = outer_cs - inner_cs
        handle = m3.Manifold.extrude(loop, hw).rotate((90.0, 0.0, 0.0)).translate((0.0, hw / 2.0, 0.0))
    handle = _tag(handle, HANDLE, groups)
    man = (solid + handle) - hole
    top = H - MUG_RIM_BAND
    names = ("handle", "body", "rim", "inner", "bottom")

    def label(g, c, n):
        z = _zeff(c, n)
        lab = np.full(len(g), 1)
        lab[(g == OUTER) & (c[:, 2] < ch + 1e-6) & (n[:, 2] < -0.3)] = 4
        lab[g == CAVITY] = 3
        lab[z > top] = 2
        lab[g == HANDLE] = 0
        return lab

    return _Shape(man, groups, names, [top], label)


# ----------------------------------------------------------------------------------------------
# bottle


def _cap_profile(rc: float, z_cap: float, H: float, cr: float) -> list:
    th = np.linspace(0.0, np.pi / 2.0, 5)
    arc = [(rc - cr + cr * math.cos(a), H - cr + cr * math.sin(a)) for a in th]
    return [(rc, z_cap)] + arc + [(0.0, H)]


# Parameter ranges (m) per bottle family, drawn in this order.
_BOTTLE_RANGES = {
    "round_bottle": (("height", 0.15, 0.26), ("body_diameter", 0.045, 0.072), ("neck_diameter", 0.02, 0.032),
                     ("shoulder_height", 0.025, 0.045), ("neck_height", 0.015, 0.03), ("cap_height", 0.012, 0.022)),
    "wine_bottle": (("height", 0.28, 0.30), ("body_diameter", 0.068, 0.072), ("neck_diameter", 0.025, 0.03),
                    ("shoulder_height", 0.05, 0.07), ("neck_height", 0.06, 0.08), ("cap_height", 0.03, 0.045)),
    "flask_bottle": (("height", 0.16, 0.24), ("body_diameter", 0.06, 0.072), ("neck_diameter", 0.02, 0.035),
                     ("shoulder_height", 0.015, 0.03), ("neck_height", 0.025, 0.04), ("cap_height", 0.012, 0.022)),
    "square_bottle": (("height", 0.16, 0.26), ("body_width", 0.045, 0.065), ("neck_diameter", 0.02, 0.032),
                      ("shoulder_height", 0.025, 0.045), ("neck_height", 0.015, 0.03), ("cap_height", 0.012, 0.022)),
}


def _build_bottle(family: str, d: _Draw) -> _Shape:
    m3 = _m3d()
    BODY = 0
    groups: dict = {}
    v = {name: d.u(name, lo, hi) for name, lo, hi in _BOTTLE_RANGES[family]}
    H, hs, hn, hc = v["height"], v["shoulder_height"], v["neck_height"], v["cap_height"]
    R = v.get("body_diameter", v.get("body_width")) / 2.0
    rn = v["neck_diameter"] / 2.0
    rc = rn + d.u("cap_overhang", 0.0015, 0.003)
    cr = 0.0015
    hb = H - hc - hn - hs
    z_sh, z_neck, z_cap = hb, hb + hs, H - hc
    cap = _cap_profile(rc, z_cap, H, cr)

    if family == "square_bottle":
        rr = d.u("corner_radius", 0.006, 0.8 * R)
        side = 2 * R - 2 * rr
        cs = m3.CrossSection.square((side, side), True).offset(rr, m3.JoinType.Round, 2.0, 40)
        prism = m3.Manifold.extrude(cs, hb)
        collar = m3.Manifold.cylinder(0.001, rn + 0.001, rn + 0.001, _LATHE_SEGS)
        collar = collar.translate((0.0, 0.0, z_neck - 0.001))
        lower = m3.Manifold.batch_hull([prism, collar])
        neck = _lathe([(0.0, z_neck - 0.003), (rn, z_neck - 0.003), (rn, z_cap)] + cap)
        man = _tag(lower + neck, BODY, groups)
    else:
        bev = 0.003
        prof = [(0.0, 0.0), (R - bev, 0.0), (R, bev)]
        if family == "flask_bottle":
            heel = d.u("heel_height", 0.012, 0.022)
            rs = R * d.u("cone_top_frac", 0.55, 0.7)
            prof += [(R, heel)]
            for u in np.linspace(0.0, 1.0, 8)[1:]:
                prof.append((R + (rs - R) * u, heel + (z_sh - heel) * u))
            th = np.linspace(0.0, np.pi / 2.0, 10)[1:]
            prof += [(rn + (rs - rn) * math.cos(a), z_sh + hs * math.sin(a)) for a in th]
        elif family == "wine_bottle":
            prof += [(R, z_sh)]
            for u in np.linspace(0.0, 1.0, 14)[1:]:
                prof.append((rn + (R - rn) * (1.0 + math.cos(math.pi * u)) / 2.0, z_sh + hs * u))
        else:
            prof += [(R, z_sh)]
            th = np.linspace(0.0, np.pi / 2.0, 12)[1:]
            prof += [(rn + (R - rn) * math.cos(a), z_sh + hs * math.sin(a)) for a in th]
        prof += [(rn, z_cap)] + cap
        man = _tag(_lathe(prof), BODY, groups)

    levels = [BOTTLE_BOTTOM_BAND, hb / 2.0, z_sh, z_neck, z_cap]
    names = ("bottom", "lower_body", "upper_body", "shoulder", "neck", "cap")
    edges = np.array(levels)

    def label(g, c, n):
        return np.searchsorted(edges, _zeff(c, n), side="right")

    return _Shape(man, groups, names, levels, label)


# ----------------------------------------------------------------------------------------------
# knife


def _build_knife(family: str, d: _Draw) -> _Shape:
    m3 = _m3d()
    HANDLE, BLADE = 0, 1
    groups: dict = {}
    Lh = d.u("handle_length", 0.09, 0.13)
    hh = d.u("handle_height", 0.014, 0.022)
    th = d.u("handle_thickness", 0.009, min(0.016, hh - 0.002))
    taper = d.u("handle_taper", 0.85, 1.0)
    tb = d.u("blade_thickness", 0.0015, 0.003)
    if family == "chef_knife":
        Lb = d.u("blade_length", 0.15, 0.20)
        hb = d.u("blade_height", 0.035, 0.045)
    elif family == "bread_knife":
        Lb = d.u("blade_length", 0.16, 0.20)
        hb = d.u("blade_height", 0.022, 0.032)
    elif family == "cleaver":
        Lb = d.u("blade_length", 0.12, 0.16)
        hb = d.u("blade_height", 0.04, 0.045)
    else:  # paring
        Lb = d.u("blade_length", 0.10, 0.11)
        hb = d.u("blade_height", 0.02, 0.025)
    ys = hh / 2.0 * d.u("spine_frac", 0.4, 0.95)
    ye = ys - hb
    ty = 0.3 * hh / 2.0
    x0 = 0.003

    # spine(x), edge(x) over x in [x0, Lb], meeting at the tip
    xs = np.linspace(x0, Lb, 40)
    u = (xs - x0) / (Lb - x0)
    if family == "chef_knife":
        ytip = ys - hb * d.u("tip_drop_frac", 0.1, 0.25)
        k = d.u("belly_exponent", 2.5, 4.0)
        us = np.clip((u - 0.55) / 0.45, 0.0, 1.0)
        spine = ys - (ys - ytip) * us**2
        edge = ye + (ytip - ye) * detmath.power(u, k)
    elif family == "bread_knife":
        ytip = ye + hb * d.u("tip_height_frac", 0.3, 0.5)
        serr = d.u("serration_depth", 0.0006, 0.001)
        period = d.u("serration_period", 0.004, 0.006)
        xs = np.arange(x0, Lb, period / 6.0)
        xs = np.append(xs, Lb)
        xr = Lb - 0.6 * hb
        ur = np.clip((xs - xr) / (Lb - xr), 0.0, 1.0)
        f = 1.0 - np.sqrt(np.clip(1.0 - ur**2, 0.0, 1.0))
        spine = ys - (ys - ytip) * f
        edge = ye + (ytip - ye) * f
        edge = edge - serr * np.abs(detmath.sin(np.pi * (xs - x0) / period)) * (ur == 0.0)
    elif family == "cleaver":
        ytip = ye + hb * d.u("tip_height_frac", 0.05, 0.15)
        xr = Lb - 0.008
        ur = np.clip((xs - xr) / (Lb - xr), 0.0, 1.0)
        spine = ys - (ys - ytip) * ur
        edge = ye + (ytip - ye) * ur**3
    else:
        ytip = ye + hb * d.u("tip_height_frac", 0.4, 0.6)
        ur = np.clip((u - 0.35) / 0.65, 0.0, 1.0)
        spine = ys - (ys - ytip) * ur**2
        edge = ye + (ytip - ye) * ur**2
    outline = (
        [(-0.015, -ty), (x0, -ty)]
        + list(zip(xs, edge))
        + list(zip(xs[::-1][1:], spine[::-1][1:]))
        + [(x0, ty), (-0.015, ty)]
    )
    blade = m3.Manifold.extrude(_poly(outline), tb).translate((0.0, 0.0, -tb / 2.0))
    blade = _tag(blade, BLADE, groups)

    ell = m3.CrossSection.circle(1.0, 32).scale((hh / 2.0, th / 2.0))
    grip = m3.Manifold.extrude(ell, Lh, 6, 0.0, (taper, taper))
    grip = grip.transform(np.array([[0.0, 0.0, 1.0, -Lh], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]]))
    bl = d.u("butt_length", 0.006, 0.012)
    butt = m3.Manifold.sphere(1.0, _SMALL_SEGS).scale((bl, 0.97 * hh / 2.0, 0.97 * th / 2.0))
    butt = butt.translate((-Lh, 0.0, 0.0))
    handle = _tag(grip + butt, HANDLE, groups)
    man = handle + blade
    names = ("handle", "blade")

    def label(g, c, n):
        return np.where(g == HANDLE, 0, 1)

    return _Shape(man, groups, names, [], label)


# ----------------------------------------------------------------------------------------------
# hat


def _crown_profile(R: float, Hc: float, hv: float, p: float, t: float, n: int = 12) -> list:
    outer = _superellipse(R, Hc - hv, p, n, hv)
    inner = _superellipse(R - t, Hc - hv - t, p, n, hv)[::-1]
    return [(R - t, 0.0), (R, 0.0)] + [tuple(q) for q in outer] + [tuple(q) for q in inner]


def _build_hat(family: str, d: _Draw) -> _Shape:
    m3 = _m3d()
    CROWN, BRIM, BUTTON = 0, 1, 2
    groups: dict = {}
    width = d.u("crown_width", 0.17, 0.20)
    oval = d.u("oval", 0.88, 0.97)
    R = min(width / oval, 0.21) / 2.0  # front-back half length; side-to-side is ``width``
    oval = width / (2.0 * R)
    t = d.u("shell", 0.0032, 0.0058)
    parts = []
    if family == "baseball_cap":
        Hc = d.u("crown_height", 0.075, 0.1)
        hv = d.u("crown_straight", 0.005, 0.012)
        p = d.u("crown_exponent", 2.0, 2.4)
        Lv = d.u("visor_length", 0.06, 0.08)
        tv = d.u("visor_thickness", 0.003, 0.005)
        Wv = R * d.u("visor_width_frac", 0.75, 0.9)
        droop = d.u("visor_droop_deg", 4.0, 12.0)
        ell = m3.CrossSection.circle(1.0, 96).scale((R + Lv, Wv))
        half = m3.CrossSection.square((R + Lv + 0.01, 2 * Wv + 0.02)).translate((0.0, -Wv - 0.01))
        visor_cs = (ell ^ half) - m3.CrossSection.circle(R - 0.6 * t, 96)
        visor = m3.Manifold.extrude(visor_cs, tv).translate((0.0, 0.0, -0.3 * tv))
        pivot = 0.95 * R
        visor = visor.translate((-pivot, 0.0, 0.0)).rotate((0.0, droop, 0.0)).translate((pivot, 0.0, 0.0))
        parts.append(_tag(visor, BRIM, groups))
        rb = d.u("button_radius", 0.005, 0.007)
    elif family == "brimmed_hat":
        Hc = d.u("crown_height", 0.09, 0.12)
        hv = d.u("crown_straight", 0.03, 0.05)
        p = d.u("crown_exponent", 2.5, 4.0)
        w = d.u("brim_width", 0.04, 0.07)
        tbm = d.u("brim_thickness", 0.003, 0.005)
        drop = d.u("brim_droop", -0.01, 0.015)
        r0, r1, zb = R - 0.5 * t, R + w, 0.004
        rs = np.linspace(r0, r1, 8)
        zo = zb - drop * ((rs - r0) / (r1 - r0)) ** 2
        prof = [(r, z) for r, z in zip(rs, zo)] + [(r, z + tbm) for r, z in zip(rs[::-1], zo[::-1])]
        parts.append(_tag(_lathe(prof), BRIM, groups))
        rb = 0.0
    else:  # beanie
        hcuff = d.u("cuff_height", 0.035, 0.06)
        Hc = d.u("crown_height", 0.10, 0.13)
        hv = hcuff + 0.01
        p = d.u("crown_exponent", 2.0, 2.3)
        tc = d.u("cuff_thickness", 0.004, 0.007)
        prof = [(R - 0.5 * t, -0.002), (R + tc, -0.002), (R + tc, hcuff), (R - 0.5 * t, hcuff)]
        parts.append(_tag(_lathe(prof), BRIM, groups))
        rb = d.u("button_radius", 0.014, 0.02)
    crown = _tag(_lathe(_crown_profile(R, Hc, hv, p, t)), CROWN, groups)
    man = crown
    for q in parts:
        man = man + q
    if family == "brimmed_hat":
        # a fedora's crown crease: a ridge along the top that a parallel gripper can pinch from
        # above (the crown's side wall cannot be pinched past the brim and the palm)
        lr = d.u("crease_length", 0.5, 0.7) * R
        tr = d.u("crease_thickness", 0.008, 0.014)
        hr = d.u("crease_height", 0.015, 0.025)
        ridge = m3.Manifold.cube((lr, tr, hr + t), True).translate((0.0, 0.0, Hc - t + 0.5 * (hr + t)))
        man = man + _tag(ridge, CROWN, groups)
    if rb > 0:
        if family == "beanie":
            # a pom-pom on a short stalk, high enough that fingers pinching it clear the crown
            lift = rb + 0.008
            stalk = m3.Manifold.cylinder(lift + 0.5 * t, 0.45 * rb, 0.45 * rb, 24).translate((0.0, 0.0, Hc - t))
            button = m3.Manifold.sphere(rb, 32).translate((0.0, 0.0, Hc + lift)) + stalk
        else:
            button = m3.Manifold.sphere(rb, 32).translate((0.0, 0.0, Hc + rb - 0.5 * t))
        man = man + _tag(button, BUTTON, groups)
    man = man.scale((1.0, oval, 1.0))
    names = ("crown", "brim", "button")

    def label(g, c, n):
        return g.copy()

    return _Shape(man, groups, names, [], label)


# ----------------------------------------------------------------------------------------------
# bowl


def _build_bowl(family: str, d: _Draw) -> _Shape:
    OUTER, CAVITY, FOOT = 0, 1, 2
    groups: dict = {}
    R = d.u("diameter", 0.12, 0.20) / 2.0
    H = d.u("height", 0.05, 0.09)
    t = d.u("wall", 0.0032, 0.006)
    extra = []
    if family == "hemispherical_bowl":
        rf = R * d.u("base_radius_frac", 0.25, 0.4)
        phi0 = math.asin(rf / R)
        Ho = H / math.cos(phi0)
        ph = np.linspace(phi0, np.pi / 2.0, 16)
        outer = [(0.0, 0.0)] + [(R * math.sin(a), H - Ho * math.cos(a)) for a in ph] + [(0.0, H)]
        Ri, Hi, floor = R - t, Ho - t, t * 1.2
        ratio = (H - floor) / Hi
        phs = np.linspace(math.acos(ratio) if ratio < 1.0 else 0.0, np.pi / 2.0, 16)
        inner = [(Ri * math.sin(a), H - Hi * math.cos(a)) for a in phs]
        z_foot = 0.008
    elif family == "conical_bowl":
        rf = R * d.u("base_radius_frac", 0.35, 0.55)
        L = math.hypot(R - rf, H)
        zz = np.linspace(0.0, H, 10)
        outer = [(0.0, 0.0)] + [(rf + (R - rf) * z / H, z) for z in zz] + [(0.0, H)]
        floor = t * 1.2
        off = t * L / H
        zi = np.linspace(floor, H, 10)
        inner = [(rf + (R - rf) * z / H - off, z) for z in zi]
        z_foot = 0.008
    else:  # footed
        p = d.u("profile_exponent", 2.8, 4.0)
        zf = d.u("foot_height", 0.006, 0.012)
        body = _superellipse(R, H - zf, p, 18)
        # superellipse from (R,0) to (0, H-zf); flip to a bowl: z = H - (H - zf) * s
        outer_pts = np.stack([body[:, 0], H - body[:, 1]], axis=1)[::-1]  # from (0, zf) to (R, H)
        outer = [tuple(q) for q in outer_pts] + [(0.0, H)]
        ib = _superellipse(R - t, H - zf - t, p, 18)
        inner = [tuple(q) for q in np.stack([ib[:, 0], H - ib[:, 1]], axis=1)[::-1]]
        floor = zf + t

        def zr(pts, r):
            pts = np.asarray(pts)
            return float(np.interp(r, pts[:, 0], pts[:, 1]))

        rfo = R * d.u("foot_radius_frac", 0.32, 0.45)
        wf = d.u("foot_ring_width", 0.004, 0.007)
        ztop = 0.5 * (zr(outer_pts, rfo) + zr(inner, rfo - wf))
        ring = [(rfo - wf, 0.0), (rfo, 0.0), (rfo, ztop), (rfo - wf, ztop)]
        extra.append(_tag(_lathe(ring), FOOT, groups))
        z_foot = zf + 0.003
    inner = [tuple(q) for q in inner]
    cavity = [(0.0, inner[0][1])] + inner + [(inner[-1][0], H + 0.01), (0.0, H + 0.01)]
    man = _tag(_lathe(outer), OUTER, groups)
    for q in extra:
        man = man + q
    man = man - _tag(_lathe(cavity), CAVITY, groups)
    top = H - BOWL_RIM_BAND
    names = ("rim", "wall", "inner", "foot")

    def label(g, c, n):
        z = _zeff(c, n)
        lab = np.full(len(g), 1)
        lab[(g == OUTER) & (z < z_foot)] = 3
        lab[g == FOOT] = 3
        lab[g == CAVITY] = 2
        lab[z > top] = 0
        return lab

    return _Shape(man, groups, names, [top, z_foot], label)


# ----------------------------------------------------------------------------------------------
# scissors


def _build_scissors(family: str, d: _Draw) -> _Shape:
    m3 = _m3d()
    LOOP, PIVOT, BLADE = 0, 1, 2
    groups: dict = {}
    if family == "office_scissors":
        Lb = d.u("blade_length", 0.06, 0.08)
        wb = d.u("blade_width", 0.012, 0.018)
        tb = d.u("blade_thickness", 0.0015, 0.0025)
        stretch = 1.0
    elif family == "long_scissors":
        Lb = d.u("blade_length", 0.085, 0.10)
        wb = d.u("blade_width", 0.009, 0.013)
        tb = d.u("blade_thickness", 0.0015, 0.0025)
        stretch = 1.0
    else:  # kitchen, asymmetric loops
        Lb = d.u("blade_length", 0.07, 0.09)
        wb = d.u("blade_width", 0.014, 0.02)
        tb = d.u("blade_thickness", 0.0022, 0.003)
        stretch = d.u("loop_stretch", 1.3, 1.6)
    rt = d.u("loop_tube", 0.005, 0.009) / 2.0
    rh = d.u("loop_hole", 0.015, 0.025) / 2.0
    xl = d.u("loop_distance", 0.045, 0.065)
    gap = d.u("loop_gap", 0.004, 0.008)
    alpha = d.u("opening_deg", 0.0, 20.0)
    rp = d.u("pivot_radius", 0.004, 0.0065)
    hp = d.u("pivot_height", 0.0015, 0.003)
    ws = 2.0 * rt * d.u("shank_width_frac", 0.8, 1.2)
    Rl = rh + rt
    ov = 0.0002
    ts = tb + 0.0008

    # blade: spine on +y, cutting edge towards -y, tip at (Lb, 0)
    xs = np.concatenate([[-0.008], np.linspace(0.0, Lb, 24)])
    xp = np.clip(xs / Lb, 0.0, 1.0)
    w = wb * (1.0 - 0.55 * xp) * np.sqrt(np.clip(1.0 - xp**4, 0.0, 1.0))
    blade_pts = list(zip(xs, -0.35 * w)) + list(zip(xs[::-1], 0.65 * w[::-1]))
    blade = m3.Manifold.extrude(_poly(blade_pts), tb)
    blade = _tag(blade, BLADE, groups)

    def half(sx: float):
        # loop below the axis: opening rotates the loop away from the other one
        half_y = Rl + rt
        yl = half_y + gap / 2.0
        c = np.array([-xl - (sx - 1.0) * Rl, -yl])
        u = -c / np.linalg.norm(c)
        rho = 1.0 / math.hypot(u[0] / (sx * Rl), u[1] / Rl)  # ring centre line along u
        p1 = c + (rho + 0.3 * rt) * u
        shank_cs = m3.CrossSection.batch_hull(
            [m3.CrossSection.circle(ws / 2.0, 20), m3.CrossSection.circle(ws / 2.0, 20).translate(tuple(p1))]
        )
        shank = m3.Manifold.extrude(shank_cs, ts).translate((0.0, 0.0, -0.0004))
        ring = _torus(Rl, rt, 48, 16).scale((sx, 1.0, 1.0)).translate((c[0], c[1], tb / 2.0))
        return _tag(shank + ring, LOOP, groups)

    a = alpha / 2.0
    half_a = (blade + half(1.0)).rotate((0.0, 0.0, a))
    half_b = (blade + half(stretch)).rotate((0.0, 0.0, a)).mirror((0.0, 1.0, 0.0))
    half_b = half_b.translate((0.0, 0.0, tb - ov))
    z_top = 2 * tb - ov
    head = m3.Manifold.cylinder(hp + 0.0002, rp, 0.85 * rp, 32).translate((0.0, 0.0, z_top - 0.0002))
    nut = m3.Manifold.cylinder(0.001, 0.8 * rp, 0.8 * rp, 32).translate((0.0, 0.0, -0.0008))
    pivot = _tag(head + nut, PIVOT, groups)
    man = half_a + half_b + pivot
    names = ("loop", "pivot", "blade")

    def label(g, c, n):
        return g.copy()

    return _Shape(man, groups, names, [], label)


_BUILDERS: dict[str, Callable[[str, _Draw], _Shape]] = {
    "mug": _build_mug,
    "bottle": _build_bottle,
    "knife": _build_knife,
    "hat": _build_hat,
    "bowl": _build_bowl,
    "scissors": _build_scissors,
}
