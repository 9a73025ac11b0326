"""Scoring a predictions file against a dataset: ``sixdtg score predictions.h5 --dataset D``.

Results carry :data:`SCORER_VERSION`; metric definitions are in :mod:`sixdtg.benchmark.metrics`.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from sixdtg import format as fmt
from sixdtg import store
from sixdtg.assets.library import AssetLibrary
from sixdtg.benchmark import metrics as M
from sixdtg.benchmark.predictions import read_predictions
from sixdtg.dataset import Dataset, open_dataset
from sixdtg.parallel import run_tasks
from sixdtg.vocab import vocabulary

SCORER_VERSION = "1.0"
METRICS = ("success_rate@1", "success_rate@10", "success_rate@all", "coverage@1", "coverage@10", "coverage@all",
           "gt_coverage", "precision")


class ScoringContext:
    """Per-shard caches of what scoring reads: scene objects and grasps, camera poses, task points.

    Public: the Random baseline and the figures read scene grasps and cameras through it too."""

    def __init__(self, ds: Dataset):
        self.ds = ds
        self.lib = AssetLibrary(ds.attrs["library"])
        self.asset_ids = store.read_group(ds.path / fmt.ASSETS_GROUP)[1]["asset_ids"]
        self._scene_shard = (None, None)
        self._view_shard = (None, None)
        self._points: dict = {}
        self._raw: dict = {}

    def scene(self, scene: int) -> dict:
        sps = self.ds.scene_cfg.scenes_per_shard
        s, k = divmod(scene, sps)
        if self._scene_shard[0] != s:
            names = ["obj_offsets", "obj_asset", "obj_pose", "grasp_offsets", "grasp_pose", "grasp_object", "grasp_task_mask"]
            a, _ = store.read_group(self.ds.path / fmt.SCENES_GROUP / store.shard_name(s), names)
            self._scene_shard = (s, a)
        a = self._scene_shard[1]
        o0, o1 = a["obj_offsets"][k], a["obj_offsets"][k + 1]
        g0, g1 = a["grasp_offsets"][k], a["grasp_offsets"][k + 1]
        return {"asset": a["obj_asset"][o0:o1], "pose": a["obj_pose"][o0:o1], "grasp_pose": a["grasp_pose"][g0:g1],
                "grasp_object": a["grasp_object"][g0:g1], "grasp_task_mask": a["grasp_task_mask"][g0:g1]}

    def camera(self, view: int) -> np.ndarray:
        vps = self.ds.render_cfg.views_per_shard
        s, r = divmod(view, vps)
        if self._view_shard[0] != s:
            a, _ = store.read_group(self.ds.path / fmt.VIEWS_GROUP / store.shard_name(s), ["T_world_cam"])
            self._view_shard = (s, a["T_world_cam"])
        return self._view_shard[1][r]

    def task_points(self, asset: int, task: int) -> np.ndarray:
        """(P, 3) task-t points of an asset, object frame (read once per asset)."""
        key = (asset, task)
        if key not in self._points:
            if asset not in self._raw:
                self._raw[asset] = _read_task_points(self.lib.path / self.lib.entry(self.asset_ids[asset])["file"])
            xyz, mask = self._raw[asset]
            self._points[key] = xyz[(mask & (1 << task)) != 0]
        return self._points[key]


def _read_task_points(path) -> tuple[np.ndarray, np.ndarray]:
    """Only the task-oriented points of an asset file (not its mesh and grasps)."""
    import h5py

    with h5py.File(path, "r") as f:
        return f["task_points/points"][()].astype(np.float64), f["task_points/mask"][()]


def ground_truth_object_frame(ctx: ScoringContext, i: int):
    """Triplet i in the target object's frame: (gt (m,4,4) T_obj_gripper, task points (P,3), T_obj_cam
    (4,4)). Every metric is invariant to a rigid change of frame, and in the object frame the task points
    are shared by all the views of the object (read once)."""
    t = ctx.ds.table
    scene, view, k, task = int(t["scene_index"][i]), int(t["view_index"][i]), int(t["object"][i]), int(t["task"][i])
    sc = ctx.scene(scene)
    T_wo = sc["pose"][k]
    T_ow = np.linalg.inv(T_wo)
    sel = (sc["grasp_object"] == k) & ((sc["grasp_task_mask"] & (1 << task)) != 0)
    gt = T_ow @ sc["grasp_pose"][sel].astype(np.float64)
    asset = int(sc["asset"][k])
    pts = ctx.task_points(asset, task)
    return gt, pts, T_ow @ ctx.camera(view)


def ground_truth(ctx: ScoringContext, i: int) -> tuple[np.ndarray, np.ndarray]:
    """(gt (m,4,4) T_cam_gripper, task points (P,3) camera frame) of triplet i."""
    gt, pts, T_oc = ground_truth_object_frame(ctx, i)
    T_co = np.linalg.inv(T_oc)
    return T_co @ gt, pts @ T_co[:3, :3].T + T_co[:3, 3]


def _score_part(task) -> list:
    """Metrics of a run of triplets (module level: it runs in worker processes)."""
    path, index, transforms, scores = task
    ctx = ScoringContext(open_dataset(path))
    out = []
    for i, T, S in zip(index, transforms, scores):
        if len(T):
            gt, pts, T_oc = ground_truth_object_frame(ctx, int(i))
            r = M.triplet_metrics(T_oc @ T, S, gt, pts)
        else:  # nothing predicted: every metric is 0 and the ground truth need not be read
            r = M.triplet_metrics(T, S, np.zeros((0, 4, 4)), np.zeros((0, 3)))
            r["n_gt"] = int(ctx.ds.table["n_gt"][i])
        r["index"] = int(i)
        out.append(r)
    return out


def validate(predictions, ds: Dataset):
    """Read and validate a predictions file against a dataset (ids of its split, content hash)."""
    import h5py

    expected = None
    try:
        with h5py.File(predictions, "r") as f:  # the split names the expected ids; validated below
            split = f.attrs.get("split")
        split = split.decode() if isinstance(split, bytes) else split
        if split in fmt.SPLITS:
            ids = ds.ids
            expected = [ids[i] for i in ds.split_indices(split)]
    except OSError:
        pass  # not readable: read_predictions reports it with its code
    return read_predictions(predictions, expected_ids=expected, dataset_hash=ds.content_hash)


def score(predictions, dataset, *, per_triplet_csv=None, bootstrap: int = 1000, workers: int = 2) -> dict:
    """Validate and score a predictions file. Returns the result dict (see ``docs/benchmark.md``)."""
    ds = dataset if isinstance(dataset, Dataset) else open_dataset(dataset)
    pred = validate(predictions, ds)
    index = np.array([ds.index_of(tid) for tid in pred.triplet_ids], dtype=np.int64)
    order = np.argsort(ds.table["scene_index"][index], kind="stable") if len(index) else index  # shard by shard
    # the work is split into contiguous runs (in scene order, so each scene shard is read by one
    # worker) of about equal cost: a triplet costs its predictions (empty ones almost nothing)
    n_parts = max(1, min(workers, len(order) // 500 or 1))
    cost = np.cumsum(np.diff(pred.offsets)[order] + 1) if len(order) else np.zeros(0)
    cuts = np.searchsorted(cost, cost[-1] * np.arange(1, n_parts) / n_parts) if len(order) else []
    parts = [p for p in np.split(order, cuts) if len(p)]
    tasks = [(str(ds.path), index[p], [pred.transforms[pred.of(int(j))] for j in p],
              [pred.scores[pred.of(int(j))] for j in p]) for p in parts]
    rows = []
    for _, part in run_tasks(_score_part, tasks, workers=len(tasks), start_method="fork"):
        rows.extend(part)
    ids = ds.ids
    voc = vocabulary()
    for r in rows:
        i = r.pop("index")
        r.update(id=ids[i], task=voc.tasks[int(ds.table["task"][i])], category=voc.categories[int(ds.table["category"][i])],
                 split=fmt.SPLITS[int(ds.table["split"][i])])
    rows.sort(key=lambda r: r["id"])  # results (bootstrap intervals included) do not depend on file order
    result = {
        "scorer_version": SCORER_VERSION, "format": fmt.PREDICTIONS_FORMAT, "format_version": fmt.PREDICTIONS_VERSION,
        "dataset_hash": ds.content_hash, "submission_sha256": pred.sha256, "method": pred.method, "split": pred.split,
        "n_triplets": len(rows), "metrics": _aggregate(rows, bootstrap), "breakdowns": {},
    }
    for key in ("task", "category", "split"):
        groups = sorted({r[key] for r in rows})
        result["breakdowns"][key] = {g: {m: v["mean"] for m, v in _aggregate([r for r in rows if r[key] == g], 0).items()}
                                     for g in groups}
    if per_triplet_csv:
        with open(per_triplet_csv, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=["id", "split", "category", "task", "n_pred", "n_gt", *METRICS])
            w.writeheader()
            for r in rows:
                w.writerow({k: r[k] for k in w.fieldnames})
    return result


def _aggregate(rows: list, bootstrap: int) -> dict:
    out = {}
    shared = M.resample_index(len(rows), bootstrap) if bootstrap and rows else None
    for m in METRICS:
        if m == "precision":
            v = np.array([r[m] for r in rows if r["n_pred"] > 0])
        else:
            v = np.array([r[m] for r in rows])
        mean = float(v.mean()) if len(v) else 0.0
        out[m] = {"mean": mean}
        if bootstrap:
            same = shared is not None and len(v) == shared.shape[1]
            lo, hi = M.bootstrap_ci(v, bootstrap, index=shared if same else None)
            out[m]["ci95"] = [lo, hi]
    return out


def format_table(result: dict) -> str:
    """A readable terminal table of a result."""
    lines = [f"{result['method']} on {result['split']} ({result['n_triplets']} triplets), scorer {result['scorer_version']}, "
             f"dataset {result['dataset_hash'][:12]}"]
    lines.append(f"{'metric':<18} {'value':>7}  95% CI")
    for m, v in result["metrics"].items():
        ci = v.get("ci95")
        lines.append(f"{m:<18} {100 * v['mean']:7.2f}  " + (f"[{100 * ci[0]:.2f}, {100 * ci[1]:.2f}]" if ci else ""))
    lines.append("")
    keys = ("success_rate@all", "coverage@all", "gt_coverage")
    lines.append(f"{'per task':<18} " + " ".join(f"{k:>16}" for k in keys))
    for g, vals in result["breakdowns"]["task"].items():
        lines.append(f"{g:<18} " + " ".join(f"{100 * vals[k]:16.2f}" for k in keys))
    return "\n".join(lines)


def write_result(result: dict, path) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    Path(path).write_text(json.dumps(result, indent=1))
