"""The one-stage track's physical metrics: would a triplet's top-ranked grasps work?

Each triplet's predictions (``T_cam_gripper``) are ranked by score as the pose metrics rank them
(:func:`sixdtg.benchmark.metrics.rank_order`), and the top :data:`~sixdtg.benchmark.metrics.PHYSICAL_TOP`
(50) are judged by the physical verdict (:func:`sixdtg.verdict.judge_many`, compiled when numba is
installed) in the scene's world frame, against every mesh of the scene (the objects, the lift cubes and
the table), with the triplet's object as the target and its task region: the asset's surface sample
(``task_points``) and the points that carry the task's bit. The metrics of the verdicts are
:func:`sixdtg.benchmark.metrics.physical_metrics` (physical SR@1, SR@10 and Task-AP).

A scene's meshes (:func:`scene_meshes`) are world-frame triangles: each asset's mesh is read once (its
vertices and faces only) and moved by the object's pose; the table's triangles are made once per
dataset; the last scene's :class:`sixdtg.verdict.SceneMeshes` is kept, since the triplets of one scene
are scored one after another. These caches are per process (a forked scoring worker fills its own).
Every transform is :mod:`sixdtg.detmath` arithmetic, so the triangles, and the verdicts, are the same
on every machine.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np
from scipy.spatial import cKDTree

from sixdtg import detmath
from sixdtg import format as fmt
from sixdtg import verdict as V
from sixdtg.benchmark import metrics as M
from sixdtg.benchmark.truth import GroundTruth
from sixdtg.scenes.config import make_table
from sixdtg.vocab import has_task

MAX_ASSETS = 256
MAX_ASSET_BYTES = 256 * 2**20
"""Asset meshes kept per process: the most recently used, at most this many and this many bytes of
triangles (a scene needs a handful, and triplets are scored scene by scene)."""


class SceneMeshCache:
    """The meshes the physical verdict judges against, for one dataset: each asset's triangles (object
    frame, read once; the most recently used are kept, :data:`MAX_ASSETS` and :data:`MAX_ASSET_BYTES` at
    most), the table's, and the last scene's :class:`~sixdtg.verdict.SceneMeshes`."""

    def __init__(self, truth: GroundTruth):
        self.truth = truth
        self.key = cache_key(truth)
        self.assets: OrderedDict[int, np.ndarray] = OrderedDict()
        self.table: np.ndarray | None = None
        self.last: tuple[int, V.SceneMeshes] | None = None
        self.trees: dict[int, cKDTree] = {}
        self.broad: dict[int, V.BodyBroad] = {}

    def table_triangles(self) -> np.ndarray:
        """(F, 3, 3) the table's triangles, world frame (the scene config's table)."""
        if self.table is None:
            self.table = np.asarray(make_table(self.truth.ds.scene_cfg.table).mesh.triangles, np.float64)
        return self.table

    def asset_triangles(self, asset: int) -> np.ndarray:
        """(F, 3, 3) an asset's mesh triangles, object frame (only its vertices and faces are read)."""
        if asset in self.assets:
            self.assets.move_to_end(asset)
            return self.assets[asset]
        a = self.truth.lib.arrays(self.truth.asset_ids[asset], (fmt.MESH_VERTICES, fmt.MESH_FACES))
        tri = np.asarray(a[fmt.MESH_VERTICES], np.float64)[np.asarray(a[fmt.MESH_FACES], np.int64)]
        self.assets[asset] = tri
        while len(self.assets) > 1 and (
            len(self.assets) > MAX_ASSETS or sum(t.nbytes for t in self.assets.values()) > MAX_ASSET_BYTES
        ):
            self.assets.popitem(last=False)
        return tri

    def asset_broad(self, asset: int) -> V.BodyBroad:
        """The verdict's broad-phase spheres of an asset's mesh, object frame (made once per asset)."""
        if asset not in self.broad:
            self.broad[asset] = V.body_broad(self.asset_triangles(asset))
        return self.broad[asset]

    def sample_tree(self, asset: int, points: np.ndarray) -> cKDTree:
        """A KD-tree over the asset's surface sample ``points`` (made once per asset): it only proposes
        the nearest points to the verdict's task rule, whose exact distances decide."""
        if asset not in self.trees:
            self.trees[asset] = cKDTree(points)
        return self.trees[asset]

    def scene(self, index: int) -> V.SceneMeshes:
        """The scene's meshes in body order: the table, its lift cubes, then its objects (so that object k
        of the scene is ``meshes.objects[k]``), all world-frame triangles."""
        if self.last is not None and self.last[0] == index:
            return self.last[1]
        rows = self.truth.scene(index)
        meshes = V.SceneMeshes.of_scene(
            self.table_triangles(),
            zip(rows["cube_pose"], rows["cube_extents"]),
            [
                (self.asset_triangles(int(a)), pose, self.asset_broad(int(a)))
                for a, pose in zip(rows["asset"], rows["pose"])
            ],
        )
        self.last = (index, meshes)
        return meshes


def cache_key(truth: GroundTruth) -> tuple[str, str]:
    """What a :class:`SceneMeshCache` is valid for: the dataset's folder and benchmark hash."""
    return str(truth.ds.path), str(truth.ds.benchmark_hash)


CACHE: dict = {}
"""This process's :class:`SceneMeshCache` (``"meshes"``), for the dataset being scored only."""


def mesh_cache(truth: GroundTruth) -> SceneMeshCache:
    """This process's :class:`SceneMeshCache` for the dataset of ``truth`` (made anew for another dataset)."""
    c = CACHE.get("meshes")
    if c is None or c.key != cache_key(truth):
        c = SceneMeshCache(truth)
        CACHE["meshes"] = c
    return c


def scene_meshes(truth: GroundTruth, index: int) -> V.SceneMeshes:
    """Scene ``index``'s table, lift cubes and objects as world-frame triangles (cached:
    :class:`SceneMeshCache`)."""
    return mesh_cache(truth).scene(index)


def task_region(truth: GroundTruth, i: int) -> tuple:
    """The verdict's task region of triplet i: ``(T_world_obj (4, 4), the asset's surface sample (P, 3)
    object frame, which of its points carry the task (P,) bool, a KD-tree over the sample)``."""
    t = truth.ds.table
    rows = truth.scene(int(t["scene_index"][i]))
    k = int(t["object"][i])
    asset = int(rows["asset"][k])
    points, mask = truth.surface_sample(asset)
    return rows["pose"][k], points, has_task(mask, int(t["task"][i])), mesh_cache(truth).sample_tree(asset, points)


def judge_triplet(
    truth: GroundTruth, i: int, transforms: np.ndarray, order: np.ndarray, *, compiled: bool | None = None
) -> V.Verdicts:
    """The verdicts of triplet i's predictions ``transforms`` (n, 4, 4) T_cam_gripper taken in ``order``
    (the ranked indices to judge), in one :func:`sixdtg.verdict.judge_many` call: the scene's world
    frame, the triplet's object as the target, its task region. ``compiled`` as in ``judge_many`` (None:
    numba when installed; the same decisions either way)."""
    t = truth.ds.table
    T = np.asarray(transforms, np.float64)[np.asarray(order, np.int64)]
    T_wg = detmath.matmul(truth.camera(int(t["view_index"][i])), T)  # T_world_cam T_cam_gripper, no BLAS
    meshes = scene_meshes(truth, int(t["scene_index"][i]))
    return V.judge_many(meshes, T_wg, int(t["object"][i]), task_region=task_region(truth, i), compiled=compiled)


def verdict_metrics(v: V.Verdicts) -> dict:
    """:func:`sixdtg.benchmark.metrics.physical_metrics` of the verdicts of a triplet's ranked grasps,
    best first (at most ``PHYSICAL_TOP``; fewer count the missing ones as failures)."""
    n = len(v.reason)
    holds = np.stack([v.holds(mu) for mu in V.MU]) if n else np.zeros((len(V.MU), 0), bool)
    return M.physical_metrics(v.holds(V.MU_SUCCESS), holds)


def triplet_physical(
    truth: GroundTruth, i: int, transforms, scores, *, per_grasp: bool = False, compiled: bool | None = None
) -> dict:
    """The physical metrics of triplet i's predictions (n, 4, 4) T_cam_gripper and (n,) scores, with
    ``verdict@1``: the top-ranked grasp's verdict (a :data:`sixdtg.verdict.REASONS` name; None without
    predictions). ``per_grasp``: also ``grasps``, the verdict of each judged grasp in rank order
    (:func:`grasp_records`)."""
    scores = np.asarray(scores, np.float64)
    order = M.rank_order(scores)[: M.PHYSICAL_TOP]
    if len(order):
        v = judge_triplet(truth, i, transforms, order, compiled=compiled)
    else:
        v = V.Verdicts(np.zeros(0, np.int8), np.zeros(0), np.zeros(0), np.zeros((0, 2, 3)), np.zeros(0, np.int8))
    out = verdict_metrics(v)
    out["verdict@1"] = V.REASONS[int(v.reason[0])] if len(order) else None
    if per_grasp:
        out["grasps"] = grasp_records(v, scores[order])
    return out


def grasp_records(v: V.Verdicts, scores: np.ndarray) -> dict:
    """The per-grasp record of judged grasps in rank order: ``rank`` (1 = best), ``score``, ``verdict``
    (index into :data:`sixdtg.verdict.REASONS`), ``quality`` (NaN when no coefficient holds),
    ``opening`` (m; NaN when none is free), ``on_task`` (1, 0, or -1 when undecided: no contact pair)."""
    return {
        "rank": np.arange(1, len(v.reason) + 1, dtype=np.int64),
        "score": np.asarray(scores, np.float64),
        "verdict": np.asarray(v.reason, np.int8),
        "quality": np.asarray(v.quality, np.float64),
        "opening": np.asarray(v.opening, np.float64),
        "on_task": np.asarray(v.on_task, np.int8),
    }


def top1_reasons(rows: list) -> dict:
    """``{reason: count}`` of the top-ranked grasps' verdicts over the rows (every name of
    :data:`sixdtg.verdict.REASONS`, 0 included; triplets without predictions are not counted)."""
    out = dict.fromkeys(V.REASONS, 0)
    for r in rows:
        if r.get("verdict@1") is not None:
            out[r["verdict@1"]] += 1
    return out


def summary(rows: list) -> dict:
    """The ``physical`` part of a one-stage result: the friction coefficients, the one of the success
    rates, how many grasps a triplet has judged at most, how many were judged, and the top-1 verdicts."""
    return {
        "mu": list(V.MU),
        "mu_success": V.MU_SUCCESS,
        "top": M.PHYSICAL_TOP,
        "grasps_judged": int(sum(min(int(r["n_pred"]), M.PHYSICAL_TOP) for r in rows)),
        "top1_reasons": top1_reasons(rows),
    }


def warm() -> None:
    """Load (or compile) the compiled verdict once in this process, before scoring workers fork, so that
    they do not each load it: one grasp judged on a one-triangle scene (nothing when numba is missing)."""
    import importlib.util

    if importlib.util.find_spec("numba") is None:
        return
    tri = np.array([[[-1.0, -1.0, -0.5], [1.0, -1.0, -0.5], [0.0, 1.0, -0.5]]])
    meshes = V.SceneMeshes.from_parts([("table", tri), ("object", tri + 2.0)])
    V.judge_many(meshes, np.eye(4)[None].copy(), 0, compiled=True)
