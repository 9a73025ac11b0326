"""The PyTorch view of a dataset: :class:`TripletDataset` and :func:`collate` (needs ``sixdtg[baselines]``).

    from torch.utils.data import DataLoader
    from sixdtg.torch import TripletDataset, collate

    data = TripletDataset("out/dataset", "train", n_points=2048)
    loader = DataLoader(data, batch_size=8, shuffle=True, collate_fn=collate, num_workers=2)
    for batch in loader:
        batch["points"]        # (B, 2048, 3) float32, camera frame
        batch["gt_grasps"]     # list of B (K_i, 4, 4) T_cam_gripper, with batch["gt_widths"]

Fixed-size fields are stacked; the ragged grasp sets (and ids) stay lists of B. Loader workers reopen the
dataset (its zarr readers are not pickled). The baselines train on this same loader.
"""

from __future__ import annotations

import os

import numpy as np

from sixdtg import format as fmt
from sixdtg.baselines.plan import geometry_plan
from sixdtg.dataset import open_dataset
from sixdtg.errors import require
from sixdtg.vocab import has_task, vocabulary

# OpenMP threads that wait for work sleep instead of spinning. Spinning threads of a 2-thread torch on a
# 2-core machine that also runs a loader worker (or anything else) made each step several times slower
# than one thread (scripts/perf/bench_baselines.py measures a step); passive waiting keeps both cores' gain when the machine
# is free and costs little when it is not. libgomp reads it once, when torch is first imported, so this
# only acts in a process that has not imported torch yet; a value the user set wins. This module is the
# one place that imports torch: the baselines take it from here.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")
torch = require("torch", "baselines")

RAGGED = ("id", "gt_grasps", "gt_widths", "gt_openings", "stable_grasps", "stable_widths", "stable_openings")
"""Item fields of varying length, kept as lists by :func:`collate`."""


class TripletDataset(torch.utils.data.Dataset):
    """Triplets of a split as tensors: points, per-point labels, target/task one-hots, grasps.

    Item: ``points`` (N, 3) float32 camera frame; ``objectness`` (N,) 1 on objects; ``target`` (N,) 1 on
    the target; ``taskness`` (N,) 1 on the target's task-t points; ``category_onehot`` (C,);
    ``task_onehot`` (T,); ``gt_grasps`` (K, 4, 4) and ``stable_grasps`` (S, 4, 4) T_cam_gripper with their
    contact widths ``gt_widths`` (K,) and ``stable_widths`` (S,) (metres, NaN where unknown) and pre-grasp
    openings ``gt_openings`` (K,) and ``stable_openings`` (S,) (metres); ``id`` (str). ``n_points``
    subsamples the cloud with a per-item seed (None keeps all).

    ``plan`` = (levels, n_fp) of a PointNet++ adds ``plan``, the cloud's neighbourhoods
    (:func:`sixdtg.baselines.plan.geometry_plan`), computed where the item is loaded (a data loader
    worker). ``index`` (dataset triplet indices) replaces the split. ``cache`` keeps every item in
    memory once loaded: the subsample is seeded by the triplet, so an item never changes.
    """

    def __init__(
        self,
        path,
        split: str = "train",
        n_points: int | None = None,
        seed: int = 0,
        *,
        index: np.ndarray | None = None,
        plan: tuple | None = None,
        cache: bool = False,
    ):
        self.path = path
        self.ds = open_dataset(path)
        self.index = self.ds.split_indices(split) if index is None else np.asarray(index, np.int64)
        self.n_points, self.seed = n_points, seed
        self.plan = plan
        self._cache: dict | None = {} if cache else None
        voc = vocabulary()
        self.n_cat, self.n_task = len(voc.categories), len(voc.tasks)

    def __len__(self):
        return len(self.index)

    def __getstate__(self) -> dict:
        """For spawned loader workers: the dataset is reopened there (not its open zarr readers)."""
        st = dict(self.__dict__, ds=None)
        st["_cache"] = None if self._cache is None else {}
        return st

    def __setstate__(self, st: dict) -> None:
        self.__dict__.update(st)
        self.ds = open_dataset(self.path)

    def __getitem__(self, k: int) -> dict:
        if self._cache is not None and k in self._cache:
            return self._cache[k]
        item = self._load(k)
        if self._cache is not None:
            self._cache[k] = item
        return item

    def _load(self, k: int) -> dict:
        t = self.ds[int(self.index[k])]
        voc = vocabulary()
        pts, inst, mask = t.points, t.instance_labels, t.task_mask
        if self.n_points is not None and self.n_points < len(pts):
            sel = np.random.default_rng([self.seed, int(self.index[k])]).choice(len(pts), self.n_points, replace=False)
            pts, inst, mask = pts[sel], inst[sel], mask[sel]
        on_target = inst == t.instance
        cat = np.zeros(self.n_cat, np.float32)
        cat[voc.category_id(t.category)] = 1
        task = np.zeros(self.n_task, np.float32)
        task[voc.task_id(t.task)] = 1
        item = {
            "id": t.id,
            "points": torch.from_numpy(np.ascontiguousarray(pts, dtype=np.float32)),
            "objectness": torch.from_numpy((inst >= fmt.OBJECT_INSTANCE_BASE).astype(np.float32)),
            "target": torch.from_numpy(on_target.astype(np.float32)),
            "taskness": torch.from_numpy((on_target & has_task(mask, t.task)).astype(np.float32)),
            "category_onehot": torch.from_numpy(cat),
            "task_onehot": torch.from_numpy(task),
            "gt_grasps": torch.from_numpy(t.gt_grasps.astype(np.float32)),
            "gt_widths": torch.from_numpy(t.gt_widths.astype(np.float32)),
            "stable_grasps": torch.from_numpy(t.stable_grasps.astype(np.float32)),
            "stable_widths": torch.from_numpy(t.stable_widths.astype(np.float32)),
            "gt_openings": torch.from_numpy(t.gt_openings.astype(np.float32)),
            "stable_openings": torch.from_numpy(t.stable_openings.astype(np.float32)),
        }
        if self.plan is not None:
            levels, n_fp = self.plan
            item["plan"] = {
                k: torch.from_numpy(v) for k, v in geometry_plan(item["points"].numpy(), levels, n_fp).items()
            }
        return item


def collate(items: list[dict]) -> dict:
    """Stack fixed-size fields (and each array of the plans); keep the ragged grasp sets as lists."""
    out = {}
    for k in items[0]:
        if k in RAGGED:
            out[k] = [it[k] for it in items]
        elif k == "plan":
            out[k] = {name: torch.stack([it[k][name] for it in items]) for name in items[0][k]}
        else:
            out[k] = torch.stack([it[k] for it in items])
    return out


__all__ = ["RAGGED", "TripletDataset", "collate"]
