"""The one-stage metrics and the scorer on the small dataset's test split: ground truth scores exactly one,
the tolerances are inclusive and sharp, the fast paths equal the dense references, the work split and the
workers change nothing, and a committed submission scores to its golden numbers."""

import json
from pathlib import Path

import numpy as np
import pytest
from helpers.submissions import write_submission
from scipy.spatial.transform import Rotation

from sixdtg import gripper
from sixdtg.benchmark import metrics as M
from sixdtg.benchmark.scorer import score
from sixdtg.benchmark.truth import GroundTruth, ground_truth


def _score(tmp_path, ds, truth, make, name="p.h5"):
    """Score a submission whose grasps for each triplet are ``make(ground-truth poses)`` = (poses, scores)."""
    ids = [t[0] for t in truth]
    T, S = [], []
    for _tid, gt, _pts in truth:
        t, s = make(gt)
        T.append(t)
        S.append(s)
    p = write_submission(tmp_path / name, ds, ids, T, S)
    return score(p, ds, bootstrap=200)


def _perturb(g, dist, deg):
    """Move every grasp point by ``dist`` and rotate by ``deg`` about an axis through the grasp point."""
    rng = np.random.default_rng(0)
    out = g.copy()
    for i in range(len(g)):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        R = Rotation.from_rotvec(np.deg2rad(deg) * axis).as_matrix()
        p = gripper.to_grasp_point(g[i])[0][0]
        T = g[i].copy()
        T[:3, :3] = R @ g[i][:3, :3]
        T[:3, 3] = p + dist * d - gripper.GRIPPER_DEPTH * T[:3, 2]
        out[i] = T
    return out


def test_ground_truth_scores_exactly_one_and_so_does_its_flip(tmp_path, ds, truth):
    """Submitting the ground truth, or its 180-degree flip about the approach, scores 1 on every metric."""
    r = _score(tmp_path, ds, truth, lambda g: (g, np.ones(len(g))))
    assert r["metrics"]["success_rate@1"]["mean"] == 1.0
    assert r["metrics"]["success_rate@all"]["mean"] == 1.0
    assert r["metrics"]["precision"]["mean"] == 1.0
    assert r["metrics"]["coverage@all"]["mean"] == 1.0
    r = _score(tmp_path, ds, truth, lambda g: (gripper.flip(g), np.ones(len(g))), "f.h5")
    assert r["metrics"]["success_rate@1"]["mean"] == 1.0 and r["metrics"]["precision"]["mean"] == 1.0


def test_thresholds_are_inclusive_and_sharp(tmp_path, ds, truth):
    """A grasp just inside 3 cm / 30 deg of a ground-truth grasp matches it and one just outside does not."""
    one = [(t, g[:1], p) for t, g, p in truth]
    inside = _score(tmp_path, ds, one, lambda g: (_perturb(g, 0.029, 29.0), np.ones(1)), "in.h5")
    assert inside["metrics"]["success_rate@1"]["mean"] == 1.0
    # just outside, against the single ground-truth grasp it came from
    t_out = [(t, g[:1], p) for t, g, p in one]
    dist_out = _score(tmp_path, ds, t_out, lambda g: (_perturb(g, 0.031, 0.0), np.ones(1)), "d.h5")
    ang_out = _score(tmp_path, ds, t_out, lambda g: (_perturb(g, 0.0, 31.0), np.ones(1)), "a.h5")
    # other ground-truth grasps of the triplet may still be near: compare with a direct check
    for r in (dist_out, ang_out):
        assert r["metrics"]["success_rate@1"]["mean"] < 1.0
    g = truth[0][1][:1]
    assert M.match_matrix(_perturb(g, 0.031, 0), g).sum() == 0
    assert M.match_matrix(_perturb(g, 0.0, 31.0), g).sum() == 0
    assert M.match_matrix(_perturb(g, 0.03 - 1e-7, 30.0 - 1e-5), g).sum() == 1


def test_other_task_ground_truth_scores_lower(tmp_path, ds, truth):
    """The ground truth of another task of the same object and view scores well below the queried task's."""
    ctx = GroundTruth(ds)
    by_id = {t[0]: t for t in truth}
    swapped = []
    for i in ds.split_indices("test"):
        tid = ds.ids[i]
        others = [
            j
            for j in range(len(ds))
            if j != i
            and ds.table["view_index"][j] == ds.table["view_index"][i]
            and ds.table["object"][j] == ds.table["object"][i]
            and ds.table["task"][j] != ds.table["task"][i]
        ]
        other = ground_truth(ctx, others[0])[0][:200] if others else np.zeros((0, 4, 4))
        swapped.append((tid, other, by_id[tid][2]))
    right = _score(tmp_path, ds, truth, lambda g: (g, np.ones(len(g))), "r.h5")
    wrong = _score(tmp_path, ds, swapped, lambda g: (g, np.ones(len(g))), "w.h5")
    assert wrong["metrics"]["success_rate@1"]["mean"] < right["metrics"]["success_rate@1"]["mean"] - 0.2
    assert wrong["metrics"]["coverage@all"]["mean"] < 0.9


def test_empty_submission_scores_zero(tmp_path, ds, truth):
    """No predictions at all: every metric is 0 except precision, which is undefined (None)."""
    r = _score(tmp_path, ds, truth, lambda g: (np.zeros((0, 4, 4)), np.zeros(0)), "e.h5")
    # precision is not defined without predictions (None), every other metric is 0
    assert r["metrics"]["precision"]["mean"] is None and r["metrics"]["strict_precision"]["mean"] is None
    assert all(v["mean"] == 0.0 for k, v in r["metrics"].items() if not k.endswith("precision"))
    assert r["grasps_per_triplet"] == {"mean": 0.0, "max": 0}


def test_strict_tolerance_separates_what_the_loose_one_cannot(tmp_path, ds, truth):
    """Grasps 2 cm / 20 deg off pass the loose tolerance and fail the strict 1.5 cm / 15 deg one."""
    one = [(t, g[:1], p) for t, g, p in truth]
    r = _score(tmp_path, ds, one, lambda g: (_perturb(g, 0.02, 20.0), np.ones(1)), "s.h5")
    m = r["metrics"]
    assert m["success_rate@1"]["mean"] == 1.0 and m["precision"]["mean"] == 1.0
    # 2 cm / 20 deg from its only ground-truth grasp: outside 1.5 cm / 15 deg (unless another grasp is near)
    assert m["strict_success_rate@1"]["mean"] < 0.5 and m["strict_precision"]["mean"] < 0.5
    r = _score(tmp_path, ds, one, lambda g: (_perturb(g, 0.014, 14.0), np.ones(1)), "s2.h5")
    assert r["metrics"]["strict_success_rate@1"]["mean"] == 1.0
    assert r["tolerances"]["strict"] == {"distance_m": 0.015, "angle_deg": pytest.approx(15.0)}


def test_order_does_not_matter(tmp_path, ds, truth):
    """Reordering the triplets and shuffling each triplet's grasps with their scores leaves the metrics."""
    rng = np.random.default_rng(3)
    noisy = [(t, _perturb(g, 0.02, 20.0)[:50], p) for t, g, p in truth]

    def make(g):
        return g, np.linspace(1, 0, len(g))

    a = _score(tmp_path, ds, noisy, make, "o1.h5")
    shuffled = []
    for t, g, p in noisy[::-1]:
        shuffled.append((t, g, p))

    def make2(g):
        perm = rng.permutation(len(g))
        return g[perm], np.linspace(1, 0, len(g))[perm]

    b = _score(tmp_path, ds, shuffled, make2, "o2.h5")
    assert a["metrics"] == b["metrics"]


def test_fast_match_and_box_equal_the_dense_references(truth):
    """The KD-tree paths (metrics.matched, closing_region_hits) against the dense (n, m) references, at
    both tolerances, on real triplets with predictions near and far, and on poses at the thresholds."""
    rng = np.random.default_rng(5)
    for _tid, g, pts in truth:
        pred = np.concatenate(
            [_perturb(g[:40], 0.012, 12.0), _perturb(g[:40], 0.028, 28.0), _perturb(g[:40], 0.06, 5.0)]
        )
        pred = pred[rng.permutation(len(pred))]
        fast = M.matched(pred, g)
        for p, (d, a) in M.TOLERANCES.items():
            np.testing.assert_array_equal(fast[p], M.match_matrix(pred, g, d, a).any(1))
        np.testing.assert_array_equal(M.closing_region_hits(pred, pts), M.closing_region_hits_dense(pred, pts))
        assert fast[""].any() and (fast["strict_"] <= fast[""]).all()
    # points a hair inside and outside each face of the box, a metre from the origin: float32 cannot
    # tell them apart, so the fast test must decide them again in float64
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0.3, -0.5, 0.2]).as_matrix()
    T[:3, 3] = [0.6, -0.4, 0.9]
    for axis in range(3):
        for face in (0, 1):
            for off in (-3e-9, 3e-9, -1e-6, 1e-6):
                q = M.CLOSING_BOX.mean(0).copy()
                q[axis] = M.CLOSING_BOX[face, axis] + (off if face else -off)
                world = q @ T[:3, :3].T + T[:3, 3]
                assert M.closing_region_hits(T[None], world[None]) == M.closing_region_hits_dense(T[None], world[None])
                # the same point behind a decoy that is nearer the box centre but outside the box: the
                # nearest-point stage cannot decide, so the full float32 test and its float64 recheck do
                decoy = M.CLOSING_BOX.mean(0) + [0.0, M.CLOSING_BOX[1, 1] + 1e-3, 0.0]
                two = np.stack([decoy, q]) @ T[:3, :3].T + T[:3, 3]
                want = M.closing_region_hits_dense(T[None], two)
                assert want == M.closing_region_hits_dense(T[None], world[None])
                assert M.closing_region_hits(T[None], two) == want
                assert M.closing_region_hits_full(T[None], two) == want
    g = truth[0][1][:1]
    for dist, deg, want in ((0.03 - 1e-7, 30.0 - 1e-5, True), (0.031, 0.0, False), (0.0, 31.0, False)):
        assert M.matched(_perturb(g, dist, deg), g)[""][0] == want
        assert M.matched(gripper.flip(_perturb(g, dist, deg)), g)[""][0] == want


def test_box_test_paths_agree_and_are_both_taken(truth):
    """closing_region_hits decides some predictions by the nearest task point and hands the rest to the
    full test; with or without a prebuilt KD-tree the answer is the dense float64 one, and on realistic
    predictions both stages decide some (so neither path goes untested)."""
    from scipy.spatial import cKDTree

    taken = {"nearest": 0, "full": 0}
    for _tid, g, pts in truth:
        pred = np.concatenate([_perturb(g[:60], 0.02, 20.0), _perturb(g[:60], 0.05, 40.0)])
        want = M.closing_region_hits_dense(pred, pts)
        np.testing.assert_array_equal(M.closing_region_hits(pred, pts, tree=cKDTree(pts)), want)
        np.testing.assert_array_equal(M.closing_region_hits(pred, pts), want)
        np.testing.assert_array_equal(M.closing_region_hits_full(pred, pts), want)
        R, t = np.ascontiguousarray(pred[:, :3, :3]), np.ascontiguousarray(pred[:, :3, 3])
        centre = t + (R * M.BOX_CENTRE[None, None, :]).sum(2)
        d, j = cKDTree(pts).query(centre, k=1)
        near_hit = (d <= M.BOX_RADIUS) & M.in_box(R, t, pts, np.arange(len(pred)), np.minimum(j, len(pts) - 1))
        taken["nearest"] += int(near_hit.sum())
        taken["full"] += int(((d <= M.BOX_RADIUS) & ~near_hit).sum())
    assert taken["nearest"] > 0 and taken["full"] > 0, taken


def test_work_is_split_for_both_cores_whatever_the_triplet_count(tmp_path, ds, truth):
    """The scorer's work parts are balanced for two workers at any triplet count, and one worker and two
    workers give the same result."""
    from sixdtg.benchmark.one_stage_track import split_parts

    for n in (2, 3, 40, 926, 7000):
        parts = split_parts(np.arange(n), np.full(n, 101.0), 2)
        assert len(parts) == min(4, n) and sum(len(p) for p in parts) == n
        assert max(len(p) for p in parts) - min(len(p) for p in parts) <= 1
    assert len(split_parts(np.arange(10), np.r_[np.full(9, 1.0), 50.0], 2)) == 1  # one triplet has predictions
    # one worker and two workers give the same result
    ids = [t[0] for t in truth]
    p = write_submission(
        tmp_path / "w.h5",
        ds,
        ids,
        [_perturb(g, 0.02, 20.0)[:30] for _, g, _ in truth],
        [np.arange(min(30, len(g)), dtype=float) for _, g, _ in truth],
    )
    assert score(p, ds, bootstrap=50, workers=1) == score(p, ds, bootstrap=50, workers=2)


def _blas_threads(_):
    from threadpoolctl import threadpool_info

    return [p["num_threads"] for p in threadpool_info()]


def test_forked_scoring_workers_use_one_blas_thread():
    """Forked workers inherit the parent's BLAS pool; run_tasks limits it to one thread in each (two
    2-thread pools on two cores made the numpy path's box test about 3x slower)."""
    from sixdtg.parallel import run_tasks

    got = [r for _, r in run_tasks(_blas_threads, [0, 1], workers=2, start_method="fork")]
    assert len(got) == 2 and all(got) and all(n == 1 for r in got for n in r), got


def test_vectorised_metrics_equal_naive_loops(truth):
    """triplet_metrics' success rates and coverage equal plain per-grasp loops over the same predictions."""
    rng = np.random.default_rng(1)
    for _tid, g, pts in truth[:4]:
        pred = _perturb(g[:20], 0.028, 25.0)
        pred = np.concatenate([pred, _perturb(g[:20], 0.05, 10.0)])
        s = rng.random(len(pred))
        r = M.triplet_metrics(pred, s, g, pts)
        for k in (1, 10, None):
            assert r[f"success_rate@{'all' if k is None else k}"] == M.naive_success(pred, s, g, k)
        # coverage: a grasp covers when a task point lies between its fingers
        order = np.argsort(-s, kind="stable")
        naive = []
        for T in pred[order]:
            local = (pts - T[:3, 3]) @ T[:3, :3]
            naive.append(bool(((local >= M.CLOSING_BOX[0]) & (local <= M.CLOSING_BOX[1])).all(1).any()))
        assert r["coverage@all"] == pytest.approx(np.mean(naive))


def test_committed_submission_scores_to_golden_numbers():
    """tests/data/golden_triplets.npz (6 triplets) against the numbers pinned in golden_metrics.json."""
    data = Path(__file__).parent / "data"
    z = np.load(data / "golden_triplets.npz")
    golden = json.loads((data / "golden_metrics.json").read_text())
    for t, exp in enumerate(golden):
        got = M.triplet_metrics(z[f"pred{t}"], z[f"scores{t}"], z[f"gt{t}"], z[f"points{t}"])
        assert set(got) == set(exp), t
        for k, v in exp.items():
            assert (got[k] is None and v is None) or got[k] == pytest.approx(v, abs=1e-12), (t, k)
    assert any(0 < g["success_rate@all"] for g in golden) and any(0 < g["coverage@all"] < 1 for g in golden)
    assert golden[0]["n_pred"] == 0 and golden[0]["precision"] is None and golden[0]["strict_precision"] is None
    assert all(v == 0 for k, v in golden[0].items() if k not in ("n_gt",) and not k.endswith("precision"))
