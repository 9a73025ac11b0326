"""OSTG: shapes, rotations, overfitting a fixed mini-batch, determinism on CPU."""

import pytest

torch = pytest.importorskip("torch", reason="install sixdtg[baselines] (torch) to test the baselines")

from sixdtg.baselines.ostg import OSTG, OSTGConfig, losses  # noqa: E402
from sixdtg.baselines.runtime import seed_everything  # noqa: E402
from sixdtg.torch import TripletDataset, collate  # noqa: E402


@pytest.fixture(scope="module")
def batch(small_dataset):
    ds = TripletDataset(small_dataset, "train", n_points=512)
    return collate([ds[0], ds[1]])


def _train(batch, steps, seed=0):
    seed_everything(seed)
    model = OSTG(OSTGConfig.tiny())
    opt = torch.optim.Adam(model.parameters(), lr=3e-3)
    hist = []
    for step in range(steps):
        out = model(batch["points"], batch["category_onehot"], batch["task_onehot"], guide=batch)
        L = losses(model, batch, out, step)
        opt.zero_grad()
        L["total"].backward()
        opt.step()
        hist.append({k: float(v.detach()) for k, v in L.items()})
    return model, hist


def test_forward_shapes_and_rigid_grasps(batch):
    """OSTG's heads have the configured shapes, its task grasps are rigid, and the selected points nest (task within
    target within object points)."""
    model = OSTG(OSTGConfig.tiny())
    out = model(batch["points"], batch["category_onehot"], batch["task_onehot"])
    cfg = model.cfg
    assert out["objectness"].shape == (2, 512) and out["target"].shape == (2, cfg.n_obj)
    assert out["taskness"].shape == (2, cfg.n_target) and out["task_grasps"].shape == (2, cfg.n_task, 4, 4)
    R = out["task_grasps"][..., :3, :3]
    assert torch.allclose(R.transpose(-1, -2) @ R, torch.eye(3).expand_as(R), atol=1e-4)
    # the selected points nest: task points among target points among object points
    for b in range(2):
        assert set(out["i3"][b].tolist()) <= set(out["i2"][b].tolist()) <= set(out["i1"][b].tolist())


def test_overfits_a_fixed_mini_batch(batch):
    """Training OSTG on one fixed mini-batch lowers the total, task-grasp and objectness losses."""
    _, hist = _train(batch, 60)
    first, last = hist[0], hist[-1]
    assert last["total"] < 0.35 * first["total"], (first, last)
    assert first["task_grasp"] > 0 and last["task_grasp"] < 0.6 * first["task_grasp"]
    assert last["objectness"] < 0.3 * first["objectness"]


def test_training_is_deterministic_on_cpu(batch):
    """Two OSTG training runs with the same seed give the same losses on CPU."""
    _, h1 = _train(batch, 3, seed=7)
    _, h2 = _train(batch, 3, seed=7)
    assert h1 == h2
