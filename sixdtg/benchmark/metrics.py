"""Benchmark metrics of 6DTG, as pure functions over arrays (units: metres, radians).

Two tracks, as in the paper's Table 3 (``docs/benchmark.md``):

**One-stage track** (a method predicts 6-DoF grasps from the cloud). All poses are ``T_cam_gripper``
(4, 4) in the ACRONYM convention. A grasp's position is its grasp point (the finger-pad centre at
0.1034 m along the approach, :func:`sixdtg.gripper.to_grasp_point`). It is not the point that a
GraspNet-1Billion translation denotes (:func:`sixdtg.gripper.to_graspnet` puts that 0.086 m along
the approach, with depth 0.0262 m).

* **Match** (paper, after GraspNet-1Billion): a prediction matches a ground-truth grasp when
  ``||p1 - p2|| <= 0.03`` and ``arccos((trace(R1 R2^T) - 1) / 2) <= 30 deg``, both inclusive, with the
  rotation distance taken as the minimum over the 180-degree flip of the gripper about its approach.
  GraspNet-1Billion does not handle the flip; we do, so that ground truth scores exactly 1.0.
  The **strict** variant (our addition) uses 0.015 m and 15 deg, so that methods the paper's loose
  tolerance cannot separate can still be told apart.
* **Ranking**: predictions are ranked by score, highest first; ties keep the order of the file (a
  stable sort), so the top-k of a file is always the same.
* **Success Rate@k** (paper): 1 for a triplet if one of its top-k predictions matches some ground-truth
  task grasp of the triplet, else 0; averaged over triplets (no prediction: 0). k = 1, 10 and all.
* **Coverage@k**: the paper's wording ("grasp poses that grasp the task-oriented points, without
  requiring the grasp to be stable") is ambiguous. We define it as the fraction of the top-k
  predictions whose closing region (the box between the fingers at full opening: |x| <= 0.0399,
  |y| <= 0.0105, 0.0585 <= z <= 0.1122 in the gripper frame) contains at least one task-oriented point
  of the target for the queried task; averaged over triplets (no prediction: 0). Read as a precision of
  grasp locations, it fits the paper's numbers (a scene-wide predictor gets well under 1%), whereas a
  recall reading does not. The task-oriented points are the asset's surface sample (see the scorer).
* **GT coverage** (Contact-GraspNet): the fraction of a triplet's ground-truth task grasps that have a
  prediction within 2 cm (grasp points, no rotation term), averaged over triplets.
* **Precision**: the fraction of a triplet's predictions that match a ground-truth task grasp, averaged
  over the triplets that have predictions (a triplet without predictions has no precision: ``None``).
* **Physical metrics** (:func:`physical_metrics`): whether the top-ranked predictions would work, by the
  physical verdict (:mod:`sixdtg.verdict`; judged by :mod:`sixdtg.benchmark.physical`): physical SR@1
  and SR@10, and Task-AP. The pose metrics above stay, for comparison with the paper.
* Every pose and box threshold is compared with a slack of ``EPS`` (1e-9 m, or rad for angles).

**Two-stage track** (a method is handed the target's ground-truth stable grasps, the *candidates*, and
assigns each one task class of the vocabulary, or none). The paper's two-stage Success Rate is "the
average grasp task classification precision"; we define, over all (triplet, candidate) pairs:

* a pair assigned class c is **right** when c is one of the candidate's true tasks (a candidate with
  several true tasks is right for any of them); a pair assigned "none" is right when the candidate
  has no task;
* **precision of class c** = right pairs assigned c / pairs assigned c (undefined when none is);
* **micro precision** (the headline, the paper's Success Rate) = right pairs assigned a class / pairs
  assigned a class; **macro precision** = mean of the defined per-class precisions;
* **accuracy** = right pairs / all pairs; **recall** = right pairs assigned a class / pairs whose
  candidate has at least one task.

Every aggregate comes with a 95% bootstrap interval over triplets (ratios are recomputed on each
resample, so a triplet with many candidates weighs more, as in the pooled value).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from sixdtg import gripper
from sixdtg.benchmark import pair_tests

TH_DIST = 0.03
TH_ANGLE = np.deg2rad(30.0)
STRICT_DIST = 0.015
STRICT_ANGLE = np.deg2rad(15.0)
TOLERANCES = {"": (TH_DIST, TH_ANGLE), "strict_": (STRICT_DIST, STRICT_ANGLE)}
"""Metric-name prefix -> (distance m, angle rad) of the match: the paper's, and the strict variant."""
GT_COVERAGE_RADIUS = 0.02
TOPK = (1, 10, None)
EPS = 1e-9
_FLIP = np.diag([-1.0, -1.0, 1.0])
# the closing region of the gripper (between the finger inner faces at full opening), gripper frame
CLOSING_BOX = np.array(
    [
        [-gripper.FINGER_INNER_X, -gripper.FINGER_HALF_Y, gripper.FINGER_Z[0]],
        [gripper.FINGER_INNER_X, gripper.FINGER_HALF_Y, gripper.FINGER_Z[1]],
    ]
)
BOX_CENTRE = CLOSING_BOX.mean(0)
_LO, _HI = CLOSING_BOX[0] - EPS, CLOSING_BOX[1] + EPS
"""The closing box's bounds as every box test compares them (inclusive, grown by ``EPS``)."""
ONE_STAGE_METRICS = (
    tuple(f"{p}success_rate@{'all' if k is None else k}" for p in TOLERANCES for k in TOPK)
    + tuple(f"coverage@{'all' if k is None else k}" for k in TOPK)
    + ("gt_coverage", "precision", "strict_precision")
)
"""The pose-match metrics of the one-stage track (the paper's protocol)."""
PHYSICAL_TOP = 50
"""Only a triplet's top 50 predictions are judged physically (Task-AP's largest k)."""
PHYSICAL_TOPK = (1, 10)
PHYSICAL_METRICS = tuple(f"physical_success_rate@{k}" for k in PHYSICAL_TOPK) + ("task_ap",)
"""The physical metrics of the one-stage track (:func:`physical_metrics`)."""


def rank_order(scores: np.ndarray) -> np.ndarray:
    """The ranking of a triplet's predictions: their indices by score, highest first; equal scores keep
    their order in the file (a stable sort), so the top-k of a file is always the same set."""
    return np.argsort(-np.asarray(scores, np.float64), kind="stable")


def physical_metrics(success: np.ndarray, holds: np.ndarray, top: int = PHYSICAL_TOP) -> dict:
    """The physical metrics of one triplet from the verdicts of its ranked predictions.

    success : (n,) bool, ranked prediction j holds at ``MU_SUCCESS``; holds : (M, n) bool, it holds at
    the m-th friction coefficient of the verdict's list; n <= ``top``, best first. A triplet with
    fewer than k predictions counts the missing ones as failures.

    * ``physical_success_rate@k`` (k = 1, 10): 1 when one of the top-k holds at ``MU_SUCCESS``, else 0.
    * ``task_ap``: the mean over the M coefficients and k = 1..``top`` of precision@k, the number of the
      top-k that hold at that coefficient divided by k (GraspNet's AP, with the task in the verdict).
      Summed exactly (:func:`math.fsum`), so it does not depend on the machine.
    """
    success = np.asarray(success, bool)[:top]
    holds = np.atleast_2d(np.asarray(holds, bool))[:, :top]
    out: dict[str, float | int | None] = {f"physical_success_rate@{k}": float(success[:k].any()) for k in PHYSICAL_TOPK}
    padded = np.zeros((len(holds), top), np.int64)
    padded[:, : holds.shape[1]] = holds
    precision = np.cumsum(padded, axis=1) / np.arange(1, top + 1, dtype=np.float64)
    out["task_ap"] = math.fsum(precision.ravel().tolist()) / precision.size if precision.size else 0.0
    return out


# --- one-stage: reference (dense) implementations -----------------------------------------------


def rotation_distance(R1: np.ndarray, R2: np.ndarray) -> np.ndarray:
    """(n, m) angle (rad) between rotations R1 (n,3,3) and R2 (m,3,3), minimum over R2's flip."""
    a = R1.reshape(len(R1), 9)
    b = R2.reshape(len(R2), 9)
    bf = (R2 @ _FLIP).reshape(len(R2), 9)
    tr = np.maximum(a @ b.T, a @ bf.T)  # trace(R1 R2^T) = sum of the elementwise product
    return np.arccos(np.clip((tr - 1.0) / 2.0, -1.0, 1.0))


def match_matrix(pred: np.ndarray, gt: np.ndarray, th_d: float = TH_DIST, th_a: float = TH_ANGLE) -> np.ndarray:
    """(n, m) bool: prediction i matches ground truth j (inclusive thresholds, flip-aware). Dense: the
    reference that :func:`matched` is tested against."""
    if len(pred) == 0 or len(gt) == 0:
        return np.zeros((len(pred), len(gt)), bool)
    pp = gripper.to_grasp_point(pred)[0]
    pg = gripper.to_grasp_point(gt)[0]
    d2 = ((pp[:, None, :] - pg[None, :, :]) ** 2).sum(-1)
    close = d2 <= (th_d + EPS) ** 2
    out = np.zeros_like(close)
    rows = np.nonzero(close.any(1))[0]
    if len(rows):
        ang = rotation_distance(pred[rows, :3, :3], gt[:, :3, :3])
        out[rows] = close[rows] & (ang <= th_a + EPS)
    return out


def closing_region_hits_dense(pred: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(n,) bool: some point (P, 3) lies in the closing region of prediction i. Dense (P, n) test: the
    reference that :func:`closing_region_hits` is tested against."""
    out = np.zeros(len(pred), bool)
    if len(pred) == 0 or len(points) == 0:
        return out
    lo, hi = _LO, _HI
    t = pred[:, :3, 3]
    inside = np.ones((len(points), len(pred)), bool)
    for axis in range(3):
        a = pred[:, :3, axis]  # (n, 3) gripper axis in the parent frame
        c = points @ a.T - (t * a).sum(1)  # (P, n) coordinate along that axis
        inside &= (c >= lo[axis]) & (c <= hi[axis])
    return np.asarray(inside.any(axis=0), bool)


# --- one-stage: fast implementations ------------------------------------------------------------


def grasp_points(T: np.ndarray) -> np.ndarray:
    """(n, 3) grasp points of (n, 4, 4) poses, elementwise (no BLAS: the same bits on every machine)."""
    return T[:, :3, 3] + gripper.GRIPPER_DEPTH * T[:, :3, 2]


def pair_distance(a: np.ndarray, b: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """(k,) distances ``||a[i] - b[j]||`` as every path of the scorer computes them:
    ``sqrt(dx * dx + dy * dy + dz * dz)``, summed in that order."""
    d = np.take(a, i, axis=0) - np.take(b, j, axis=0)
    return np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2])


def gt_covered(
    gt_points: np.ndarray,
    pred_points: np.ndarray,
    radius: float = GT_COVERAGE_RADIUS,
    *,
    pred_tree: cKDTree | None = None,
) -> np.ndarray:
    """(m,) bool: ground-truth grasp point j has a predicted grasp point within ``radius`` (inclusive,
    by :func:`pair_distance`). The KD-tree's nearest distance decides every point except the few
    within 1 nm of the radius, which are decided again over all predictions."""
    out = np.zeros(len(gt_points), bool)
    if len(gt_points) == 0 or len(pred_points) == 0:
        return out
    tree = cKDTree(pred_points) if pred_tree is None else pred_tree
    r = radius + EPS
    d, _ = tree.query(gt_points)
    out = d <= r
    near = np.flatnonzero(np.abs(d - r) <= 1e-9)
    for q in near:  # almost never any
        out[q] = bool(
            (
                pair_distance(
                    gt_points[q : q + 1], pred_points, np.zeros(len(pred_points), np.int64), np.arange(len(pred_points))
                )
                <= r
            ).any()
        )
    return out


def matched(
    pred: np.ndarray, gt: np.ndarray, tolerances: dict = TOLERANCES, *, pred_tree: cKDTree | None = None
) -> dict:
    """``{prefix: (n,) bool}``: prediction i matches some ground-truth grasp under each tolerance
    ``(distance m, angle rad)`` (inclusive, flip-aware). pred (n,4,4), gt (m,4,4) in one frame.
    ``pred_tree`` is a KD-tree over the predictions' grasp points, when the caller has one.

    The close pairs of grasp points come from a KD-tree join at the largest distance (with their
    distances); the angle of a pair follows from the elementwise products of the two rotations: with
    ``a`` the sum over the first two columns and ``c`` over the approach column, ``trace(R1 R2^T) = a +
    c`` and, for R2 flipped about its approach, ``-a + c``; the smaller angle is at most the threshold
    when ``(|a| + c - 1) / 2 >= cos(threshold)`` (arccos is decreasing, so no arccos is taken). The
    distance of a pair is :func:`pair_distance` (the KD-tree only proposes the pairs). Every sum is
    written out in a fixed order, so the decisions do not depend on BLAS, SIMD or the KD-tree's own
    arithmetic, and :func:`sixdtg.benchmark.pair_tests.match` makes the same ones.
    """
    out = {k: np.zeros(len(pred), bool) for k in tolerances}
    if len(pred) == 0 or len(gt) == 0:
        return out
    gp, gg = grasp_points(pred), grasp_points(gt)
    tree = cKDTree(gp) if pred_tree is None else pred_tree
    reach = pair_tests.outward(max(d for d, _ in tolerances.values()) + EPS)  # a superset of the close pairs
    sp = tree.sparse_distance_matrix(cKDTree(gg), reach, output_type="ndarray")
    if len(sp) == 0:
        return out
    i, j = sp["i"], sp["j"]
    d = pair_distance(gp, gg, i, j)
    r = np.take(np.ascontiguousarray(pred[:, :3, :3]).reshape(-1, 9), i, axis=0)
    r *= np.take(np.ascontiguousarray(gt[:, :3, :3]).reshape(-1, 9), j, axis=0)
    a = r[:, 0] + r[:, 1] + r[:, 3] + r[:, 4] + r[:, 6] + r[:, 7]  # row-major entries of the first two columns
    c = r[:, 2] + r[:, 5] + r[:, 8]  # ... and of the approach column
    cos = (np.abs(a) + c - 1.0) / 2.0
    for k, (th_d, th_a) in tolerances.items():
        ok = (d <= th_d + EPS) & (cos >= math.cos(th_a + EPS))  # the C library's cosine: the same on every machine
        out[k][i[ok]] = True
    return out


_BOX_HALF = (CLOSING_BOX[1] - CLOSING_BOX[0]) / 2 + EPS
BOX_RADIUS = pair_tests.outward(float(np.sqrt((_BOX_HALF**2).sum())))
"""Metres: a point farther than this from the centre of the (tolerance-grown) closing box is outside it."""
_SURE_MARGIN = 2e-6
"""Metres: float32 coordinates (about 1e-8 m off at object scale) decide every point farther than this
from a face of the box; the rest are decided again in float64."""


def in_box(R: np.ndarray, t: np.ndarray, points: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
    """(k,) bool, exact in float64: point j[q] lies in the closing region of prediction i[q] (rotation
    R, translation t). Elementwise, in a fixed order: the same bits on every machine."""
    d = np.take(points, j, axis=0) - np.take(t, i, axis=0)
    Ri = np.take(R, i, axis=0)
    ok = np.ones(len(d), bool)
    for k in (1, 2, 0):  # thinnest axis first
        loc = d[:, 0] * Ri[:, 0, k] + d[:, 1] * Ri[:, 1, k] + d[:, 2] * Ri[:, 2, k]
        ok &= (loc >= _LO[k]) & (loc <= _HI[k])
    return ok


def closing_region_hits_full(pred: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The box test of every (point, prediction) pair: three float32 (P, n) products, thinnest axis
    first. A pair inside the box shrunk by ``_SURE_MARGIN`` is a hit; a pair inside the grown box but
    not the shrunk one (a point within a few micrometres of a face) is decided again in float64, so
    neither float32 rounding nor the BLAS kernel ever changes the result."""
    R, t = pred[:, :3, :3], pred[:, :3, 3]
    p32 = points.astype(np.float32)

    def distance(k: int) -> np.ndarray:  # (P, n) float32 |coordinate along axis k - box centre|
        a = R[:, :, k]
        c = p32 @ a.T.astype(np.float32)
        c -= ((t * a).sum(1) + BOX_CENTRE[k]).astype(np.float32)
        return np.abs(c, out=c)

    c = distance(1)  # y (2.1 cm), then z (5.4 cm), then x (8 cm): thinnest first
    sure, maybe = c <= np.float32(_BOX_HALF[1] - _SURE_MARGIN), c <= np.float32(_BOX_HALF[1] + _SURE_MARGIN)
    for k in (2, 0):
        c = distance(k)
        sure &= c <= np.float32(_BOX_HALF[k] - _SURE_MARGIN)
        maybe &= c <= np.float32(_BOX_HALF[k] + _SURE_MARGIN)
    out = np.asarray(sure.any(0), bool)
    # a prediction without a sure hit whose grown box holds a point: its pairs in the grown box are the
    # undecided ones (almost never any, so reduce first and look at those columns only)
    cand = np.flatnonzero(maybe.any(0) & ~out)
    if len(cand):
        j, ic = np.nonzero(maybe[:, cand])
        i = cand[ic]
        out[i[in_box(R, t, points, i, j)]] = True
    return out


def closing_region_hits(pred: np.ndarray, points: np.ndarray, *, tree: cKDTree | None = None) -> np.ndarray:
    """(n,) bool: some point (P, 3) lies in the closing region of prediction i (n, 4, 4); the same
    answer as :func:`closing_region_hits_dense`, faster. ``tree`` is a KD-tree over ``points`` (the
    scorer keeps one per asset and task).

    1. The point nearest to each box centre (KD-tree): a prediction with none within the box's
       circumradius holds no point (a miss); one whose nearest point is inside the box (exact float64
       test) is a hit. This decides about two thirds of realistic predictions.
    2. The rest get the full test over every point (:func:`closing_region_hits_full`).

    Every decision is exact, whichever path takes it, so the result does not depend on the KD-tree's
    tie-breaking, the BLAS kernel or the SIMD level.
    """
    out = np.zeros(len(pred), bool)
    if len(pred) == 0 or len(points) == 0:
        return out
    R, t = np.ascontiguousarray(pred[:, :3, :3]), np.ascontiguousarray(pred[:, :3, 3])
    centre = t + R[:, :, 0] * BOX_CENTRE[0] + R[:, :, 1] * BOX_CENTRE[1] + R[:, :, 2] * BOX_CENTRE[2]
    tree = cKDTree(points) if tree is None else tree
    dist, j = tree.query(centre, k=1, distance_upper_bound=BOX_RADIUS)
    near = np.flatnonzero(np.isfinite(dist))
    out[near[in_box(R, t, points, near, j[near])]] = True
    rest = near[~out[near]]
    if len(rest):
        out[rest] = closing_region_hits_full(pred[rest], points)
    return out


def triplet_metrics(
    pred: np.ndarray,
    scores: np.ndarray,
    gt: np.ndarray,
    task_points: np.ndarray,
    *,
    points_tree: cKDTree | None = None,
    chunks: tuple | None = None,
    compiled: bool = False,
) -> dict:
    """Every one-stage metric of one triplet. pred (n,4,4), scores (n,), gt (m,4,4), task_points (P,3),
    all in one frame (every metric is invariant to the choice); ``points_tree`` an optional KD-tree over
    ``task_points`` (numpy path), ``chunks`` their :func:`sixdtg.benchmark.pair_tests.chunked` order
    (compiled path). ``precision`` and ``strict_precision`` are None when there is no prediction.

    ``compiled``: the pair tests run in :mod:`sixdtg.benchmark.pair_tests` (numba) rather than numpy; both
    make the same decisions (the kernels' docstring says why), so the metrics do not depend on which
    runs."""
    order = rank_order(scores)
    pred = np.asarray(pred, np.float64)[order]
    n = len(pred)
    gt = np.asarray(gt, np.float64)
    if compiled:  # the same decisions, compiled (sixdtg.benchmark.pair_tests)
        m, cover, gcov = pair_tests_compiled(pred, gt, task_points, chunks)
    else:
        pred_tree = cKDTree(grasp_points(pred)) if n else None
        m = matched(pred, gt, pred_tree=pred_tree)
        cover = closing_region_hits(pred, task_points, tree=points_tree)
        gcov = gt_covered(grasp_points(gt), grasp_points(pred), pred_tree=pred_tree) if len(gt) and n else None
    out: dict[str, float | int | None] = {}
    first = {p: (int(np.argmax(m[p])) if m[p].any() else n) for p in TOLERANCES}  # rank of the first match
    hits = np.cumsum(cover)  # covering predictions among the top k: hits[k - 1]
    for k in TOPK:
        name = "all" if k is None else str(k)
        kk = n if k is None else min(k, n)
        for p in TOLERANCES:
            out[f"{p}success_rate@{name}"] = float(first[p] < kk)
        out[f"coverage@{name}"] = float(hits[kk - 1] / kk) if kk else 0.0
    for p in TOLERANCES:
        out[f"{p}precision"] = float(np.count_nonzero(m[p]) / n) if n else None
    out["gt_coverage"] = float(gcov.mean()) if len(gt) and n else 0.0
    out["n_pred"] = int(n)
    out["n_gt"] = int(len(gt))
    return out


_TH_D = np.array([d + EPS for d, _ in TOLERANCES.values()])
_COS_TH = np.array([math.cos(a + EPS) for _, a in TOLERANCES.values()])
"""The match thresholds per tolerance, as :func:`matched` compares them (distance, rotation cosine)."""


def pair_tests_compiled(pred: np.ndarray, gt: np.ndarray, task_points: np.ndarray, chunks: tuple | None):
    """(matched per tolerance, covering (n,), GT covered (m,)) by the compiled kernels."""
    n = len(pred)
    gp, gg = grasp_points(pred), grasp_points(gt)
    rows = pair_tests.match(gp, pred[:, :3, :3].reshape(n, 9), gg, gt[:, :3, :3].reshape(len(gt), 9), _TH_D, _COS_TH)
    m = {p: rows[k] for k, p in enumerate(TOLERANCES)}
    if chunks is None:
        chunks = pair_tests.chunked(task_points)
    cover = pair_tests.box_hits(pred[:, :3, :3], pred[:, :3, 3], chunks, _LO, _HI)
    return m, cover, pair_tests.covered(gg, gp, GT_COVERAGE_RADIUS + EPS)


def naive_success(pred, scores, gt, k=None, th_d: float = TH_DIST, th_a: float = TH_ANGLE) -> float:
    """Slow reference of Success Rate@k for one triplet: plain loops, explicit flip."""
    order = sorted(range(len(pred)), key=lambda i: -scores[i])
    if k is not None:
        order = order[:k]
    for i in order:
        for g in gt:
            for G in (g, gripper.flip(g)):
                dp = np.linalg.norm(gripper.to_grasp_point(pred[i])[0][0] - gripper.to_grasp_point(G)[0][0])
                c = (np.trace(pred[i][:3, :3] @ G[:3, :3].T) - 1) / 2
                if dp <= th_d + EPS and np.arccos(np.clip(c, -1, 1)) <= th_a + EPS:
                    return 1.0
    return 0.0


# --- two-stage: task classification of the given candidates --------------------------------------

NONE_LABEL = -1
"""The label of a candidate assigned no task."""


def classification_counts(labels: np.ndarray, task_mask: np.ndarray, n_classes: int) -> np.ndarray:
    """Counts of one triplet, (2 * n_classes + 4,) int64:
    ``[assigned_c for c] + [right_c for c] + [n_pairs, n_labelled, right_none, assigned_none]``.

    labels (S,) int, a class id in [0, n_classes) or NONE_LABEL; task_mask (S,) uint8 true task bits."""
    labels = np.asarray(labels, np.int64)
    mask = np.asarray(task_mask, np.int64)
    cls = labels >= 0
    right = cls & (((mask >> np.where(cls, labels, 0)) & 1) == 1)
    out = np.zeros(2 * n_classes + 4, np.int64)
    out[:n_classes] = np.bincount(labels[cls], minlength=n_classes)[:n_classes]
    out[n_classes : 2 * n_classes] = np.bincount(labels[right], minlength=n_classes)[:n_classes]
    out[2 * n_classes :] = [len(labels), int((mask != 0).sum()), int((~cls & (mask == 0)).sum()), int((~cls).sum())]
    return out


def classification_metrics(counts: np.ndarray, n_classes: int) -> dict:
    """Pooled two-stage metrics from summed counts (:func:`classification_counts`), (..., K) -> dict of
    (...) float arrays; NaN where undefined (no pair assigned a class, no labelled candidate)."""
    counts = np.asarray(counts, np.float64)
    assigned, right = counts[..., :n_classes], counts[..., n_classes : 2 * n_classes]
    n, labelled, right_none = counts[..., 2 * n_classes], counts[..., 2 * n_classes + 1], counts[..., 2 * n_classes + 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        per_class = np.where(assigned > 0, right / assigned, np.nan)
        tot_a, tot_r = assigned.sum(-1), right.sum(-1)
        defined = (assigned > 0).sum(-1)
        macro = np.where(defined > 0, np.nansum(per_class, axis=-1) / np.maximum(defined, 1), np.nan)
        return {
            "precision": np.where(tot_a > 0, tot_r / tot_a, np.nan),
            "precision_macro": macro,
            "accuracy": np.where(n > 0, (tot_r + right_none) / n, np.nan),
            "recall": np.where(labelled > 0, tot_r / labelled, np.nan),
            "per_class": per_class,
        }


def random_classifier_expectation(task_masks: list, n_classes: int) -> dict:
    """Expected two-stage metrics of a classifier that draws a class uniformly from all ``n_classes``
    for every candidate (the paper's Random), from the candidates' true task masks (one (S_i,) array
    per triplet). A pair is right with probability popcount(mask) / n_classes, so the expected micro
    precision (and accuracy, since Random never says none) is the mean popcount over pairs / n_classes,
    and class c's precision is the share of pairs whose candidate has task c."""
    m = np.concatenate([np.asarray(x, np.int64) for x in task_masks]) if task_masks else np.zeros(0, np.int64)
    if len(m) == 0:
        return {"precision": float("nan"), "precision_macro": float("nan"), "labelled_share": float("nan")}
    bits = (m[:, None] >> np.arange(n_classes)) & 1
    share = bits.mean(0)
    return {
        "precision": float(bits.sum(1).mean() / n_classes),
        "accuracy": float(bits.sum(1).mean() / n_classes),
        "precision_macro": float(share.mean()),
        "labelled_share": float((m != 0).mean()),
        "labelled_share_over_classes": float((m != 0).mean() / n_classes),
        "per_class": share.tolist(),
    }


# --- bootstrap ------------------------------------------------------------------------------------


def bootstrap_ci(
    values: np.ndarray, n: int = 1000, seed: int = 0, index: np.ndarray | None = None
) -> tuple[float, float]:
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


def resample_weights(index: np.ndarray) -> np.ndarray:
    """(n, n_items) float64: how often each item is drawn in each resample of ``index`` (n, n_items), so
    that pooled sums over a resample are one matrix product ``weights @ per_item``."""
    n, k = index.shape
    w = np.zeros((n, k), np.float64)
    np.add.at(w, (np.repeat(np.arange(n), k), index.ravel()), 1.0)
    return w
