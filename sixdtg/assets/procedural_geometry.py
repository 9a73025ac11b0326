"""The geometry the procedural families are built from: manifold3d profiles, lathes and tori, face groups, plane cuts.

A family builder (:mod:`sixdtg.assets.procedural_families`) draws its parameters through :class:`Draw`,
tags each primitive with a group code (:func:`tag`) and returns a :class:`Shape`;
:func:`export_groups` turns the solid into arrays with the group of every face and :func:`split_z` cuts
band boundaries into the mesh. Transcendental functions come from :mod:`sixdtg.detmath`, so the meshes
are bit-identical across machines.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sixdtg import detmath

LATHE_SEGS = 64
SMALL_SEGS = 24


class Draw:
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
class Shape:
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


def m3d():
    import manifold3d

    return manifold3d


def tag(man, code: int, groups: dict):
    man = man.as_original()
    groups[int(man.original_id())] = code
    return man


def clean_polygon(points) -> np.ndarray:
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


def polygon(points):
    m3 = m3d()
    return m3.CrossSection([clean_polygon(points)])


def lathe(points_rz, segs: int = LATHE_SEGS):
    """Revolve a closed (r, z) profile (m) about the z axis."""
    return polygon(points_rz).revolve(segs, 360.0)


def torus(major: float, tube: float, segs: int = 48, tube_segs: int = 16):
    """Torus about the z axis, centred at the origin."""
    m3 = m3d()
    return m3.CrossSection.circle(tube, tube_segs).translate((major, 0.0)).revolve(segs, 360.0)


def export_groups(man, groups: dict):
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


def zeff(centroids, normals):
    """Centroid height nudged against the normal (the band test of :mod:`sixdtg.assets.procedural_families`)."""
    return centroids[:, 2] - 1e-6 * normals[:, 2]


def superellipse(a: float, b: float, p: float, n: int, z0: float = 0.0) -> np.ndarray:
    """Quarter superellipse from (a, z0) to (0, z0 + b): (n, 2) points (r, z)."""
    th = np.linspace(0.0, np.pi / 2.0, n)
    # transcendental functions from the C library (sixdtg.detmath): numpy's AVX-512 loops round differently
    c, s = detmath.cos(th), detmath.sin(th)
    return np.stack([a * detmath.power(np.abs(c), 2.0 / p), z0 + b * detmath.power(np.abs(s), 2.0 / p)], axis=1)
