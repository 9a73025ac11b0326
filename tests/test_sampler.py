"""The antipodal grasp sampler (sixdtg.assets.sampler) on a thick-handled tool: the fast path against the naive
reference, antipodal and collision-free grasps, determinism, and the selection of grasps by stratum."""

import numpy as np
import pytest
import trimesh

from sixdtg import gripper
from sixdtg.assets import sampler as S
from sixdtg.collision import naive_gripper_collides
from sixdtg.errors import ConfigError


@pytest.fixture(scope="module")
def mesh():
    # a thick-handled "tool": a box handle and a thin plate, unioned into one watertight solid
    import manifold3d as m3

    handle = m3.Manifold.cube([0.1, 0.02, 0.015], center=True)
    plate = m3.Manifold.cube([0.12, 0.04, 0.003], center=True).translate([0.1, 0, 0])
    mg = (handle + plate).to_mesh()
    return trimesh.Trimesh(mg.vert_properties[:, :3], mg.tri_verts, process=False)


def test_fast_sampler_equals_naive_reference(mesh):
    """The vectorised antipodal sampler gives the naive reference's grasps, qualities and faces."""
    rng = np.random.default_rng(3)
    pts, nrm, fid = S.surface_samples(mesh, 120, rng)
    phases = rng.uniform(0, 2 * np.pi, len(pts))
    cfg = S.SamplerConfig(n_approaches=6)
    fast = S.sample_antipodal_from(mesh, pts, nrm, fid, phases, cfg)
    slow = S.sample_antipodal_naive(mesh, pts, nrm, fid, phases, cfg)
    assert len(fast.quality) > 50
    assert len(fast.quality) == len(slow.quality)
    np.testing.assert_allclose(fast.transforms, slow.transforms, atol=1e-7)
    np.testing.assert_allclose(fast.quality, slow.quality, atol=1e-6)
    np.testing.assert_array_equal(fast.faces, slow.faces)


def test_sampled_grasps_are_antipodal_and_collision_free(mesh):
    """Sampled grasps are rigid, within the width limits, centred between their contacts along the contact axis,
    collision-free, and grasp both the thin plate and the thick handle."""
    cfg = S.SamplerConfig(n_points=600, max_grasps=400, oversample=1.0)
    g = S.sample_antipodal(mesh, cfg, np.random.default_rng(0))
    assert len(g.quality) >= 400
    assert gripper.is_rigid(g.transforms).all()
    assert (g.widths <= cfg.max_width + 1e-9).all() and (g.widths >= cfg.min_width).all()
    assert ((g.quality >= 0) & (g.quality <= 1)).all()
    # the finger-pad centre sits at the contact midpoint
    p, _, b = gripper.to_grasp_point(g.transforms)
    np.testing.assert_allclose(p, g.contacts.mean(axis=1), atol=1e-9)
    # the closing direction is the contact axis
    axis = g.contacts[:, 1] - g.contacts[:, 0]
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    assert (np.abs((axis * b).sum(1)) > 1 - 1e-9).all()
    # independent exact check of a subset
    idx = np.random.default_rng(1).choice(len(g.quality), 25, replace=False)
    op = gripper.pregrasp_opening(g.widths)
    assert not any(naive_gripper_collides(t, mesh, o) for t, o in zip(g.transforms[idx], op[idx]))
    # the faces under the contacts are the faces the contact points lie on
    d = np.abs(((g.contacts - mesh.triangles_center[g.faces]) * mesh.face_normals[g.faces]).sum(-1))
    assert d.max() < 1e-6
    # both thin plate and thick handle are grasped
    assert (g.widths < 0.005).any() and (g.widths > 0.012).any()


def test_sampler_is_deterministic(mesh):
    """The sampler gives the same grasps for the same seed and others for another seed."""
    cfg = S.SamplerConfig(n_points=300, max_grasps=200, max_rounds=1)
    a = S.sample_antipodal(mesh, cfg, np.random.default_rng(7))
    b = S.sample_antipodal(mesh, cfg, np.random.default_rng(7))
    c = S.sample_antipodal(mesh, cfg, np.random.default_rng(8))
    np.testing.assert_array_equal(a.transforms, b.transforms)
    assert a.transforms.shape != c.transforms.shape or not np.array_equal(a.transforms, c.transforms)


def test_wide_objects_get_no_grasps():
    """An object wider than the gripper's opening everywhere gets no grasps."""
    big = trimesh.creation.box(extents=[0.2, 0.2, 0.2])
    g = S.sample_antipodal(big, S.SamplerConfig(n_points=200, max_rounds=1), np.random.default_rng(0))
    assert len(g.quality) == 0


def test_select_grasps_balances_strata():
    """Selecting grasps keeps every member of a small stratum, balances the rest, and keeps all when there are fewer
    than asked."""
    rng = np.random.default_rng(0)
    strata = np.array([0] * 900 + [1] * 30 + [2] * 70)
    sel = S.select_grasps(1000, 100, rng, strata)
    assert len(sel) == 100 and len(np.unique(sel)) == 100 and (np.diff(sel) > 0).all()
    assert (strata[sel] == 1).sum() == 30 and (strata[sel] == 2).sum() >= 33
    np.testing.assert_array_equal(S.select_grasps(50, 100, rng, None), np.arange(50))


def test_bad_config():
    """A width beyond the gripper and a non-positive point count are config errors."""
    with pytest.raises(ConfigError, match="max_width"):
        S.SamplerConfig(max_width=0.1)
    with pytest.raises(ConfigError, match="positive"):
        S.SamplerConfig(n_points=0)
