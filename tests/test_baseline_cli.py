"""The learned baselines end to end through the CLI: train, predict, validate, score; the train and
predict subcommands; checkpoint checks; determinism of a whole run for a seed."""

import json

import pytest

pytest.importorskip("torch", reason="install sixdtg[baselines] (torch) to test the baselines")

from click.testing import CliRunner  # noqa: E402

from sixdtg import format as fmt  # noqa: E402
from sixdtg.benchmark.predictions import read_predictions  # noqa: E402
from sixdtg.benchmark.scorer import score, validate  # noqa: E402
from sixdtg.cli import main  # noqa: E402
from sixdtg.dataset import open_dataset  # noqa: E402

TINY = ["--steps", "4", "--batch-size", "2", "--n-points", "512", "--tiny", "--no-progress"]


@pytest.mark.train
@pytest.mark.parametrize("name", ["two-stage", "cgn"])
def test_train_predict_score(name, small_dataset, tmp_path):
    """`sixdtg baseline two-stage|cgn` trains, predicts, validates and scores its track end to end, writing the
    predictions, the result and run.json."""
    out = tmp_path / name
    r = CliRunner().invoke(main, ["baseline", name, "--dataset", str(small_dataset), "--out-dir", str(out), *TINY])
    assert r.exit_code == 0, r.output
    assert f"trained {name} 4 steps" in r.output and "s per triplet" in r.output
    res = json.loads((out / "result-test.json").read_text())
    if name == "two-stage":  # the two-stage track: a task label (or none) for every candidate
        from sixdtg.benchmark.two_stage_file import read_two_stage

        assert "task_precision" in r.output and res["track"] == "two-stage"
        p = read_two_stage(out / "two-stage-test.h5")
        assert 0 <= res["metrics"]["task_precision"]["mean"] <= 1
    else:
        assert "success_rate@1" in r.output
        p = read_predictions(out / "predictions-test.h5")
        validate(out / "predictions-test.h5", open_dataset(small_dataset))
        assert res["metrics"]["success_rate@1"]["mean"] >= 0
    assert p.method == name
    run = json.loads((out / "run.json").read_text())
    assert run["seed"] == 0 and run["train"]["steps"] == 4 and run["predict"]["triplets"] == len(p.triplet_ids)


@pytest.mark.slow
@pytest.mark.train
def test_two_stage_keeps_only_ground_truth_stable_grasps(small_dataset, tmp_path):
    """Two-stage predictions are a subset of the target's stable grasps, so its precision is that of a
    classifier of them; with threshold 0 and top-k large it keeps every stable grasp it scores (at most --max-candidates)."""
    import numpy as np

    ck = tmp_path / "ts.pt"
    r = CliRunner().invoke(
        main, ["baseline", "train", "two-stage", "--dataset", str(small_dataset), "--checkpoint", str(ck), *TINY]
    )
    assert r.exit_code == 0, r.output
    r = CliRunner().invoke(
        main,
        [
            "baseline",
            "predict",
            "two-stage",
            "--dataset",
            str(small_dataset),
            "--checkpoint",
            str(ck),
            "--out",
            str(tmp_path / "p.h5"),
            "--threshold",
            "0",
            "--top-k",
            "100000",
            "--max-candidates",
            "600",
            "--n-points",
            "512",
            "--no-progress",
        ],
    )
    assert r.exit_code == 0, r.output
    p = read_predictions(tmp_path / "p.h5")
    ds = open_dataset(small_dataset)
    for k, tid in enumerate(p.triplet_ids[:5]):
        t = ds[tid]
        T = p.transforms[p.of(k)]
        assert len(T) == min(len(t.stable_grasps), 600, fmt.MAX_GRASPS_PER_TRIPLET)
        d = np.linalg.norm(T[:, None, :3, 3] - t.stable_grasps[None, :, :3, 3], axis=-1).min(1)
        assert d.max() < 1e-5


@pytest.mark.slow
@pytest.mark.train
def test_subcommands_are_deterministic_for_a_seed(small_dataset, tmp_path):
    """`baseline train` then `baseline predict` with one seed give identical predictions twice, and the file scores."""
    files = []
    for run in ("a", "b"):
        ck = tmp_path / run / "cgn.pt"
        r = CliRunner().invoke(
            main,
            [
                "baseline",
                "train",
                "cgn",
                "--dataset",
                str(small_dataset),
                "--checkpoint",
                str(ck),
                "--seed",
                "3",
                *TINY,
            ],
        )
        assert r.exit_code == 0, r.output
        f = tmp_path / run / "p.h5"
        r = CliRunner().invoke(
            main,
            [
                "baseline",
                "predict",
                "cgn",
                "--dataset",
                str(small_dataset),
                "--checkpoint",
                str(ck),
                "--out",
                str(f),
                "--n-points",
                "512",
                "--seed",
                "3",
                "--no-progress",
            ],
        )
        assert r.exit_code == 0, r.output
        files.append(read_predictions(f))
    assert (files[0].transforms == files[1].transforms).all() and (files[0].scores == files[1].scores).all()
    s = score(tmp_path / "a" / "p.h5", small_dataset, bootstrap=10)
    assert 0 <= s["metrics"]["coverage@all"]["mean"] <= 1


@pytest.mark.train
def test_bad_checkpoints_are_refused(small_dataset, tmp_path):
    """Predicting from a file that is no checkpoint, or from another method's checkpoint, is refused naming it, and
    writes nothing."""
    bad = tmp_path / "junk.pt"
    bad.write_bytes(b"not a checkpoint")
    r = CliRunner().invoke(
        main,
        [
            "baseline",
            "predict",
            "cgn",
            "--dataset",
            str(small_dataset),
            "--checkpoint",
            str(bad),
            "--out",
            str(tmp_path / "p.h5"),
            "--no-progress",
        ],
    )
    assert r.exit_code != 0 and "junk.pt: not a sixdtg checkpoint" in r.output
    ck = tmp_path / "ts.pt"
    CliRunner().invoke(
        main,
        [
            "baseline",
            "train",
            "two-stage",
            "--dataset",
            str(small_dataset),
            "--checkpoint",
            str(ck),
            "--steps",
            "1",
            "--tiny",
            "--n-points",
            "256",
            "--no-progress",
        ],
    )
    r = CliRunner().invoke(
        main,
        [
            "baseline",
            "predict",
            "cgn",
            "--dataset",
            str(small_dataset),
            "--checkpoint",
            str(ck),
            "--out",
            str(tmp_path / "p.h5"),
            "--no-progress",
        ],
    )
    assert r.exit_code != 0 and "a checkpoint of 'two-stage', expected 'cgn'" in r.output
    assert not (tmp_path / "p.h5").exists()


def test_cuda_request_without_a_gpu_is_a_clear_error(small_dataset, tmp_path):
    """`--device cuda` on a machine without a GPU is a clear error."""
    import torch

    if torch.cuda.is_available():
        pytest.skip("a CUDA device is present")
    r = CliRunner().invoke(
        main,
        [
            "baseline",
            "train",
            "cgn",
            "--dataset",
            str(small_dataset),
            "--checkpoint",
            str(tmp_path / "c.pt"),
            "--device",
            "cuda",
            *TINY,
        ],
    )
    assert r.exit_code != 0 and "no CUDA device is available" in r.output
