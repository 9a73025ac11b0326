"""The collision-free scene-level grasps of a placed scene: every object-level grasp moved into the world
frame and dropped when the gripper at full opening touches the table, a cube or another object."""

from __future__ import annotations

import functools

import fcl
import numpy as np
import trimesh

from sixdtg import detmath, gripper
from sixdtg.collision import GeometryCollider, bvh
from sixdtg.reader import Scene
from sixdtg.scenes.asset_table import SceneAsset
from sixdtg.scenes.config import Table

_TABLE_MODELS: dict = {}


def table_model(table: Table) -> fcl.BVHModel:
    key = id(table)
    if key not in _TABLE_MODELS:
        _TABLE_MODELS[key] = bvh(table.mesh)
    return _TABLE_MODELS[key]


@functools.lru_cache(maxsize=8)
def box_model(ext: tuple) -> fcl.BVHModel:
    return bvh(trimesh.creation.box(extents=ext))


_BOX_CORNERS = None


def _gripper_corners() -> np.ndarray:
    """(24, 3) corners of the three gripper boxes at full opening, gripper frame."""
    global _BOX_CORNERS
    if _BOX_CORNERS is None:
        sgn = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
        _BOX_CORNERS = np.concatenate([c + sgn * e / 2 for e, c in gripper.collision_boxes(gripper.MAX_WIDTH)])
    return _BOX_CORNERS


def scene_geometry(scene: Scene, assets: list[SceneAsset], table: Table):
    """Meshes and poses of everything in the scene: [(kind, index, mesh, T_world_mesh)], table first."""
    out = [("table", 0, table.mesh, np.eye(4))]
    for j, c in enumerate(scene.cubes):
        out.append(("cube", j, trimesh.creation.box(extents=c.extents), c.pose))
    for k, o in enumerate(scene.objects):
        out.append(("object", k, assets[o.asset].mesh, o.pose))
    return out


def prune_grasps(scene: Scene, assets: list[SceneAsset], table: Table):
    """Collision-free scene-level grasps of every object.

    Returns dict of arrays (pose (G,4,4) f64, object (G,), source (G,), task_mask, width) and the
    number of grasps checked. A vectorised broad phase settles the clear cases exactly (no gripper
    box corner below the table top and no overlap of the gripper's bounding box with any other
    geometry's -> free; a box corner inside a box table -> collides); fcl decides the rest.
    """
    corners = _gripper_corners()
    geo = scene_geometry(scene, assets, table)
    models = (
        [table_model(table)]
        + [box_model(tuple(c.extents)) for c in scene.cubes]
        + [assets[o.asset].model for o in scene.objects]
    )
    poses = [g[3] for g in geo]
    aabbs = []
    for kind, _, mesh, T in geo:
        v = detmath.transform(T, mesh.vertices if kind != "object" else assets[scene.objects[_].asset].hull)
        aabbs.append((v.min(0), v.max(0)))
    out = {k: [] for k in ("pose", "object", "source", "task_mask", "width")}
    n_checked = 0
    for k, o in enumerate(scene.objects):
        a, T_obj = assets[o.asset], o.pose
        if len(a.grasps) == 0:
            continue
        Tw = detmath.matmul(T_obj, a.grasps)
        n_checked += len(Tw)
        # corner-major (24, N, 3): the reductions over the corners run over contiguous rows (min and max
        # are exact, so the values are those of any other layout)
        cw = detmath.transform(Tw[None], corners[:, None])
        lo, hi = cw.min(0), cw.max(0)
        below = cw[:, :, 2] < 1e-9
        any_below = below.any(0)
        certain = np.zeros(len(Tw), bool)
        if table.is_box:
            inside = (
                below
                & (cw[:, :, 2] > table.bottom_z)
                & (np.abs(cw[:, :, 0]) < table.half_xy[0])
                & (np.abs(cw[:, :, 1]) < table.half_xy[1])
            )
            certain = inside.any(0)
        others = [g for g in range(1, len(geo)) if not (geo[g][0] == "object" and geo[g][1] == k)]
        overlap = np.zeros(len(Tw), bool)
        for g in others:
            glo, ghi = aabbs[g]
            overlap |= np.all((lo <= ghi) & (hi >= glo), axis=1)
        undecided = ~certain & (any_below | overlap)
        free = ~certain & ~undecided
        if undecided.any():
            sel = [0] + others
            col = GeometryCollider.from_models(
                [models[g] for g in sel], [poses[g] for g in sel], [aabbs[g] for g in sel]
            )
            idx = np.nonzero(undecided)[0]
            free[idx] = ~col.gripper_collides(Tw[idx])
        idx = np.nonzero(free)[0]
        out["pose"].append(Tw[idx])
        out["object"].append(np.full(len(idx), k, np.int8))
        out["source"].append(idx.astype(np.int32))
        out["task_mask"].append(a.task_mask[idx])
        out["width"].append(a.width[idx])
    if not out["pose"]:
        return {
            "pose": np.zeros((0, 4, 4)),
            "object": np.zeros(0, np.int8),
            "source": np.zeros(0, np.int32),
            "task_mask": np.zeros(0, np.uint8),
            "width": np.zeros(0, np.float32),
        }, n_checked
    return {k: np.concatenate(v) for k, v in out.items()}, n_checked
