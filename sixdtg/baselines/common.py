"""Parts shared by the learned baselines: the torch dataset over triplets (with each cloud's PointNet++
neighbourhoods), the held-out validation triplets, grasp parametrisation and the control-point grasp
loss. Needs the optional extra ``sixdtg[baselines]`` (torch, fpsample).
"""

from __future__ import annotations

import numpy as np

from sixdtg import format as fmt
from sixdtg import gripper
from sixdtg.baselines.pointnet2 import torch  # sets the OpenMP wait policy before torch loads
from sixdtg.dataset import open_dataset
from sixdtg.errors import InputError
from sixdtg.vocab import has_task, vocabulary


_CONTROL = torch.tensor(gripper.CONTROL_POINTS, dtype=torch.float32)
_CONTROL_FLIP = torch.tensor(gripper.CONTROL_POINTS @ np.diag([-1.0, -1.0, 1.0]), dtype=torch.float32)


def seed_everything(seed: int) -> None:
    """Seed torch and numpy's legacy global state (our own code passes explicit generators)."""
    import random

    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def gram_schmidt(approach: "torch.Tensor", baseline: "torch.Tensor") -> "torch.Tensor":
    """(..., 3, 3) rotations R = [b, a x b, a] from raw approach and baseline vectors (..., 3).

    a is normalised, b is made orthogonal to a and normalised (Gram-Schmidt), as in Contact-GraspNet
    and OSTG's task-guided grasp head.
    """
    a = torch.nn.functional.normalize(approach, dim=-1, eps=1e-8)
    b = baseline - (baseline * a).sum(-1, keepdim=True) * a
    b = torch.nn.functional.normalize(b, dim=-1, eps=1e-8)
    return torch.stack([b, torch.cross(a, b, dim=-1), a], dim=-1)


def grasps_from_heads(points: "torch.Tensor", approach, baseline, width) -> "torch.Tensor":
    """(..., 4, 4) grasps from contact points (..., 3) and head outputs (Contact-GraspNet's formula)."""
    R = gram_schmidt(approach, baseline)
    b, a = R[..., :, 0], R[..., :, 2]
    t = points + 0.5 * width.unsqueeze(-1) * b - gripper.GRIPPER_DEPTH * a
    T = torch.zeros(*points.shape[:-1], 4, 4, dtype=points.dtype, device=points.device)
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def control_points(T: "torch.Tensor", flip: bool = False) -> "torch.Tensor":
    """(..., 5, 3) control points of grasps (..., 4, 4)."""
    cp = (_CONTROL_FLIP if flip else _CONTROL).to(T)
    return cp @ T[..., :3, :3].transpose(-1, -2) + T[..., None, :3, 3]


LABEL_CHUNK = 1 << 22
"""Entries of one (predictions x candidates) distance block in :func:`nearest_grasp` (16 MB in float32)."""


def nearest_grasp(p: "torch.Tensor", cand: "torch.Tensor") -> "torch.Tensor":
    """(P,) int64: for each grasp's control points p (P, 5, 3) the candidate (C, 5, 3) of least mean
    control-point distance. Five exact ``cdist`` (no matrix-product shortcut) per block of predictions,
    so the (P, C, 5, 3) differences are never formed."""
    rows = max(1, LABEL_CHUNK // max(1, 5 * len(cand)))
    c = cand.transpose(0, 1)  # (5, C, 3)
    out = []
    for i in range(0, len(p), rows):
        d = torch.cdist(p[i:i + rows].transpose(0, 1), c, compute_mode="donot_use_mm_for_euclid_dist")  # (5, r, C)
        out.append(d.sum(0).argmin(-1))
    return torch.cat(out)


def grasp_loss(pred: "torch.Tensor", gt: "torch.Tensor", confidence: "torch.Tensor | None" = None) -> "torch.Tensor":
    """Control-point loss (Contact-GraspNet, OSTG): for each predicted grasp (P, 4, 4) the mean distance
    of its 5 control points to those of the nearest ground-truth grasp (G, 4, 4), taking the minimum over
    each ground-truth grasp and its 180-degree flip; weighted by ``confidence`` (P,) when given.

    The nearest candidate is found without gradient (:func:`nearest_grasp`) and the distance to it
    recomputed with gradient: the minimum's gradient flows to that candidate only, so value and gradient
    are those of the plain minimum over all candidates (tested against it), at a fraction of the cost.
    """
    if len(gt) == 0 or len(pred) == 0:
        return pred.sum() * 0.0
    with torch.autocast(pred.device.type, enabled=False):  # float32 under mixed precision (metre-scale positions)
        return _grasp_loss(pred.float(), gt.float(), None if confidence is None else confidence.float())


def _grasp_loss(pred, gt, confidence):
    p = control_points(pred)  # (P, 5, 3)
    cand = torch.cat([control_points(gt), control_points(gt, flip=True)])  # (2G, 5, 3)
    with torch.no_grad():
        near = nearest_grasp(p.detach(), cand)
    per = (p - cand[near]).norm(dim=-1).mean(-1)  # (P,)
    if confidence is not None:
        return (per * confidence).sum() / confidence.sum().clamp_min(1e-8)
    return per.mean()


def sample_points(label: "torch.Tensor", k: int, gen: "torch.Generator") -> "torch.Tensor":
    """Indices of up to k points with label > 0 (N,), drawn without replacement with ``gen``."""
    pos = torch.nonzero(label > 0).flatten()
    return pos[torch.randperm(len(pos), generator=gen)[:k].to(pos.device)]


VAL_SCENE_FRACTION = 0.1
"""Share of the train split's scenes held out for validation while the dataset has no ``val`` split."""


def validation_split(ds) -> tuple[np.ndarray, np.ndarray, str]:
    """(train indices, validation indices, how the validation set was chosen) of a dataset.

    The dataset's ``val`` split when it has a non-empty one. Otherwise the train split's scenes of
    highest index, ``ceil(VAL_SCENE_FRACTION x`` the number of train scenes``)`` of them (none when the
    split has a single scene), are held out whole: the validation triplets never share a scene, and so
    an object placement, with a training triplet. Scenes are drawn independently, so the last ones are
    as random as any.
    """
    train = ds.split_indices("train")
    try:
        val = ds.split_indices("val")
    except InputError:  # a dataset format without a val split
        val = np.zeros(0, np.int64)
    if len(val):
        return train, val, "the dataset's val split"
    scene = np.asarray(ds.table["scene_index"])[train]
    scenes = np.unique(scene)
    n_val = int(np.ceil(VAL_SCENE_FRACTION * len(scenes))) if len(scenes) >= 2 else 0
    held = scenes[len(scenes) - n_val:]
    is_val = np.isin(scene, held)
    how = f"train-split scenes held out: {', '.join(str(int(s)) for s in held)}" if n_val else "none (one train scene)"
    return train[~is_val], train[is_val], how


class TripletDataset(torch.utils.data.Dataset):
    """Triplets of a split as tensors: points, per-point labels, target/task one-hots, grasps.

    Item: ``points`` (N, 3) float32 camera frame; ``objectness`` (N,) 1 on objects; ``target`` (N,) 1 on
    the target; ``taskness`` (N,) 1 on the target's task-t points; ``category_onehot`` (C,);
    ``task_onehot`` (T,); ``gt_grasps`` (K, 4, 4) and ``stable_grasps`` (S, 4, 4) T_cam_gripper;
    ``id`` (str). ``n_points`` subsamples the cloud with a per-item seed (None keeps all).

    ``plan`` = (levels, n_fp) of a PointNet++ adds ``plan``, the cloud's neighbourhoods
    (:func:`sixdtg.baselines.pointnet2.geometry_plan`), computed where the item is loaded (a data loader
    worker). ``index`` (dataset triplet indices) replaces the split. ``cache`` keeps every item in
    memory once loaded: the subsample is seeded by the triplet, so an item never changes.
    """

    def __init__(self, path, split: str = "train", n_points: int | None = None, seed: int = 0, *,
                 index: np.ndarray | None = None, plan: tuple | None = None, cache: bool = False):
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
            "stable_grasps": torch.from_numpy(t.stable_grasps.astype(np.float32)),
        }
        if self.plan is not None:
            from sixdtg.baselines.pointnet2 import geometry_plan

            levels, n_fp = self.plan
            item["plan"] = {k: torch.from_numpy(v) for k, v in geometry_plan(item["points"].numpy(), levels, n_fp).items()}
        return item


def collate(items: list[dict]) -> dict:
    """Stack fixed-size fields (and each array of the plans); keep the ragged grasp sets as lists."""
    out = {}
    for k in items[0]:
        if k in ("gt_grasps", "stable_grasps", "id"):
            out[k] = [it[k] for it in items]
        elif k == "plan":
            out[k] = {name: torch.stack([it[k][name] for it in items]) for name in items[0][k]}
        else:
            out[k] = torch.stack([it[k] for it in items])
    return out
