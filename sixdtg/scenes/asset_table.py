"""The assets as the scene builder sees them (meshes, hulls, collision models, stable poses), and the
store's asset table (held-out flags, stable poses) that the scene stage writes first."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import fcl
import numpy as np
import trimesh

from sixdtg import detmath, seeds
from sixdtg import verdict as V
from sixdtg.assets.library import AssetLibrary
from sixdtg.collision import bvh
from sixdtg.parallel import run_tasks
from sixdtg.reader import StoreReader
from sixdtg.scene_meshes import mesh_triangles
from sixdtg.scenes.config import SceneConfig
from sixdtg.scenes.stable_poses import stable_poses
from sixdtg.vocab import vocabulary


@dataclass
class SceneAsset:
    asset_id: str
    category: int
    mesh: trimesh.Trimesh
    hull: np.ndarray  # (H, 3) convex hull vertices
    com: np.ndarray
    stable: np.ndarray  # (S, 4, 4)
    grasps: np.ndarray  # (G, 4, 4)
    task_mask: np.ndarray
    width: np.ndarray
    point_xyz: np.ndarray  # (P, 3) task-oriented surface points, object frame
    point_mask: np.ndarray  # (P,) their task masks
    closing_reason: np.ndarray  # (G,) steps (a)-(b) of the verdict on the object alone (object_closing)
    closing_opening: np.ndarray  # (G,) and the opening they found

    @functools.cached_property
    def model(self) -> fcl.BVHModel:
        """The fcl collision model of the mesh, built on first use (the scene builder's; rendering never
        needs it)."""
        return bvh(self.mesh)

    @functools.cached_property
    def triangles(self) -> np.ndarray:
        """(F, 3, 3) the mesh's triangles, object frame, float64 (as scoring reads them)."""
        return mesh_triangles(self.mesh)

    @functools.cached_property
    def broad(self) -> V.BodyBroad:
        """The verdict's broad-phase spheres of the mesh, object frame (made on first use)."""
        return V.body_broad(self.triangles)


def _stable_task(task):
    """An asset's stable poses and the closing-only verdict of its object-level grasps on it alone."""
    lib_path, asset_id, threshold = task
    a = AssetLibrary(lib_path)[asset_id]
    poses, probs = stable_poses(a.mesh, threshold)
    reason, opening = object_closing(a.mesh, a.grasps)
    return poses, probs, reason, opening


def object_closing(mesh: trimesh.Trimesh, grasps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(reason (G,) int8, opening (G,) float64)``: steps (a) and (b) of the physical verdict
    (:func:`sixdtg.verdict.judge_many`, ``closing_only``) of each object-level grasp on its object alone,
    object frame. The scene stage reuses them for every grasp that no other body reaches
    (:mod:`sixdtg.scenes.sweep`)."""
    meshes = V.SceneMeshes.from_parts([("object", mesh_triangles(mesh))])
    v = V.judge_many(meshes, np.asarray(grasps, np.float64), 0, closing_only=True)
    return v.reason, v.opening


def asset_table(lib: AssetLibrary, cfg: SceneConfig, *, workers=1, progress=False) -> tuple[dict, dict]:
    """Arrays and attrs of the asset table (held-out flags and stable poses of every asset)."""
    voc = vocabulary()
    ids = lib.ids()
    cats = np.array([voc.category_id(lib.entry(a)["category"]) for a in ids], dtype=np.int8)
    held = np.zeros(len(ids), bool)
    if lib.manifest["source"] == "acronym":
        held = np.array([lib.entry(a).get("split") == "test" for a in ids])
    else:
        for c in np.unique(cats):
            idx = np.nonzero(cats == c)[0]
            k = int(round(cfg.novel_object_fraction * len(idx)))
            rng = np.random.default_rng([cfg.seed, seeds.HELD_OUT_STREAM, int(c)])
            held[rng.permutation(idx)[:k]] = True
    res: list = [None] * len(ids)
    tasks = [(str(lib.path), a, cfg.stable_threshold) for a in ids]
    desc = "stable poses, opening"
    for i, r in run_tasks(_stable_task, tasks, workers=workers, progress=progress, desc=desc, unit="obj"):
        res[i] = r
    offs = np.zeros(len(ids) + 1, dtype=np.int64)
    offs[1:] = np.cumsum([len(r[1]) for r in res])
    arrays = {
        "category": cats,
        "held_out": held,
        "stable_offsets": offs,
        "stable_poses": np.concatenate([r[0] for r in res]).astype(np.float64),
        "stable_probs": np.concatenate([r[1] for r in res]).astype(np.float64),
        "closing_offsets": np.concatenate([[0], np.cumsum([len(r[2]) for r in res])]).astype(np.int64),
        "closing_reason": np.concatenate([r[2] for r in res]).astype(np.int8),
        "closing_opening": np.concatenate([r[3] for r in res]).astype(np.float64),
    }
    return arrays, {"asset_ids": ids, "library": str(lib.path)}


@functools.lru_cache(maxsize=4)
def load_scene_assets(lib_path: str, store_path: str) -> tuple[list[SceneAsset], dict]:
    """Every asset of the store's asset table with its mesh and stable poses, and the table's arrays;
    once per worker process (cached on the two paths)."""
    lib = AssetLibrary(lib_path)
    table = StoreReader(store_path).assets
    arrays = table.arrays
    out = []
    for i, aid in enumerate(table.ids):
        a = lib[aid]
        s0, s1 = arrays["stable_offsets"][i], arrays["stable_offsets"][i + 1]
        c0, c1 = arrays["closing_offsets"][i], arrays["closing_offsets"][i + 1]
        hull = a.mesh.convex_hull.vertices if len(a.mesh.vertices) > 3 else a.mesh.vertices
        com = detmath.center_mass(a.mesh.vertices, a.mesh.faces)
        out.append(
            SceneAsset(
                aid,
                int(arrays["category"][i]),
                a.mesh,
                np.asarray(hull, dtype=np.float64),
                com,
                arrays["stable_poses"][s0:s1],
                a.grasps,
                a.task_mask,
                a.width,
                a.point_xyz,
                a.point_mask,
                arrays["closing_reason"][c0:c1],
                arrays["closing_opening"][c0:c1],
            )
        )
    return out, arrays
