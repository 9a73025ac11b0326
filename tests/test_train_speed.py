"""The fast training path: the loader (workers, precomputed neighbourhoods) changes nothing but the
speed, a run is deterministic for a seed, and validation is recorded against step in the history."""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="install sixdtg[baselines] (torch) to test the baselines")

from sixdtg.baselines import registry as R  # noqa: E402
from sixdtg.baselines import train as T  # noqa: E402
from sixdtg.baselines import validation as V  # noqa: E402
from sixdtg.baselines.train import TrainConfig, history_path, train  # noqa: E402


def _cfg(**kw):
    base = dict(method="ostg", steps=3, batch_size=2, n_points=256, tiny=True, val_every=0)
    return TrainConfig(**{**base, **kw})


@pytest.mark.train
def test_training_is_the_same_for_any_number_of_workers_and_deterministic(small_dataset, tmp_path):
    """Training gives the same losses and weights with 0 or 1 loader workers and twice for one seed, and other losses
    for another seed."""
    runs = {}
    for name, workers in (("a", 0), ("b", 0), ("w", 1)):
        st = train(small_dataset, tmp_path / f"{name}.pt", _cfg(seed=3, workers=workers))
        assert st["workers"] == workers
        ck = torch.load(tmp_path / f"{name}.pt", weights_only=True)
        runs[name] = (ck["loss_history"], ck["state_dict"])
    for name in ("b", "w"):
        assert runs[name][0] == runs["a"][0]
        assert all(torch.equal(runs[name][1][k], v) for k, v in runs["a"][1].items())
    train(small_dataset, tmp_path / "c.pt", _cfg(seed=4, workers=0))
    assert torch.load(tmp_path / "c.pt", weights_only=True)["loss_history"] != runs["a"][0], "another seed, another run"


def test_training_on_precomputed_neighbourhoods_equals_the_torch_path(small_dataset):
    """One OSTG step on a batch with the loader's plan gives the losses of the model computing it."""
    from sixdtg.baselines.ostg import OSTG, OSTGConfig
    from sixdtg.baselines.runtime import seed_everything
    from sixdtg.torch import TripletDataset, collate

    cfg = OSTGConfig.tiny()
    plan = R.backbone_plan(cfg)
    data = TripletDataset(small_dataset, "train", n_points=256, plan=plan)
    batch = collate([data[0], data[len(data) - 1]])
    seed_everything(0)
    model = OSTG(cfg)
    with_plan = R.ostg_step(model, batch, 0)
    without = R.ostg_step(model, {k: v for k, v in batch.items() if k != "plan"}, 0)
    for k in with_plan:
        assert with_plan[k].item() == pytest.approx(without[k].item(), rel=1e-4, abs=1e-6), k


@pytest.mark.train
def test_validation_metrics_are_recorded_against_step(small_dataset, tmp_path, monkeypatch, capsys):
    """With validation triplets (here: the test split, standing in for held-out train scenes, as the small
    dataset has one train scene), the history holds the loss of every step and the validation loss
    and metrics at every val_every steps and at the last."""
    from sixdtg.dataset import open_dataset

    ds = open_dataset(small_dataset)
    test = ds.split_indices("test")
    monkeypatch.setattr(
        T, "validation_split", lambda d: (d.split_indices("train"), test, "the test split, for the test")
    )
    st = train(small_dataset, tmp_path / "run" / "ostg.pt", _cfg(steps=5, val_every=2, val_triplets=4, workers=0))
    h = json.loads(history_path(tmp_path / "run" / "ostg.pt").read_text())
    assert h["format"] == T.HISTORY_FORMAT and h["method"] == "ostg" and h["dataset_hash"] == ds.benchmark_hash
    assert h["loss"]["step"] == [1, 2, 3, 4, 5] and len(h["loss"]["total"]) == 5
    assert set(h["loss"]) >= {"objectness", "task_grasp", "stable_grasp"}
    assert [v["step"] for v in h["val"]] == [2, 4, 5]
    assert h["validation"]["triplets"] == 4 and "test split" in h["validation"]["how"]
    for v in h["val"]:
        assert np.isfinite(v["loss"]) and v["loss"] > 0
        for m in V.VAL_METRICS:
            assert v[m] is None or 0.0 <= v[m] <= 1.0, (m, v[m])
    assert st["validation"] == h["val"][-1] and st["validation_seconds"] > 0
    # without a bar, a line at every validation: the step, the mean loss since the last line, the metrics
    lines = [ln for ln in capsys.readouterr().err.splitlines() if ln.startswith("train ostg: step")]
    assert [ln.split(",")[0] for ln in lines] == ["train ostg: step 2/5", "train ostg: step 4/5"]
    for ln, a, v in zip(lines, (0, 2), h["val"]):
        assert f"loss {np.mean(h['loss']['total'][a : a + 2]):.4f} (last 2 steps)" in ln and "it/s" in ln
        for m in V.VAL_METRICS:
            assert f"{m} " + ("-" if v[m] is None else f"{100 * v[m]:.1f}%") in ln, (m, ln)
    # validation leaves training alone: the same losses as a run without it
    plain = train(small_dataset, tmp_path / "plain.pt", _cfg(steps=5, workers=0))
    assert json.loads(history_path(tmp_path / "plain.pt").read_text())["loss"]["total"] == h["loss"]["total"]
    assert plain["validation"] is None
    # the figure reads the same history
    from sixdtg.viz.charts import HISTORY_FORMAT, training_curve

    assert HISTORY_FORMAT == T.HISTORY_FORMAT
    assert training_curve(history_path(tmp_path / "run" / "ostg.pt"), tmp_path / "c.png", size=(320, 240)).is_file()


def test_validator_scores_like_the_benchmark(small_dataset):
    """The validation metrics of a triplet are the benchmark's one-stage metrics of its predictions."""
    from sixdtg.baselines.runtime import seed_everything
    from sixdtg.benchmark import metrics as M
    from sixdtg.benchmark.truth import GroundTruth, ground_truth_object_frame
    from sixdtg.dataset import open_dataset
    from sixdtg.torch import TripletDataset, collate

    ds = open_dataset(small_dataset)
    idx = ds.split_indices("test")[:3]
    m = R.method("cgn")
    seed_everything(0)
    mcfg = m.config.tiny()
    model = m.model(mcfg)
    cfg = _cfg(method="cgn", val_triplets=3)
    v = V.Validator(small_dataset, idx, m, mcfg, cfg, torch.device("cpu"))(model, 7)
    data = TripletDataset(small_dataset, n_points=cfg.n_points, seed=cfg.seed, index=idx)
    ctx = GroundTruth(ds)
    rows = []
    for k, i in enumerate(idx):
        g, s = m.predict_one(model.eval(), collate([data[k]]), 100)
        gt, pts, T_oc = ground_truth_object_frame(ctx, int(i))
        rows.append(M.triplet_metrics(T_oc @ g.double().numpy(), s.double().numpy(), gt, pts))
    assert v["step"] == 7
    for name in V.VAL_METRICS:
        vals = [r[name] for r in rows if r[name] is not None]
        assert v[name] == pytest.approx(float(np.mean(vals)) if vals else None, abs=1e-9), name


@pytest.mark.train
def test_an_interrupted_run_resumes_to_the_same_weights_and_history(small_dataset, tmp_path, monkeypatch):
    """A run stopped after its state was saved continues with --resume to exactly what an uninterrupted
    run gives (losses, validation records, weights); the state goes when the run is complete."""
    import dataclasses

    from sixdtg.dataset import open_dataset
    from sixdtg.errors import InputError

    test = open_dataset(small_dataset).split_indices("test")  # held-out stand-in, as in the test above
    monkeypatch.setattr(
        T, "validation_split", lambda d: (d.split_indices("train"), test, "the test split, for the test")
    )
    cfg = _cfg(seed=5, steps=6, workers=0, val_every=3, val_triplets=2)
    whole = train(small_dataset, tmp_path / "whole.pt", cfg, save_every=2)
    assert not T.resume_path(tmp_path / "whole.pt").exists()

    real = R.METHODS["ostg"]
    calls = {"n": 0}

    def dies_at_step_5(model, batch, step):
        calls["n"] += 1
        if step == 4:
            raise KeyboardInterrupt
        return real.step(model, batch, step)

    monkeypatch.setitem(R.METHODS, "ostg", dataclasses.replace(real, step=dies_at_step_5))
    ck = tmp_path / "cut.pt"
    with pytest.raises(KeyboardInterrupt):
        train(small_dataset, ck, cfg, save_every=2)
    assert T.resume_path(ck).is_file() and not ck.exists()
    monkeypatch.setitem(R.METHODS, "ostg", real)
    with pytest.raises(InputError, match="other settings .*lr"):
        train(small_dataset, ck, dataclasses.replace(cfg, lr=0.5), resume=True, save_every=2)
    resumed = train(small_dataset, ck, cfg, resume=True, save_every=2)
    a = torch.load(tmp_path / "whole.pt", weights_only=True)
    b = torch.load(ck, weights_only=True)
    assert a["loss_history"] == b["loss_history"] and len(b["loss_history"]) == 6
    assert all(torch.equal(a["state_dict"][k], v) for k, v in b["state_dict"].items())
    ha = json.loads(history_path(tmp_path / "whole.pt").read_text())
    hb = json.loads(history_path(ck).read_text())
    assert ha["loss"] == hb["loss"]
    strip = lambda recs: [{k: v for k, v in r.items() if "seconds" not in k} for r in recs]  # noqa: E731
    assert strip(ha["val"]) == strip(hb["val"]) and [r["step"] for r in hb["val"]] == [3, 6]
    assert not T.resume_path(ck).exists()
    assert resumed["steps"] == whole["steps"] == 6 and resumed["seconds"] > 0
    with pytest.raises(InputError, match="no saved state"):
        train(small_dataset, tmp_path / "none.pt", cfg, resume=True)
