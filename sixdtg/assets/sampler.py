"""Antipodal stable-grasp sampling for meshes that come without grasps (procedural or user meshes).

Recipe (in the spirit of ACRONYM's antipodal sampler and Dex-Net):

1. Sample ``n_points`` surface points with their face normals (explicit seed: trimesh's samplers do
   not follow numpy's global seed).
2. From each point cast a ray into the object along ``-n``; every point where it leaves the material
   is an opposite contact (the inner wall of a mug for a wall pinch, its far side for a wrap).
3. Keep pairs with width ``w = |p2 - p1|`` in ``[min_width, max_width]`` whose normals both lie in
   the friction cone (half-angle ``atan(friction_coef)``) of the grasp axis.
4. Around each axis place ``n_approaches`` approach directions (evenly spaced, random phase); the
   finger-pad centre sits at the contact midpoint: ``T = from_grasp_point(mid, a, axis)``.
5. Keep the grasps whose gripper, as fcl boxes at the pre-grasp opening (contact width plus
   ``PREGRASP_MARGIN`` = 1 cm on each side, at most 0.08 m; :func:`sixdtg.gripper.pregrasp_opening`),
   does not touch the object, and whose finger-pad rays at that opening reach the object
   (:func:`sixdtg.gripper.contacts`). A fully opened gripper would rule out every pinch of a thin
   wall next to a cavity (a mug rim): the inner finger would reach the far wall.

Quality is ``1 - max(angle1, angle2) / cone_half_angle`` in [0, 1]. The fast path (embree ray
casting, fcl) has a slow reference twin, :func:`sample_antipodal_naive`, that the tests compare
against on identical samples.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import trimesh

from sixdtg import detmath, gripper
from sixdtg.collision import GeometryCollider, naive_gripper_collides
from sixdtg.config_check import check_fields
from sixdtg.errors import ConfigError


@dataclass(frozen=True)
class SamplerConfig:
    n_points: int = 800
    """Surface samples per round."""
    n_approaches: int = 12
    """Approach directions around each grasp axis."""
    friction_coef: float = 0.5
    min_width: float = 0.002
    max_width: float = 0.075
    """Largest contact distance (m), kept below the 0.08 m opening for clearance."""
    max_grasps: int = 2000
    """Cap on the grasps kept (ACRONYM files hold 2000)."""
    oversample: float = 3.0
    """Sampling repeats with fresh points until ``oversample * max_grasps`` candidates are found
    (or ``max_rounds``), so that :func:`select_grasps` can balance the tasks."""
    max_rounds: int = 10
    surface_offset: float = 1e-5
    """Ray origins start this far inside the surface (m)."""

    def __post_init__(self):
        check_fields(
            self,
            "assets.sampler",
            {
                "n_points": (None, 10**7),
                "n_approaches": (None, 10**4),
                "friction_coef": (None, 100),
                "max_grasps": (1, 10**7),
                "oversample": (None, 1000),
                "max_rounds": (None, 10**5),
                "surface_offset": (0, 0.01),
            },
        )  # lower bounds: below, with their own messages
        if self.n_points <= 0 or self.n_approaches <= 0 or self.max_rounds <= 0 or self.oversample < 1:
            raise ConfigError("sampler n_points, n_approaches and max_rounds must be positive, oversample >= 1")
        if not 0 < self.min_width < self.max_width <= gripper.MAX_WIDTH:
            raise ConfigError(f"sampler widths must satisfy 0 < min_width < max_width <= {gripper.MAX_WIDTH}")
        if self.friction_coef <= 0:
            raise ConfigError("sampler friction_coef must be positive")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class SampledGrasps:
    """transforms (G,4,4) f64; quality (G,) f64; widths (G,) f64 contact distance (m); contacts (G,2,3);
    faces (G,2) int64, the triangles under the two contacts."""

    transforms: np.ndarray
    quality: np.ndarray
    widths: np.ndarray
    contacts: np.ndarray
    faces: np.ndarray

    def subset(self, idx) -> SampledGrasps:
        return SampledGrasps(*(getattr(self, f)[idx] for f in _FIELDS))


_FIELDS = ("transforms", "quality", "widths", "contacts", "faces")


def _basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (N,3) orthogonal to ``axis`` (N,3) and to each other."""
    ref = np.where(np.abs(axis[:, [0]]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    u = np.cross(axis, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(axis, u)
    return u, v


def _pair_quality(n1, n2, axis, cone):
    """Angles of the two contact normals to the squeezing directions, and the quality in [0, 1]."""
    # the C library's acos (sixdtg.detmath): numpy's AVX-512 loops round differently
    a1 = detmath.arccos(np.clip((-n1 * axis).sum(-1), -1, 1))
    a2 = detmath.arccos(np.clip((n2 * axis).sum(-1), -1, 1))
    worst = np.maximum(a1, a2)
    return worst, 1.0 - worst / cone


def _frames(p1, p2, phases, n_approaches):
    """Grasp transforms for contact pairs: (P*K, 4, 4) and the pair index of each."""
    axis = p2 - p1
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    u, v = _basis(axis)
    ang = phases[:, None] + 2 * np.pi * np.arange(n_approaches)[None] / n_approaches  # (P,K)
    a = detmath.cos(ang)[..., None] * u[:, None] + detmath.sin(ang)[..., None] * v[:, None]
    mid = np.repeat(((p1 + p2) / 2)[:, None], n_approaches, 1)
    T = gripper.from_grasp_point(
        mid.reshape(-1, 3), a.reshape(-1, 3), np.repeat(axis[:, None], n_approaches, 1).reshape(-1, 3)
    )
    return T, np.repeat(np.arange(len(p1)), n_approaches)


def surface_samples(mesh: trimesh.Trimesh, n: int, rng: np.random.Generator, face_weight=None):
    """(n,3) points, (n,3) outward unit normals, (n,) face ids, drawn with an explicit seed.

    ``face_weight`` (F,) restricts or reweights the faces (multiplied by their area)."""
    w = None if face_weight is None else np.asarray(face_weight, dtype=np.float64) * mesh.area_faces
    pts, fid = trimesh.sample.sample_surface(mesh, n, face_weight=w, seed=int(rng.integers(2**31)))
    return np.asarray(pts), mesh.face_normals[fid], np.asarray(fid)


def _candidates_fast(mesh, pts, nrm, fid, cfg: SamplerConfig):
    origins = pts - cfg.surface_offset * nrm
    _, ray_idx, tri = mesh.ray.intersects_location(origins, -nrm, multiple_hits=True)
    cone = detmath.arctan(cfg.friction_coef)
    p1, n1, f1 = pts[ray_idx], nrm[ray_idx], fid[ray_idx]
    # embree picks the triangles; the points are solved in float64 on their planes (sixdtg.detmath)
    p2, n2 = detmath.ray_plane_points(mesh.triangles[tri], origins[ray_idx], -nrm[ray_idx]), mesh.face_normals[tri]
    w = detmath.norm3(p2 - p1)
    # every exit of the ray from the material is a candidate opposite contact (a hollow mug gives
    # the wall pinch at its inner surface and the whole-body wrap at the far outer surface)
    order = np.lexsort((w, ray_idx))
    ray_idx, p1, n1, f1, p2, n2, w, tri = (x[order] for x in (ray_idx, p1, n1, f1, p2, n2, w, tri))
    keep = ((n2 * -n1).sum(-1) > 0) & (w >= cfg.min_width) & (w <= cfg.max_width)
    axis = (p2 - p1) / np.maximum(w, 1e-12)[:, None]
    worst, q = _pair_quality(n1, n2, axis, cone)
    keep &= worst <= cone
    idx = np.nonzero(keep)[0]
    return ray_idx[idx], p1[idx], p2[idx], w[idx], q[idx], np.stack([f1[idx], tri[idx]], axis=1)


def _empty() -> SampledGrasps:
    return SampledGrasps(np.zeros((0, 4, 4)), np.zeros(0), np.zeros(0), np.zeros((0, 2, 3)), np.zeros((0, 2), np.int64))


def _finish(mesh, src_idx, p1, p2, w, q, faces, phases, cfg, collides):
    if len(src_idx) == 0:
        return _empty()
    T, pair = _frames(p1, p2, phases[src_idx], cfg.n_approaches)
    free = ~collides(T, gripper.pregrasp_opening(w[pair]))
    T, pair = T[free], pair[free]
    _, reach = gripper.contacts(T, mesh, opening=gripper.pregrasp_opening(w[pair]))
    T, pair = T[reach], pair[reach]
    return SampledGrasps(T, q[pair], w[pair], np.stack([p1[pair], p2[pair]], axis=1), faces[pair])


def sample_antipodal_from(mesh: trimesh.Trimesh, pts, nrm, fid, phases, cfg: SamplerConfig) -> SampledGrasps:
    """Fast path on given surface samples: pts, nrm (n,3), face ids (n,), approach phases (n,) in radians."""
    col = GeometryCollider([mesh])
    src, p1, p2, w, q, faces = _candidates_fast(mesh, pts, nrm, fid, cfg)
    return _finish(mesh, src, p1, p2, w, q, faces, phases, cfg, col.gripper_collides)


def sample_antipodal_naive(mesh: trimesh.Trimesh, pts, nrm, fid, phases, cfg: SamplerConfig) -> SampledGrasps:
    """Slow reference on the same samples: per-ray Moller-Trumbore over all triangles, exact
    box-versus-mesh tests instead of fcl. Same outputs as :func:`sample_antipodal_from`."""
    tri = mesh.triangles
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    cone = detmath.arctan(cfg.friction_coef)
    keep_src, P1, P2, W, Q, FF = [], [], [], [], [], []
    for i, (p, n) in enumerate(zip(pts, nrm)):
        o, d = p - cfg.surface_offset * n, -n
        a, u, v, t = detmath.ray_triangle(d, v0, e1, e2, o)
        with np.errstate(invalid="ignore"):
            ok = (np.abs(a) > 1e-14) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
        for j in np.nonzero(ok)[0][np.argsort(t[ok])]:
            if mesh.face_normals[j] @ d <= 0:  # entering material: not an opposite contact
                continue
            p2 = o + t[j] * d
            w = float(np.linalg.norm(p2 - p))
            if not cfg.min_width <= w <= cfg.max_width:
                continue
            axis = (p2 - p) / w
            worst, q = _pair_quality(n[None], mesh.face_normals[j][None], axis[None], cone)
            if worst[0] > cone:
                continue
            keep_src.append(i)
            P1.append(p)
            P2.append(p2)
            W.append(w)
            Q.append(q[0])
            FF.append((fid[i], j))
    if not keep_src:
        return _empty()

    def collides(T, openings):
        return np.array([naive_gripper_collides(t, mesh, o) for t, o in zip(T, openings)], dtype=bool)

    return _finish(
        mesh,
        np.array(keep_src),
        np.array(P1),
        np.array(P2),
        np.array(W),
        np.array(Q),
        np.array(FF, dtype=np.int64),
        phases,
        cfg,
        collides,
    )


def sample_antipodal(
    mesh: trimesh.Trimesh,
    cfg: SamplerConfig = SamplerConfig(),
    rng: np.random.Generator | None = None,
    *,
    face_strata: np.ndarray | None = None,
    grasp_strata=None,
    min_per_stratum: int = 0,
) -> SampledGrasps:
    """Collision-free antipodal grasp candidates on ``mesh`` (metres). Deterministic for a given ``rng``.

    Rounds of fresh samples run until ``oversample * max_grasps`` candidates are found or
    ``max_rounds`` is reached. All candidates are returned; :func:`select_grasps` keeps ``max_grasps``.

    Region-aware rounds: with ``face_strata`` (F,) (e.g. the task of each face's part) and
    ``grasp_strata(faces (G, 2)) -> (G,)``, a stratum with fewer than ``min_per_stratum`` candidates
    after a round gets the next round's surface samples on its own faces only, so that small task
    regions (a rim, a crown) are searched as hard as large ones.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    col = GeometryCollider([mesh])
    parts = []
    total = 0
    weight = None
    values = np.unique(face_strata) if face_strata is not None else np.zeros(0)
    for _ in range(cfg.max_rounds):
        pts, nrm, fid = surface_samples(mesh, cfg.n_points, rng, weight)
        phases = rng.uniform(0, 2 * np.pi, len(pts))
        src, p1, p2, w, q, faces = _candidates_fast(mesh, pts, nrm, fid, cfg)
        g = _finish(mesh, src, p1, p2, w, q, faces, phases, cfg, col.gripper_collides)
        parts.append(g)
        total += len(g.quality)
        weight = None
        if len(values) and grasp_strata is not None and min_per_stratum > 0:
            got = np.concatenate([grasp_strata(p.faces) for p in parts])
            short = [v for v in values if np.count_nonzero(got == v) < min_per_stratum]
            if short:
                weight = np.isin(face_strata, short).astype(np.float64)
                continue
        if total >= cfg.oversample * cfg.max_grasps:
            break
    return SampledGrasps(*(np.concatenate([getattr(p, f) for p in parts]) for f in _FIELDS))


def select_grasps(
    n_candidates: int, n_keep: int, rng: np.random.Generator, strata: np.ndarray | None = None
) -> np.ndarray:
    """Sorted indices of ``n_keep`` candidates, balanced over ``strata`` (e.g. task masks).

    Every stratum first gets up to ``n_keep // n_strata`` of its candidates (uniformly at random);
    the rest of the budget is filled uniformly from the remaining candidates. Without strata the
    choice is uniform.
    """
    if n_candidates <= n_keep:
        return np.arange(n_candidates)
    if strata is None:
        return np.sort(rng.choice(n_candidates, n_keep, replace=False))
    strata = np.asarray(strata)
    values = np.unique(strata)
    quota = n_keep // len(values)
    chosen = []
    for v in values:
        idx = np.nonzero(strata == v)[0]
        chosen.append(rng.permutation(idx)[:quota])
    chosen = np.concatenate(chosen)
    rest = np.setdiff1d(np.arange(n_candidates), chosen)
    fill = rng.choice(rest, n_keep - len(chosen), replace=False)
    return np.sort(np.concatenate([chosen, fill]))
