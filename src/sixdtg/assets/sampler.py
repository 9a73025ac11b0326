"""Antipodal stable-grasp sampling for meshes that come without grasps (procedural or user meshes).

Recipe (in the spirit of ACRONYM's antipodal sampler and Dex-Net):

1. Sample ``n_points`` surface points with their face normals (explicit seed: trimesh's samplers do
   not follow numpy's global seed).
2. From each point cast a ray into the object along ``-n``; its first hit is the opposite contact.
3. Keep pairs with width ``w = |p2 - p1|`` in ``[min_width, max_width]`` whose normals both lie in
   the friction cone (half-angle ``atan(friction_coef)``) of the grasp axis.
4. Around each axis place ``n_approaches`` approach directions (evenly spaced, random phase); the
   finger-pad centre sits at the contact midpoint: ``T = from_grasp_point(mid, a, axis)``.
5. Keep the grasps whose gripper, as fcl boxes at full opening (0.08 m), does not touch the object,
   and whose finger-pad rays reach the object (:func:`sixdtg.gripper.contacts`).

Quality is ``1 - max(angle1, angle2) / cone_half_angle`` in [0, 1]. The fast path (embree ray
casting, fcl) has a slow reference twin, :func:`sample_antipodal_naive`, that the tests compare
against on identical samples.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
import trimesh

from sixdtg import gripper
from sixdtg.collision import GeometryCollider, naive_gripper_collides
from sixdtg.errors import ConfigError


@dataclass(frozen=True)
class SamplerConfig:
    n_points: int = 1500
    """Surface samples per round."""
    n_approaches: int = 12
    """Approach directions around each grasp axis."""
    friction_coef: float = 0.5
    min_width: float = 0.002
    max_width: float = 0.075
    """Largest contact distance (m), kept below the 0.08 m opening for clearance."""
    max_grasps: int = 2000
    """Cap on the grasps kept (ACRONYM files hold 2000)."""
    min_grasps: int = 300
    """Sampling repeats with fresh points until this many grasps are found (or max_rounds)."""
    max_rounds: int = 4
    surface_offset: float = 1e-5
    """Ray origins start this far inside the surface (m)."""

    def __post_init__(self):
        if self.n_points <= 0 or self.n_approaches <= 0 or self.max_rounds <= 0:
            raise ConfigError("sampler n_points, n_approaches and max_rounds must be positive")
        if not 0 < self.min_width < self.max_width <= gripper.MAX_WIDTH:
            raise ConfigError(f"sampler widths must satisfy 0 < min_width < max_width <= {gripper.MAX_WIDTH}")
        if self.friction_coef <= 0:
            raise ConfigError("sampler friction_coef must be positive")

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class SampledGrasps:
    """transforms (G,4,4) f64; quality (G,) f64; widths (G,) f64 contact distance (m); contacts (G,2,3)."""

    transforms: np.ndarray
    quality: np.ndarray
    widths: np.ndarray
    contacts: np.ndarray


def _basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (N,3) orthogonal to ``axis`` (N,3) and to each other."""
    ref = np.where(np.abs(axis[:, [0]]) < 0.9, np.array([[1.0, 0, 0]]), np.array([[0, 1.0, 0]]))
    u = np.cross(axis, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(axis, u)
    return u, v


def _pair_quality(n1, n2, axis, cone):
    """Angles of the two contact normals to the squeezing directions, and the quality in [0, 1]."""
    a1 = np.arccos(np.clip((-n1 * axis).sum(-1), -1, 1))
    a2 = np.arccos(np.clip((n2 * axis).sum(-1), -1, 1))
    worst = np.maximum(a1, a2)
    return worst, 1.0 - worst / cone


def _frames(p1, p2, phases, n_approaches):
    """Grasp transforms for contact pairs: (P*K, 4, 4) and the pair index of each."""
    axis = p2 - p1
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    u, v = _basis(axis)
    ang = phases[:, None] + 2 * np.pi * np.arange(n_approaches)[None] / n_approaches  # (P,K)
    a = np.cos(ang)[..., None] * u[:, None] + np.sin(ang)[..., None] * v[:, None]
    mid = np.repeat(((p1 + p2) / 2)[:, None], n_approaches, 1)
    T = gripper.from_grasp_point(mid.reshape(-1, 3), a.reshape(-1, 3), np.repeat(axis[:, None], n_approaches, 1).reshape(-1, 3))
    return T, np.repeat(np.arange(len(p1)), n_approaches)


def surface_samples(mesh: trimesh.Trimesh, n: int, rng: np.random.Generator):
    """(n,3) points, (n,3) outward unit normals, (n,) face ids, drawn with an explicit seed."""
    pts, fid = trimesh.sample.sample_surface(mesh, n, seed=int(rng.integers(2**31)))
    return np.asarray(pts), mesh.face_normals[fid], np.asarray(fid)


def _candidates_fast(mesh, pts, nrm, phases, cfg: SamplerConfig):
    origins = pts - cfg.surface_offset * nrm
    locs, ray_idx, tri = mesh.ray.intersects_location(origins, -nrm, multiple_hits=False)
    cone = np.arctan(cfg.friction_coef)
    p1, n1 = pts[ray_idx], nrm[ray_idx]
    p2, n2 = locs, mesh.face_normals[tri]
    w = np.linalg.norm(p2 - p1, axis=1)
    keep = (w >= cfg.min_width) & (w <= cfg.max_width)
    axis = (p2 - p1) / np.maximum(w, 1e-12)[:, None]
    worst, q = _pair_quality(n1, n2, axis, cone)
    keep &= worst <= cone
    idx = np.nonzero(keep)[0]
    return ray_idx[idx], p1[idx], p2[idx], w[idx], q[idx]


def _finish(mesh, src_idx, p1, p2, w, q, phases, cfg, collides):
    if len(src_idx) == 0:
        return SampledGrasps(np.zeros((0, 4, 4)), np.zeros(0), np.zeros(0), np.zeros((0, 2, 3)))
    T, pair = _frames(p1, p2, phases[src_idx], cfg.n_approaches)
    free = ~collides(T)
    T, pair = T[free], pair[free]
    _, reach = gripper.contacts(T, mesh)
    T, pair = T[reach], pair[reach]
    return SampledGrasps(T, q[pair], w[pair], np.stack([p1[pair], p2[pair]], axis=1))


def sample_antipodal_from(mesh: trimesh.Trimesh, pts, nrm, phases, cfg: SamplerConfig) -> SampledGrasps:
    """Fast path on given surface samples: pts, nrm (n,3), approach phases (n,) in radians."""
    col = GeometryCollider([mesh])
    src, p1, p2, w, q = _candidates_fast(mesh, pts, nrm, phases, cfg)
    return _finish(mesh, src, p1, p2, w, q, phases, cfg, col.gripper_collides)


def sample_antipodal_naive(mesh: trimesh.Trimesh, pts, nrm, phases, cfg: SamplerConfig) -> SampledGrasps:
    """Slow reference on the same samples: per-ray Moller-Trumbore over all triangles, exact
    box-versus-mesh tests instead of fcl. Same outputs as :func:`sample_antipodal_from`."""
    tri = mesh.triangles
    v0, e1, e2 = tri[:, 0], tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    cone = np.arctan(cfg.friction_coef)
    keep_src, P1, P2, W, Q = [], [], [], [], []
    for i, (p, n) in enumerate(zip(pts, nrm)):
        o, d = p - cfg.surface_offset * n, -n
        h = np.cross(d, e2)
        a = (e1 * h).sum(-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            f = 1.0 / a
            s = o - v0
            u = f * (s * h).sum(-1)
            qv = np.cross(s, e1)
            v = f * (qv @ d)
            t = f * (e2 * qv).sum(-1)
            ok = (np.abs(a) > 1e-14) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
        if not ok.any():
            continue
        j = np.argmin(np.where(ok, t, np.inf))
        p2 = o + t[j] * d
        w = float(np.linalg.norm(p2 - p))
        if not cfg.min_width <= w <= cfg.max_width:
            continue
        axis = (p2 - p) / w
        worst, q = _pair_quality(n[None], mesh.face_normals[j][None], axis[None], cone)
        if worst[0] > cone:
            continue
        keep_src.append(i); P1.append(p); P2.append(p2); W.append(w); Q.append(q[0])
    if not keep_src:
        return _finish(mesh, np.zeros(0, int), None, None, None, None, phases, cfg, None)
    collides = lambda T: np.array([naive_gripper_collides(t, mesh) for t in T], dtype=bool)  # noqa: E731
    return _finish(mesh, np.array(keep_src), np.array(P1), np.array(P2), np.array(W), np.array(Q), phases, cfg, collides)


def sample_antipodal(mesh: trimesh.Trimesh, cfg: SamplerConfig = SamplerConfig(),
                     rng: np.random.Generator | None = None) -> SampledGrasps:
    """Collision-free antipodal grasps on ``mesh`` (metres). Deterministic for a given ``rng``.

    Rounds of fresh samples run until ``cfg.min_grasps`` are found or ``cfg.max_rounds`` is reached;
    at most ``cfg.max_grasps`` are kept, chosen uniformly at random.
    """
    rng = np.random.default_rng(0) if rng is None else rng
    col = GeometryCollider([mesh])
    parts = []
    total = 0
    for _ in range(cfg.max_rounds):
        pts, nrm, _ = surface_samples(mesh, cfg.n_points, rng)
        phases = rng.uniform(0, 2 * np.pi, len(pts))
        src, p1, p2, w, q = _candidates_fast(mesh, pts, nrm, phases, cfg)
        g = _finish(mesh, src, p1, p2, w, q, phases, cfg, col.gripper_collides)
        parts.append(g)
        total += len(g.quality)
        if total >= max(cfg.min_grasps * 2, cfg.max_grasps):
            break
    out = SampledGrasps(*(np.concatenate([getattr(p, f) for p in parts]) for f in ("transforms", "quality", "widths", "contacts")))
    if len(out.quality) > cfg.max_grasps:
        sel = np.sort(rng.choice(len(out.quality), cfg.max_grasps, replace=False))
        out = SampledGrasps(out.transforms[sel], out.quality[sel], out.widths[sel], out.contacts[sel])
    return out
