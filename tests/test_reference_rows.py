"""The one-stage track's bracketing rows: ground truth on top, location alone in between, uniform
random poses at the floor; reproducible; added as 'bracket' entries that the board shows after the
methods."""

import json

import numpy as np
import pytest
from click.testing import CliRunner

from sixdtg import gripper
from sixdtg.benchmark.brackets import KINDS, run_brackets, triplet_grasps
from sixdtg.benchmark.metrics import closing_region_hits_dense, match_matrix
from sixdtg.benchmark.truth import GroundTruth, ground_truth
from sixdtg.cli import main
from sixdtg.dataset import open_dataset


@pytest.fixture(scope="module")
def rows(small_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("brackets")
    return {k: r for k, _, r in run_brackets(small_dataset, out, bootstrap=100)}, out


def test_brackets_are_ordered_and_ground_truth_is_exact(rows):
    """The ground-truth bracket scores exactly 1, location alone sits between it and uniform random poses on every
    metric, and no bracket submits over 100 grasps."""
    r, _ = rows
    m = {k: {n: v["mean"] for n, v in r[k]["metrics"].items()} for k in KINDS}
    gt, loc, uni = m["ground-truth"], m["task-points"], m["uniform"]
    for k in (
        "success_rate@1",
        "success_rate@10",
        "precision",
        "strict_success_rate@1",
        "strict_precision",
        "coverage@all",
    ):
        assert gt[k] == 1.0, k
    # location alone: every grasp point is a task point, so the closing region always holds one
    assert loc["coverage@all"] == 1.0 and loc["success_rate@1"] < 0.5 and loc["precision"] < 0.2
    for k in ("success_rate@all", "success_rate@10", "precision", "coverage@all", "gt_coverage"):
        assert gt[k] >= loc[k] >= uni[k], k
    assert uni["coverage@all"] < 0.5 and uni["precision"] < loc["precision"]
    # every jittered grasp still matches the ground-truth grasp it came from
    assert m["jitter"]["success_rate@1"] == 1.0 and m["jitter"]["precision"] == 1.0
    # physically: the upper bound's grasps, ranked by their verdict, work; a match within the tolerance
    # mostly does not, and location alone almost never does
    p1 = {k: m[k]["physical_success_rate@1"] for k in KINDS}
    assert p1["ground-truth"] >= 0.95, p1
    assert p1["ground-truth"] > p1["jitter"] + 0.3 and p1["jitter"] >= p1["task-points"] >= p1["uniform"], p1
    assert p1["task-points"] <= 0.1, p1
    assert all(r[k]["grasps_per_triplet"]["max"] <= 100 for k in KINDS)


def test_bracket_grasps_are_reproducible_and_where_they_should_be(small_dataset):
    """Bracket grasps are rigid and seeded; location-alone grasps sit on task points with the task point in the
    closing region, their approaches spread over SO(3)."""
    ds = open_dataset(small_dataset)
    ctx = GroundTruth(ds)
    i = int(ds.split_indices("test")[0])
    for kind in KINDS:
        a, b = triplet_grasps(ctx, i, kind, 50, seed=3), triplet_grasps(ctx, i, kind, 50, seed=3)
        np.testing.assert_array_equal(a, b)
        assert gripper.is_rigid(a).all()
        if kind != "ground-truth":
            assert len(a) == 50 and not np.array_equal(a, triplet_grasps(ctx, i, kind, 50, seed=4))
    gt, pts = ground_truth(ctx, i)
    jit = triplet_grasps(ctx, i, "jitter", 50)
    assert match_matrix(jit, gt).any(1).all()  # inside the tolerance of some ground-truth grasp
    assert not match_matrix(jit, gt, 0.001, np.deg2rad(1.0)).any(1).all()  # but moved
    loc = triplet_grasps(ctx, i, "task-points", 50)
    gp = gripper.to_grasp_point(loc)[0]
    assert np.abs(gp[:, None] - pts[None]).sum(-1).min(1).max() < 1e-9  # grasp points are task points
    assert closing_region_hits_dense(loc, pts).all()
    # rotations are spread over SO(3): the approach directions point every way
    assert np.abs(loc[:, :3, 2].mean(0)).max() < 0.4


def test_cli_brackets_add_entries_shown_after_the_methods(small_dataset, tmp_path):
    """`sixdtg brackets` adds the four bracket entries (one-stage, no ground-truth grasps), the board lists them
    after the methods, and it needs --dataset-name."""
    from sixdtg.benchmark.leaderboard import load_entries, render_markdown

    entries = tmp_path / "entries"
    entries.mkdir()
    r = CliRunner().invoke(
        main,
        [
            "brackets",
            "--dataset",
            str(small_dataset),
            "--out-dir",
            str(tmp_path / "b"),
            "--entries",
            str(entries),
            "--dataset-name",
            "small",
        ],
    )
    assert r.exit_code == 0, r.output
    es = load_entries(entries)
    assert sorted(e["method"] for e in es) == sorted(
        [
            "bracket: ground truth (upper bound)",
            "bracket: ground truth jittered inside the paper tolerance",
            "bracket: random orientation at the task points",
            "bracket: uniform random poses (floor)",
        ]
    )
    assert all(e["kind"] == "bracket" and e["track"] == "one-stage" and not e["uses_gt_grasps"] for e in es)
    res = json.loads((tmp_path / "b" / "uniform-test.json").read_text())
    method = dict(es[0], method="a method", kind="submitted", metrics={"success_rate@1": {"mean": 0.0}})
    md = render_markdown(es + [method])
    lines = [ln for ln in md.splitlines() if ln.startswith("| ") and not ln.startswith("| method")]
    assert lines[0].startswith("| a method") and all(ln.startswith("| *bracket:") for ln in lines[1:])
    assert res["track"] == "one-stage"
    r = CliRunner().invoke(main, ["brackets", "--dataset", str(small_dataset), "--entries", str(entries)])
    assert r.exit_code == 2 and "--dataset-name" in r.output
