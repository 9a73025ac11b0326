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
    g = torch.Generator().manual_seed(0)
    xyz = torch.rand(3, 500, 3, generator=g, dtype=torch.float64)
    idx = farthest_point_sample(xyz, 64)
    for b in range(3):
        assert idx[b].tolist() == naive_fps(xyz[b].numpy(), 64)
    assert len(set(idx[0].tolist())) == 64


def test_ball_query_finds_neighbours_within_radius_in_index_order():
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
