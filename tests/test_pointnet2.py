"""Pure-torch PointNet++: FPS against a naive loop, ball query, shapes, gradients, determinism."""

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="install sixdtg[baselines] (torch) to test the baselines")

from sixdtg.baselines.pointnet2 import PointNet2, ball_query, farthest_point_sample, gather  # noqa: E402


def naive_fps(points: np.ndarray, n: int) -> list[int]:
    chosen = [0]
    d = np.full(len(points), np.inf)
    for _ in range(n - 1):
        d = np.minimum(d, ((points - points[chosen[-1]]) ** 2).sum(1))
        chosen.append(int(np.argmax(d)))
    return chosen


def test_fps_equals_naive_loop():
    """Farthest point sampling picks the same points, in the same order, as the naive loop."""
    g = torch.Generator().manual_seed(0)
    xyz = torch.rand(3, 500, 3, generator=g, dtype=torch.float64)
    idx = farthest_point_sample(xyz, 64)
    for b in range(3):
        assert idx[b].tolist() == naive_fps(xyz[b].numpy(), 64)
    assert len(set(idx[0].tolist())) == 64


def test_ball_query_finds_neighbours_within_radius_in_index_order():
    """Ball query returns the first neighbours within the radius in index order, padded with the first one."""
    g = torch.Generator().manual_seed(1)
    xyz = torch.rand(2, 300, 3, generator=g)
    centres = gather(xyz, farthest_point_sample(xyz, 16))
    idx = ball_query(0.2, 8, xyz, centres)
    assert idx.shape == (2, 16, 8)
    d = (gather(xyz, idx) - centres.unsqueeze(2)).norm(dim=-1)
    assert (d <= 0.2 + 1e-6).all()
    for b in range(2):
        for s in range(16):
            within = torch.nonzero(((xyz[b] - centres[b, s]) ** 2).sum(-1) <= 0.04).flatten().tolist()
            expect = within[:8] + [within[0]] * max(0, 8 - len(within))
            assert idx[b, s].tolist() == expect


def test_backbone_shapes_gradients_and_determinism():
    """The PointNet++ backbone gives per-point features of the stated width, finite gradients to every parameter, and
    the same output for the same seed."""
    torch.manual_seed(0)
    net = PointNet2(levels=[(64, 0.2, 16, [16, 32]), (16, 0.4, 16, [32, 64])], fp=[[64], [32]], in_channels=1)
    xyz = torch.rand(2, 256, 3)
    feat = torch.rand(2, 1, 256)
    out = net(xyz, feat)
    assert out.shape == (2, 32, 256) and net.out_channels == 32
    out.sum().backward()
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in net.parameters())
    torch.manual_seed(0)
    net2 = PointNet2(levels=[(64, 0.2, 16, [16, 32]), (16, 0.4, 16, [32, 64])], fp=[[64], [32]], in_channels=1)
    assert torch.equal(net2(xyz, feat), net(xyz, feat))


def test_set_abstraction_is_scale_equivariant():
    """Grouped offsets are in units of the radius: scaling the cloud and the radius together gives the
    same features (metre-sized offsets would otherwise be drowned by the first layer's bias)."""
    import torch

    from sixdtg.baselines.pointnet2 import SetAbstraction

    torch.manual_seed(0)
    xyz = torch.rand(2, 256, 3) * 0.3
    a = SetAbstraction(32, 0.05, 16, 0, [16, 32])
    b = SetAbstraction(32, 0.05 * 10, 16, 0, [16, 32])
    b.load_state_dict(a.state_dict())
    ca, fa = a(xyz)
    cb, fb = b(xyz * 10)
    assert torch.allclose(cb, ca * 10, atol=1e-5)
    assert torch.allclose(fa, fb, atol=1e-4)
    assert fa.std() > 0.1  # the geometry is not washed out


# --- the neighbourhood plan: numpy fast path against the torch reference and naive loops -----------

LEVELS = [(128, 0.15, 16), (32, 0.3, 8), (8, 0.6, 8)]


def test_numpy_plan_equals_torch_plan_on_tie_free_clouds():
    """The numpy neighbourhood plan (sampling, grouping, interpolation weights) equals the torch reference on clouds
    without ties."""
    from sixdtg.baselines.plan import geometry_plan, plan_keys
    from sixdtg.baselines.pointnet2 import torch_plan

    rng = np.random.default_rng(3)
    xyz = rng.random((2, 700, 3))  # float64: no ties, no float32 rounding at the radii
    ref = torch_plan(torch.from_numpy(xyz), LEVELS, 3)
    assert sorted(ref) == sorted(plan_keys(3, 3))
    for b in range(2):
        fast = geometry_plan(xyz[b], LEVELS, 3)
        assert sorted(fast) == sorted(ref)
        for k, v in fast.items():
            r = ref[k][b].numpy()
            assert v.shape == r.shape, k
            if k.startswith("w"):
                np.testing.assert_allclose(v, r, atol=1e-6)
                np.testing.assert_allclose(v.sum(-1), 1.0, atol=1e-6)
            else:
                assert v.dtype == np.int64 and np.array_equal(v, r), k


def test_fast_fps_is_a_farthest_point_sampling_on_quantised_clouds():
    """Clouds stored to the millimetre repeat distances: any tied farthest point is a valid choice."""
    from sixdtg.baselines.plan import fps_numpy

    rng = np.random.default_rng(4)
    xyz = (np.round(rng.random((600, 3)) * 300) / 1000).astype(np.float32)
    xyz[50:80] = xyz[0:30]  # duplicates too
    idx = fps_numpy(xyz, 100)
    assert idx[0] == 0 and len(set(idx.tolist())) == 100
    d = np.full(len(xyz), np.inf, np.float32)
    for i in range(1, 100):
        d = np.minimum(d, ((xyz - xyz[idx[i - 1]]) ** 2).sum(1))
        assert d[idx[i]] == d.max(), f"step {i}: point {idx[i]} is not a farthest point"


def test_numpy_ball_query_equals_the_naive_loop():
    """The numpy ball query equals the naive loop, including a centre with no neighbour at all."""
    from sixdtg.baselines.plan import ball_query_numpy

    rng = np.random.default_rng(5)
    xyz = rng.random((400, 3))
    centres = np.concatenate([xyz[:20], [[5.0, 5.0, 5.0]]])  # the last has no neighbour at all
    idx = ball_query_numpy(0.2, 8, xyz, centres)
    assert idx.shape == (21, 8)
    for s, c in enumerate(centres):
        within = np.nonzero(np.linalg.norm(xyz - c, axis=1) <= 0.2)[0].tolist()
        expect = (within[:8] + [within[0]] * max(0, 8 - len(within))) if within else [0] * 8
        assert idx[s].tolist() == expect


def test_backbone_with_a_precomputed_plan_equals_computing_it():
    """The backbone with a loader-computed plan gives the features it computes itself, and refuses a plan that lacks
    a key or was made for other levels."""
    from sixdtg.torch import collate

    torch.manual_seed(0)
    net = PointNet2(levels=[(64, 0.2, 16, [16, 32]), (16, 0.4, 16, [32, 64])], fp=[[64], [32]])
    xyz = torch.rand(2, 256, 3, dtype=torch.float64).float()
    items = [{"plan": {k: torch.from_numpy(v) for k, v in net.plan(xyz[b].numpy()).items()}} for b in range(2)]
    plan = collate(items)["plan"]
    np.testing.assert_allclose(net(xyz, plan=plan).detach().numpy(), net(xyz).detach().numpy(), atol=1e-5)
    with pytest.raises(ValueError, match="plan lacks"):
        net(xyz, plan={k: v for k, v in plan.items() if k != "ball1"})
    other = PointNet2(levels=[(32, 0.2, 16, [16, 32]), (16, 0.4, 16, [32, 64])], fp=[[64], [32]])
    with pytest.raises(ValueError, match="32"):
        other(xyz, plan=plan)


def test_pointwise_convolutions_equal_torch_convolutions():
    """The pointwise convolutions equal torch's 1x1 convolutions in output and gradients, with the same state dict
    keys."""
    from sixdtg.baselines.pointnet2 import PointwiseConv1d, PointwiseConv2d

    torch.manual_seed(1)
    for fast, ref, shape in (
        (PointwiseConv2d(5, 7), torch.nn.Conv2d(5, 7, 1), (3, 5, 11, 4)),
        (PointwiseConv1d(5, 7), torch.nn.Conv1d(5, 7, 1), (3, 5, 13)),
    ):
        ref.load_state_dict(fast.state_dict())  # the same parameters and state dict keys
        x = torch.randn(*shape, requires_grad=True)
        a, b = fast(x), ref(x)
        assert a.shape == b.shape and torch.allclose(a, b, atol=1e-5)
        ga = torch.autograd.grad(a.square().sum(), [x, fast.weight, fast.bias])
        gb = torch.autograd.grad(b.square().sum(), [x, ref.weight, ref.bias])
        for u, v in zip(ga, gb):
            assert torch.allclose(u, v, atol=1e-4)
