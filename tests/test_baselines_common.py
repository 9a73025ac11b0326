"""Shared baseline parts: Gram-Schmidt rotations, the flip-invariant grasp loss, the torch dataset."""

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="install sixdtg[baselines] (torch) to test the baselines")

from sixdtg import gripper  # noqa: E402
from sixdtg.baselines.common import TripletDataset, collate, grasp_loss, grasps_from_heads, gram_schmidt  # noqa: E402


def test_gram_schmidt_gives_orthonormal_rotations():
    g = torch.Generator().manual_seed(0)
    a, b = torch.randn(1000, 3, generator=g), torch.randn(1000, 3, generator=g)
    R = gram_schmidt(a, b)
    eye = torch.eye(3).expand(1000, 3, 3)
    assert torch.allclose(R.transpose(1, 2) @ R, eye, atol=1e-4)  # float32; one pair is nearly parallel
    assert torch.allclose(torch.linalg.det(R), torch.ones(1000), atol=1e-5)
    assert torch.allclose(R[:, :, 2], torch.nn.functional.normalize(a, dim=-1), atol=1e-6)


def test_heads_match_the_numpy_contact_formula():
    g = torch.Generator().manual_seed(1)
    c, a, b = torch.randn(20, 3, generator=g, dtype=torch.float64), torch.randn(20, 3, generator=g, dtype=torch.float64), torch.randn(20, 3, generator=g, dtype=torch.float64)
    w = torch.rand(20, generator=g, dtype=torch.float64) * 0.08
    a_n = torch.nn.functional.normalize(a, dim=-1)
    b_o = torch.nn.functional.normalize(b - (b * a_n).sum(-1, keepdim=True) * a_n, dim=-1)
    T = grasps_from_heads(c, a, b, w).numpy()
    np.testing.assert_allclose(T, gripper.from_contact(c.numpy(), a_n.numpy(), b_o.numpy(), w.numpy()), atol=1e-9)


def test_grasp_loss_is_flip_invariant_zero_on_ground_truth_and_grows_with_error():
    from scipy.spatial.transform import Rotation

    R = Rotation.random(30, random_state=2).as_matrix()
    gt = np.tile(np.eye(4), (30, 1, 1))
    gt[:, :3, :3] = R
    gt[:, :3, 3] = np.random.default_rng(0).normal(size=(30, 3)) * 0.1
    G = torch.tensor(gt, dtype=torch.float32)
    assert grasp_loss(G, G).item() < 1e-6
    flipped = torch.tensor(gripper.flip(gt), dtype=torch.float32)
    assert grasp_loss(flipped, G).item() < 1e-6  # a flipped prediction is the same grasp
    assert abs(grasp_loss(G[:10], flipped).item() - grasp_loss(G[:10], G).item()) < 1e-6
    moved = G.clone()
    moved[:, :3, 3] += 0.01
    far = G.clone()
    far[:, :3, 3] += 0.05
    assert 0 < grasp_loss(moved, G) < grasp_loss(far, G)
    conf = torch.zeros(30)
    conf[0] = 1
    assert grasp_loss(far, G, conf).item() == pytest.approx(grasp_loss(far[:1], G).item(), rel=1e-5)


def test_triplet_dataset_items_and_collate(small_dataset):
    ds = TripletDataset(small_dataset, "train", n_points=1024)
    assert len(ds) > 0
    it = ds[0]
    assert it["points"].shape == (1024, 3) and it["points"].dtype == torch.float32
    assert it["target"].sum() > 0 and (it["taskness"] <= it["target"]).all() and (it["target"] <= it["objectness"]).all()
    assert it["category_onehot"].sum() == 1 and it["task_onehot"].sum() == 1
    assert it["gt_grasps"].shape[1:] == (4, 4) and len(it["stable_grasps"]) >= len(it["gt_grasps"])
    again = TripletDataset(small_dataset, "train", n_points=1024)[0]
    assert torch.equal(again["points"], it["points"])  # seeded subsampling
    batch = collate([ds[0], ds[1 % len(ds)]])
    assert batch["points"].shape == (2, 1024, 3) and len(batch["gt_grasps"]) == 2
