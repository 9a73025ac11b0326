"""The ground truth of a finished dataset, as scoring, the baselines, the brackets and the figures read it.

:class:`GroundTruth` is the one door to it: scene objects and scene-level grasps through the dataset's
reader (:class:`sixdtg.reader.StoreReader`, whole-shard reads cached there), camera poses, and the task
points of each asset, read through the asset library by their :mod:`sixdtg.format` names (only those
arrays, once per asset). :func:`ground_truth_object_frame` and :func:`ground_truth` give one triplet's
task grasps and task points, in the target's frame or the camera's.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from sixdtg import detmath
from sixdtg import format as fmt
from sixdtg.assets.library import AssetLibrary
from sixdtg.benchmark import pair_tests
from sixdtg.dataset import Dataset
from sixdtg.reader import select_grasps
from sixdtg.vocab import has_task


def dataset_hash(ds: Dataset) -> str:
    """The identity submissions, results and leaderboard entries key on: the dataset's benchmark hash
    (independent of the machine and GL driver that rendered it)."""
    return ds.benchmark_hash


class GroundTruth:
    """What scoring reads of a dataset: scene objects and grasps (whole-shard reads, cached by the
    reader), camera poses, and the task points of each asset (cached here, read once per asset)."""

    SCENE_NAMES = (
        "obj_asset",
        "obj_pose",
        "grasp_pose",
        "grasp_object",
        "grasp_task_mask",
        "grasp_source",
        "cube_pose",
        "cube_extents",
    )

    def __init__(self, ds: Dataset):
        self.ds = ds
        self.reader = ds.reader
        self.lib = AssetLibrary(ds.attrs["library"])
        self.asset_ids = self.reader.assets.ids
        self._points: dict = {}
        self._trees: dict = {}
        self._chunks: dict = {}
        self._raw: dict = {}
        # ((scene, object, task), gt, task points, T_obj_world) of the last triplet
        self._last: tuple[tuple[int, int, int], np.ndarray, np.ndarray, np.ndarray] | None = None

    def scene(self, scene: int) -> dict:
        """Objects (``asset``, ``pose`` T_world_obj), scene-level grasps (``grasp_pose`` T_world_gripper,
        ``grasp_object``, ``grasp_task_mask``, ``grasp_source``) and lift cubes (``cube_pose`` T_world_cube,
        ``cube_extents``) of one scene, in store order."""
        rows = self.reader.scene_rows(scene, self.SCENE_NAMES)
        rows["asset"], rows["pose"] = rows.pop("obj_asset"), rows.pop("obj_pose")
        return rows

    def camera(self, view: int) -> np.ndarray:
        return self.ds.camera(view)

    def task_points(self, asset: int, task: int) -> np.ndarray:
        """(P, 3) task-t points of an asset, object frame (read once per asset): the asset's own surface
        sample, not the rendered points, so that scoring does not depend on the renderer."""
        key = (asset, task)
        if key not in self._points:
            xyz, mask = self.surface_sample(asset)
            self._points[key] = xyz[has_task(mask, task)]
        return self._points[key]

    def surface_sample(self, asset: int) -> tuple[np.ndarray, np.ndarray]:
        """The asset's whole surface sample: (points (P, 3) float64 object frame, task masks (P,) uint8),
        read once per asset (the task points and the physical verdict's task region come from it)."""
        if asset not in self._raw:
            a = self.lib.arrays(self.asset_ids[asset], (fmt.TASK_POINTS, fmt.TASK_POINT_MASK))
            self._raw[asset] = (a[fmt.TASK_POINTS].astype(np.float64), a[fmt.TASK_POINT_MASK])
        return self._raw[asset]

    def task_chunks(self, asset: int, task: int) -> tuple:
        """:meth:`task_points` in the compiled box test's chunk order (:func:`pair_tests.chunked`; once per
        asset and task)."""
        key = (asset, task)
        if key not in self._chunks:
            self._chunks[key] = pair_tests.chunked(self.task_points(asset, task))
        return self._chunks[key]

    def task_tree(self, asset: int, task: int) -> cKDTree:
        """A KD-tree over :meth:`task_points` (built once per asset and task, like the points)."""
        key = (asset, task)
        if key not in self._trees:
            self._trees[key] = cKDTree(self.task_points(asset, task))
        return self._trees[key]

    def asset_task(self, i: int) -> tuple[int, int]:
        """(asset, task) of triplet i: the key of its task points."""
        t = self.ds.table
        return int(self.scene(int(t["scene_index"][i]))["asset"][int(t["object"][i])]), int(t["task"][i])

    def object_frame(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Triplet i in the target object's frame: (gt (m,4,4) T_obj_gripper, task points (P,3), T_obj_cam
        (4,4)). Every metric is invariant to a rigid change of frame, and in the object frame the ground
        truth and the task points are shared by all the views of the object (the views of a scene are
        scored one after another, so the last scene's are kept)."""
        t = self.ds.table
        scene, view, k, task = int(t["scene_index"][i]), int(t["view_index"][i]), int(t["object"][i]), int(t["task"][i])
        key = (scene, k, task)
        if self._last is None or self._last[0] != key:
            sc = self.scene(scene)
            T_ow = detmath.inverse_rigid(sc["pose"][k])
            sel = select_grasps(sc["grasp_object"], sc["grasp_task_mask"], k, task)
            gt = detmath.matmul(T_ow, sc["grasp_pose"][sel].astype(np.float64))  # no BLAS: the same bits everywhere
            self._last = (key, gt, self.task_points(int(sc["asset"][k]), task), T_ow)
        _, gt, pts, T_ow = self._last
        return gt, pts, detmath.matmul(T_ow, self.camera(view))


def ground_truth_object_frame(truth: GroundTruth, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`GroundTruth.object_frame` of triplet i: (gt T_obj_gripper, task points, T_obj_cam)."""
    return truth.object_frame(i)


def ground_truth(truth: GroundTruth, i: int) -> tuple[np.ndarray, np.ndarray]:
    """(gt (m,4,4) T_cam_gripper, task points (P,3) camera frame) of triplet i."""
    gt, pts, T_oc = truth.object_frame(i)
    T_co = detmath.inverse_rigid(T_oc)
    return detmath.matmul(T_co, gt), detmath.transform(T_co, pts)
