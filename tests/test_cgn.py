"""Baseline 2 (Contact-GraspNet-style): shapes, rigid grasps, overfitting a fixed mini-batch, determinism."""

import pytest

torch = pytest.importorskip("torch", reason="install sixdtg[baselines] (torch) to test the baselines")

from sixdtg.baselines.cgn import CGN, CGNConfig, losses, predict_one  # noqa: E402
from sixdtg.baselines.runtime import seed_everything  # noqa: E402
from sixdtg.torch import TripletDataset, collate  # noqa: E402


@pytest.fixture(scope="module")
def batch(small_dataset):
    """Two triplets of the small dataset (any split: this overfits, it does not evaluate): among those with
    at least 15 task points in their 1024-point clouds, the two with the most ground-truth task grasps (a
    per-point grasp head can only reach a task grasp from a task point near its contacts). Chosen by these
    properties over every split, not by a count that one machine's build of one split happens to give."""
    items = []
    for split in ("train", "val", "test", "test_novel"):
        ds = TripletDataset(small_dataset, split, n_points=1024)
        items += [ds[k] for k in range(len(ds))]
    items = [it for it in items if float(it["taskness"].sum()) >= 15]
    assert len(items) >= 2, "the small dataset should have two triplets with at least 15 task points"
    items.sort(key=lambda it: (-len(it["gt_grasps"]), -float(it["taskness"].sum())))
    return collate(items[:2])


def _train(batch, steps, seed=0):
    seed_everything(seed)
    model = CGN(CGNConfig.tiny())
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    hist = []
    for step in range(steps):
        out = model(batch["points"], batch["category_onehot"], batch["task_onehot"])
        L = losses(model, batch, out, step)
        opt.zero_grad()
        L["total"].backward()
        opt.step()
        hist.append({k: float(v.detach()) for k, v in L.items()})
    return model, hist


def test_per_point_heads_and_one_hot_conditioning(batch):
    """The Contact-GraspNet-style model gives a rigid task grasp and a confidence per point, the task head reading
    the task one-hot and the stable head not."""
    seed_everything(0)
    model = CGN(CGNConfig.tiny())
    out = model(batch["points"], batch["category_onehot"], batch["task_onehot"])
    assert out["task_grasps"].shape == (2, 1024, 4, 4) and out["task_conf"].shape == (2, 1024)
    assert out["stable_grasps"].shape == (2, 1024, 4, 4)
    R = out["task_grasps"][..., :3, :3]
    assert torch.allclose(R.transpose(-1, -2) @ R, torch.eye(3).expand_as(R), atol=1e-4)
    # the task head depends on the task one-hot, the stable head does not
    other = torch.roll(batch["task_onehot"], 1, dims=1)
    out2 = model(batch["points"], batch["category_onehot"], other)
    assert not torch.allclose(out["task_conf"], out2["task_conf"])
    assert torch.allclose(out["stable_conf"], out2["stable_conf"])


def test_overfits_a_fixed_mini_batch(batch):
    """Training on one fixed mini-batch lowers the loss and makes the most confident points the target's task points."""
    model, hist = _train(batch, 60)
    first, last = hist[0], hist[-1]
    assert last["total"] < 0.35 * first["total"], (first, last)
    assert last["task_grasp"] < 0.6 * first["task_grasp"]
    # after overfitting, the most confident points are task points of the target
    model.eval()
    one = {k: (v[:1] if isinstance(v, torch.Tensor) else v[:1]) for k, v in batch.items()}
    g, s = predict_one(model, one, 10)
    o = model(one["points"], one["category_onehot"], one["task_onehot"])
    top = torch.sigmoid(o["task_conf"][0]).argsort(descending=True)[:10]
    assert one["taskness"][0, top].mean() >= 0.5  # against a base rate of about 2%
    assert g.shape == (10, 4, 4) and (s[:-1] >= s[1:]).all()


def test_training_is_deterministic_on_cpu(batch):
    """Two training runs with the same seed give the same losses on CPU."""
    _, h1 = _train(batch, 3, seed=5)
    _, h2 = _train(batch, 3, seed=5)
    assert h1 == h2


def test_the_ablation_variants_see_what_their_rows_say(batch):
    """cgn-plain (the paper's "Contact-GraspNet") is told neither object nor task: its grasps are the same
    for every query of a cloud, where Baseline 2's change with the task. cgn-tps (+ TPS) keeps OSTG's point
    selection (which reads the task) but its grasp head has no task input."""
    from sixdtg.baselines.cgn import CGNPlainConfig
    from sixdtg.baselines.ostg import OSTG, OSTGConfig, TPSConfig
    from sixdtg.baselines.registry import method

    seed_everything(0)
    other = batch["task_onehot"].roll(1, dims=1)
    for cfg, same in ((CGNPlainConfig.tiny(), True), (CGNConfig.tiny(), False)):
        model = CGN(cfg).eval()
        with torch.no_grad():
            a = model(batch["points"], batch["category_onehot"], batch["task_onehot"])
            b = model(batch["points"], batch["category_onehot"].roll(1, dims=1), other)
        assert torch.equal(a["task_grasps"], b["task_grasps"]) is same
    assert isinstance(CGNPlainConfig.tiny(), CGNPlainConfig) and not CGNPlainConfig.tiny().conditioned
    full, tps = OSTG(OSTGConfig.tiny()), OSTG(TPSConfig.tiny())
    c = full.backbone.out_channels
    assert full.grasp[0].weight.shape[1] == c + OSTGConfig.tiny().n_tasks
    assert tps.grasp[0].weight.shape[1] == c
    assert tps.taskness[0].weight.shape[1] == c + TPSConfig.tiny().n_tasks  # selection still reads the task
    assert method("cgn-plain").config is CGNPlainConfig and method("cgn-tps").config is TPSConfig


@pytest.mark.slow
@pytest.mark.train
def test_ablation_variants_train_predict_and_score_from_the_cli(small_dataset, tmp_path):
    """The cgn-plain and cgn-tps ablations train, predict and score through the CLI, and their checkpoints name their
    method."""
    import json

    from click.testing import CliRunner

    from sixdtg.cli import main

    for name in ("cgn-plain", "cgn-tps"):
        out = tmp_path / name
        r = CliRunner().invoke(
            main,
            [
                "baseline",
                name,
                "--dataset",
                str(small_dataset),
                "--tiny",
                "--steps",
                "2",
                "--val-every",
                "0",
                "--out-dir",
                str(out),
                "--no-progress",
            ],
        )
        assert r.exit_code == 0, r.output
        res = json.loads((out / "result-test.json").read_text())
        assert res["track"] == "one-stage" and res["method"] == name
        ck = torch.load(out / f"{name}.pt", map_location="cpu", weights_only=True)
        assert ck["method"] == name
