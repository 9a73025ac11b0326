"""Gripper-versus-geometry collision checks with python-fcl (the only module that imports fcl).

The gripper is three fcl boxes (palm and two fingers, :func:`sixdtg.gripper.collision_boxes`); the
geometry is one or more triangle meshes held as fcl BVH models. fcl counts touching as collision.
"""

from __future__ import annotations

import fcl
import numpy as np
import trimesh

from sixdtg.gripper import MAX_WIDTH, collision_boxes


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

    def _boxes(self, opening: float):
        key = round(float(opening), 6)
        if key not in self._box_cache:
            self._box_cache[key] = [
                (fcl.CollisionObject(fcl.Box(*ext)), c) for ext, c in collision_boxes(opening)
            ]
        return self._box_cache[key]

    def gripper_collides(self, transforms: np.ndarray, opening: float = MAX_WIDTH) -> np.ndarray:
        """(N,) bool: True where the gripper at ``transforms`` (N,4,4) touches any mesh."""
        transforms = np.asarray(transforms, dtype=np.float64).reshape(-1, 4, 4)
        boxes = self._boxes(opening)
        out = np.zeros(len(transforms), dtype=bool)
        req = fcl.CollisionRequest()
        for i, T in enumerate(transforms):
            R = T[:3, :3]
            for obj, c in boxes:
                obj.setTransform(fcl.Transform(R, R @ c + T[:3, 3]))
                data = fcl.CollisionData(request=req)
                self._mgr.collide(obj, data, fcl.defaultCollisionCallback)
                if data.result.is_collision:
                    out[i] = True
                    break
        return out

    def mesh_collides(self, mesh: trimesh.Trimesh, pose: np.ndarray | None = None) -> bool:
        """True if ``mesh`` at ``pose`` touches any of the held meshes."""
        obj = fcl.CollisionObject(bvh(mesh), _tf(np.eye(4) if pose is None else np.asarray(pose, float)))
        data = fcl.CollisionData(request=fcl.CollisionRequest())
        self._mgr.collide(obj, data, fcl.defaultCollisionCallback)
        return bool(data.result.is_collision)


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
