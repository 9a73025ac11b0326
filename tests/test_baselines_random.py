"""The Random baseline (paper, two-stage track): reproducible, one uniform label per candidate, and a
task precision at its stated expectation."""

import numpy as np
from click.testing import CliRunner

from sixdtg.baselines.random_baseline import predict, stable_grasps
from sixdtg.benchmark.scorer import score
from sixdtg.benchmark.truth import GroundTruth
from sixdtg.benchmark.two_stage_file import read_two_stage
from sixdtg.benchmark.two_stage_track import random_expectation
from sixdtg.cli import main
from sixdtg.dataset import open_dataset
from sixdtg.reader import StoreReader
from sixdtg.vocab import vocabulary


def test_random_baseline_is_reproducible_uniform_and_at_its_expectation(small_dataset, tmp_path):
    """The Random baseline is seeded, labels every candidate with a uniform task, and scores within 3 points of its
    expectation counted from the scene store."""
    a = predict(small_dataset, tmp_path / "a.h5", seed=0)
    b = predict(small_dataset, tmp_path / "b.h5", seed=0)
    c = predict(small_dataset, tmp_path / "c.h5", seed=1)
    pa, pb, pc = read_two_stage(a), read_two_stage(b), read_two_stage(c)
    np.testing.assert_array_equal(pa.labels, pb.labels)
    assert not np.array_equal(pa.labels, pc.labels)
    ds = open_dataset(small_dataset)
    ctx = GroundTruth(ds)
    n = len(vocabulary().tasks)
    # one label per candidate (the target's scene-level grasps), drawn from all the tasks, never none
    for j, tid in enumerate(pa.triplet_ids):
        assert pa.of(j).stop - pa.of(j).start == len(stable_grasps(ctx, ds.index_of(tid)))
    assert pa.labels.min() >= 0 and pa.labels.max() < n
    share = np.bincount(pa.labels, minlength=n) / len(pa.labels)
    assert np.abs(share - 1 / n).max() < 0.03
    # the expectation, counted independently from the scene store: mean number of true tasks / n
    tasks = 0
    pairs = 0
    for i in ds.split_indices("test"):
        g = StoreReader(ds.path).grasps(int(ds.table["scene_index"][i]))
        m = g["task_mask"][g["object"] == ds.table["object"][i]]
        tasks += sum(bin(int(x)).count("1") for x in m)
        pairs += len(m)
    exp = random_expectation(ds, "test")
    assert abs(exp["precision"] - tasks / pairs / n) < 1e-12
    r = score(a, ds, bootstrap=200)
    prec = r["metrics"]["task_precision"]["mean"]
    assert abs(prec - exp["precision"]) < 0.03  # within 3 points of the expectation
    lo, hi = r["metrics"]["task_precision"]["ci95"]
    assert lo <= prec <= hi
    assert r["random_expectation"]["task_precision"] == exp["precision"]
    # Random never says none, so accuracy equals precision
    assert r["metrics"]["task_accuracy"]["mean"] == prec


def test_cli_baseline_random(small_dataset, tmp_path):
    """`sixdtg baseline random` writes its result and prints the two-stage board with the Random expectation."""
    r = CliRunner().invoke(
        main,
        [
            "baseline",
            "random",
            "--dataset",
            str(small_dataset),
            "--out",
            str(tmp_path / "r.h5"),
            "--result",
            str(tmp_path / "r.json"),
        ],
    )
    assert r.exit_code == 0, r.output
    assert "random (seed 0)" in r.output and "task_precision" in r.output and "Random expects" in r.output
    assert "## Two-stage track" in r.output and "One-stage track" not in r.output.split("## Two-stage track")[1][:200]
    assert (tmp_path / "r.json").is_file()


def test_cli_baseline_random_shows_progress_unless_told_not_to(small_dataset, tmp_path):
    """`baseline random` shows a progress bar while it reads and while it scores the candidates, and none with --no-
    progress."""
    import subprocess
    import sys

    def run(*extra):
        return subprocess.run(
            [
                sys.executable,
                "-m",
                "sixdtg",
                "baseline",
                "random",
                "--dataset",
                str(small_dataset),
                "--out-dir",
                str(tmp_path / f"run{len(extra)}"),
                *extra,
            ],
            capture_output=True,
            text=True,
        )

    on, off = run(), run("--no-progress")
    assert on.returncode == 0 and off.returncode == 0, on.stderr[-2000:] + off.stderr[-2000:]
    # a bar while the submission's candidates are read and another while they are scored
    assert on.stderr.count("candidates: 100%") == 2, on.stderr[-2000:]
    assert "candidates:" not in off.stderr
