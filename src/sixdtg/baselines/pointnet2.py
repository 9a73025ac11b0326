"""A pure-torch PointNet++ (Qi et al., NeurIPS 2017): farthest point sampling, ball query, grouping,
set abstraction and feature propagation, vectorised over the batch, with no compiled extension.

Shapes: ``xyz`` (B, N, 3) float, features (B, C, N) float (channels first, as in the reference code).
Needs the optional extra ``sixdtg[baselines]`` (torch).
"""

from __future__ import annotations

from sixdtg.errors import require

torch = require("torch", "baselines")
nn = torch.nn


def farthest_point_sample(xyz: "torch.Tensor", npoint: int) -> "torch.Tensor":
    """(B, npoint) int64 indices of farthest point sampling, starting at point 0 of each cloud.

    One vectorised step per sampled point over the whole batch (the naive loop over points is the
    slow part of PointNet++ on CPU; facts.md section 5).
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


def gather(points: "torch.Tensor", idx: "torch.Tensor") -> "torch.Tensor":
    """points (B, N, C), idx (B, ...) -> (B, ..., C)."""
    B = points.shape[0]
    flat = idx.reshape(B, -1)
    out = torch.gather(points, 1, flat.unsqueeze(-1).expand(-1, -1, points.shape[-1]))
    return out.reshape(*idx.shape, points.shape[-1])


def ball_query(radius: float, nsample: int, xyz: "torch.Tensor", new_xyz: "torch.Tensor") -> "torch.Tensor":
    """(B, S, nsample) indices of up to nsample points of xyz within radius of each new_xyz centre.

    Points are taken in index order; slots beyond the neighbours found repeat the first one (as the
    reference CUDA op). The centre itself is always within radius when new_xyz is a subset of xyz.
    """
    d2 = torch.cdist(new_xyz, xyz) ** 2  # (B, S, N)
    N = xyz.shape[1]
    order = torch.arange(N, device=xyz.device).expand_as(d2)
    key = torch.where(d2 <= radius * radius, order, torch.full_like(order, N))
    idx = key.sort(-1).values[..., :nsample]
    first = idx[..., :1].expand_as(idx)
    idx = torch.where(idx == N, first, idx)
    return torch.where(idx == N, torch.zeros_like(idx), idx)  # no neighbour at all: point 0


def _mlp(channels, dims=2) -> "nn.Sequential":
    conv = nn.Conv2d if dims == 2 else nn.Conv1d
    norm = nn.GroupNorm
    layers = []
    for a, b in zip(channels[:-1], channels[1:]):
        layers += [conv(a, b, 1), norm(min(8, b), b), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)


class SetAbstraction(nn.Module):
    """Sample npoint centres (FPS), group nsample neighbours within radius, shared MLP, max-pool."""

    def __init__(self, npoint: int, radius: float, nsample: int, in_channels: int, mlp: list[int]):
        super().__init__()
        self.npoint, self.radius, self.nsample = npoint, radius, nsample
        self.mlp = _mlp([in_channels + 3, *mlp])

    def forward(self, xyz, features=None):
        """xyz (B, N, 3), features (B, C, N) or None -> (new_xyz (B, S, 3), new_features (B, C', S))."""
        idx = farthest_point_sample(xyz, self.npoint)
        new_xyz = gather(xyz, idx)
        nb = ball_query(self.radius, self.nsample, xyz, new_xyz)  # (B, S, K)
        # relative coordinates in units of the radius: O(1) inputs, as PointNet++ has on unit-sphere objects;
        # in metres (about 0.01) the first layer's bias swamps the geometry after GroupNorm
        grouped = (gather(xyz, nb) - new_xyz.unsqueeze(2)) / self.radius  # (B, S, K, 3)
        if features is not None:
            grouped = torch.cat([grouped, gather(features.transpose(1, 2), nb)], dim=-1)
        x = self.mlp(grouped.permute(0, 3, 1, 2))  # (B, C', S, K)
        return new_xyz, x.max(dim=-1).values


class FeaturePropagation(nn.Module):
    """Interpolate coarse features to fine points (inverse distance over 3 neighbours), skip, MLP."""

    def __init__(self, in_channels: int, mlp: list[int]):
        super().__init__()
        self.mlp = _mlp([in_channels, *mlp], dims=1)

    def forward(self, xyz_fine, xyz_coarse, feat_fine, feat_coarse):
        d = torch.cdist(xyz_fine, xyz_coarse)  # (B, N, S)
        k = min(3, xyz_coarse.shape[1])
        dist, idx = d.topk(k, dim=-1, largest=False)
        w = 1.0 / (dist + 1e-8)
        w = w / w.sum(-1, keepdim=True)
        interp = (gather(feat_coarse.transpose(1, 2), idx) * w.unsqueeze(-1)).sum(2).transpose(1, 2)  # (B, C, N)
        x = interp if feat_fine is None else torch.cat([interp, feat_fine], dim=1)
        return self.mlp(x)


class PointNet2(nn.Module):
    """Backbone N x 3 -> per-point features (B, C, N): set abstraction levels, then feature propagation.

    ``levels``: [(npoint, radius, nsample, [mlp...]), ...] from fine to coarse; ``fp``: MLP widths of each
    propagation step, coarse to fine.
    """

    def __init__(self, levels, fp, in_channels: int = 0):
        super().__init__()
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

    def forward(self, xyz, features=None):
        xs, fs = [xyz], [features]
        for sa in self.sa:
            x, f = sa(xs[-1], fs[-1])
            xs.append(x)
            fs.append(f)
        f = fs[-1]
        for j, fp in enumerate(self.fp):
            lvl = len(self.sa) - 1 - j
            f = fp(xs[lvl], xs[lvl + 1], fs[lvl], f)
        return f
