"""The grasp parametrisation and the grasp loss shared by the learned baselines: rotations and grasps
from head outputs (Gram-Schmidt, Contact-GraspNet's formula), the gripper's control points, the
control-point grasp loss (minimum over the ground truth and its 180-degree flips) and the seeded
sampling of labelled points. Needs the optional extra ``sixdtg[baselines]`` (torch).
"""

from __future__ import annotations

import numpy as np

from sixdtg import gripper
from sixdtg.torch import torch

_CONTROL = torch.tensor(gripper.CONTROL_POINTS, dtype=torch.float32)
_CONTROL_FLIP = torch.tensor(gripper.CONTROL_POINTS @ np.diag([-1.0, -1.0, 1.0]), dtype=torch.float32)


def gram_schmidt(approach: torch.Tensor, baseline: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) rotations R = [b, a x b, a] from raw approach and baseline vectors (..., 3).

    a is normalised, b is made orthogonal to a and normalised (Gram-Schmidt), as in Contact-GraspNet
    and OSTG's task-guided grasp head.
    """
    a = torch.nn.functional.normalize(approach, dim=-1, eps=1e-8)
    b = baseline - (baseline * a).sum(-1, keepdim=True) * a
    b = torch.nn.functional.normalize(b, dim=-1, eps=1e-8)
    return torch.stack([b, torch.cross(a, b, dim=-1), a], dim=-1)


def grasps_from_heads(points: torch.Tensor, approach, baseline, width) -> torch.Tensor:
    """(..., 4, 4) grasps from contact points (..., 3) and head outputs (Contact-GraspNet's formula)."""
    R = gram_schmidt(approach, baseline)
    b, a = R[..., :, 0], R[..., :, 2]
    t = points + 0.5 * width.unsqueeze(-1) * b - gripper.GRIPPER_DEPTH * a
    T = torch.zeros(*points.shape[:-1], 4, 4, dtype=points.dtype, device=points.device)
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def control_points(T: torch.Tensor, flip: bool = False) -> torch.Tensor:
    """(..., 5, 3) control points of grasps (..., 4, 4)."""
    cp = (_CONTROL_FLIP if flip else _CONTROL).to(T)
    return cp @ T[..., :3, :3].transpose(-1, -2) + T[..., None, :3, 3]


LABEL_CHUNK = 1 << 22
"""Entries of one (predictions x candidates) distance block in :func:`nearest_grasp` (16 MB in float32)."""


def nearest_grasp(p: torch.Tensor, cand: torch.Tensor) -> torch.Tensor:
    """(P,) int64: for each grasp's control points p (P, 5, 3) the candidate (C, 5, 3) of least mean
    control-point distance. Five exact ``cdist`` (no matrix-product shortcut) per block of predictions,
    so the (P, C, 5, 3) differences are never formed."""
    rows = max(1, LABEL_CHUNK // max(1, 5 * len(cand)))
    c = cand.transpose(0, 1)  # (5, C, 3)
    out = []
    for i in range(0, len(p), rows):
        d = torch.cdist(p[i : i + rows].transpose(0, 1), c, compute_mode="donot_use_mm_for_euclid_dist")  # (5, r, C)
        out.append(d.sum(0).argmin(-1))
    return torch.cat(out)


def grasp_loss(pred: torch.Tensor, gt: torch.Tensor, confidence: torch.Tensor | None = None) -> torch.Tensor:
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


def sample_points(label: torch.Tensor, k: int, gen: torch.Generator) -> torch.Tensor:
    """Indices of up to k points with label > 0 (N,), drawn without replacement with ``gen``."""
    pos = torch.nonzero(label > 0).flatten()
    return pos[torch.randperm(len(pos), generator=gen)[:k].to(pos.device)]
