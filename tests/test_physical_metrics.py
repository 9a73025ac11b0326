"""The one-stage track's physical metrics (sixdtg.benchmark.physical): physical SR@1 / SR@10 and Task-AP from
hand-made verdicts with known answers, real triplets of the test dataset judged in their scenes, the per-grasp
CSV of ``sixdtg score --per-grasp``, and scoring that does not depend on the number of workers."""

from __future__ import annotations

import csv
import json
from fractions import Fraction

import numpy as np
import pytest
from click.testing import CliRunner

from sixdtg import detmath
from sixdtg import verdict as V
from sixdtg.benchmark import metrics as M
from sixdtg.benchmark import physical as P
from sixdtg.benchmark.one_stage_track import format_table
from sixdtg.benchmark.predictions import read_predictions, write_predictions
from sixdtg.benchmark.results import PER_GRASP_FIELDS
from sixdtg.benchmark.scorer import score
from sixdtg.benchmark.truth import GroundTruth, dataset_hash, ground_truth
from sixdtg.cli import main

OK, FRICTION, TASK, PALM = (V.REASONS.index(r) for r in ("ok", "friction", "task", "collision-palm"))


def verdicts(rows) -> V.Verdicts:
    """Verdicts from ``[(reason index, quality or None, on_task)]``, best rank first."""
    n = len(rows)
    return V.Verdicts(
        np.array([r for r, _, _ in rows], np.int8),
        np.array([np.nan if q is None else q for _, q, _ in rows], np.float64),
        np.full(n, 0.05),
        np.zeros((n, 2, 3)),
        np.array([t for _, _, t in rows], np.int8),
    )


def harmonic(n: int, start: int = 1) -> Fraction:
    return sum((Fraction(1, k) for k in range(start, n + 1)), Fraction(0))


def exact_ap(hits_per_mu: list[list[int]], top: int = M.PHYSICAL_TOP) -> float:
    """Task-AP by its definition, in fractions: ``hits_per_mu[m][k - 1]`` holding grasps among the top k."""
    total = Fraction(0)
    for hits in hits_per_mu:
        for k in range(1, top + 1):
            total += Fraction(hits[min(k, len(hits)) - 1] if hits else 0, k)
    return float(total / (len(hits_per_mu) * top))


def test_task_ap_and_success_rates_of_hand_made_verdicts():
    """Rank 1 holds from mu 0.2 on, rank 2 only from mu 1.0 (a friction failure at 0.8), rank 3 misses its task
    region: SR@1 = SR@10 = 1 and Task-AP = (8 H50 - 2) / 300, with H50 the 50th harmonic number (two grasps are
    missing from every k > 3 and count as failures)."""
    v = verdicts([(OK, 0.2, 1), (FRICTION, 1.0, 1), (TASK, 0.4, 0)])
    r = P.verdict_metrics(v)
    assert r["physical_success_rate@1"] == 1.0 and r["physical_success_rate@10"] == 1.0
    want = float((8 * harmonic(50) - 2) / 300)
    assert r["task_ap"] == pytest.approx(want, abs=1e-15)
    assert r["task_ap"] == pytest.approx(exact_ap([[1, 1, 1]] * 4 + [[1, 2, 2]] * 2), abs=1e-15)
    # the first grasp that works at 0.8 is rank 5, then rank 11: SR@1 0, SR@10 1, then SR@10 0
    for first, sr10 in ((5, 1.0), (11, 0.0)):
        rows = [(PALM, None, -1)] * (first - 1) + [(OK, 0.8, 1)]
        r = P.verdict_metrics(verdicts(rows))
        assert (r["physical_success_rate@1"], r["physical_success_rate@10"]) == (0.0, sr10)
        hits = [[0] * (first - 1) + [0]] * 3 + [[0] * (first - 1) + [1]] * 3  # holds at 0.8, 1.0 and 1.2 only
        assert r["task_ap"] == pytest.approx(exact_ap(hits), abs=1e-15)


def test_missing_grasps_count_as_failures_and_only_the_top_50_count():
    """Ten grasps that all hold at every mu: Task-AP is the mean over k of min(k, 10) / k, not 1; no grasp at all
    scores 0 everywhere; 50 holding grasps score exactly 1, and the 51st onwards are never looked at."""
    r = P.verdict_metrics(verdicts([(OK, 0.2, 1)] * 10))
    want = float((10 + 10 * harmonic(50, 11)) / 50)
    assert r == {"physical_success_rate@1": 1.0, "physical_success_rate@10": 1.0, "task_ap": pytest.approx(want)}
    assert P.verdict_metrics(verdicts([])) == {
        "physical_success_rate@1": 0.0,
        "physical_success_rate@10": 0.0,
        "task_ap": 0.0,
    }
    assert P.verdict_metrics(verdicts([(OK, 0.2, 1)] * 50))["task_ap"] == 1.0
    ranked = np.array([False] * 50 + [True] * 10)
    r = M.physical_metrics(ranked, np.tile(ranked, (len(V.MU), 1)))
    assert r["task_ap"] == 0.0 and r["physical_success_rate@10"] == 0.0


def test_the_physical_ranking_is_the_pose_ranking(ds):
    """The verdicts are taken in the pose metrics' order (highest score first, ties in file order), top 50 only."""
    ctx = GroundTruth(ds)
    i = next(int(i) for i in ds.split_indices("test") if len(ground_truth(ctx, int(i))[0]) >= 60)
    g = ground_truth(ctx, i)[0][:60].copy()
    T_wc = ctx.camera(int(ds.table["view_index"][i]))
    world = detmath.matmul(T_wc, g[::3])
    world[:, 2, 3] -= 0.1  # the first of each tie in the table: the tie order shows in the verdicts
    g[::3] = detmath.matmul(detmath.inverse_rigid(T_wc), world)
    scores = np.repeat(np.arange(20, dtype=np.float64), 3)[::-1].copy()  # ties in threes
    scores[[7, 30]] = 100.0
    r = P.triplet_physical(ctx, i, g, scores, per_grasp=True)
    order = M.rank_order(scores)
    assert list(order[:4]) == [7, 30, 0, 1]
    np.testing.assert_array_equal(r["grasps"]["score"], scores[order[:50]])
    v = P.judge_triplet(ctx, i, g, order[:50])
    for k, want in (("verdict", v.reason), ("opening", v.opening), ("quality", v.quality), ("on_task", v.on_task)):
        np.testing.assert_array_equal(r["grasps"][k], want, err_msg=k)  # the grasps themselves, ties included
    bad = np.isin(order[:50], np.arange(0, 60, 3))
    assert set(V.REASONS[k] for k in v.reason[bad]) <= {"collision-palm", "collision-fingers"}
    assert v.holds(V.MU_SUCCESS)[~bad].mean() > 0.5
    assert r["verdict@1"] == V.REASONS[int(v.reason[0])]


def test_ground_truth_grasps_work_and_a_grasp_in_the_table_does_not(ds):
    """The test split's ground-truth task grasps, fed back as predictions (camera frame), pass the verdict at mu
    0.8 for the top-ranked grasp of most triplets; one moved 30 cm straight down (into the table) fails, and one
    moved down until its grasp point is 1 cm under the table top collides."""
    ctx = GroundTruth(ds)
    rng = np.random.default_rng(0)
    sr1 = []
    for i in ds.split_indices("test"):
        g = ground_truth(ctx, int(i))[0][:100]
        sr1.append(P.triplet_physical(ctx, int(i), g, rng.random(len(g)))["physical_success_rate@1"])
    assert len(sr1) >= 10 and np.mean(sr1) >= 0.8, sr1
    i = int(ds.split_indices("test")[0])
    g = ground_truth(ctx, i)[0][:20]
    T_wc = ctx.camera(int(ds.table["view_index"][i]))
    T_cw = detmath.inverse_rigid(T_wc)
    base = P.judge_triplet(ctx, i, g, np.arange(len(g)))
    assert base.holds(V.MU_SUCCESS).any()
    world = detmath.matmul(T_wc, g)
    deep = world.copy()
    deep[:, 2, 3] -= 0.30
    v = P.judge_triplet(ctx, i, detmath.matmul(T_cw, deep), np.arange(len(g)))
    assert not v.holds(V.MU_SUCCESS).any() and not v.holds(max(V.MU)).any()
    assert set(V.REASONS[r] for r in v.reason) <= {"collision-palm", "collision-fingers", "closing-air"}
    under = world.copy()
    under[:, 2, 3] -= M.grasp_points(world)[:, 2] + 0.01  # grasp points 1 cm below the top (z = 0)
    v = P.judge_triplet(ctx, i, detmath.matmul(T_cw, under), np.arange(len(g)))
    assert set(V.REASONS[r] for r in v.reason) <= {"collision-palm", "collision-fingers"}, v.reason


def _write(ds, path, rng, n=60):
    """Ground-truth task grasps (up to n) of every test triplet with random scores, the last triplet empty."""
    ctx = GroundTruth(ds)
    idx = ds.split_indices("test")
    T, S = [], []
    for k, i in enumerate(idx):
        g = ground_truth(ctx, int(i))[0][:n] if k < len(idx) - 1 else np.zeros((0, 4, 4))
        T.append(g)
        S.append(np.round(rng.random(len(g)), 1))  # ties
    return write_predictions(
        path,
        triplet_ids=[ds.ids[i] for i in idx],
        transforms=T,
        scores=S,
        dataset_hash=dataset_hash(ds),
        split="test",
        method="gt",
    )


@pytest.fixture(scope="module")
def gt_file(ds, tmp_path_factory):
    return _write(ds, tmp_path_factory.mktemp("phys") / "gt.h5", np.random.default_rng(1))


def test_one_and_two_workers_give_identical_results(ds, gt_file, tmp_path):
    """The physical metrics run in the scoring workers: one worker and two give the same result, per-triplet CSV
    and per-grasp CSV, byte for byte; the result carries the physical part and the top-1 verdict counts."""
    a = score(gt_file, ds, workers=1, per_triplet_csv=tmp_path / "a.csv", per_grasp_csv=tmp_path / "a-g.csv")
    b = score(gt_file, ds, workers=2, per_triplet_csv=tmp_path / "b.csv", per_grasp_csv=tmp_path / "b-g.csv")
    assert json.dumps(a) == json.dumps(b)
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    assert (tmp_path / "a-g.csv").read_bytes() == (tmp_path / "b-g.csv").read_bytes()
    m = a["metrics"]
    assert list(m)[:3] == list(M.PHYSICAL_METRICS)
    assert 0.8 <= m["physical_success_rate@1"]["mean"] <= m["physical_success_rate@10"]["mean"] < 1.0  # one empty
    assert 0.0 < m["task_ap"]["mean"] < 1.0 and "ci95" in m["task_ap"]
    assert m["success_rate@1"]["mean"] < 1.0  # the empty triplet
    reasons = a["physical"]["top1_reasons"]
    assert set(reasons) == set(V.REASONS) and sum(reasons.values()) == a["n_triplets"] - 1
    assert a["physical"]["top"] == 50 and a["physical"]["mu"] == list(V.MU)
    assert all(k in a["breakdowns"]["task"][t] for t in a["breakdowns"]["task"] for k in M.PHYSICAL_METRICS)
    text = format_table(a)
    assert text.index("-- physical") < text.index("physical_success_rate@1") < text.index("-- paper protocol")
    assert text.index("-- paper protocol") < text.index("\nsuccess_rate@1 ") and "top-1 verdicts: ok" in text
    rows = list(csv.DictReader(open(tmp_path / "a.csv")))
    assert all(k in rows[0] for k in (*M.PHYSICAL_METRICS, "verdict@1"))
    assert sum(r["verdict@1"] == "" for r in rows) == 1


def test_per_grasp_csv_round_trip(ds, gt_file, tmp_path):
    """One row per judged grasp (each triplet's top 50 in rank order): reading the CSV back gives the verdicts,
    qualities, openings and task flags the verdict gave, and each triplet's physical metrics follow from its
    rows."""
    out = tmp_path / "grasps.csv"
    r = score(gt_file, ds, bootstrap=0, per_triplet_csv=tmp_path / "t.csv", per_grasp_csv=out)
    rows = list(csv.DictReader(open(out, newline="")))
    assert tuple(rows[0]) == PER_GRASP_FIELDS
    assert len(rows) == r["physical"]["grasps_judged"] > 0
    by_id: dict = {}
    for row in rows:
        by_id.setdefault(row["id"], []).append(row)
    per_triplet = {t["id"]: t for t in csv.DictReader(open(tmp_path / "t.csv"))}
    assert len(by_id) == len(per_triplet) - 1  # the empty triplet has no rows
    pred = read_predictions(gt_file)
    ctx = GroundTruth(ds)
    for pos, tid in enumerate(pred.triplet_ids):
        got = by_id.get(tid, [])
        assert [int(x["rank"]) for x in got] == list(range(1, len(got) + 1)) and len(got) <= 50
        assert [float(x["score"]) for x in got] == sorted((float(x["score"]) for x in got), reverse=True)
        assert per_triplet[tid]["verdict@1"] == (got[0]["verdict"] if got else "")
        success = [row_holds(x, V.MU_SUCCESS) for x in got]
        holds = [[row_holds(x, mu) for x in got] for mu in V.MU]
        want = M.physical_metrics(np.array(success, bool), np.array(holds, bool).reshape(len(V.MU), -1))
        for k, v in want.items():
            assert float(per_triplet[tid][k]) == v, (tid, k)
        if pos < 3:  # the cells are the verdict's own values
            sl = pred.of(pos)
            T, S = pred.transforms[sl].astype(np.float64), pred.scores[sl]
            v = P.judge_triplet(ctx, ds.index_of(tid), T, M.rank_order(S)[:50])
            assert [x["verdict"] for x in got] == [V.REASONS[k] for k in v.reason]
            np.testing.assert_array_equal([float(x["quality"] or "nan") for x in got], v.quality)
            np.testing.assert_array_equal([float(x["opening_m"] or "nan") for x in got], v.opening)
            assert [int(x["on_task"] or -1) for x in got] == v.on_task.tolist()
            np.testing.assert_array_equal([float(x["score"]) for x in got], S[M.rank_order(S)[:50]])


def row_holds(row: dict, mu: float) -> bool:
    """:meth:`sixdtg.verdict.Verdicts.holds` of one per-grasp CSV row."""
    return (
        row["verdict"] in ("ok", "friction", "task")
        and row["quality"] != ""
        and float(row["quality"]) <= mu + 1e-12
        and row["on_task"] != "0"
    )


def test_cli_per_grasp_refuses_a_foreign_file_before_scoring(ds, gt_file, small_dataset, tmp_path):
    """``--per-grasp`` never overwrites a file sixdtg did not write, and says so before anything is read (even a
    missing predictions file is not reached); a missing folder or a folder is refused too; its own file is
    rewritten."""
    foreign = tmp_path / "notes.csv"
    foreign.write_text("my,own,data\n1,2,3\n")
    run = CliRunner().invoke
    r = run(main, ["score", str(tmp_path / "missing.h5"), "--dataset", str(small_dataset), "--per-grasp", str(foreign)])
    assert r.exit_code != 0 and "notes.csv" in r.output and "not a per-grasp CSV" in r.output, r.output
    assert foreign.read_text() == "my,own,data\n1,2,3\n"
    for bad, words in ((tmp_path / "nope" / "g.csv", "does not exist"), (tmp_path, "is a directory")):
        r = run(main, ["score", str(gt_file), "--dataset", str(small_dataset), "--per-grasp", str(bad)])
        assert r.exit_code != 0 and words in r.output, r.output
    own = tmp_path / "g.csv"
    for _ in range(2):  # written, then rewritten: the toolkit's own file
        r = run(main, ["score", str(gt_file), "--dataset", str(small_dataset), "--per-grasp", str(own)])
        assert r.exit_code == 0, r.output
        assert "per-grasp verdicts written to" in r.output and "-- physical" in r.output
    assert own.read_text().startswith(",".join(PER_GRASP_FIELDS) + "\n")
    r = run(main, ["score", "--help"])
    assert "--per-grasp" in r.output


def test_results_without_physical_metrics_still_display(ds, gt_file):
    """A scorer 2.0 result (no physical metrics, no physical part) still prints, with the paper's group only."""
    r = score(gt_file, ds, bootstrap=0)
    old = json.loads(json.dumps(r))
    old["scorer_version"] = "2.0"
    old.pop("physical")
    for k in M.PHYSICAL_METRICS:
        old["metrics"].pop(k)
        for group in old["breakdowns"].values():
            for vals in group.values():
                vals.pop(k)
    text = format_table(old)
    assert "-- physical" not in text and "-- paper protocol" in text and "top-1 verdicts" not in text


def test_scene_meshes_are_the_same_from_a_small_cache(ds, monkeypatch):
    """A scene's meshes are the table, its cubes and its objects in order, and the same, bit for bit, whether
    the asset meshes come from the cache or are read again (a cache of one asset evicts all the time)."""
    ctx = GroundTruth(ds)
    scenes = sorted({int(s) for s in ds.table["scene_index"]})[:3]
    full = {s: P.SceneMeshCache(ctx).scene(s) for s in scenes}
    monkeypatch.setattr(P, "MAX_ASSETS", 1)
    small = P.SceneMeshCache(ctx)
    for s in scenes + scenes[::-1]:
        m = small.scene(s)
        np.testing.assert_array_equal(m.tri, full[s].tri)
        np.testing.assert_array_equal(m.body, full[s].body)
        rows = ctx.scene(s)
        assert m.kinds == ["table"] + ["cube"] * len(rows["cube_pose"]) + ["object"] * len(rows["asset"])
        assert len(small.assets) == 1
    assert P.scene_meshes(ctx, scenes[0]) is P.scene_meshes(ctx, scenes[0])  # the last scene is kept
