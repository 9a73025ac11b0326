"""A pure-torch PointNet++ (Qi et al., NeurIPS 2017): farthest point sampling, ball query, grouping,
set abstraction and feature propagation, vectorised over the batch, with no compiled extension.

Shapes: ``xyz`` (B, N, 3) float, features (B, C, N) float (channels first, as in the reference code).
Needs the optional extra ``sixdtg[baselines]`` (torch, fpsample).

The neighbourhoods (which points each level samples, groups and interpolates from) depend on the
cloud only, never on the weights. :func:`geometry_plan` computes them once per cloud in numpy
(``fpsample``'s compiled FPS, scipy's ``cKDTree`` for the ball query and the 3 nearest neighbours), in
the data loader's workers, off the training step; :meth:`PointNet2.forward` takes that ``plan`` and
then only gathers. Without a plan it computes the same neighbourhoods in torch
(:func:`torch_plan`, also the slow reference twin of the tests and the path for tensors already on a
GPU). The two agree exactly on clouds without distance ties; on ties (clouds quantised to millimetres
repeat distances) each picks a valid farthest point but not always the same one.
"""

from __future__ import annotations

import numpy as np

from sixdtg.baselines.plan import geometry_plan, plan_keys
from sixdtg.torch import torch

nn = torch.nn

_EXACT = "donot_use_mm_for_euclid_dist"
"""cdist without the matrix-product shortcut, whose float32 rounding at camera distances (about 1 m)
is about 0.3 mm, a tenth of the finest ball radius."""


def farthest_point_sample(xyz: torch.Tensor, npoint: int) -> torch.Tensor:
    """(B, npoint) int64 indices of farthest point sampling, starting at point 0 of each cloud.

    One vectorised step per sampled point over the whole batch; a tie goes to the lowest index.
    """
    B, N, _ = xyz.shape
    if npoint > N:
        raise ValueError(f"farthest_point_sample: npoint {npoint} > N {N}")
    idx = torch.zeros(B, npoint, dtype=torch.long, device=xyz.device)
    dist = torch.full((B, N), float("inf"), device=xyz.device, dtype=xyz.dtype)
    far = torch.zeros(B, dtype=torch.long, device=xyz.device)
    arange = torch.arange(B, device=xyz.device)
    for i in range(npoint):
        idx[:, i] = far
        c = xyz[arange, far].unsqueeze(1)  # (B, 1, 3)
        dist = torch.minimum(dist, ((xyz - c) ** 2).sum(-1))
        far = dist.argmax(-1)
    return idx


def gather(points: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """points (B, N, C), idx (B, ...) -> (B, ..., C)."""
    B = points.shape[0]
    flat = idx.reshape(B, -1)
    out = torch.gather(points, 1, flat.unsqueeze(-1).expand(-1, -1, points.shape[-1]))
    return out.reshape(*idx.shape, points.shape[-1])


def gather_channels(features: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    """features (B, C, N) channels first, idx (B, ...) -> (B, C, ...), still channels first.

    Gathers along the contiguous last axis (and its gradient scatters back along it): several times
    faster on CPU than :func:`gather` on the transposed (B, N, C) view, and no transposes around it."""
    B, C = features.shape[:2]
    flat = idx.reshape(B, 1, -1).expand(B, C, -1)
    return torch.gather(features, 2, flat).reshape(B, C, *idx.shape[1:])


def ball_query(radius: float, nsample: int, xyz: torch.Tensor, new_xyz: torch.Tensor) -> torch.Tensor:
    """(B, S, nsample) indices of up to nsample points of xyz within radius of each new_xyz centre.

    Points are taken in index order; slots beyond the neighbours found repeat the first one (as the
    reference CUDA op). The centre itself is always within radius when new_xyz is a subset of xyz.
    A centre with no neighbour at all gets point 0.
    """
    B, N = xyz.shape[:2]
    within = torch.cdist(new_xyz, xyz, compute_mode=_EXACT) <= radius  # (B, S, N)
    rank = within.cumsum(-1) - 1  # each neighbour's place in index order
    slot = torch.where(within & (rank < nsample), rank, torch.full_like(rank, nsample))  # nsample: dropped
    out = torch.full((*within.shape[:2], nsample + 1), N, dtype=torch.long, device=xyz.device)
    out.scatter_(-1, slot, torch.arange(N, device=xyz.device).expand_as(slot))
    idx = out[..., :nsample]
    idx = torch.where(idx == N, idx[..., :1], idx)
    return torch.where(idx == N, torch.zeros_like(idx), idx)


def three_nn(xyz_fine: torch.Tensor, xyz_coarse: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(idx (B, N, k), w (B, N, k)): the k = min(3, S) nearest coarse points of each fine point and
    their normalised inverse-distance weights (feature propagation's interpolation)."""
    k = min(3, xyz_coarse.shape[1])
    dist, idx = torch.cdist(xyz_fine, xyz_coarse, compute_mode=_EXACT).topk(k, dim=-1, largest=False)
    w = 1.0 / (dist + 1e-8)
    return idx, w / w.sum(-1, keepdim=True)


# --- the same neighbourhoods in torch (sixdtg.baselines.plan computes them in numpy) ---------------


def torch_plan(xyz: torch.Tensor, levels, n_fp: int) -> dict:
    """:func:`geometry_plan` for a batch (B, N, 3) in torch (on the tensor's device): the reference."""
    pts = [xyz]
    plan = {}
    for lvl, (npoint, radius, nsample, *_m) in enumerate(levels):
        idx = farthest_point_sample(pts[-1], npoint)
        centres = gather(pts[-1], idx)
        plan[f"fps{lvl}"] = idx
        plan[f"ball{lvl}"] = ball_query(radius, nsample, pts[-1], centres)
        pts.append(centres)
    L = len(levels)
    for j in range(n_fp):
        i = L - 1 - j
        plan[f"nn{i}"], plan[f"w{i}"] = three_nn(pts[i], pts[i + 1])
    return plan


# --- layers ----------------------------------------------------------------------------------------


def _pointwise(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor | None) -> torch.Tensor:
    """A 1x1 convolution of x (B, C, ...) as one batched matrix product (B, C', L) = W (C', C) @ x (B, C, L)
    plus bias: on CPU several times faster than the convolution kernels, which fall back to a slow
    im2col path with one thread and are slow on strided (channels-last) input."""
    B = x.shape[0]
    xf = x.reshape(B, x.shape[1], -1)
    w = weight.reshape(weight.shape[0], -1).expand(B, -1, -1)
    if bias is None:
        y = torch.bmm(w, xf)
    else:
        y = torch.baddbmm(bias[None, :, None].expand(B, -1, xf.shape[-1]), w, xf)
    return y.reshape(B, -1, *x.shape[2:])


class PointwiseConv1d(nn.Conv1d):
    """``nn.Conv1d`` with kernel 1 (same parameters and state dict) computed by :func:`_pointwise`."""

    def __init__(self, c_in: int, c_out: int):
        super().__init__(c_in, c_out, 1)

    def forward(self, x):
        return _pointwise(x, self.weight, self.bias)


class PointwiseConv2d(nn.Conv2d):
    """``nn.Conv2d`` with kernel 1x1 (same parameters and state dict) computed by :func:`_pointwise`."""

    def __init__(self, c_in: int, c_out: int):
        super().__init__(c_in, c_out, 1)

    def forward(self, x):
        return _pointwise(x, self.weight, self.bias)


def _mlp(channels, dims=2) -> nn.Sequential:
    conv = PointwiseConv2d if dims == 2 else PointwiseConv1d
    norm = nn.GroupNorm
    layers = []
    for a, b in zip(channels[:-1], channels[1:]):
        layers += [conv(a, b), norm(min(8, b), b), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)


class SetAbstraction(nn.Module):
    """Sample npoint centres (FPS), group nsample neighbours within radius, shared MLP, max-pool."""

    def __init__(self, npoint: int, radius: float, nsample: int, in_channels: int, mlp: list[int]):
        super().__init__()
        self.npoint, self.radius, self.nsample = npoint, radius, nsample
        self.mlp = _mlp([in_channels + 3, *mlp])

    def forward(self, xyz, features=None, fps=None, ball=None):
        """xyz (B, N, 3), features (B, C, N) or None -> (new_xyz (B, S, 3), new_features (B, C', S)).

        ``fps`` (B, S) and ``ball`` (B, S, K): precomputed neighbourhoods (:func:`geometry_plan`);
        computed here when None."""
        if fps is None:
            fps = farthest_point_sample(xyz, self.npoint)
        if fps.shape[-1] != self.npoint:
            raise ValueError(f"SetAbstraction: a plan of {fps.shape[-1]} centres for a level of {self.npoint}")
        new_xyz = gather(xyz, fps)
        if ball is None:
            ball = ball_query(self.radius, self.nsample, xyz, new_xyz)  # (B, S, K)
        if ball.shape[-1] != self.nsample:
            raise ValueError(f"SetAbstraction: a plan of {ball.shape[-1]} neighbours for a level of {self.nsample}")
        # relative coordinates in units of the radius: O(1) inputs, as PointNet++ has on unit-sphere objects;
        # in metres (about 0.01) the first layer's bias swamps the geometry after GroupNorm
        rel = (
            gather_channels(xyz.transpose(1, 2).contiguous(), ball) - new_xyz.transpose(1, 2).unsqueeze(-1)
        ) / self.radius
        grouped = (
            rel if features is None else torch.cat([rel, gather_channels(features, ball)], dim=1)
        )  # (B, 3 + C, S, K)
        x = self.mlp(grouped)  # (B, C', S, K)
        return new_xyz, x.max(dim=-1).values


class FeaturePropagation(nn.Module):
    """Interpolate coarse features to fine points (inverse distance over 3 neighbours), skip, MLP."""

    def __init__(self, in_channels: int, mlp: list[int]):
        super().__init__()
        self.mlp = _mlp([in_channels, *mlp], dims=1)

    def forward(self, xyz_fine, xyz_coarse, feat_fine, feat_coarse, idx=None, w=None):
        """``idx``, ``w`` (B, N, 3): precomputed neighbours and weights (:func:`three_nn`), or None."""
        if idx is None:
            idx, w = three_nn(xyz_fine, xyz_coarse)
        interp = (gather_channels(feat_coarse, idx) * w.unsqueeze(1)).sum(-1)  # (B, C, N)
        x = interp if feat_fine is None else torch.cat([interp, feat_fine], dim=1)
        return self.mlp(x)


class PointNet2(nn.Module):
    """Backbone N x 3 -> per-point features (B, C, N): set abstraction levels, then feature propagation.

    ``levels``: [(npoint, radius, nsample, [mlp...]), ...] from fine to coarse; ``fp``: MLP widths of each
    propagation step, coarse to fine.
    """

    def __init__(self, levels, fp, in_channels: int = 0):
        super().__init__()
        self.levels = [tuple(lv[:3]) for lv in levels]
        self.sa = nn.ModuleList()
        ch = [in_channels]
        c = in_channels
        for npoint, radius, nsample, mlp in levels:
            self.sa.append(SetAbstraction(npoint, radius, nsample, c, mlp))
            c = mlp[-1]
            ch.append(c)
        self.fp = nn.ModuleList()
        for j, mlp in enumerate(fp):
            skip = ch[len(levels) - 1 - j]
            self.fp.append(FeaturePropagation(c + skip, mlp))
            c = mlp[-1]
        self.out_channels = c

    def plan(self, xyz: np.ndarray) -> dict[str, np.ndarray]:
        """The neighbourhoods of one cloud (N, 3) for this network (:func:`geometry_plan`)."""
        return geometry_plan(xyz, self.levels, len(self.fp))

    def forward(self, xyz, features=None, plan: dict | None = None):
        """xyz (B, N, 3), features (B, C, N) or None -> (B, C', N). ``plan``: the batch's stacked
        :func:`geometry_plan` (int64 indices, float32 weights on xyz's device), or None to compute it."""
        if plan is None:
            plan = torch_plan(xyz, self.levels, len(self.fp))
        missing = [k for k in plan_keys(len(self.sa), len(self.fp)) if k not in plan]
        if missing:
            raise ValueError(f"PointNet2: the plan lacks {', '.join(missing)} (made for another network?)")
        xs, fs = [xyz], [features]
        for lvl, sa in enumerate(self.sa):
            x, f = sa(xs[-1], fs[-1], plan[f"fps{lvl}"], plan[f"ball{lvl}"])
            xs.append(x)
            fs.append(f)
        f = fs[-1]
        for j, fp in enumerate(self.fp):
            lvl = len(self.sa) - 1 - j
            f = fp(xs[lvl], xs[lvl + 1], fs[lvl], f, plan[f"nn{lvl}"], plan[f"w{lvl}"])
        return f
