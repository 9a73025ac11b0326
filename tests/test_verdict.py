"""The physical verdict (sixdtg.verdict) on hand-made geometry with a known answer, and its compiled twin
against the numpy reference."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from sixdtg import gripper
from sixdtg import verdict as V

GP = gripper.GRIPPER_DEPTH  # the grasp point (pad centre) on the approach axis


def box(ext, angle_deg: float = 0.0, at=(0.0, 0.0, GP)) -> np.ndarray:
    """(12, 3, 3) triangles of a box of extents ``ext`` turned by ``angle_deg`` about z, centred at ``at``."""
    m = trimesh.creation.box(extents=ext)
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("z", angle_deg, degrees=True).as_matrix()
    T[:3, 3] = at
    m.apply_transform(T)
    return m.triangles


TABLE = box((1.0, 1.0, 0.02), at=(0.0, 0.0, -0.3))


def scene(*parts) -> V.SceneMeshes:
    """The table far below, then ``(kind, triangles)`` parts; objects count from 0 in order."""
    return V.SceneMeshes.from_parts([("table", TABLE), *parts])


def judge(meshes, target=0, T=None):
    return V.judge(meshes, np.eye(4) if T is None else T, target)


CUBE = (0.04, 0.04, 0.04)


def test_a_box_between_the_pads_passes_at_every_mu():
    """A box squarely between the pads is held at the smallest friction coefficient."""
    v = judge(scene(("object", box(CUBE))))
    assert v.ok and v.quality == 0.2
    assert all(v.holds(mu) for mu in V.MU)
    assert v.opening == pytest.approx(gripper.MAX_WIDTH)
    np.testing.assert_allclose(np.abs(v.contacts[:, 0]), 0.02)


def test_a_box_turned_45_degrees_about_the_approach_fails_at_mu_0_2_and_holds_at_1_2():
    """The same box turned 45 deg about the approach axis: the pads meet its vertical edges, and every
    face in the patches makes 45 deg with the closing direction. The best pair joins contacts across the
    pad's width (its line turned about 20 deg towards their normals): it fails at mu 0.2 and holds from
    0.4. Each contact's normal makes 45 deg with the line of a same-line pair, which needs mu 1.0."""
    v = judge(scene(("object", box(CUBE, 45.0))))
    assert v.quality == 0.4
    assert not v.holds(0.2) and v.holds(0.4) and v.holds(1.2)


def test_a_thin_plate_tilted_into_the_pads_holds_through_its_patch():
    """A 2 mm plate tilted 15 deg in the closing plane: each pad first meets it at one end, so the first
    contacts alone make a steep line. The patch (the surface within PAD_DEPTH of the first contact, which
    the plate reaches as it turns into the pads) holds a pair across the plate at mu 0.4."""
    m = trimesh.creation.box(extents=(0.002, 0.015, 0.05))
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("y", 15.0, degrees=True).as_matrix()
    T[:3, 3] = (0.0, 0.0, GP)
    m.apply_transform(T)
    v = judge(scene(("object", m.triangles)))
    assert v.ok and v.quality == 0.4
    shallow = V.PAD_DEPTH
    try:
        V.PAD_DEPTH = 0.001  # a rigid pad: only the first contacts, at opposite ends, are in the patches
        assert judge(scene(("object", m.triangles))).reason == "friction"
    finally:
        V.PAD_DEPTH = shallow


def test_a_lift_cube_in_one_fingers_sweep_fails_closing():
    """A lift cube between the target and one finger is met first: the grasp fails at closing."""
    m = scene(
        ("object", box((0.03, 0.02, 0.04), at=(0.005, 0.0, GP))),
        ("cube", box((0.01, 0.01, 0.01), at=(-0.025, 0.0, GP))),
    )
    assert judge(m).reason == "closing-other"


def test_a_neighbour_touching_the_palm_fails_collision():
    """A neighbour under the palm collides whatever the opening."""
    m = scene(("object", box((0.04, 0.02, 0.04))), ("object", box((0.05, 0.05, 0.02), at=(0.0, 0.0, 0.05))))
    v = judge(m)
    assert v.reason == "collision-palm" and np.isnan(v.opening)


def test_a_grasp_that_closes_on_a_neighbour_first_fails():
    """The left finger meets a neighbour before the target."""
    m = scene(
        ("object", box((0.02, 0.02, 0.04), at=(-0.01, 0.0, GP))),
        ("object", box((0.01, 0.02, 0.04), at=(0.02, 0.0, GP))),
    )
    assert judge(m, 0).reason == "closing-other"
    assert judge(m, 1).reason == "closing-other"  # and the right one meets object 0 before object 1


def test_fingers_that_close_on_air_fail():
    """Nothing between the pads: the fingers close on air."""
    assert judge(scene(("object", box((0.02, 0.02, 0.02), at=(0.0, 0.0, 0.3))))).reason == "closing-air"


def test_the_opening_is_the_widest_free_one():
    """A neighbour just inside the full opening on one side narrows the opening to where the finger
    clears it; the grasp still closes on the target first and holds."""
    m = scene(("object", box((0.03, 0.02, 0.04))), ("object", box((0.01, 0.02, 0.04), at=(0.07, 0.0, GP))))
    v = judge(m)
    # the neighbour's near face is at x = 0.065: the left finger's outer face (s + thickness) must stay below it
    s = 0.065 - gripper.FINGER_THICKNESS_X
    assert v.ok and v.opening == pytest.approx(float(V.opening_of(s)))
    assert v.opening < gripper.MAX_WIDTH


def test_a_target_wider_than_the_gripper_fails_at_the_fingers():
    """A box wider than the full opening leaves no collision-free opening."""
    assert judge(scene(("object", box((0.09, 0.02, 0.04))))).reason == "collision-fingers"


def test_a_grasp_on_the_non_task_part_fails_the_task_rule_only():
    """The same box grasp with a task region elsewhere on the object fails only (d)."""
    m = scene(("object", box((0.04, 0.02, 0.04))))
    pts = np.array([[0.02, 0.0, 0.0], [-0.02, 0.0, 0.0], [0.0, 0.0, 0.02]])  # object frame (centred on the box)
    T_wo = np.eye(4)
    T_wo[:3, 3] = (0.0, 0.0, GP)
    on = V.judge(m, np.eye(4), 0, task_region=(T_wo, pts, np.array([True, True, False])))
    off = V.judge(m, np.eye(4), 0, task_region=(T_wo, pts, np.array([False, False, True])))
    assert on.ok and on.on_task is True
    assert off.reason == "task" and off.on_task is False and off.quality == 0.2


def _random_scene(seed: int = 0):
    """Three procedural objects on a table, and grasps around them (many collide, some hold)."""
    from sixdtg.assets.procedural import make_object

    parts = [("table", box((1.0, 1.0, 0.02), at=(0.0, 0.0, -0.01)))]
    centres = []
    for cat, (x, y) in zip(("mug", "bottle", "knife"), ((0.0, 0.0), (0.12, 0.0), (-0.1, 0.08))):
        mesh = make_object(cat, 0).mesh.copy()
        mesh.apply_translation([x, y, -mesh.bounds[0][2]])
        parts.append(("object", mesh.triangles))
        centres.append(mesh.bounds.mean(0))
    rng = np.random.default_rng(seed)
    n = 400
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    target = rng.integers(0, 3, n)
    point = np.asarray(centres)[target] + rng.normal(0.0, 0.012, (n, 3))
    T[:, :3, 3] = point - T[:, :3, 2] * GP
    return V.SceneMeshes.from_parts(parts), T, target


def _closing_scene(seed: int = 0, n: int = 300):
    """The scene of :func:`_random_scene`, with grasps from above (tilted about 20 deg at random, turned at
    random about the approach) around each object's top: many close on the target and reach the friction
    step, at every quality."""
    from sixdtg.assets.procedural import make_object

    meshes, _, _ = _random_scene(seed)
    rng = np.random.default_rng(seed)
    centres = []
    for cat, (x, y) in zip(("mug", "bottle", "knife"), ((0.0, 0.0), (0.12, 0.0), (-0.1, 0.08))):
        mesh = make_object(cat, 0).mesh.copy()
        mesh.apply_translation([x, y, -mesh.bounds[0][2]])
        c = mesh.bounds.mean(0)
        c[2] = mesh.bounds[1][2] - 0.012
        centres.append(c)
    target = rng.integers(0, 3, n)
    spin = Rotation.from_euler("z", rng.uniform(0, 360, (n, 1)), degrees=True)
    R = Rotation.from_rotvec(rng.normal(0, 0.35, (n, 3))) * Rotation.from_euler("x", 180, degrees=True) * spin
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = R.as_matrix()
    T[:, :3, 3] = np.asarray(centres)[target] + rng.normal(0, 0.01, (n, 3)) - T[:, :3, 2] * GP
    return meshes, T, target


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="the compiled verdict needs numba (sixdtg[fast])")
@pytest.mark.parametrize("make", [_random_scene, _closing_scene], ids=["random", "closing"])
def test_the_compiled_verdict_decides_every_grasp_as_the_reference(make):
    """The numba twin gives the reference's reason, quality, opening and contacts bit for bit: on random
    grasps (most collide) and on grasps that close on their target (every quality, and pairs found on
    one closing line or across lines)."""
    meshes, T, target = make()
    ref = V.judge_many(meshes, T, target, compiled=False)
    fast = V.judge_many(meshes, T, target, compiled=True)
    for name in ("reason", "quality", "opening", "contacts", "on_task"):
        np.testing.assert_array_equal(getattr(fast, name), getattr(ref, name), err_msg=name)
    counts = np.bincount(ref.reason, minlength=len(V.REASONS))
    assert counts[V.REASONS.index("collision-palm")] and counts[V.REASONS.index("ok")], counts
    if make is _closing_scene:
        assert len(np.unique(ref.quality[np.isfinite(ref.quality)])) == len(V.MU), ref.quality


def test_the_verdict_does_not_depend_on_the_order_of_the_grasps():
    """Each grasp is judged on its own: reversing the grasps reverses the verdicts."""
    meshes, T, target = _random_scene(1)
    a = V.judge_many(meshes, T[:60], target[:60])
    b = V.judge_many(meshes, T[:60][::-1], target[:60][::-1])
    np.testing.assert_array_equal(a.reason, b.reason[::-1])
    np.testing.assert_array_equal(a.quality, b.quality[::-1])


@pytest.mark.skipif(importlib.util.find_spec("numba") is None, reason="the compiled verdict needs numba (sixdtg[fast])")
def test_the_verdicts_do_not_depend_on_the_threads():
    """Runs of the grasps judged in two threads give the verdicts of one thread, bit for bit."""
    meshes, T, target = _random_scene(2)
    one = V.judge_many(meshes, T, target, compiled=True, threads=1)
    two = V.judge_many(meshes, T, target, compiled=True, threads=3)
    for name in ("reason", "quality", "opening", "contacts", "on_task"):
        np.testing.assert_array_equal(getattr(two, name), getattr(one, name), err_msg=name)


def test_the_task_rule_takes_the_exact_nearest_sample_point_lowest_index_on_a_tie():
    """task_hits against a brute force over every sample point (exact float64 distances, the lowest index
    among equal ones), with duplicated points and contacts placed exactly on sample points and midway
    between two, so that ties really occur."""
    rng = np.random.default_rng(7)
    pts = rng.uniform(-0.05, 0.05, (400, 3))
    pts = np.concatenate([pts, pts[:50]])  # exact duplicates: ties between index i and 400 + i
    on_task = rng.random(len(pts)) < 0.5
    on_task[400:] = ~on_task[:50]  # a duplicate disagrees with its twin: only the lowest index is right
    T_wo = np.eye(4)
    T_wo[:3, 3] = (0.1, -0.2, 0.05)
    n = 300
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=8).as_matrix()
    T[:, :3, 3] = rng.uniform(-0.1, 0.1, (n, 3))
    world = np.concatenate([pts[rng.integers(0, 450, n)], (pts[:n] + pts[1 : n + 1]) / 2]) + T_wo[:3, 3]
    world = np.concatenate([world, rng.uniform(-0.06, 0.06, (2 * n, 3)) + T_wo[:3, 3]])[: 2 * n]
    contacts = np.stack(
        [np.einsum("nji,nj->ni", T[:, :3, :3], world.reshape(n, 2, 3)[:, s] - T[:, :3, 3]) for s in (0, 1)], 1
    )
    got = V.task_hits(T, contacts, T_wo, pts, on_task)
    T_og = np.linalg.inv(T_wo)[None] @ T
    c = np.einsum("nij,nkj->nki", T_og[:, :3, :3], contacts) + T_og[:, None, :3, 3]
    want = np.empty(n, bool)
    for g in range(n):
        hits = []
        for q in c[g]:
            diff = pts - q
            dd = (diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1]) + diff[:, 2] * diff[:, 2]
            hits.append(on_task[int(np.flatnonzero(dd <= dd.min() * (1 + 1e-9) + 1e-24)[0])])
        want[g] = all(hits)
    assert (got == want).mean() >= 0.99 and got.any() and not got.all()
