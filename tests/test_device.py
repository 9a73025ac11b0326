"""Device selection: the code runs where it is told (CPU here and in CI), and --device cuda without a
GPU is a clear error. Mixed precision's code path runs on CPU in bfloat16."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch", reason="install sixdtg[baselines] (torch) to test the baselines")

from click.testing import CliRunner  # noqa: E402

from sixdtg.baselines import runtime as RT  # noqa: E402
from sixdtg.baselines import train as T  # noqa: E402
from sixdtg.errors import InputError  # noqa: E402


def test_device_names_resolve_or_fail_clearly(monkeypatch):
    """Device names resolve (an unknown one or cuda without a GPU is refused), and a cuda run gets float16 autocast,
    the larger batch and loader workers, a cpu run bfloat16 only when asked."""
    assert RT.resolve_device("cpu") == torch.device("cpu")
    with pytest.raises(InputError, match="valid: cpu, cuda"):
        RT.resolve_device("tpu")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(InputError, match="--device cuda: no CUDA device"):
        RT.resolve_device("cuda")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    dev = RT.resolve_device("cuda")
    assert dev == torch.device("cuda")
    # what a cuda run gets: float16 autocast with gradient scaling, the larger batch, several loader workers
    assert RT.amp_dtype(T.TrainConfig(device="cuda").amp, dev) == torch.float16
    assert RT.amp_dtype(T.TrainConfig(device="cuda", amp=False).amp, dev) is None
    assert T.TrainConfig.for_device("cuda").batch_size == T.GPU_BATCH_SIZE
    assert T.TrainConfig.for_device("cuda", batch_size=8).batch_size == 8
    assert T.TrainConfig.for_device("cpu").batch_size == 4
    assert RT.loader_workers(T.TrainConfig().workers, dev) >= 1
    assert RT.amp_dtype(T.TrainConfig().amp, torch.device("cpu")) is None
    assert RT.amp_dtype(T.TrainConfig(amp=True).amp, torch.device("cpu")) == torch.bfloat16


def test_batches_move_to_the_device_they_are_told():
    """Every tensor of a batch, the plan's and the ragged grasp lists' too, goes to the given device
    ('meta': a device other than cpu that exists without a GPU)."""
    batch = {
        "points": torch.zeros(2, 5, 3),
        "gt_grasps": [torch.eye(4)[None], torch.eye(4)[None]],
        "id": ["a", "b"],
        "plan": {"fps0": torch.zeros(2, 3, dtype=torch.long), "w0": torch.ones(2, 5, 3)},
    }
    out = RT.to_device(batch, torch.device("meta"))
    assert out["points"].device.type == "meta" and all(g.device.type == "meta" for g in out["gt_grasps"])
    assert all(v.device.type == "meta" for v in out["plan"].values()) and out["id"] == ["a", "b"]
    assert batch["points"].device.type == "cpu"  # the input is left as it was


@pytest.mark.train
def test_training_runs_on_the_device_it_is_told_with_and_without_mixed_precision(small_dataset, tmp_path):
    """Training runs on the CPU with and without bfloat16 mixed precision, with finite losses and float32 weights
    saved."""
    cfg = dict(method="cgn", steps=2, batch_size=2, n_points=256, tiny=True, val_every=0, workers=0)
    st = T.train(small_dataset, tmp_path / "a.pt", T.TrainConfig(device="cpu", **cfg))
    assert st["device"] == "cpu" and st["amp"] is None
    st = T.train(small_dataset, tmp_path / "b.pt", T.TrainConfig(device="cpu", amp=True, **cfg))
    assert st["device"] == "cpu" and st["amp"] == "bfloat16"
    assert all(
        torch.isfinite(torch.tensor(x)) for x in torch.load(tmp_path / "b.pt", weights_only=True)["loss_history"]
    )
    ck = torch.load(tmp_path / "b.pt", weights_only=True)
    assert all(
        v.dtype == torch.float32 for v in ck["state_dict"].values() if v.is_floating_point()
    )  # weights stay float32


@pytest.mark.skipif(torch.cuda.is_available(), reason="checks the error of a machine without a GPU")
def test_cli_device_cuda_without_a_gpu_is_a_clear_error(small_dataset, tmp_path):
    """`baseline train --device cuda` without a GPU is a clear error and writes no checkpoint."""
    from sixdtg.cli import main

    r = CliRunner().invoke(
        main,
        [
            "baseline",
            "train",
            "ostg",
            "--dataset",
            str(small_dataset),
            "--device",
            "cuda",
            "--steps",
            "1",
            "--tiny",
            "--checkpoint",
            str(tmp_path / "x.pt"),
            "--no-progress",
        ],
    )
    assert r.exit_code != 0 and "--device cuda: no CUDA device is available" in r.output
    assert not (tmp_path / "x.pt").exists()
