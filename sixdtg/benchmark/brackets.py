"""Bracketing rows of the one-stage track, computed by the toolkit on any dataset: what a submission of
each kind scores, so that every learned result can be read against them.

* ``ground-truth`` (the upper bound): each triplet's ground-truth task grasps, ranked by their physical
  verdict (:func:`oracle_order`: the upper bound knows the scene), the best ``n`` of them, with scores
  that follow the ranking.
* ``task-points`` (what location alone earns): ``n`` grasps per triplet whose grasp points are drawn
  (with replacement) from the target's task-oriented points for the queried task (the asset's surface
  sample), each with a uniformly random rotation.
* ``jitter`` (what the pose rule lets through): ``n`` ground-truth task grasps of the triplet (drawn with
  replacement), each moved at random inside the paper's tolerance: its grasp point by a displacement
  uniform in the ball of radius ``JITTER_FRACTION`` x 3 cm, its rotation by an angle uniform in
  ``[0, JITTER_FRACTION x 30 deg)`` about a uniformly random axis. Every one still matches the grasp it
  came from, so its pose-match scores are the upper bound's; its physical scores show how many of those
  matches would work.
* ``uniform`` (the floor): ``n`` grasps per triplet with uniformly random rotations and grasp points
  uniform in the axis-aligned box (world frame) of the grasp points of every stable grasp of the scene,
  the region where grasps of any object of the scene lie.

Rotations are uniform on SO(3) (``scipy.spatial.transform.Rotation.random``). The generator of triplet
i is ``default_rng([seed, i, stream])`` with one stream per kind, so rows are reproducible and
independent of the order of the triplets. Scores are uniform random (the order of the top-k is random), except the upper bound's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from sixdtg import gripper, seeds
from sixdtg.benchmark.metrics import TH_ANGLE, TH_DIST
from sixdtg.benchmark.physical import judge_triplet
from sixdtg.benchmark.predictions import write_predictions
from sixdtg.benchmark.results import write_result
from sixdtg.benchmark.scorer import score
from sixdtg.benchmark.truth import GroundTruth, dataset_hash, ground_truth
from sixdtg.dataset import open_dataset
from sixdtg.errors import InputError
from sixdtg.verdict import MU_SUCCESS

KINDS = ("ground-truth", "jitter", "task-points", "uniform")
METHOD_NAMES = {
    "ground-truth": "bracket: ground truth (upper bound)",
    "jitter": "bracket: ground truth jittered inside the paper tolerance",
    "task-points": "bracket: random orientation at the task points",
    "uniform": "bracket: uniform random poses (floor)",
}
N_GRASPS = 100
"""Grasps per triplet: the one-stage board flags submissions with more."""
JITTER_FRACTION = 0.99
"""The jitter bracket moves grasps by at most this share of the paper's tolerances (3 cm, 30 deg), clear of
their edges."""


def _jitter(T: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(n, 4, 4) the grasps T moved inside the paper's tolerance about their grasp points (see the module)."""
    n = len(T)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d *= (TH_DIST * JITTER_FRACTION * rng.random(n) ** (1 / 3))[:, None]
    axis = rng.normal(size=(n, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = TH_ANGLE * JITTER_FRACTION * rng.random(n)
    R = T[:, :3, :3] @ Rotation.from_rotvec(axis * angle[:, None]).as_matrix()
    out = np.tile(np.eye(4), (n, 1, 1))
    out[:, :3, :3] = R
    out[:, :3, 3] = gripper.to_grasp_point(T)[0] + d - gripper.GRIPPER_DEPTH * R[:, :, 2]
    return out


def _poses(points: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(n, 4, 4) grasps with uniformly random rotations whose grasp points are ``points`` (n, 3)."""
    R = Rotation.random(len(points), random_state=rng).as_matrix() if len(points) else np.zeros((0, 3, 3))
    T = np.tile(np.eye(4), (len(points), 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = points - gripper.GRIPPER_DEPTH * R[:, :, 2]
    return T


def triplet_grasps(ctx: GroundTruth, i: int, kind: str, n: int = N_GRASPS, seed: int = 0) -> np.ndarray:
    """(<= n, 4, 4) T_cam_gripper: the bracketing grasps of one kind for triplet i."""
    if kind not in KINDS:
        raise InputError(f"unknown bracketing row {kind!r}; valid: {', '.join(KINDS)}")
    rng = np.random.default_rng([seed, i, seeds.BRACKET_STREAMS[kind]])
    gt, pts = ground_truth(ctx, i)
    if kind == "ground-truth":
        return gt[oracle_order(ctx, i, gt, rng)[:n]]
    if kind == "jitter":
        return _jitter(gt[rng.integers(0, len(gt), n)], rng) if len(gt) else np.zeros((0, 4, 4))
    if kind == "task-points":
        return _poses(pts[rng.integers(0, len(pts), n)], rng) if len(pts) else np.zeros((0, 4, 4))
    t = ctx.ds.table
    sc = ctx.scene(int(t["scene_index"][i]))
    gp = gripper.to_grasp_point(sc["grasp_pose"].astype(np.float64))[0] if len(sc["grasp_pose"]) else np.zeros((1, 3))
    lo, hi = gp.min(0), gp.max(0)
    T_cw = np.linalg.inv(ctx.camera(int(t["view_index"][i])))
    return T_cw @ _poses(lo + (hi - lo) * rng.random((n, 3)), rng)


def oracle_order(ctx: GroundTruth, i: int, gt: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """The ground-truth grasps ``gt`` (m, 4, 4) T_cam_gripper of triplet i, best first by their physical
    verdict as the scorer will see them (float32, as a predictions file stores them): the grasps that
    work at ``MU_SUCCESS`` first, by quality (the smallest mu that holds), then the rest; ties in a seeded
    random order. The upper bound knows the scene, so it can rank as the verdict does."""
    if not len(gt):
        return np.zeros(0, np.int64)
    stored = gt.astype(np.float32).astype(np.float64)
    v = judge_triplet(ctx, i, stored, np.arange(len(gt)))
    works = v.holds(MU_SUCCESS)
    quality = np.where(works, v.quality, np.inf)
    return np.lexsort((rng.random(len(gt)), quality, ~works))


def write_bracket(dataset, kind: str, out, *, split: str = "test", n: int = N_GRASPS, seed: int = 0) -> Path:
    """Write one bracketing row's predictions file (format ``sixdtg-predictions``) for a split."""
    ds = open_dataset(dataset) if not hasattr(dataset, "table") else dataset
    ctx = GroundTruth(ds)
    idx = ds.split_indices(split)
    T, S = {}, {}
    for i in idx[np.argsort(ds.table["scene_index"][idx], kind="stable")]:  # each scene shard read once
        g = triplet_grasps(ctx, int(i), kind, n, seed)
        T[int(i)] = g
        if kind == "ground-truth":  # ranked best first
            S[int(i)] = np.linspace(1.0, 0.0, len(g), endpoint=False) if len(g) else np.zeros(0)
        else:
            S[int(i)] = np.random.default_rng([seed, int(i), seeds.BRACKET_STREAMS[kind], 1]).random(len(g))
    ids = ds.ids
    return write_predictions(
        out,
        triplet_ids=[ids[i] for i in idx],
        transforms=[T[int(i)] for i in idx],
        scores=[S[int(i)] for i in idx],
        dataset_hash=dataset_hash(ds),
        split=split,
        method=METHOD_NAMES[kind],
    )


def run_brackets(
    dataset, out_dir, *, split: str = "test", n: int = N_GRASPS, seed: int = 0, kinds=KINDS, bootstrap: int = 1000
) -> list[tuple[str, Path, dict]]:
    """Write and score every bracketing row: ``[(kind, predictions path, result), ...]``; the files are
    ``<out_dir>/<kind>-<split>.h5`` and the results ``<kind>-<split>.json`` beside them."""
    ds = open_dataset(dataset)
    out_dir = Path(out_dir)
    rows = []
    for kind in kinds:
        path = write_bracket(ds, kind, out_dir / f"{kind}-{split}.h5", split=split, n=n, seed=seed)
        r = score(path, ds, bootstrap=bootstrap)
        write_result(r, path.with_suffix(".json"))
        rows.append((kind, path, r))
    return rows
