"""Benchmark metrics of 6DTG, as pure functions over arrays (units: metres, radians).

All poses are ``T_cam_gripper`` (4, 4) in the ACRONYM convention. A grasp's position is its grasp
point (finger-pad centre, :func:`sixdtg.gripper.to_grasp_point`), the counterpart of the grasp centre
that GraspNet-1Billion's translation denotes.

* **Match** (paper, after GraspNet-1Billion): a prediction matches a ground-truth grasp when
  ``||p1 - p2|| <= 0.03`` and ``arccos((trace(R1 R2^T) - 1) / 2) <= 30 deg``, both inclusive, with the
  rotation distance taken as the minimum over the 180-degree flip of the gripper (facts.md section 2).
  GraspNet-1Billion does not handle the flip; we do, so that ground truth scores exactly 1.0.
* **Success Rate@k** (paper): 1 for a triplet if one of its top-k predictions by score matches some
  ground-truth task grasp of the triplet, else 0; averaged over triplets. k = 1, 10 and all.
* **Coverage@k**: the paper's wording ("grasp poses that grasp the task-oriented points, without
  requiring the grasp to be stable") is ambiguous. We define it as the fraction of the top-k
  predictions whose closing region (the box between the fingers at full opening: |x| <= 0.04,
  |y| <= 0.0105, 0.0585 <= z <= 0.1122 in the gripper frame) contains at least one task-oriented point
  of the target for the queried task; averaged over triplets (no prediction: 0). Read as a precision of
  grasp locations, it fits the paper's numbers (facts.md section 1: a scene-wide predictor gets well
  under 1%), whereas a recall reading does not.
* **GT coverage** (Contact-GraspNet): the fraction of a triplet's ground-truth task grasps that have a
  prediction within 2 cm (grasp points, no rotation term), averaged over triplets.
* **Precision** (the paper's two-stage Success Rate): the fraction of a triplet's predictions that
  match a ground-truth task grasp, averaged over triplets with predictions.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from sixdtg import gripper

TH_DIST = 0.03
TH_ANGLE = np.deg2rad(30.0)
GT_COVERAGE_RADIUS = 0.02
TOPK = (1, 10, None)
_EPS = 1e-9
_FLIP = np.diag([-1.0, -1.0, 1.0])
# the closing region of the gripper (between the finger inner faces at full opening), gripper frame
CLOSING_BOX = np.array([[-gripper.FINGER_INNER_X, -gripper.FINGER_HALF_Y, gripper.FINGER_Z[0]],
                        [gripper.FINGER_INNER_X, gripper.FINGER_HALF_Y, gripper.FINGER_Z[1]]])


def rotation_distance(R1: np.ndarray, R2: np.ndarray) -> np.ndarray:
    """(n, m) angle (rad) between rotations R1 (n,3,3) and R2 (m,3,3), minimum over R2's flip."""
    a = R1.reshape(len(R1), 9)
    b = R2.reshape(len(R2), 9)
    bf = (R2 @ _FLIP).reshape(len(R2), 9)
    tr = np.maximum(a @ b.T, a @ bf.T)  # trace(R1 R2^T) = sum of the elementwise product
    return np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))


def match_matrix(pred: np.ndarray, gt: np.ndarray, th_d: float = TH_DIST, th_a: float = TH_ANGLE) -> np.ndarray:
    """(n, m) bool: prediction i matches ground truth j (inclusive thresholds, flip-aware)."""
    if len(pred) == 0 or len(gt) == 0:
        return np.zeros((len(pred), len(gt)), bool)
    pp = gripper.to_grasp_point(pred)[0]
    pg = gripper.to_grasp_point(gt)[0]
    d2 = ((pp[:, None, :] - pg[None, :, :]) ** 2).sum(-1)
    close = d2 <= (th_d + _EPS) ** 2
    out = np.zeros_like(close)
    rows = np.nonzero(close.any(1))[0]
    if len(rows):
        ang = rotation_distance(pred[rows, :3, :3], gt[:, :3, :3])
        out[rows] = close[rows] & (ang <= th_a + _EPS)
    return out


def closing_region_hits(pred: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(n,) bool: some point (P, 3) lies in the closing region of prediction i.

    The gripper-frame coordinates of every point for every prediction are three (P, n) products,
    ``x = p . X_i - t_i . X_i`` (and y, z likewise), so the test is a few BLAS calls per triplet.
    """
    out = np.zeros(len(pred), bool)
    if len(pred) == 0 or len(points) == 0:
        return out
    lo, hi = CLOSING_BOX[0] - _EPS, CLOSING_BOX[1] + _EPS
    t = pred[:, :3, 3]
    inside = None
    for axis in range(3):
        a = pred[:, :3, axis]  # (n, 3) gripper axis in the parent frame
        c = points @ a.T - (t * a).sum(1)  # (P, n) coordinate along that axis
        ok = (c >= lo[axis]) & (c <= hi[axis])
        inside = ok if inside is None else inside & ok
    return inside.any(axis=0)


def triplet_metrics(pred: np.ndarray, scores: np.ndarray, gt: np.ndarray, task_points: np.ndarray) -> dict:
    """Every metric of one triplet. pred (n,4,4), scores (n,), gt (m,4,4), task_points (P,3), all in
    one frame (every metric is invariant to the choice)."""
    order = np.argsort(-scores, kind="stable")
    pred = pred[order]
    m = match_matrix(pred, gt)
    matched = m.any(1)
    cover = closing_region_hits(pred, task_points)
    out = {}
    for k in TOPK:
        name = "all" if k is None else str(k)
        kk = len(pred) if k is None else min(k, len(pred))
        out[f"success_rate@{name}"] = float(matched[:kk].any()) if kk else 0.0
        out[f"coverage@{name}"] = float(cover[:kk].mean()) if kk else 0.0
    out["precision"] = float(matched.mean()) if len(pred) else 0.0
    if len(gt) and len(pred):
        pp = gripper.to_grasp_point(pred)[0]
        pg = gripper.to_grasp_point(gt)[0]
        d, _ = cKDTree(pp).query(pg)
        out["gt_coverage"] = float((d <= GT_COVERAGE_RADIUS + _EPS).mean())
    else:
        out["gt_coverage"] = 0.0
    out["n_pred"] = int(len(pred))
    out["n_gt"] = int(len(gt))
    return out


def naive_success(pred, scores, gt, k=None) -> float:
    """Slow reference of Success Rate@k for one triplet: plain loops, explicit flip."""
    order = sorted(range(len(pred)), key=lambda i: -scores[i])
    if k is not None:
        order = order[:k]
    for i in order:
        for g in gt:
            for G in (g, gripper.flip(g)):
                dp = np.linalg.norm(gripper.to_grasp_point(pred[i])[0][0] - gripper.to_grasp_point(G)[0][0])
                c = (np.trace(pred[i][:3, :3] @ G[:3, :3].T) - 1) / 2
                if dp <= TH_DIST + _EPS and np.arccos(np.clip(c, -1, 1)) <= TH_ANGLE + _EPS:
                    return 1.0
    return 0.0


def bootstrap_ci(values: np.ndarray, n: int = 1000, seed: int = 0, index: np.ndarray | None = None) -> tuple[float, float]:
    """95% percentile interval of the mean over triplets (n resamples, seeded).

    ``index`` (n, len(values)) reuses one set of resamples for several metrics (:func:`resample_index`).
    """
    v = np.asarray(values, dtype=np.float64)
    if len(v) == 0:
        return (0.0, 0.0)
    idx = resample_index(len(v), n, seed) if index is None else index
    means = v[idx].mean(1)
    return float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


def resample_index(n_items: int, n: int = 1000, seed: int = 0) -> np.ndarray:
    """(n, n_items) int32 bootstrap resamples of the items, from ``default_rng(seed)``."""
    return np.random.default_rng(seed).integers(0, n_items, size=(n, n_items), dtype=np.int32)
