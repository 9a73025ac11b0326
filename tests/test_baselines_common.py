"""Shared baseline parts: Gram-Schmidt rotations, the flip-invariant grasp loss, the torch dataset."""

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="install sixdtg[baselines] (torch) to test the baselines")

from sixdtg import gripper  # noqa: E402
from sixdtg.baselines.losses import gram_schmidt, grasp_loss, grasps_from_heads  # noqa: E402
from sixdtg.torch import TripletDataset, collate  # noqa: E402


def test_gram_schmidt_gives_orthonormal_rotations():
    """Gram-Schmidt of two vectors gives proper rotations whose third column is the first vector's direction."""
    g = torch.Generator().manual_seed(0)
    a, b = torch.randn(1000, 3, generator=g), torch.randn(1000, 3, generator=g)
    R = gram_schmidt(a, b)
    eye = torch.eye(3).expand(1000, 3, 3)
    assert torch.allclose(R.transpose(1, 2) @ R, eye, atol=1e-4)  # float32; one pair is nearly parallel
    assert torch.allclose(torch.linalg.det(R), torch.ones(1000), atol=1e-5)
    assert torch.allclose(R[:, :, 2], torch.nn.functional.normalize(a, dim=-1), atol=1e-6)


def test_heads_match_the_numpy_contact_formula():
    """The torch grasp heads build the poses of gripper.from_contact, the numpy contact formula."""
    g = torch.Generator().manual_seed(1)
    c, a, b = (
        torch.randn(20, 3, generator=g, dtype=torch.float64),
        torch.randn(20, 3, generator=g, dtype=torch.float64),
        torch.randn(20, 3, generator=g, dtype=torch.float64),
    )
    w = torch.rand(20, generator=g, dtype=torch.float64) * 0.08
    a_n = torch.nn.functional.normalize(a, dim=-1)
    b_o = torch.nn.functional.normalize(b - (b * a_n).sum(-1, keepdim=True) * a_n, dim=-1)
    T = grasps_from_heads(c, a, b, w).numpy()
    np.testing.assert_allclose(T, gripper.from_contact(c.numpy(), a_n.numpy(), b_o.numpy(), w.numpy()), atol=1e-9)


def test_grasp_loss_is_flip_invariant_zero_on_ground_truth_and_grows_with_error():
    """The grasp loss is zero on the ground truth and on its flip, grows with the error, and weights predictions by
    confidence."""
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
    """TripletDataset items have the stated shapes and nested masks, their subsampling is seeded, and collate batches
    them with ragged grasp lists."""
    ds = TripletDataset(small_dataset, "train", n_points=1024)
    assert len(ds) > 0
    it = ds[0]
    assert it["points"].shape == (1024, 3) and it["points"].dtype == torch.float32
    assert (
        it["target"].sum() > 0 and (it["taskness"] <= it["target"]).all() and (it["target"] <= it["objectness"]).all()
    )
    assert it["category_onehot"].sum() == 1 and it["task_onehot"].sum() == 1
    assert it["gt_grasps"].shape[1:] == (4, 4) and len(it["stable_grasps"]) >= len(it["gt_grasps"])
    again = TripletDataset(small_dataset, "train", n_points=1024)[0]
    assert torch.equal(again["points"], it["points"])  # seeded subsampling
    batch = collate([ds[0], ds[1 % len(ds)]])
    assert batch["points"].shape == (2, 1024, 3) and len(batch["gt_grasps"]) == 2


def _naive_grasp_loss(pred, gt, confidence=None):
    """The plain formula: every prediction against every candidate and its flip, minimum with gradient."""
    from sixdtg.baselines.losses import control_points

    p = control_points(pred)
    cand = torch.cat([control_points(gt), control_points(gt, flip=True)])
    per = (p[:, None] - cand[None]).norm(dim=-1).mean(-1).min(dim=1).values
    if confidence is not None:
        return (per * confidence).sum() / confidence.sum().clamp_min(1e-8)
    return per.mean()


@pytest.mark.parametrize("chunk", [None, 64])
def test_grasp_loss_value_and_gradient_equal_the_plain_minimum(chunk, monkeypatch):
    """The chunked nearest-grasp loss equals the plain minimum over every candidate and its flip, in value and
    gradient, with and without weights."""
    from scipy.spatial.transform import Rotation

    from sixdtg.baselines import losses

    if chunk is not None:  # several blocks of predictions in nearest_grasp
        monkeypatch.setattr(losses, "LABEL_CHUNK", chunk)
    rng = np.random.default_rng(6)
    gt = np.tile(np.eye(4), (40, 1, 1))
    gt[:, :3, :3] = Rotation.random(40, random_state=6).as_matrix()
    gt[:, :3, 3] = rng.normal(size=(40, 3)) * 0.05 + [0, 0, 0.7]
    g = torch.Generator().manual_seed(6)
    a, b = torch.randn(25, 3, generator=g, requires_grad=True), torch.randn(25, 3, generator=g, requires_grad=True)
    w = torch.rand(25, generator=g) * 0.08
    c = torch.tensor(gt[:25, :3, 3], dtype=torch.float32) + 0.01 * torch.randn(25, 3, generator=g)
    conf = torch.rand(25, generator=g)
    G = torch.tensor(gt, dtype=torch.float32)
    for weights in (None, conf):
        fast = grasp_loss(grasps_from_heads(c, a, b, w), G, weights)
        ref = _naive_grasp_loss(grasps_from_heads(c, a, b, w), G, weights)
        assert fast.item() == pytest.approx(ref.item(), rel=1e-6)
        ga, gb = torch.autograd.grad(fast, [a, b]), torch.autograd.grad(ref, [a, b])
        for u, v in zip(ga, gb):
            assert torch.allclose(u, v, atol=1e-6)


class _Table:
    """The two things validation_split reads of a dataset: split_indices and the scene of each triplet."""

    def __init__(self, split, scene, with_val=False):
        self.split, self.table, self.with_val = np.asarray(split), {"scene_index": np.asarray(scene)}, with_val

    def split_indices(self, name):
        from sixdtg.errors import InputError

        names = ["train", "test", "test_novel"] + (["val"] if self.with_val else [])
        if name not in names:
            raise InputError(f"unknown split {name!r}")
        return np.nonzero(self.split == names.index(name))[0]


def test_validation_split_holds_out_the_last_tenth_of_the_train_scenes():
    """validation_split holds out the last tenth of the train scenes (deterministically), nothing with one scene, and
    uses a val split when the dataset has one."""
    from sixdtg.baselines.validation import validation_split

    rng = np.random.default_rng(7)
    scene = np.sort(rng.integers(0, 40, 300))
    split = np.where(scene % 5 == 4, 1, 0)  # scenes 4, 9, ... are test scenes
    train, val, how = validation_split(_Table(split, scene))
    train_scenes = sorted(set(scene[split == 0].tolist()))
    held = train_scenes[-int(np.ceil(0.1 * len(train_scenes))) :]
    assert sorted(set(scene[val].tolist())) == held and str(held[-1]) in how
    assert not set(scene[train]) & set(held)
    assert sorted(np.concatenate([train, val]).tolist()) == np.nonzero(split == 0)[0].tolist()
    assert validation_split(_Table(split, scene))[1].tolist() == val.tolist()  # deterministic
    # one train scene: nothing to hold out
    tr, va, how1 = validation_split(_Table(np.zeros(5), np.full(5, 3)))
    assert len(tr) == 5 and len(va) == 0 and "one train scene" in how1
    # a dataset with a val split: that split, and the whole train split trains
    split_v = np.where(scene % 5 == 3, 3, split)
    tr, va, how2 = validation_split(_Table(split_v, scene, with_val=True))
    assert va.tolist() == np.nonzero(split_v == 3)[0].tolist() and tr.tolist() == np.nonzero(split_v == 0)[0].tolist()
    assert "val split" in how2


def test_validation_split_of_a_real_dataset_partitions_its_train_split(small_dataset):
    """On the small dataset, the validation split and the training triplets share no scene and together are the train
    split."""
    from sixdtg.baselines.validation import validation_split
    from sixdtg.dataset import open_dataset

    ds = open_dataset(small_dataset)
    train, val, _ = validation_split(ds)
    scene = np.asarray(ds.table["scene_index"])
    assert len(train) > 0 and not set(scene[train]) & set(scene[val])
    if len(val) == 0 or "val split" not in _:
        assert sorted(np.concatenate([train, val]).tolist()) == ds.split_indices("train").tolist()


def test_items_carry_the_plan_are_cached_and_survive_pickling(small_dataset):
    """Items carry the precomputed neighbourhood plan, are cached, survive pickling for spawned loader workers, and
    collate batches the plan."""
    import pickle

    from sixdtg.baselines.plan import geometry_plan

    levels = ((64, 0.05, 8), (16, 0.1, 8))
    ds = TripletDataset(small_dataset, "train", n_points=512, plan=(levels, 2), cache=True)
    it = ds[1]
    ref = geometry_plan(it["points"].numpy(), levels, 2)
    assert sorted(it["plan"]) == sorted(ref) and all(np.array_equal(it["plan"][k].numpy(), v) for k, v in ref.items())
    assert ds[1] is it  # cached
    again = pickle.loads(pickle.dumps(ds))  # what a spawned loader worker receives
    assert again[1] is not it and torch.equal(again[1]["points"], it["points"])
    assert torch.equal(again[1]["plan"]["ball1"], it["plan"]["ball1"])
    batch = collate([ds[0], ds[1]])
    assert batch["plan"]["fps0"].shape == (2, 64) and batch["plan"]["ball0"].shape == (2, 64, 8)
