"""Parts shared by the learned baselines: the torch dataset over triplets, grasp parametrisation and
the control-point grasp loss. Needs the optional extra ``sixdtg[baselines]`` (torch).
"""

from __future__ import annotations

import numpy as np

from sixdtg import format as fmt
from sixdtg import gripper
from sixdtg.dataset import open_dataset
from sixdtg.errors import require
from sixdtg.vocab import vocabulary

torch = require("torch", "baselines")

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
    return torch.einsum("...ij,pj->...pi", T[..., :3, :3], cp) + T[..., None, :3, 3]


def grasp_loss(pred: "torch.Tensor", gt: "torch.Tensor", confidence: "torch.Tensor | None" = None) -> "torch.Tensor":
    """Control-point loss (Contact-GraspNet, OSTG): for each predicted grasp (P, 4, 4) the mean distance
    of its 5 control points to those of the nearest ground-truth grasp (G, 4, 4), taking the minimum over
    each ground-truth grasp and its 180-degree flip; weighted by ``confidence`` (P,) when given.
    """
    if len(gt) == 0 or len(pred) == 0:
        return pred.sum() * 0.0
    p = control_points(pred)  # (P, 5, 3)
    cand = torch.cat([control_points(gt), control_points(gt, flip=True)])  # (2G, 5, 3)
    per = (p[:, None] - cand[None]).norm(dim=-1).mean(-1).min(dim=1).values  # (P,)
    if confidence is not None:
        return (per * confidence).sum() / confidence.sum().clamp_min(1e-8)
    return per.mean()


def sample_points(label: "torch.Tensor", k: int, gen: "torch.Generator") -> "torch.Tensor":
    """Indices of up to k points with label > 0 (N,), drawn without replacement with ``gen``."""
    pos = torch.nonzero(label > 0).flatten()
    return pos[torch.randperm(len(pos), generator=gen)[:k].to(pos.device)]


class TripletDataset(torch.utils.data.Dataset):
    """Triplets of a split as tensors: points, per-point labels, target/task one-hots, grasps.

    Item: ``points`` (N, 3) float32 camera frame; ``objectness`` (N,) 1 on objects; ``target`` (N,) 1 on
    the target; ``taskness`` (N,) 1 on the target's task-t points; ``category_onehot`` (C,);
    ``task_onehot`` (T,); ``gt_grasps`` (K, 4, 4) and ``stable_grasps`` (S, 4, 4) T_cam_gripper;
    ``id`` (str). ``n_points`` subsamples the cloud with a per-item seed (None keeps all).
    """

    def __init__(self, path, split: str = "train", n_points: int | None = None, seed: int = 0):
        self.ds = open_dataset(path)
        self.index = self.ds.split_indices(split)
        self.n_points, self.seed = n_points, seed
        voc = vocabulary()
        self.n_cat, self.n_task = len(voc.categories), len(voc.tasks)

    def __len__(self):
        return len(self.index)

    def __getitem__(self, k: int) -> dict:
        t = self.ds[int(self.index[k])]
        voc = vocabulary()
        pts, inst, mask = t.points, t.instance_labels, t.task_mask
        if self.n_points is not None and self.n_points < len(pts):
            sel = np.random.default_rng([self.seed, int(self.index[k])]).choice(len(pts), self.n_points, replace=False)
            pts, inst, mask = pts[sel], inst[sel], mask[sel]
        on_target = inst == t.instance
        task_bit = 1 << voc.task_id(t.task)
        cat = np.zeros(self.n_cat, np.float32)
        cat[voc.category_id(t.category)] = 1
        task = np.zeros(self.n_task, np.float32)
        task[voc.task_id(t.task)] = 1
        return {
            "id": t.id,
            "points": torch.from_numpy(np.ascontiguousarray(pts, dtype=np.float32)),
            "objectness": torch.from_numpy((inst >= fmt.OBJECT_INSTANCE_BASE).astype(np.float32)),
            "target": torch.from_numpy(on_target.astype(np.float32)),
            "taskness": torch.from_numpy((on_target & ((mask & task_bit) != 0)).astype(np.float32)),
            "category_onehot": torch.from_numpy(cat),
            "task_onehot": torch.from_numpy(task),
            "gt_grasps": torch.from_numpy(t.gt_grasps.astype(np.float32)),
            "stable_grasps": torch.from_numpy(t.stable_grasps.astype(np.float32)),
        }


def collate(items: list[dict]) -> dict:
    """Stack fixed-size fields; keep the ragged grasp sets as lists."""
    out = {}
    for k in items[0]:
        if k in ("gt_grasps", "stable_grasps", "id"):
            out[k] = [it[k] for it in items]
        else:
            out[k] = torch.stack([it[k] for it in items])
    return out
