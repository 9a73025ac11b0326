"""Stable resting poses of a rigid object on a plane: the resting facets of its convex hull, the
probability that each is the one it lands on, and the rotations, all in machine-independent float64
(:mod:`sixdtg.detmath`)."""

from __future__ import annotations

import math

import numpy as np
import trimesh

from sixdtg import detmath

STABLE_NORMAL_GRID = 1e-6
"""Stable resting facets are identified by their outward normal (object frame) rounded to this grid."""
STABLE_PROB_GRID = 1e-6
"""Stable-pose probabilities are rounded to this grid before the threshold and the order."""


def _static_probability(s0: np.ndarray, s1: np.ndarray, s2: np.ndarray) -> float:
    """Probability that a facet is the first to touch the table when the object is dropped in a
    uniformly random orientation: the area of the spherical triangle of its corners' unit directions
    ``s0, s1, s2`` from the centre of mass (L'Huilier's formula) over ``4 pi``. NaN for a sliver whose
    rounded angles break the triangle inequality (such a facet then counts for no pose)."""
    a = math.acos(min(1.0, max(-1.0, float(detmath.dot3(s0, s1)))))
    b = math.acos(min(1.0, max(-1.0, float(detmath.dot3(s1, s2)))))
    c = math.acos(min(1.0, max(-1.0, float(detmath.dot3(s2, s0)))))
    s = (a + b + c) / 2.0
    q = math.tan(s / 2) * math.tan((s - a) / 2) * math.tan((s - b) / 2) * math.tan((s - c) / 2)
    if not q >= 0.0:
        return math.nan
    return 1.0 / math.pi * math.atan(math.sqrt(q))


def _orient(pa, pb, pc, pd) -> float:
    """Orientation of ``pd`` against the plane through ``pa, pb, pc`` (its sign says the side)."""
    adx, bdx, cdx = pa[0] - pd[0], pb[0] - pd[0], pc[0] - pd[0]
    ady, bdy, cdy = pa[1] - pd[1], pb[1] - pd[1], pc[1] - pd[1]
    adz, bdz, cdz = pa[2] - pd[2], pb[2] - pd[2], pc[2] - pd[2]
    return float(adx * (bdy * cdz - bdz * cdy) + bdx * (cdy * adz - cdz * ady) + cdx * (ady * bdz - adz * bdy))


def _merge_facets(prob: np.ndarray, nrm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(probabilities (K,), normals (K, 3))`` of the facets with a positive probability, those whose
    normals round alike to 3 decimals merged into one (the first one's normal, the probabilities added)."""
    merged: dict[tuple, list] = {}
    for f in np.nonzero(prob > 0.0)[0].tolist():
        key = tuple(np.around(nrm[f], decimals=3).tolist())
        if key in merged:
            merged[key][0] += prob[f]
        else:
            merged[key] = [prob[f], nrm[f]]
    p = np.array([v[0] for v in merged.values()], dtype=np.float64)
    normals = np.array([v[1] for v in merged.values()], dtype=np.float64).reshape(-1, 3)
    return p, normals


def resting_facets(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    """The quasi-static resting facets of ``mesh``: ``(probabilities (K,), outward unit normals (K, 3))``,
    unsorted, every value computed the same way on every machine.

    The method is Goldberg et al.'s topple graph on the convex hull, as trimesh implements it
    (``compute_stable_poses`` with ``sigma = 0``), re-done in elementwise float64 (:mod:`sixdtg.detmath`,
    angles from :mod:`math`) so that no BLAS kernel or SIMD loop decides anything:
    * each hull facet gets the probability of being hit first (:func:`_static_probability`), seen from
      the centre of mass (:func:`sixdtg.detmath.volume_center_mass`);
    * a facet on which the centre of mass projects outside the triangle (a barycentric coordinate < 0)
      topples to the neighbour across the edge the projection leaves through (the first neighbour, in
      the hull's face-adjacency order, whose wedge holds it; else the last neighbour);
    * probabilities flow down the topple edges breadth-first from the facets nothing topples to, for at
      most one round per mesh face;
    * facets left holding a positive probability are the resting facets; facets whose normals round
      alike to 3 decimals are one facet (the first one's normal, the probabilities added).
    It gives trimesh's facets and, to within rounding, its probabilities (a test compares the two), but
    where trimesh's answer would hang on a BLAS kernel's last bits (a centre of mass projecting onto a
    facet's edge, as at the centre of a flat bottom) this one is the same everywhere.
    """
    cvh = mesh.convex_hull
    V = np.asarray(cvh.vertices, dtype=np.float64)
    tri = V[np.asarray(cvh.faces, dtype=np.int64)]
    com = detmath.volume_center_mass(
        np.asarray(mesh.vertices, dtype=np.float64)[np.asarray(mesh.faces, dtype=np.int64)]
    )
    v0, v1, v2 = tri[:, 0], tri[:, 1], tri[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        cr = detmath.cross3(v1 - v0, v2 - v0)
        nrm = cr / detmath.norm3(cr)[:, None]
        unit = [(v - com) / detmath.norm3(v - com)[:, None] for v in (v0, v1, v2)]
        prob = np.array([_static_probability(unit[0][i], unit[1][i], unit[2][i]) for i in range(len(tri))])
        # barycentric coordinates of the centre of mass projected onto each facet's plane (Cramer's rule)
        proj = com - detmath.dot3(nrm, com - v0)[:, None] * nrm
        e0, e1, w = v1 - v0, v2 - v0, proj - v0
        d00, d01, d02 = detmath.dot3(e0, e0), detmath.dot3(e0, e1), detmath.dot3(e0, w)
        d11, d12 = detmath.dot3(e1, e1), detmath.dot3(e1, w)
        inv = 1.0 / (d00 * d11 - d01 * d01)
        b2 = (d00 * d12 - d01 * d02) * inv
        b1 = (d11 * d02 - d01 * d12) * inv
        b0 = 1 - b1 - b2
    unstable = np.nonzero((b0 < 0) | (b1 < 0) | (b2 < 0))[0]
    neighbours: dict[int, dict[int, np.ndarray]] = {}
    for (f0, f1), edge in zip(np.asarray(cvh.face_adjacency).tolist(), np.asarray(cvh.face_adjacency_edges)):
        neighbours.setdefault(f0, {})[f1] = edge
        neighbours.setdefault(f1, {})[f0] = edge
    centre = ((v0 + v1) + v2) / 3.0
    topples_to: dict[int, int] = {}
    for fi in unstable.tolist():
        p, cen, n, to = proj[fi], centre[fi], nrm[fi], None
        for nb, edge in neighbours.get(fi, {}).items():
            to = nb  # the neighbour it topples to: the one whose wedge holds it, else the last one
            a, b = V[edge[0]], V[edge[1]]
            if float(detmath.dot3(detmath.cross3(a - cen, b - cen), n)) < 0:
                a, b = b, a
            if _orient(cen, a, a + n, p) >= 0 and _orient(cen, b + n, b, p) >= 0:
                break
        if to is not None:
            topples_to[fi] = to
    fed = np.zeros(len(tri), dtype=bool)
    fed[list(topples_to.values())] = True
    frontier = [i for i in range(len(tri)) if not fed[i]]
    rounds = 0
    while frontier and rounds <= len(mesh.faces):
        nxt = []
        for f in frontier:
            if f in topples_to:
                to = topples_to[f]
                prob[to] += prob[f]
                prob[f] = 0.0
                nxt.append(to)
        frontier, rounds = nxt, rounds + 1
    return _merge_facets(prob, nrm)


def stable_poses(mesh: trimesh.Trimesh, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Stable resting rotations (S, 4, 4) with probability > threshold (renormalised), machine-independent.

    The resting facets and their probabilities come from :func:`resting_facets`. Each pose is built
    from its facet's outward normal ``n`` on a ``STABLE_NORMAL_GRID`` grid as the rotation taking ``n``
    to -z (:func:`sixdtg.detmath.rotation_to_down`, no translation: the scene builder places the object),
    probabilities are put on a ``STABLE_PROB_GRID`` grid, and the poses are ordered by probability
    (highest first), then by normal.
    """
    p, n = resting_facets(mesh)
    p = detmath.quantize(p, STABLE_PROB_GRID)
    normals = detmath.quantize(n, STABLE_NORMAL_GRID)
    normals = normals / detmath.norm3(normals)[:, None]
    order = np.lexsort((normals[:, 2], normals[:, 1], normals[:, 0], -p))
    p, normals = p[order], normals[order]
    keep = p > threshold
    if not keep.any():
        keep = p >= p.max()
    poses = np.tile(np.eye(4), (int(keep.sum()), 1, 1))
    for i, n in enumerate(normals[keep]):
        poses[i, :3, :3] = detmath.rotation_to_down(n)
    return poses, p[keep] / detmath.fsum(p[keep])
