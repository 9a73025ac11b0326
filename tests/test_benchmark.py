"""Predictions format, validation corpus, metrics sanity checks and the scorer."""

import h5py
import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial.transform import Rotation

from sixdtg import gripper
from sixdtg.benchmark import ValidationError, read_predictions, write_predictions
from sixdtg.benchmark import metrics as M
from sixdtg.benchmark.predictions import expected_input_format, from_graspnet
from sixdtg.benchmark.scorer import score
from sixdtg.benchmark.truth import GroundTruth, ground_truth
from sixdtg.cli import main
from sixdtg.dataset import open_dataset


@pytest.fixture(scope="module")
def ds(small_dataset):
    return open_dataset(small_dataset)


@pytest.fixture(scope="module")
def truth(ds):
    """Ground truth of every test triplet: ids, gt poses (capped at 200), task points."""
    ctx = GroundTruth(ds)
    idx = ds.split_indices("test")
    out = []
    for i in idx:
        gt, pts = ground_truth(ctx, int(i))
        out.append((ds.ids[i], gt[:200], pts))
    assert len(out) > 3
    return out


def _write(path, ds, ids, T, S, **kw):
    args = dict(dataset_hash=ds.benchmark_hash, split="test", method="t")
    args.update(kw)
    return write_predictions(path, triplet_ids=ids, transforms=T, scores=S, **args)


def _score(tmp_path, ds, truth, make, name="p.h5"):
    ids = [t[0] for t in truth]
    T, S = [], []
    for tid, gt, pts in truth:
        t, s = make(gt)
        T.append(t)
        S.append(s)
    p = _write(tmp_path / name, ds, ids, T, S)
    return score(p, ds, bootstrap=200)


def test_ground_truth_scores_exactly_one_and_so_does_its_flip(tmp_path, ds, truth):
    r = _score(tmp_path, ds, truth, lambda g: (g, np.ones(len(g))))
    assert r["metrics"]["success_rate@1"]["mean"] == 1.0
    assert r["metrics"]["success_rate@all"]["mean"] == 1.0
    assert r["metrics"]["precision"]["mean"] == 1.0
    assert r["metrics"]["coverage@all"]["mean"] == 1.0
    r = _score(tmp_path, ds, truth, lambda g: (gripper.flip(g), np.ones(len(g))), "f.h5")
    assert r["metrics"]["success_rate@1"]["mean"] == 1.0 and r["metrics"]["precision"]["mean"] == 1.0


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


def test_thresholds_are_inclusive_and_sharp(tmp_path, ds, truth):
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
    ctx = GroundTruth(ds)
    by_id = {t[0]: t for t in truth}
    swapped = []
    for i in ds.split_indices("test"):
        tid = ds.ids[i]
        others = [j for j in range(len(ds)) if j != i and ds.table["view_index"][j] == ds.table["view_index"][i]
                  and ds.table["object"][j] == ds.table["object"][i] and ds.table["task"][j] != ds.table["task"][i]]
        other = ground_truth(ctx, others[0])[0][:200] if others else np.zeros((0, 4, 4))
        swapped.append((tid, other, by_id[tid][2]))
    right = _score(tmp_path, ds, truth, lambda g: (g, np.ones(len(g))), "r.h5")
    wrong = _score(tmp_path, ds, swapped, lambda g: (g, np.ones(len(g))), "w.h5")
    assert wrong["metrics"]["success_rate@1"]["mean"] < right["metrics"]["success_rate@1"]["mean"] - 0.2
    assert wrong["metrics"]["coverage@all"]["mean"] < 0.9


def test_empty_submission_scores_zero(tmp_path, ds, truth):
    r = _score(tmp_path, ds, truth, lambda g: (np.zeros((0, 4, 4)), np.zeros(0)), "e.h5")
    # precision is not defined without predictions (None), every other metric is 0
    assert r["metrics"]["precision"]["mean"] is None and r["metrics"]["strict_precision"]["mean"] is None
    assert all(v["mean"] == 0.0 for k, v in r["metrics"].items() if not k.endswith("precision"))
    assert r["grasps_per_triplet"] == {"mean": 0.0, "max": 0}


def test_strict_tolerance_separates_what_the_loose_one_cannot(tmp_path, ds, truth):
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
    for tid, g, pts in truth:
        pred = np.concatenate([_perturb(g[:40], 0.012, 12.0), _perturb(g[:40], 0.028, 28.0), _perturb(g[:40], 0.06, 5.0)])
        pred = pred[rng.permutation(len(pred))]
        fast = M.matched(pred, g)
        for p, (d, a) in M.TOLERANCES.items():
            np.testing.assert_array_equal(fast[p], M.match_matrix(pred, g, d, a).any(1))
        np.testing.assert_array_equal(M.closing_region_hits(pred, pts), M.closing_region_hits_dense(pred, pts))
        assert fast[""].any() and (fast["strict_"] <= fast[""]).all()
    # points a hair inside and outside each face of the box, a metre from the origin: float32 cannot
    # tell them apart, so the fast test must decide them again in float64
    from scipy.spatial.transform import Rotation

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
    from sixdtg.benchmark.one_stage_track import split_parts

    for n in (2, 3, 40, 926, 7000):
        parts = split_parts(np.arange(n), np.full(n, 101.0), 2)
        assert len(parts) == min(4, n) and sum(len(p) for p in parts) == n
        assert max(len(p) for p in parts) - min(len(p) for p in parts) <= 1
    assert len(split_parts(np.arange(10), np.r_[np.full(9, 1.0), 50.0], 2)) == 1  # one triplet has predictions
    # one worker and two workers give the same result
    ids = [t[0] for t in truth]
    p = _write(tmp_path / "w.h5", ds, ids, [_perturb(g, 0.02, 20.0)[:30] for _, g, _ in truth], [np.arange(min(30, len(g)), dtype=float) for _, g, _ in truth])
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
    rng = np.random.default_rng(1)
    for tid, g, pts in truth[:4]:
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


def test_submission_round_trip_and_graspnet_converter(tmp_path, ds, truth):
    ids = [t[0] for t in truth]
    rows = [gripper.to_graspnet(g, 0.05, score=0.5) for _, g, _ in truth]
    p = write_predictions(tmp_path / "gn.h5", **from_graspnet(rows, ids, dataset_hash=ds.benchmark_hash, split="test", method="gn"))
    r = read_predictions(p)
    assert r.triplet_ids == ids and r.method == "gn"
    np.testing.assert_allclose(r.transforms[r.of(0)], truth[0][1], atol=1e-9)
    assert score(p, ds, bootstrap=0)["metrics"]["success_rate@1"]["mean"] == 1.0
    assert "E050" in expected_input_format() and "/transforms" in expected_input_format()


def _corrupt(tmp_path, ds, truth, name, edit):
    ids = [t[0] for t in truth]
    p = _write(tmp_path / name, ds, ids, [g[:3] for _, g, _ in truth], [np.ones(min(3, len(g))) for _, g, _ in truth])
    with h5py.File(p, "a") as f:
        edit(f)
    return p


def _set(f, name, data):
    del f[name]
    f[name] = data


CORPUS = {
    "E002": lambda f: f.attrs.__setitem__("format_version", 7),
    "E010": lambda f: (_set(f, "triplet_ids", f["triplet_ids"][1:]), _set(f, "offsets", f["offsets"][1:] - f["offsets"][1])),
    "E011": lambda f: _set(f, "triplet_ids", np.array([b"s999999-v0-o0-cut"] + list(f["triplet_ids"][1:]))),
    "E012": lambda f: _set(f, "triplet_ids", np.array([f["triplet_ids"][1]] + list(f["triplet_ids"][1:]))),
    "E020": lambda f: _set(f, "transforms", f["transforms"][:, :3, :]),
    "E021": lambda f: _set(f, "scores", np.array([str(x).encode() for x in f["scores"][()]])),
    "E030": lambda f: _set(f, "scores", np.where(np.arange(len(f["scores"])) == 0, np.nan, f["scores"][()])),
    "E031": lambda f: _set(f, "transforms", f["transforms"][()] * np.array([1.5, 1, 1, 1.0])[:, None]),
    "E040": lambda f: _set(f, "offsets", f["offsets"][()][::-1].copy()),
    "E050": lambda f: (_set(f, "transforms", np.tile(np.eye(4), (1001 + len(f["scores"]), 1, 1))),
                       _set(f, "scores", np.ones(1001 + len(f["scores"]))),
                       _set(f, "offsets", np.concatenate([[0], f["offsets"][1:] + 1001]))),
    "E060": lambda f: f.attrs.__setitem__("dataset_hash", "0" * 64),
    "E061": lambda f: f.attrs.__setitem__("split", "validation"),
}


@pytest.mark.parametrize("code", sorted(CORPUS))
def test_broken_files_get_their_error_code(tmp_path, ds, truth, code):
    p = _corrupt(tmp_path, ds, truth, f"{code}.h5", CORPUS[code])
    with pytest.raises(ValidationError) as e:
        score(p, ds, bootstrap=0)
    codes = {pr.code for pr in e.value.problems}
    assert code in codes, str(e.value)
    assert str(p) in str(e.value)


def test_all_problems_are_listed_not_just_the_first(tmp_path, ds, truth):
    def many(f):
        f.attrs["dataset_hash"] = "x"
        _set(f, "scores", np.where(np.arange(len(f["scores"])) == 0, np.inf, f["scores"][()]))
        _set(f, "transforms", f["transforms"][()] * 2)

    p = _corrupt(tmp_path, ds, truth, "many.h5", many)
    with pytest.raises(ValidationError) as e:
        score(p, ds, bootstrap=0)
    assert {"E060", "E030", "E031"} <= {pr.code for pr in e.value.problems}


def test_declared_size_is_checked_before_reading(tmp_path, ds, truth, monkeypatch):
    from sixdtg import format as fmt

    def bomb(f):  # 25 MB of zeros that compress to a few kB
        n = 200_000
        del f["transforms"], f["scores"]
        f.create_dataset("transforms", data=np.zeros((n, 4, 4)), compression="gzip", compression_opts=9)
        f.create_dataset("scores", data=np.zeros(n), compression="gzip", compression_opts=9)

    p = _corrupt(tmp_path, ds, truth, "big.h5", bomb)
    assert p.stat().st_size < 2_000_000
    monkeypatch.setattr(fmt, "MAX_PREDICTIONS_BYTES", 2_000_000)  # the real limit is 4 GiB
    with pytest.raises(ValidationError, match="E003 datasets would take"):
        read_predictions(p)


def test_not_hdf5_and_object_dtypes_are_refused(tmp_path, ds, truth):
    bad = tmp_path / "x.h5"
    bad.write_bytes(b"not hdf5")
    with pytest.raises(ValidationError, match="E001"):
        read_predictions(bad)
    p = _corrupt(tmp_path, ds, truth, "vlen.h5",
                 lambda f: _set(f, "triplet_ids", np.array([t.decode() for t in f["triplet_ids"][()]], dtype=h5py.string_dtype())))
    with pytest.raises(ValidationError, match="E021"):
        read_predictions(p)


def test_cli_validate_score_and_print_format(tmp_path, ds, truth, small_dataset):
    ids = [t[0] for t in truth]
    p = _write(tmp_path / "c.h5", ds, ids, [g for _, g, _ in truth], [np.ones(len(g)) for _, g, _ in truth])
    r = CliRunner().invoke(main, ["validate", str(p), "--dataset", str(small_dataset)])
    assert r.exit_code == 0 and "valid" in r.output
    r = CliRunner().invoke(main, ["score", str(p), "--dataset", str(small_dataset), "--out", str(tmp_path / "r.json"),
                                  "--per-triplet", str(tmp_path / "r.csv")])
    assert r.exit_code == 0, r.output
    assert "success_rate@1" in r.output and "100.00" in r.output
    assert (tmp_path / "r.csv").read_text().count("\n") == len(ids) + 1
    # a triplet without predictions has a blank precision cell, not 0
    import csv

    p0 = _write(tmp_path / "c0.h5", ds, ids, [g if k else g[:0] for k, (_, g, _) in enumerate(truth)],
                [np.ones(len(g) if k else 0) for k, (_, g, _) in enumerate(truth)])
    score(p0, ds, bootstrap=0, per_triplet_csv=tmp_path / "c0.csv")
    rows = {r["id"]: r for r in csv.DictReader(open(tmp_path / "c0.csv"))}
    assert rows[ids[0]]["precision"] == "" and rows[ids[0]]["success_rate@1"] == "0.0" and rows[ids[1]]["precision"] == "1.0"
    import json

    res = json.loads((tmp_path / "r.json").read_text())
    assert res["scorer_version"] and res["dataset_hash"] == ds.benchmark_hash and len(res["submission_sha256"]) == 64
    assert set(res["breakdowns"]) == {"task", "category", "split"}
    r = CliRunner().invoke(main, ["score", "--print-format"])
    assert r.exit_code == 0 and "sixdtg-predictions version 1" in r.output and "sixdtg-two-stage version 1" in r.output
    assert res["track"] == "one-stage" and res["grasps_per_triplet"]["max"] == max(len(g) for _, g, _ in truth)
    bad = _corrupt(tmp_path, ds, truth, "b.h5", CORPUS["E060"])
    r = CliRunner().invoke(main, ["validate", str(bad), "--dataset", str(small_dataset)])
    assert r.exit_code == 2 and "E060" in r.output


def test_committed_submission_scores_to_golden_numbers():
    """tests/data/golden_triplets.npz (6 triplets) against the numbers pinned in golden_metrics.json."""
    import json
    from pathlib import Path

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


def test_leaderboard_entries_render_and_add(tmp_path, ds, truth, small_dataset):
    import json

    from sixdtg.benchmark.leaderboard import check_entry, entry_from_result, load_entries, render_markdown
    from sixdtg.errors import InputError

    refs = load_entries()
    assert {e["kind"] for e in refs} <= {"reference", "reproduced", "bracket"}
    assert sum(e["kind"] == "reference" for e in refs) >= 6
    ostg = next(e for e in refs if e["method"].startswith("OSTG"))
    assert ostg["metrics"]["success_rate@all"]["mean"] == 0.7213 and ostg["dataset"]["hash"] is None
    assert ostg["track"] == "one-stage" and not ostg["uses_gt_grasps"]
    md = render_markdown(refs)
    assert "not comparable to this dataset" in md and "72.13" in md and "11.73" in md
    # add a scored result through the CLI
    ids = [t[0] for t in truth]
    p = _write(tmp_path / "lb.h5", ds, ids, [g for _, g, _ in truth], [np.ones(len(g)) for _, g, _ in truth])
    r = CliRunner().invoke(main, ["score", str(p), "--dataset", str(small_dataset), "--out", str(tmp_path / "res.json")])
    assert r.exit_code == 0, r.output
    entries = tmp_path / "entries"
    entries.mkdir()
    args = ["leaderboard", "add", str(tmp_path / "res.json"), "--method", "GT oracle", "--paper", "none",
            "--code", "https://example.org/code", "--command", "sixdtg score ...", "--dataset-name", "test set",
            "--entries", str(entries)]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2 and "exists" in r.output
    r = CliRunner().invoke(main, ["leaderboard", "--entries", str(entries)])
    assert r.exit_code == 0 and "GT oracle" in r.output and ds.benchmark_hash in r.output and "100.00" in r.output
    e = json.loads(next(entries.glob("*.json")).read_text())
    res = json.loads((tmp_path / "res.json").read_text())
    assert e["breakdowns"]["task"] == res["breakdowns"]["task"]  # per-task charts of the leaderboard page
    # a local result is shown in the group of its dataset, marked, and is not written as an entry
    r = CliRunner().invoke(main, ["leaderboard", "--entries", str(entries), "--result", str(tmp_path / "res.json")])
    assert r.exit_code == 0, r.output
    group = r.output.split(ds.benchmark_hash)[1]
    assert "GT oracle" in group and f"local run ({tmp_path / 'res.json'}), not an entry" in group
    assert len(list(entries.glob("*.json"))) == 1
    local = next(line for line in group.splitlines() if "local run (" in line)
    assert local.rstrip().endswith("| - |"), "a local result has no command to show (not 'result res.json')"
    bad = dict(e, verification="trust me")
    with pytest.raises(InputError, match="verification"):
        check_entry(bad)
    with pytest.raises(InputError, match="dataset.hash"):
        check_entry(dict(e, dataset={"name": "x", "hash": "abc"}))
    with pytest.raises(InputError, match="missing field 'command'"):
        check_entry({k: v for k, v in e.items() if k != "command"})
    with pytest.raises(InputError, match="belongs to the two-stage track"):
        check_entry(dict(e, uses_gt_grasps=True))
    with pytest.raises(InputError, match="track is 'both'"):
        check_entry(dict(e, track="both"))
    with pytest.raises(InputError, match="no track"):
        entry_from_result({k: v for k, v in res.items() if k != "track"}, method="m", paper="p", code="c", command="x",
                          dataset_name="d")
    with pytest.raises(InputError, match="missing 'metrics'"):
        entry_from_result({"scorer_version": "1", "dataset_hash": "0" * 64, "split": "test"}, method="m", paper="p",
                          code="c", command="x", dataset_name="d")


def test_committed_entries_migrate_to_two_tracks():
    """Version 1 entries load as version 2: the paper's two-stage rows and the reproduced Random and
    two-stage runs go to the two-stage track, and the one-stage tables list no method handed the
    ground-truth stable grasps."""
    import json

    from sixdtg.benchmark.leaderboard import ENTRY_VERSION, entries_dir, load_entries, migrate_entry, render_markdown
    from sixdtg.errors import FormatVersionError

    es = load_entries()
    assert all(e["format_version"] == ENTRY_VERSION for e in es)
    by_file = {e["_file"]: e for e in es}
    rnd = by_file["reference-random.json"]
    assert rnd["track"] == "two-stage" and rnd["uses_gt_grasps"] and rnd["metrics"] == {"task_precision": {"mean": 0.1173}}
    assert by_file["reference-baseline1-taskgrasp.json"]["metrics"]["task_precision"]["mean"] == 0.2532
    for name, e in by_file.items():
        two = name.startswith(("reproduced-random", "reproduced-two-stage", "reference-random", "reference-baseline1"))
        assert e["track"] == ("two-stage" if two else "one-stage"), name
        assert e["uses_gt_grasps"] == two
        # a v1 reproduced two-stage-track entry was scored under the old protocol: marked legacy when migrated
        legacy = two and name.startswith("reproduced") and e.get("migrated_from_version") == 1
        assert ("legacy" in e) == legacy, name
    md = render_markdown(es)
    two, one = md.split("## One-stage track")
    assert "## Two-stage track" in two and "11.73" in two and "25.32" in two
    one_rows = [line for line in one.splitlines() if line.startswith("| ") and not line.startswith("| method")]
    assert one_rows and len(one_rows) == sum(e["track"] == "one-stage" for e in es)
    assert not any("Random" in r or "two-stage" in r.lower() for r in one_rows)
    # the file on disk is untouched (migration happens on reading); an unknown version is refused
    raw = json.loads((entries_dir() / "reference-random.json").read_text())
    assert raw["format_version"] == 1 and migrate_entry(raw)["format_version"] == ENTRY_VERSION
    with pytest.raises(FormatVersionError, match="format_version 3"):
        migrate_entry(dict(raw, format_version=3))


def test_over_100_grasps_is_flagged_beside_sr_all(tmp_path, ds, truth):
    from sixdtg.benchmark.leaderboard import entry_from_result, render_markdown

    ids = [t[0] for t in truth]
    many = [np.concatenate([g] * (101 // len(g) + 1))[:101] for _, g, _ in truth]
    r = score(_write(tmp_path / "m.h5", ds, ids, many, [np.ones(101)] * len(ids)), ds, bootstrap=0)
    assert r["grasps_per_triplet"] == {"mean": 101.0, "max": 101}
    e = entry_from_result(r, method="many", paper="p", code="c", command="x", dataset_name="d")
    few = dict(e, method="few", grasps_per_triplet={"mean": 50.0, "max": 100})
    md = render_markdown([e, few])
    row = {line.split("|")[1].strip(): line for line in md.splitlines() if line.startswith(("| many", "| few"))}
    assert "100.00 (101 grasps, over 100)" in row["many"] and "100.00 (100 grasps)" in row["few"] and "over" not in row["few"]
