"""OSTG end to end: train a few steps, predict the test split, validate and score through the CLI; a checkpoint
of another dataset is refused."""

import pytest

pytest.importorskip("torch", reason="install sixdtg[baselines] (torch) to test the baselines")

from click.testing import CliRunner  # noqa: E402

from sixdtg.benchmark.predictions import read_predictions  # noqa: E402
from sixdtg.cli import main  # noqa: E402
from sixdtg.errors import InputError  # noqa: E402


@pytest.mark.slow
@pytest.mark.train
def test_ostg_train_predict_score(small_dataset, tmp_path):
    """`sixdtg baseline ostg` trains, predicts, validates and scores, and predicting again with --skip-train gives
    the same file content."""
    out = tmp_path / "run"
    r = CliRunner().invoke(
        main,
        [
            "baseline",
            "ostg",
            "--dataset",
            str(small_dataset),
            "--out-dir",
            str(out),
            "--steps",
            "4",
            "--batch-size",
            "2",
            "--n-points",
            "512",
            "--tiny",
            "--no-progress",
        ],
    )
    assert r.exit_code == 0, r.output
    assert "trained ostg 4 steps" in r.output and "s per triplet" in r.output and "success_rate@1" in r.output
    p = read_predictions(out / "predictions-test.h5")
    assert p.method == "ostg" and len(p.scores) > 0
    assert (out / "result-test.json").is_file()
    # predicting again with the checkpoint gives the same file content
    r2 = CliRunner().invoke(
        main,
        [
            "baseline",
            "ostg",
            "--dataset",
            str(small_dataset),
            "--out-dir",
            str(out),
            "--n-points",
            "512",
            "--skip-train",
            "--no-progress",
        ],
    )
    assert r2.exit_code == 0, r2.output
    p2 = read_predictions(out / "predictions-test.h5")
    assert (p2.transforms == p.transforms).all()


def test_checkpoint_of_another_dataset_is_refused(small_dataset, tmp_path):
    """Predicting with a checkpoint trained on another dataset is refused before predicting (a shipped OSTG
    checkpoint, its dataset hash changed: no training needed)."""
    import torch

    from sixdtg.baselines import shipped
    from sixdtg.baselines.train import predict

    card = next(c for c in map(shipped.read_card, shipped.cards()) if c["method"] == "ostg")
    src, _ = shipped.shipped("ostg", card["dataset_hash"])
    ck = tmp_path / "ostg.pt"
    d = torch.load(src, weights_only=True)
    d["dataset_hash"] = "0" * 64
    torch.save(d, ck)
    with pytest.raises(InputError, match="trained on dataset"):
        predict(small_dataset, ck, tmp_path / "p.h5", n_points=256)
