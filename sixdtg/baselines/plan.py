"""The neighbourhoods of a PointNet++ computed once per cloud, in numpy, off the training step (a data
loader worker computes them; the network then only gathers): farthest point sampling, ball query and
the three nearest neighbours of feature propagation. No torch here, so :mod:`sixdtg.torch` items can
carry a plan without importing the network."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from sixdtg.errors import require


def plan_keys(n_levels: int, n_fp: int) -> list[str]:
    """Names of a plan's arrays. Stage 0 is the input cloud, stage i > 0 the centres of set abstraction
    level i - 1. ``fps{l}`` (S,) and ``ball{l}`` (S, K): level l's centres and neighbours, indices into
    stage l; ``nn{i}`` (N_i, 3) and ``w{i}`` (N_i, 3): the propagation step onto stage i, indices into
    stage i + 1 and their weights."""
    keys = [f"{n}{lvl}" for lvl in range(n_levels) for n in ("fps", "ball")]
    return keys + [f"{n}{n_levels - 1 - j}" for j in range(n_fp) for n in ("nn", "w")]


def fps_numpy(xyz: np.ndarray, npoint: int) -> np.ndarray:
    """(npoint,) int64 farthest point sampling of one cloud (N, 3) from point 0 (``fpsample``'s
    vanilla FPS; equal to :func:`sixdtg.baselines.pointnet2.farthest_point_sample` up to the choice among tied points)."""
    if npoint > len(xyz):
        raise ValueError(f"fps_numpy: npoint {npoint} > N {len(xyz)}")
    fpsample = require("fpsample", "baselines")
    return fpsample.fps_sampling(np.ascontiguousarray(xyz), npoint, start_idx=0).astype(np.int64)


def ball_query_numpy(radius: float, nsample: int, xyz: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """(S, nsample) int64: :func:`sixdtg.baselines.pointnet2.ball_query` for one cloud (N, 3) and its centres (S, 3), from the
    pairs within radius of a ``cKDTree`` (float64 distances), ranked in index order without a loop."""
    S = len(centres)
    pairs = cKDTree(centres).sparse_distance_matrix(cKDTree(xyz), radius, output_type="ndarray")
    i, j = pairs["i"], pairs["j"]
    order = np.lexsort((j, i))
    i, j = i[order], j[order]
    rank = np.arange(len(i)) - np.searchsorted(i, np.arange(S))[i]
    keep = rank < nsample
    out = np.full((S, nsample), -1, np.int64)
    out[i[keep], rank[keep]] = j[keep]
    out = np.where(out < 0, out[:, :1], out)
    return np.where(out < 0, 0, out)


def three_nn_numpy(fine: np.ndarray, coarse: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`sixdtg.baselines.pointnet2.three_nn` for one cloud: (idx (N, k) int64, w (N, k) float32) from a ``cKDTree``."""
    k = min(3, len(coarse))
    d, idx = cKDTree(coarse).query(fine, k=k)
    d, idx = d.reshape(len(fine), k), idx.reshape(len(fine), k)
    w = 1.0 / (d + 1e-8)
    return idx.astype(np.int64), (w / w.sum(-1, keepdims=True)).astype(np.float32)


def geometry_plan(xyz: np.ndarray, levels, n_fp: int) -> dict[str, np.ndarray]:
    """Every neighbourhood a :class:`sixdtg.baselines.pointnet2.PointNet2` of these ``levels`` ([(npoint, radius, nsample, mlp),
    ...]) and ``n_fp`` propagation steps uses on one cloud (N, 3): ``{name: array}`` with the names of
    :func:`plan_keys`. Deterministic for a cloud; stack the items' plans along a new first axis."""
    pts = [np.asarray(xyz, np.float64)]
    plan = {}
    for lvl, (npoint, radius, nsample, *_m) in enumerate(levels):
        idx = fps_numpy(pts[-1], npoint)
        centres = pts[-1][idx]
        plan[f"fps{lvl}"] = idx
        plan[f"ball{lvl}"] = ball_query_numpy(radius, nsample, pts[-1], centres)
        pts.append(centres)
    L = len(levels)
    for j in range(n_fp):
        i = L - 1 - j  # onto stage i from stage i + 1
        plan[f"nn{i}"], plan[f"w{i}"] = three_nn_numpy(pts[i], pts[i + 1])
    return plan
