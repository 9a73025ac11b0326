"""Gripper-versus-geometry collision checks with python-fcl (the only module that imports fcl).

The gripper is three fcl boxes (palm and two fingers, :func:`sixdtg.gripper.collision_boxes`); the
geometry is one or more triangle meshes held as fcl BVH models. fcl counts touching as collision.
"""

from __future__ import annotations

import fcl
import numpy as np
import trimesh

from sixdtg import detmath
from sixdtg.gripper import MAX_WIDTH, collision_boxes

AABB_MARGIN = 1e-6
"""Metres: a gripper box and a geometry whose world boxes are farther apart than this cannot touch, so
fcl is not asked (a thousand times any rounding of the boxes); placement's clearance test skips the
same way the pairs farther apart than the clearance plus this."""


def bvh(mesh: trimesh.Trimesh) -> fcl.BVHModel:
    """An fcl BVH model of a triangle mesh (vertices in metres)."""
    m = fcl.BVHModel()
    v = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    f = np.ascontiguousarray(mesh.faces, dtype=np.int32)
    m.beginModel(len(v), len(f))
    m.addSubModel(v, f)
    m.endModel()
    return m


def _tf(T: np.ndarray) -> fcl.Transform:
    return fcl.Transform(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3]))


class GeometryCollider:
    """Collision queries of the gripper against a fixed set of meshes, each with a pose.

    meshes: list of trimesh.Trimesh; poses: list of (4, 4) ``T_world_mesh`` (identity if None).
    """

    def __init__(self, meshes, poses=None):
        poses = [np.eye(4)] * len(meshes) if poses is None else poses
        self._objs = [fcl.CollisionObject(bvh(m), _tf(np.asarray(p, dtype=np.float64))) for m, p in zip(meshes, poses)]
        self._mgr = fcl.DynamicAABBTreeCollisionManager()
        self._mgr.registerObjects(self._objs)
        self._mgr.setup()
        self._box_cache: dict[float, list] = {}

    _aabbs = None

    @classmethod
    def from_models(cls, models, poses, aabbs=None) -> GeometryCollider:
        """A collider over prebuilt fcl geometries (BVH models or primitives) with poses (4,4).

        ``aabbs``: optional ``[(lo (3,), hi (3,))]``, a world-frame box around each geometry. With them,
        :meth:`gripper_collides` asks fcl only about the (gripper box, geometry) pairs whose boxes come
        within ``AABB_MARGIN`` of each other: a pair farther apart cannot touch, so the answer is the
        same and most fcl calls are saved."""
        self = cls.__new__(cls)
        self._objs = [fcl.CollisionObject(m, _tf(np.asarray(p, dtype=np.float64))) for m, p in zip(models, poses)]
        self._mgr = fcl.DynamicAABBTreeCollisionManager()
        self._mgr.registerObjects(self._objs)
        self._mgr.setup()
        self._box_cache = {}
        if aabbs is not None:
            if len(aabbs) != len(self._objs):
                raise ValueError(f"from_models: {len(aabbs)} boxes for {len(self._objs)} geometries")
            self._aabbs = (
                np.array([a[0] for a in aabbs], np.float64).reshape(-1, 3),
                np.array([a[1] for a in aabbs], np.float64).reshape(-1, 3),
            )
        return self

    def _boxes(self, opening: float):
        key = round(float(opening), 6)
        if key not in self._box_cache:
            self._box_cache[key] = [(fcl.CollisionObject(fcl.Box(*ext)), c) for ext, c in collision_boxes(opening)]
        return self._box_cache[key]

    def gripper_collides(self, transforms: np.ndarray, opening=MAX_WIDTH) -> np.ndarray:
        """(N,) bool: True where the gripper at ``transforms`` (N,4,4) touches any mesh.

        ``opening`` is a scalar or (N,) array (m), e.g. :func:`sixdtg.gripper.pregrasp_opening`.
        Each box is tested against each held object with ``fcl.collide`` directly (the manager's
        Python callback costs more than the query), the palm first: it is hit most often.
        """
        transforms = np.asarray(transforms, dtype=np.float64).reshape(-1, 4, 4)
        op = np.broadcast_to(np.asarray(opening, dtype=np.float64), (len(transforms),))
        out = np.zeros(len(transforms), dtype=bool)
        if len(transforms) == 0:
            return out
        req = fcl.CollisionRequest()
        # box centres in the parent frame for every grasp at once: (N, 3 boxes, 3)
        keys = np.round(op, 6)
        centres = np.empty((len(transforms), 3, 3))
        for key in np.unique(keys):
            sel = keys == key
            cs = np.array([c for _, c in self._boxes(key)])
            # elementwise (sixdtg.detmath): a collision decision must not depend on the BLAS/SIMD kernel
            centres[sel] = detmath.rotate(transforms[sel, None, :3, :3], cs[None]) + transforms[sel, None, :3, 3]
        objs = self._objs
        collide = fcl.collide
        Transform = fcl.Transform
        box_sets = {k: self._boxes(k) for k in np.unique(keys).tolist()}
        near = self._near_pairs(transforms, centres, keys, box_sets)  # (N, 3, n_objs) bool, or None
        if near is None:
            near = np.ones((len(transforms), 3, len(objs)), bool)
        # the (grasp, box, geometry) pairs to ask, grasp by grasp, the palm (box 0) first
        gi, bi, oi = np.nonzero(near)
        res = fcl.CollisionResult()  # stays empty until a hit, so it is reused until then
        key_of = keys.tolist()
        last_i = last_b = -1
        for i, b, j in zip(gi.tolist(), bi.tolist(), oi.tolist()):
            if out[i]:
                continue
            if i != last_i or b != last_b:
                obj = box_sets[key_of[i]][b][0]
                obj.setTransform(Transform(transforms[i, :3, :3], centres[i, b]))
                last_i, last_b = i, b
            if collide(obj, objs[j], req, res):
                out[i] = True
                res = fcl.CollisionResult()
        return out

    def _near_pairs(self, transforms, centres, keys, box_sets):
        """(N, 3, n_objs) bool: gripper box b of grasp i comes within ``AABB_MARGIN`` of geometry j's
        world box (None without boxes: every pair is asked). A box's world half-extents are
        ``|R| e / 2`` (exact up to rounding, which the margin covers)."""
        if self._aabbs is None:
            return None
        glo, ghi = self._aabbs
        absR = np.abs(transforms[:, :3, :3])  # (N, 3, 3)
        half = np.empty_like(centres)  # (N, 3 boxes, 3)
        for key in box_sets:
            sel = keys == key
            e = np.array([ext for ext, _ in collision_boxes(key)], np.float64) / 2  # (3 boxes, 3), as _boxes
            half[sel] = detmath.rotate(absR[sel, None], e[None])
        lo, hi = centres - half, centres + half
        return np.all(
            (lo[:, :, None, :] <= ghi[None, None] + AABB_MARGIN) & (hi[:, :, None, :] >= glo[None, None] - AABB_MARGIN),
            axis=-1,
        )


def gripper_boxes_mesh(T: np.ndarray, opening: float = MAX_WIDTH) -> trimesh.Trimesh:
    """The gripper's collision boxes at pose ``T`` as one mesh (for independent slow checks and drawing)."""
    parts = []
    for ext, c in collision_boxes(opening):
        b = trimesh.creation.box(extents=ext)
        b.apply_translation(c)
        parts.append(b)
    m = trimesh.util.concatenate(parts)
    m.apply_transform(np.asarray(T, dtype=np.float64))
    return m


# --- independent slow reference (no fcl): used by tests to cross-check the fast path ---------------

_BOX_EDGES = np.array([[0, 1], [2, 3], [4, 5], [6, 7], [0, 2], [1, 3], [4, 6], [5, 7], [0, 4], [1, 5], [2, 6], [3, 7]])


def _segments_hit_aabb(p0: np.ndarray, p1: np.ndarray, half: np.ndarray) -> np.ndarray:
    """(S,) bool: segments p0->p1 (S,3) meet the closed box [-half, half] (slab test)."""
    d = p1 - p0
    tmin = np.zeros(len(p0))
    tmax = np.ones(len(p0))
    ok = np.ones(len(p0), bool)
    for k in range(3):
        small = np.abs(d[:, k]) < 1e-15
        ok &= ~small | (np.abs(p0[:, k]) <= half[k])
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (-half[k] - p0[:, k]) / d[:, k]
            t2 = (half[k] - p0[:, k]) / d[:, k]
        lo = np.where(small, -np.inf, np.minimum(t1, t2))
        hi = np.where(small, np.inf, np.maximum(t1, t2))
        tmin = np.maximum(tmin, lo)
        tmax = np.minimum(tmax, hi)
    return ok & (tmin <= tmax)


def _segments_hit_triangles(p0: np.ndarray, p1: np.ndarray, tri: np.ndarray) -> bool:
    """True if any segment (S,3)->(S,3) crosses any triangle (F,3,3) (Moller-Trumbore, all pairs)."""
    d = (p1 - p0)[:, None]  # (S,1,3)
    v0, e1, e2 = tri[None, :, 0], tri[None, :, 1] - tri[None, :, 0], tri[None, :, 2] - tri[None, :, 0]
    a, u, v, t = detmath.ray_triangle(d, v0, e1, e2, p0[:, None])
    with np.errstate(invalid="ignore"):
        hit = (np.abs(a) > 1e-15) & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1)
    return bool(hit.any())


def naive_gripper_collides(T: np.ndarray, mesh: trimesh.Trimesh, opening: float = MAX_WIDTH) -> bool:
    """Slow exact test of the gripper boxes at pose T (4,4) against a closed mesh, without fcl.

    A box and a closed surface intersect iff a mesh edge meets the box, a box edge crosses a mesh
    triangle, or the box lies inside the mesh.
    """
    T = np.asarray(T, dtype=np.float64)
    edges = mesh.edges_unique
    tris_world = mesh.triangles
    for ext, c in collision_boxes(opening):
        half = ext / 2
        # mesh into the box frame: p_box = R^T (p - (R c + t))
        R = T[:3, :3]
        centre = R @ c + T[:3, 3]
        v = (mesh.vertices - centre) @ R
        if _segments_hit_aabb(v[edges[:, 0]], v[edges[:, 1]], half).any():
            return True
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        cw = corners @ R.T + centre
        if _segments_hit_triangles(cw[_BOX_EDGES[:, 0]], cw[_BOX_EDGES[:, 1]], tris_world):
            return True
        if mesh.is_watertight and mesh.contains(cw[:1]).any():
            return True
    return False
