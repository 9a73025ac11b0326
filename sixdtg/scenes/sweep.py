"""The ground truth's physical pruning (identity v2): every collision-free scene-level grasp is judged by
the physical verdict's steps (a) and (b) (:func:`sixdtg.verdict.judge_many` with ``closing_only``) in the
scene, and kept only when its gripper opens (the widest opening up to 8 cm that touches nothing) and each
closing finger first meets the grasp's own object. The opening it finds is the grasp's pre-grasp opening,
stored beside its pose (``grasp_opening``); the sweep of a finger runs from there to its first contact.

The verdict decides each grasp from the triangles that reach the gripper's palm box or its fingers' region
(:data:`sixdtg.verdict.PALM`, :data:`sixdtg.verdict.FINGER_REGION`), so a grasp whose region's world box
meets no other body's box (not the table, a lift cube or another object) has the verdict of its object
alone. Those verdicts are computed once per asset, in the object frame, for all its object-level grasps,
when the asset table is written (:func:`sixdtg.scenes.asset_table.object_closing`), and reused in every
scene; only the grasps that another body reaches are judged in the scene, against all its meshes, at
their stored (float32) pose. The two frames differ by rounding only.
"""

from __future__ import annotations

import numpy as np

from sixdtg import detmath
from sixdtg import verdict as V
from sixdtg.reader import Scene
from sixdtg.scenes.asset_table import SceneAsset
from sixdtg.scenes.config import Table

KEEP = V.REASONS.index("ok")
"""The closing-only verdict of a kept grasp."""

MARGIN = 1e-6
"""Metres added around the gripper's region before its box is tested against another body's (only which
grasps are judged in the scene depends on it, and a larger box only sends more there)."""


def region_corners() -> np.ndarray:
    """(16, 3) the corners of the palm box and the fingers' region, gripper frame: everything the verdict's
    steps (a) and (b) look at."""
    sgn = np.array([[sx, sy, sz] for sx in (0, 1) for sy in (0, 1) for sz in (0, 1)], np.float64)
    out = []
    for lo, hi in (V.PALM, V.FINGER_REGION):
        out.append(lo + sgn * (hi - lo))
    return np.concatenate(out)


def scene_meshes(scene: Scene, assets: list[SceneAsset], table: Table) -> V.SceneMeshes:
    """The scene's meshes as the scorer builds them (:meth:`sixdtg.verdict.SceneMeshes.of_scene`)."""
    return V.SceneMeshes.of_scene(
        np.asarray(table.mesh.triangles, np.float64),
        [(c.pose, c.extents) for c in scene.cubes],
        [(assets[o.asset].triangles, o.pose, assets[o.asset].broad) for o in scene.objects],
    )


def near_others(T: np.ndarray, body: int, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N,) bool: the grasps ``T`` (N, 4, 4) world frame whose region's world box (grown by
    :data:`MARGIN`) meets the box of a body other than ``body``."""
    c = detmath.transform(T[None], region_corners()[:, None])  # (16, N, 3)
    glo, ghi = c.min(0) - MARGIN, c.max(0) + MARGIN
    out = np.zeros(len(T), bool)
    for b in range(len(lo)):
        if b != body and np.all(np.isfinite(lo[b])):
            out |= np.all((glo <= hi[b]) & (ghi >= lo[b]), axis=1)
    return out


def closing_prune(scene: Scene, assets: list[SceneAsset], table: Table, grasps: dict) -> tuple[dict, dict]:
    """The grasps of :func:`sixdtg.scenes.pruning.prune_grasps` that pass the verdict's (a) and (b), with
    their pre-grasp opening (``opening``, metres), and how many each object lost: ``{object k: n}``.

    A grasp starts from its object's verdict alone (the asset table's ``closing_reason`` and
    ``closing_opening``); one whose region's box meets another body's box, and whose gripper another
    body's triangles really reach (:func:`sixdtg.verdict.others_touch`), is judged in the scene."""
    n = len(grasps["pose"])
    opening = np.full(n, np.nan)
    reason = np.zeros(n, np.int8)
    if n:
        meshes = scene_meshes(scene, assets, table)
        lo, hi = meshes.body_boxes()
        T32 = np.asarray(grasps["pose"], np.float32).astype(np.float64)  # as stored, as scored
        for k in np.unique(grasps["object"]):
            rows = np.nonzero(grasps["object"] == k)[0]
            a = assets[scene.objects[int(k)].asset]
            src = grasps["source"][rows]
            reason[rows], opening[rows] = a.closing_reason[src], a.closing_opening[src]
            near = rows[near_others(T32[rows], meshes.objects[int(k)], lo, hi)]
            if len(near):
                near = near[V.others_touch(meshes, T32[near], int(k))]
            if len(near):
                v = V.judge_many(meshes, T32[near], int(k), closing_only=True)
                reason[near], opening[near] = v.reason, v.opening
    keep = reason == KEEP
    lost = {int(k): int(c) for k, c in zip(*np.unique(grasps["object"][~keep], return_counts=True))}
    out = {name: a[keep] for name, a in grasps.items()}
    out["opening"] = opening[keep]
    return out, lost
