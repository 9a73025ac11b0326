"""The Panda gripper model (sixdtg.gripper) and the collider (sixdtg.collision): collision boxes, the grasp
point, contact and GraspNet conventions and their round trips, flips, control points, markers, and the
FCL collider against the exact slow test."""

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from sixdtg import gripper
from sixdtg.collision import GeometryCollider, gripper_boxes_mesh, naive_gripper_collides
from sixdtg.errors import InputError


def random_grasps(n, seed=0):
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    T[:, :3, 3] = rng.uniform(-0.3, 0.3, (n, 3))
    return T


def test_collision_boxes_match_acronym_full_opening():
    """The palm and finger collision boxes at full opening are ACRONYM's, the fingers move in at a smaller opening,
    and an opening beyond the gripper's is refused."""
    (pe, pc), (le, lc), (re, rc) = gripper.collision_boxes(0.08)
    np.testing.assert_allclose(pc - pe / 2, [-0.1004, -0.0316, -0.0259])
    np.testing.assert_allclose(pc + pe / 2, [0.104, 0.0316, 0.066])
    np.testing.assert_allclose(lc - le / 2, [0.0399, -0.0105, 0.0585])
    np.testing.assert_allclose(lc + le / 2, [0.0664, 0.0105, 0.1122])
    np.testing.assert_allclose(rc * [-1, 1, 1], lc)
    _, (le2, lc2), _ = gripper.collision_boxes(0.04)
    assert lc2[0] - le2[0] / 2 == pytest.approx(0.0399 / 2)
    with pytest.raises(InputError, match="opening"):
        gripper.collision_boxes(0.09)


def test_grasp_point_round_trip():
    """Poses round-trip through (grasp point, approach, closing), and the grasp point is the finger-pad centre 0.1034
    m along the approach."""
    T = random_grasps(50)
    p, a, b = gripper.to_grasp_point(T)
    np.testing.assert_allclose(gripper.from_grasp_point(p, a, b), T, atol=1e-12)
    # the grasp point is the finger-pad centre, 0.1034 m along the approach
    np.testing.assert_allclose(p, (T @ np.array([0, 0, 0.1034, 1.0]))[:, :3], atol=1e-12)


def test_contact_round_trip_and_cgn_formula():
    """Poses round-trip through (contact, approach, closing, width) and follow Contact-GraspNet's formula for the
    translation."""
    T = random_grasps(20, 1)
    w = np.linspace(0.01, 0.08, 20)
    c, a, b = gripper.to_contact(T, w)
    np.testing.assert_allclose(gripper.from_contact(c, a, b, w), T, atol=1e-12)
    np.testing.assert_allclose(T[:, :3, 3], c + 0.5 * w[:, None] * b - 0.1034 * a, atol=1e-12)


def test_from_grasp_point_orthonormalises_baseline():
    """from_grasp_point makes a non-orthogonal closing direction orthogonal to the approach, and refuses a parallel
    one."""
    a = np.array([[0, 0, 1.0]])
    b = np.array([[1.0, 0, 0.3]])  # not orthogonal to a
    T = gripper.from_grasp_point(np.zeros((1, 3)), a, b)
    assert gripper.is_rigid(T).all()
    np.testing.assert_allclose(T[0, :3, 0], [1, 0, 0], atol=1e-12)
    with pytest.raises(InputError, match="parallel"):
        gripper.from_grasp_point(np.zeros((1, 3)), a, a)


def test_graspnet_round_trip_and_frame():
    """Poses round-trip through GraspNet rows (width, score, object id kept), with GraspNet's axes, translation and
    depth placed on the Panda's palm and fingertips."""
    T = random_grasps(30, 2)
    w = np.full(30, 0.05)
    rows = gripper.to_graspnet(T, w, score=0.7, object_id=3)
    assert rows.shape == (30, 17)
    back = gripper.from_graspnet(rows)
    np.testing.assert_allclose(back["transforms"], T, atol=1e-12)
    np.testing.assert_allclose(back["widths"], w)
    assert (back["object_ids"] == 3).all() and np.allclose(back["scores"], 0.7)
    R_gn = rows[:, 4:13].reshape(-1, 3, 3)
    # GraspNet: x = approach (our z), y = closing (our x); the translation is 0.086 m along the
    # approach (0.02 m ahead of the palm face), the fingertips depth = 0.0262 m ahead of it
    np.testing.assert_allclose(R_gn[:, :, 0], T[:, :3, 2], atol=1e-12)
    np.testing.assert_allclose(R_gn[:, :, 1], T[:, :3, 0], atol=1e-12)
    np.testing.assert_allclose(rows[:, 13:16], (T @ np.array([0, 0, 0.086, 1.0]))[:, :3], atol=1e-12)
    np.testing.assert_allclose(rows[:, 3], 0.0262)
    tips = rows[:, 13:16] + rows[:, 3:4] * R_gn[:, :, 0]
    np.testing.assert_allclose(tips, (T @ np.array([0, 0, gripper.FINGERTIP_Z, 1.0]))[:, :3], atol=1e-12)
    with pytest.raises(InputError, match=r"\(N, 17\)"):
        gripper.from_graspnet(np.zeros((3, 16)))


def test_graspnet_constants_follow_the_two_grippers():
    """The GraspNet translation and depth constants are derived from the Panda's palm face and fingertips."""
    # graspnetAPI's palm box ends depth_base = 0.02 m behind the translation; the Panda's palm face is
    # the top of its palm box, and the fingertips are where the depth ends
    assert gripper.GRASPNET_TRANSLATION_Z == pytest.approx(
        gripper.PALM_BOUNDS[1, 2] + gripper.GRASPNET_DEPTH_BASE, abs=1e-12
    )
    assert gripper.GRASPNET_TRANSLATION_Z + gripper.GRASPNET_DEPTH == pytest.approx(gripper.FINGERTIP_Z, abs=1e-12)


def test_from_graspnet_keeps_the_fingertips_of_other_depths():
    """GraspNet rows of another depth keep their rotation and fingertips: the grasp point moves along the approach by
    the depth difference."""
    T = random_grasps(8, 6)
    rows = gripper.to_graspnet(T, 0.08)
    a = T[:, :3, 2]
    for depth in (0.01, 0.02, 0.04):
        r = rows.copy()
        r[:, 3] = depth
        got = gripper.from_graspnet(r)["transforms"]
        np.testing.assert_allclose(got[:, :3, :3], T[:, :3, :3], atol=1e-12)
        # the grasp point moves by (depth - 0.0262) along the approach; the fingertips stay at t + depth a
        shift = gripper.to_grasp_point(got)[0] - gripper.to_grasp_point(T)[0]
        np.testing.assert_allclose(shift, (depth - 0.0262) * a, atol=1e-12)
        tips = (got @ np.array([0, 0, gripper.FINGERTIP_Z, 1.0]))[:, :3]
        np.testing.assert_allclose(tips, r[:, 13:16] + depth * a, atol=1e-12)


def test_flip_is_an_involution_and_keeps_grasp_point():
    """Flipping a grasp twice gives it back; a flip keeps the grasp point and approach and reverses the closing
    direction."""
    T = random_grasps(10, 3)
    F = gripper.flip(T)
    np.testing.assert_allclose(gripper.flip(F), T, atol=1e-12)
    np.testing.assert_allclose(gripper.to_grasp_point(F)[0], gripper.to_grasp_point(T)[0], atol=1e-12)
    np.testing.assert_allclose(F[:, :3, 2], T[:, :3, 2], atol=1e-12)
    np.testing.assert_allclose(F[:, :3, 0], -T[:, :3, 0], atol=1e-12)


def test_control_points_flip_invariance():
    """A flipped grasp's control points are the original's symmetric ones, and the control-point distance is 0 to the
    flip and positive between different grasps."""
    T = random_grasps(10, 4)
    # the flipped grasp's control points are the original's symmetric control points
    np.testing.assert_allclose(
        gripper.control_points(gripper.flip(T)), gripper.control_points(T, symmetric=True), atol=1e-12
    )
    d = gripper.control_point_distance(T, gripper.flip(T))
    np.testing.assert_allclose(np.diag(d), 0, atol=1e-12)
    assert gripper.control_point_distance(T, T + 0).min() == 0
    assert (gripper.control_point_distance(T[:1], T[1:]) > 0.01).all()


def test_contacts_on_a_box():
    """Pad contacts on a box land on its faces across the thin side and are invalid across a side wider than the
    opening or for a grasp that misses."""
    box = trimesh.creation.box(extents=[0.04, 0.1, 0.1])
    T = gripper.from_grasp_point(np.zeros((2, 3)), [[0, 0, -1.0], [0, 0, -1.0]], [[1.0, 0, 0], [0, 1.0, 0]])
    pts, valid, faces = gripper.contacts(T, box, return_faces=True)
    np.testing.assert_allclose(pts[0], [[0.02, 0, 0], [-0.02, 0, 0]], atol=1e-9)
    # across the 0.1 m side the pads start inside the box and their rays exit beyond 0.08 m
    assert valid.tolist() == [True, False] and (faces[0] >= 0).all() and (faces[1] == -1).any()
    far = gripper.from_grasp_point(np.array([[0, 0, 0.5]]), [[0, 0, 1.0]], [[1.0, 0, 0]])
    _, v2 = gripper.contacts(far, box)
    assert not v2.any()


def test_marker_meshes():
    """A grasp marker reaches the fingertips, is as wide as the opening plus the fingers, takes its colour, and
    markers of several grasps concatenate."""
    m = gripper.marker_mesh(np.eye(4), width=0.06, color=(255, 0, 0, 255))
    assert m.bounds[1][2] == pytest.approx(gripper.FINGERTIP_Z, abs=3e-3)
    assert m.extents[0] == pytest.approx(0.06 + 0.004, abs=1e-3)
    assert (m.visual.face_colors[:, :3] == [255, 0, 0]).all()
    many = gripper.markers(random_grasps(3), colors=np.tile([0, 0, 255, 255], (3, 1)))
    assert len(many.faces) == 3 * len(m.faces)


@pytest.mark.filterwarnings("ignore:invalid value")
def test_is_rigid():
    """is_rigid accepts a rotation with translation and rejects a scaled rotation, a bottom row that is not (0, 0, 0,
    1) and a NaN."""
    T = random_grasps(4)
    T[1, :3, :3] *= 1.1
    T[2, 3, 0] = 0.2
    T[3, 0, 0] = np.nan
    assert gripper.is_rigid(T).tolist() == [True, False, False, False]


def test_fcl_collider_agrees_with_exact_slow_test():
    """The FCL collider gives the exact slow test's verdict on every grasp of a sample with both outcomes, and the
    boxes drawn as a mesh sit where it tests."""
    mesh = trimesh.creation.icosphere(subdivisions=2, radius=0.03)
    mesh.apply_translation([0.01, 0, 0])
    rng = np.random.default_rng(0)
    T = random_grasps(150, 5)
    T[:, :3, 3] = rng.uniform(-0.15, 0.15, (150, 3))
    fast = GeometryCollider([mesh]).gripper_collides(T)
    slow = np.array([naive_gripper_collides(t, mesh) for t in T])
    assert 10 < fast.sum() < 140  # the sample has both outcomes
    np.testing.assert_array_equal(fast, slow)
    # the boxes drawn as a mesh sit where the collider thinks they are
    for t, hit in zip(T[:20], fast[:20]):
        inside = mesh.contains(gripper_boxes_mesh(t).vertices).any()
        assert not inside or hit
