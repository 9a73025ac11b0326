"""GraspNet-1Billion interop: rows from ``gripper.to_graspnet`` put GraspNet's own gripper where the Panda is.

GraspNet's gripper is rebuilt here in numpy from graspnetAPI's documented geometry (``collision_detection``
in ``graspnetAPI/utils/eval_utils.py`` and ``plot_gripper_pro_max`` in ``graspnetAPI/utils/utils.py``),
in its gripper frame with the row's translation at the origin: x = approach, y = closing, z = height.

* two fingers: x in (-depth_base, depth), y in (-(w/2 + finger_width), -w/2) and (w/2, w/2 + finger_width);
* the palm ("bottom"): x in (-(depth_base + finger_width), -depth_base), |y| < w/2 + finger_width;
* the tail (drawn by ``plot_gripper_pro_max``, not tested by ``collision_detection``): x in
  (-(depth_base + finger_width + tail_length), -(depth_base + finger_width)), |y| < finger_width / 2;
* all of height ``height`` in z, centred; ``depth_base`` = 0.02, ``finger_width`` = 0.01 and ``height`` = 0.02
  as in ``collision_detection`` (the row's own height column is not used there), ``tail_length`` = 0.04.

A scene point strictly inside a box is a collision, and a grasp with fewer than ``EMPTY_THRESH`` points
between the fingers is "empty" (graspnetAPI counts both as failures).
"""

from __future__ import annotations

import numpy as np
import pytest

from sixdtg import gripper
from sixdtg.assets.acronym import load_acronym_file, scan_acronym_dir
from sixdtg.collision import GeometryCollider

DEPTH_BASE = 0.02
FINGER_WIDTH = 0.01
HEIGHT = 0.02
TAIL_LENGTH = 0.04
EMPTY_THRESH = 10
ACRONYM_OPENING = 0.08
"""ACRONYM grasps are simulated at the constant opening ``gripper/configuration`` = 0.04 per finger."""
CATEGORIES = ["Bottle", "Bowl", "Hat", "Knife", "Mug", "Scissors"]


def graspnet_boxes(width: float, depth: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """GraspNet's gripper boxes in its gripper frame: name -> (lo (3,), hi (3,)) in metres."""
    h = HEIGHT / 2
    half = width / 2
    return {
        "left": (np.array([-DEPTH_BASE, -(half + FINGER_WIDTH), -h]), np.array([depth, -half, h])),
        "right": (np.array([-DEPTH_BASE, half, -h]), np.array([depth, half + FINGER_WIDTH, h])),
        "bottom": (
            np.array([-(DEPTH_BASE + FINGER_WIDTH), -(half + FINGER_WIDTH), -h]),
            np.array([-DEPTH_BASE, half + FINGER_WIDTH, h]),
        ),
        "tail": (
            np.array([-(DEPTH_BASE + FINGER_WIDTH + TAIL_LENGTH), -FINGER_WIDTH / 2, -h]),
            np.array([-(DEPTH_BASE + FINGER_WIDTH), FINGER_WIDTH / 2, h]),
        ),
    }


def _row_boxes(rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi), each (N, 4, 3): the four boxes of each row, from its width and depth columns."""
    per_row = [graspnet_boxes(w, d) for w, d in rows[:, [1, 3]]]
    lo = np.array([[b[k][0] for k in ("left", "right", "bottom", "tail")] for b in per_row]).reshape(-1, 4, 3)
    hi = np.array([[b[k][1] for k in ("left", "right", "bottom", "tail")] for b in per_row]).reshape(-1, 4, 3)
    return lo, hi


def graspnet_check(rows: np.ndarray, points: np.ndarray, chunk: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """GraspNet's point test of rows (N, 17) against points (P, 3): ``(collides (N,), empty (N,))`` bool."""
    n = len(rows)
    collides = np.zeros(n, bool)
    inner = np.zeros(n, np.int64)
    lo, hi = _row_boxes(rows)
    inner_lo = np.stack([np.full(n, -DEPTH_BASE), -rows[:, 1] / 2, np.full(n, -HEIGHT / 2)], axis=1)
    inner_hi = np.stack([rows[:, 3], rows[:, 1] / 2, np.full(n, HEIGHT / 2)], axis=1)
    R = rows[:, 4:13].reshape(-1, 3, 3)
    t = rows[:, 13:16]
    for s in range(0, n, chunk):
        sl = slice(s, s + chunk)
        # gripper-frame coordinates are (p - t) @ R, as in graspnetAPI (R's columns are its axes). Every
        # box spans the same height, so only points of that slab are transformed in full.
        z = points @ R[sl, :, 2].T - (t[sl] * R[sl, :, 2]).sum(-1)  # (P, c)
        k, g = np.nonzero(np.abs(z) < HEIGHT / 2)
        g = g + s
        q = np.einsum("mi,mij->mj", points[k] - t[g], R[g])
        near = (q[:, 0] > lo[g, 3, 0]) & (q[:, 0] < hi[g, 0, 0]) & (np.abs(q[:, 1]) < hi[g, 1, 1])
        q, g = q[near], g[near]
        inside = ((q[:, None] > lo[g]) & (q[:, None] < hi[g])).all(-1).any(-1)
        collides[np.unique(g[inside])] = True
        between = ((q > inner_lo[g]) & (q < inner_hi[g])).all(-1)
        inner += np.bincount(g[between], minlength=n)
    return collides, inner < EMPTY_THRESH


def rows_at_grasp_point(T: np.ndarray, width: float) -> np.ndarray:
    """The former mapping, kept here to show the check can fail: translation at our grasp point, depth 0.0088."""
    rows = gripper.to_graspnet(T, width)
    rows[:, 3] = gripper.FINGERTIP_Z - gripper.GRIPPER_DEPTH
    rows[:, 13:16] = gripper.to_grasp_point(T)[0]
    return rows


def _graspnet_boxes_in_panda_frame(rows_fn, width):
    """GraspNet's boxes of the identity grasp as (lo, hi) in our gripper frame (axis-aligned there)."""
    row = rows_fn(np.eye(4)[None], width)[0]
    R = row[4:13].reshape(3, 3)
    t = row[13:16]
    out = {}
    for name, (lo, hi) in graspnet_boxes(row[1], row[3]).items():
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        world = corners @ R.T + t
        out[name] = (world.min(0), world.max(0))
    return out


def _inside_some_panda_box(lo, hi, opening, tol=1e-9):
    for ext, c in gripper.collision_boxes(opening):
        if np.all(lo >= c - ext / 2 - tol) and np.all(hi <= c + ext / 2 + tol):
            return True
    return False


@pytest.mark.parametrize("width", [0.08, 0.05, 0.02])
def test_graspnet_boxes_sit_inside_the_panda_boxes(width):
    """At any opening, GraspNet's gripper boxes of a converted grasp lie inside the Panda's collision boxes (palm
    face and fingertips shared), where the former mapping put the palm between the fingers."""
    boxes = _graspnet_boxes_in_panda_frame(gripper.to_graspnet, width)
    # the palm face and the fingertips are the Panda's
    assert boxes["bottom"][1][2] == pytest.approx(gripper.PALM_BOUNDS[1, 2], abs=1e-12)
    assert boxes["left"][1][2] == pytest.approx(gripper.FINGERTIP_Z, abs=1e-12)
    # every GraspNet box lies inside one of the Panda's collision boxes at that opening, so a collision
    # that GraspNet reports is also a collision of the Panda
    for name, (lo, hi) in boxes.items():
        assert _inside_some_panda_box(lo, hi, width), (name, lo, hi)
    # the former mapping drew GraspNet's palm between the Panda's fingers, inside no Panda box
    old = _graspnet_boxes_in_panda_frame(rows_at_grasp_point, width)
    assert old["bottom"][0][2] == pytest.approx(0.1034 - 0.03, abs=1e-12)
    assert not _inside_some_panda_box(*old["bottom"], width)


def test_graspnet_check_sees_points_in_each_box():
    """The numpy rebuild of GraspNet's check flags a point in each finger, palm and tail box, and counts points
    between the fingers (empty below the threshold)."""
    rows = gripper.to_graspnet(np.eye(4)[None], 0.08)
    # points in our gripper frame: inside the left finger, the palm (bottom), the tail, between the fingers
    probes = {"left": [0.045, 0, 0.1], "bottom": [0.0, 0, 0.06], "tail": [0.0, 0, 0.03]}
    for name, p in probes.items():
        hit, _ = graspnet_check(rows, np.array([p]))
        assert hit.all(), name
    between = np.tile([0.0, 0.0, 0.1], (EMPTY_THRESH, 1))
    hit, empty = graspnet_check(rows, between)
    assert not hit.any() and not empty.any()
    hit, empty = graspnet_check(rows, between[:-1] + [0, 0, 0.02])  # ahead of the fingertips: outside
    assert not hit.any() and empty.all()


def _successes(agd_root, acr_cat, use_adjusted=True):
    path = next(p for p, c in scan_acronym_dir(agd_root) if c == acr_cat)
    obj = load_acronym_file(path, use_adjusted=use_adjusted)
    points = np.vstack([obj.mesh.sample(10000, seed=0), obj.mesh.vertices])
    return obj, points


@pytest.mark.agd
@pytest.mark.parametrize("acr_cat", CATEGORIES)
def test_converted_successes_do_not_collide(agd_root, acr_cat):
    """On the first AGD file of each category: GraspNet's check accepts every converted success that
    the Panda's own boxes accept, and flags only what the Panda's boxes flag."""
    obj, points = _successes(agd_root, acr_cat)
    T = obj.grasps
    panda = GeometryCollider([obj.mesh]).gripper_collides(T)
    hit, empty = graspnet_check(gripper.to_graspnet(T, ACRONYM_OPENING), points)
    assert len(T) > 100
    assert not (hit & ~panda).any(), f"{int((hit & ~panda).sum())} of {len(T)} Panda-free grasps flagged"
    assert hit.mean() <= 0.01, f"{hit.mean():.2%} flagged"
    assert empty.mean() <= 0.01, f"{empty.mean():.2%} empty"
    # the former mapping (translation at the grasp point) is flagged on collision-free grasps
    old_hit, _ = graspnet_check(rows_at_grasp_point(T, ACRONYM_OPENING), points)
    assert (old_hit & ~panda).mean() > 0.05, f"{(old_hit & ~panda).mean():.2%}"
