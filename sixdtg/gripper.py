"""The Franka Panda gripper in the ACRONYM convention, and every conversion of a grasp pose.

Convention (ACRONYM, also Contact-GraspNet): a grasp is ``T_obj_gripper`` (4, 4) float64, the gripper
frame in the object (or world, or camera) frame.

* +z is the approach (palm to fingertips), +x the closing/baseline direction, y = z x x.
* The origin is at the gripper base on the axis. Fingertips are at z = 0.1122 m and the finger-pad
  centre, which we call the **grasp point**, at z = ``GRIPPER_DEPTH`` = 0.1034 m.
* The gripper is symmetric under a rotation of pi about z: ``T`` and ``flip(T)`` are the same grasp.

Units are metres. Functions take stacked arrays ``(N, 4, 4)`` and return stacked arrays.
"""

from __future__ import annotations

import numpy as np
import trimesh

from sixdtg import detmath
from sixdtg.errors import InputError

GRIPPER_DEPTH = 0.1034
"""Distance (m) from the gripper origin to the finger-pad centre along the approach."""
FINGERTIP_Z = 0.1122
MAX_WIDTH = 0.08
"""Maximum opening (m) between the finger inner faces."""
FINGER_INNER_X = 0.0399
FINGER_THICKNESS_X = 0.0664 - 0.0399
FINGER_HALF_Y = 0.0105
FINGER_Z = (0.0585, 0.1122)
PALM_BOUNDS = np.array([[-0.1004, -0.0316, -0.0259], [0.104, 0.0316, 0.066]])
PREGRASP_MARGIN = 0.01
"""Object-level checks open the gripper to the contact width plus this margin (m) on each side."""
GRASPNET_HEIGHT = 0.02
"""GraspNet-1Billion's default finger height (m), written into converted rows."""
GRASPNET_DEPTH_BASE = 0.02
"""graspnetAPI's ``depth_base`` (m): its palm (bottom) box ends this far behind the translation."""
GRASPNET_TRANSLATION_Z = 0.086
"""z (m) in our gripper frame of the point a GraspNet-1Billion translation denotes: the palm face
(z = 0.066, top of ``PALM_BOUNDS``) plus ``GRASPNET_DEPTH_BASE``. Not our grasp point (0.1034)."""
GRASPNET_DEPTH = 0.0262
"""GraspNet depth (m) written by :func:`to_graspnet`: fingertip (0.1122) - ``GRASPNET_TRANSLATION_Z``."""

CONTROL_POINTS = np.array(
    [
        [0.0, 0.0, 0.0],
        [0.05269, -6e-5, 0.07527],
        [-0.05269, 6e-5, 0.07527],
        [0.05269, -6e-5, 0.10527],
        [-0.05269, 6e-5, 0.10527],
    ]
)
"""(5, 3) float: Contact-GraspNet's control points in the gripper frame (m)."""

_RZ_PI = np.diag([-1.0, -1.0, 1.0, 1.0])


def _as_stack(T, name="transforms") -> tuple[np.ndarray, bool]:
    T = np.asarray(T, dtype=np.float64)
    single = T.ndim == 2
    if single:
        T = T[None]
    if T.ndim != 3 or T.shape[1:] != (4, 4):
        raise InputError(f"{name} has shape {T.shape}, expected (N, 4, 4) or (4, 4)")
    return T, single


def flip(T: np.ndarray) -> np.ndarray:
    """The same physical grasp rotated by pi about its approach: ``T @ Rz(pi)``. (N,4,4) -> (N,4,4)."""
    return np.asarray(T, dtype=np.float64) @ _RZ_PI


def pregrasp_opening(widths) -> np.ndarray:
    """Opening (m) used by object-level checks: ``min(MAX_WIDTH, width + 2 * PREGRASP_MARGIN)``.

    Rounded up to whole millimetres (so collision boxes can be cached per opening); unknown widths
    (NaN) give the full opening.
    """
    w = np.asarray(widths, dtype=np.float64)
    op = np.ceil((w + 2 * PREGRASP_MARGIN) * 1000 - 1e-6) / 1000
    return np.where(np.isfinite(w), np.minimum(MAX_WIDTH, op), MAX_WIDTH)


def collision_boxes(opening: float = MAX_WIDTH) -> list[tuple[np.ndarray, np.ndarray]]:
    """Palm, left finger and right finger as axis-aligned boxes in the gripper frame.

    Returns a list of 3 ``(extents (3,), centre (3,))`` pairs (m). At ``opening`` w the finger inner
    faces sit at x = +-w/2 scaled so that the full 0.08 m opening puts them at ACRONYM's +-0.0399.
    """
    if not 0.0 <= opening <= MAX_WIDTH + 1e-9:
        raise InputError(f"gripper opening {opening} m is outside [0, {MAX_WIDTH}]")
    lo, hi = PALM_BOUNDS
    boxes = [(hi - lo, (hi + lo) / 2)]
    inner = FINGER_INNER_X * opening / MAX_WIDTH
    ext = np.array([FINGER_THICKNESS_X, 2 * FINGER_HALF_Y, FINGER_Z[1] - FINGER_Z[0]])
    zc = (FINGER_Z[0] + FINGER_Z[1]) / 2
    for s in (1.0, -1.0):
        boxes.append((ext.copy(), np.array([s * (inner + FINGER_THICKNESS_X / 2), 0.0, zc])))
    return boxes


def control_points(T: np.ndarray, symmetric: bool = False) -> np.ndarray:
    """Control points of grasps ``T`` (N,4,4) in the parent frame: (N, 5, 3) float64.

    ``symmetric=True`` returns the points of the flipped grasp (fingers swapped).
    """
    T, _ = _as_stack(T)
    pts = CONTROL_POINTS.copy()
    if symmetric:
        pts = pts @ _RZ_PI[:3, :3].T
    return np.einsum("nij,pj->npi", T[:, :3, :3], pts) + T[:, None, :3, 3]


def control_point_distance(T_pred: np.ndarray, T_gt: np.ndarray) -> np.ndarray:
    """Mean control-point distance (m) between every prediction and ground truth, min over the flip.

    T_pred (N,4,4), T_gt (M,4,4) -> (N, M) float64.
    """
    p = control_points(T_pred)
    g = control_points(T_gt)
    gf = control_points(T_gt, symmetric=True)
    d = np.linalg.norm(p[:, None] - g[None], axis=-1).mean(-1)
    df = np.linalg.norm(p[:, None] - gf[None], axis=-1).mean(-1)
    return np.minimum(d, df)


def from_grasp_point(point, approach, baseline) -> np.ndarray:
    """Grasps from grasp points (finger-pad centres), approach and baseline directions.

    point, approach, baseline: (N, 3). The baseline is orthonormalised against the approach
    (Gram-Schmidt). Returns (N, 4, 4) with R = [b, a x b, a] and t = point - GRIPPER_DEPTH * a.
    """
    point = np.atleast_2d(np.asarray(point, dtype=np.float64))
    a = np.atleast_2d(np.asarray(approach, dtype=np.float64))
    b = np.atleast_2d(np.asarray(baseline, dtype=np.float64))
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b - (b * a).sum(-1, keepdims=True) * a
    nb = np.linalg.norm(b, axis=-1, keepdims=True)
    if np.any(nb < 1e-9):
        raise InputError("baseline is parallel to approach for some grasps")
    b = b / nb
    T = np.zeros((len(point), 4, 4))
    T[:, :3, 0] = b
    T[:, :3, 1] = np.cross(a, b)
    T[:, :3, 2] = a
    T[:, :3, 3] = point - GRIPPER_DEPTH * a
    T[:, 3, 3] = 1.0
    return T


def to_grasp_point(T) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`from_grasp_point`: (point, approach, baseline), each (N, 3)."""
    T, _ = _as_stack(T)
    a = T[:, :3, 2]
    return T[:, :3, 3] + GRIPPER_DEPTH * a, a.copy(), T[:, :3, 0].copy()


def from_contact(contact, approach, baseline, width) -> np.ndarray:
    """Contact-GraspNet's grasp from one contact point: t = c + (w/2) b - GRIPPER_DEPTH a. (N,4,4)."""
    contact = np.atleast_2d(np.asarray(contact, dtype=np.float64))
    b = np.atleast_2d(np.asarray(baseline, dtype=np.float64))
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    w = np.asarray(width, dtype=np.float64).reshape(-1, 1)
    return from_grasp_point(contact + 0.5 * w * b, approach, b)


def to_contact(T, width) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse of :func:`from_contact`: (contact, approach, baseline), each (N, 3)."""
    p, a, b = to_grasp_point(T)
    w = np.asarray(width, dtype=np.float64).reshape(-1, 1)
    return p - 0.5 * w * b, a, b


# GraspNet-1Billion: x = approach, y = closing, z = x cross y. R_ours = R_gn @ _GN_TO_OURS.
# graspnetAPI's gripper (eval_utils.collision_detection, utils.plot_gripper_pro_max), in its frame with
# the translation t at the origin: fingers x in [-depth_base, depth], |y| in [w/2, w/2 + finger_width];
# the palm ("bottom") x in [-(depth_base + finger_width), -depth_base]; depth_base = 0.02. Its palm
# therefore stays 0.02 m behind t whatever the depth, and its fingertips are ``depth`` ahead of t.
# Putting t at z = 0.086 with depth 0.0262 puts both where the Panda's are (palm face 0.066, fingertips
# 0.1122). Putting t at our grasp point (depth 0.0088) kept the fingertips but drew GraspNet's palm at
# z = 0.073-0.083, inside the space between the real fingers, so GraspNet's collision check flagged
# about half of ACRONYM's successful mug grasps.
_GN_TO_OURS = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def to_graspnet(T, width, score=None, object_id=-1) -> np.ndarray:
    """GraspNet-1Billion rows (N, 17) float64: [score, width, height, depth, R (9, row-major), t (3), object_id].

    T (N,4,4) grasps in our convention; width scalar or (N,) (m), the opening GraspNet's fingers are
    drawn at (a ground-truth grasp's pre-grasp opening, ``grasp_opening``; 0.08, ACRONYM's constant
    opening, for raw ACRONYM grasps; a contact width would put its finger boxes on the contacts); score
    scalar or (N,) (default 1.0); object_id scalar or (N,).

    The translation is the point ``GRASPNET_TRANSLATION_Z`` = 0.086 m along our approach (0.02 m ahead
    of the palm face), **not** our grasp point (0.1034 m), and ``depth`` is ``GRASPNET_DEPTH`` =
    0.0262 m, so that both GraspNet's palm box and its fingertips sit on the Panda's.
    """
    T, _ = _as_stack(T)
    n = len(T)
    rows = np.zeros((n, 17))
    rows[:, 0] = 1.0 if score is None else np.broadcast_to(np.asarray(score, dtype=np.float64), (n,))
    rows[:, 1] = np.broadcast_to(np.asarray(width, dtype=np.float64), (n,))
    rows[:, 2] = GRASPNET_HEIGHT
    rows[:, 3] = GRASPNET_DEPTH
    R_gn = T[:, :3, :3] @ _GN_TO_OURS.T
    rows[:, 4:13] = R_gn.reshape(n, 9)
    rows[:, 13:16] = T[:, :3, 3] + GRASPNET_TRANSLATION_Z * T[:, :3, 2]
    rows[:, 16] = np.broadcast_to(np.asarray(object_id, dtype=np.float64), (n,))
    return rows


def from_graspnet(rows) -> dict[str, np.ndarray]:
    """Parse GraspNet-1Billion rows (N, 17) into ``transforms`` (N,4,4), ``widths``, ``scores``, ``object_ids``.

    The Panda's fingertips (z = 0.1122) go where the row puts GraspNet's, ``depth`` ahead of the
    translation t: the origin is ``t + (depth - 0.1122) a``. For rows written by :func:`to_graspnet`
    (depth 0.0262) this is the exact inverse, palm included. Rows from a GraspNet-trained model carry
    other depths (GraspNet-1Billion labels use 0.01-0.04 m): the Panda cannot lengthen its fingers, so
    its grasp point, ``t + (depth - 0.0088) a``, is shifted by ``(depth - 0.0262)`` along the approach
    a from the 0.0262 placement ``t + 0.0174 a``, and its palm moves by the same amount (forward of
    GraspNet's palm box for deeper grasps).
    """
    rows = np.asarray(rows, dtype=np.float64)
    if rows.ndim != 2 or rows.shape[1] != 17:
        raise InputError(f"GraspNet rows have shape {rows.shape}, expected (N, 17)")
    n = len(rows)
    R_gn = rows[:, 4:13].reshape(n, 3, 3)
    R = R_gn @ _GN_TO_OURS
    a = R[:, :, 2]
    tips = rows[:, 13:16] + rows[:, 3:4] * a
    T = np.zeros((n, 4, 4))
    T[:, :3, :3] = R
    T[:, :3, 3] = tips - FINGERTIP_Z * a
    T[:, 3, 3] = 1.0
    return {
        "transforms": T,
        "widths": rows[:, 1].copy(),
        "scores": rows[:, 0].copy(),
        "object_ids": rows[:, 16].astype(np.int64),
    }


def is_rigid(T, atol: float = 1e-4) -> np.ndarray:
    """(N,) bool: rotation part orthonormal with det +1 and last row [0, 0, 0, 1] (within ``atol``),
    every entry finite."""
    T, _ = _as_stack(T)
    return rigid_columns(np.ascontiguousarray(T.reshape(len(T), 16).T), atol)


def rigid_columns(r: np.ndarray, atol: float = 1e-4) -> np.ndarray:
    """:func:`is_rigid` of transforms given as (16, N) rows (entry 4 i + j of transform n is ``r[4 i + j,
    n]``, in any float dtype: float32 rows are checked in float32, whose rounding (1e-7) is far below any
    useful ``atol``). Written entry by entry on contiguous (N,) rows, for files with millions of
    transforms: the six distinct entries of R^T R against the identity, det R = (c0 x c1) . c2, and
    the last row."""
    e = lambda i, j: r[4 * i + j]  # noqa: E731
    ok = np.isfinite(r).all(axis=0)
    with np.errstate(invalid="ignore", over="ignore"):
        for a, b, want in ((0, 0, 1.0), (1, 1, 1.0), (2, 2, 1.0), (0, 1, 0.0), (0, 2, 0.0), (1, 2, 0.0)):
            dot = e(0, a) * e(0, b) + e(1, a) * e(1, b) + e(2, a) * e(2, b)
            ok &= np.abs(dot - want) < atol
        x = e(1, 0) * e(2, 1) - e(2, 0) * e(1, 1)  # c0 x c1
        y = e(2, 0) * e(0, 1) - e(0, 0) * e(2, 1)
        z = e(0, 0) * e(1, 1) - e(1, 0) * e(0, 1)
        ok &= np.abs(x * e(0, 2) + y * e(1, 2) + z * e(2, 2) - 1.0) < atol
        for j, want in enumerate((0.0, 0.0, 0.0, 1.0)):
            ok &= np.abs(e(3, j) - want) < atol
    return ok


def contacts(T, mesh: trimesh.Trimesh, max_width: float = MAX_WIDTH, return_faces: bool = False, opening=MAX_WIDTH):
    """Contact points of grasps on a mesh by ray casting from the finger pads (Contact-GraspNet).

    Rays start at the pad centres (+-0.0399, 0, 0.1034) at full opening, or at +-0.0399 * o / 0.08
    for an ``opening`` o (scalar or (N,)), and point towards each other. A grasp has
    contacts when both rays hit the mesh within ``max_width``. Returns ``points`` (N, 2, 3) float64
    (left then right pad; NaN where missed) and ``valid`` (N,) bool; with ``return_faces`` also
    ``faces`` (N, 2) int64, the hit triangle (-1 where missed).
    """
    T, _ = _as_stack(T)
    n = len(T)
    half = FINGER_INNER_X * np.broadcast_to(np.asarray(opening, dtype=np.float64), (n,)) / MAX_WIDTH
    pads = np.zeros((n, 2, 3))
    pads[:, 0, 0], pads[:, 1, 0] = half, -half
    pads[:, :, 2] = GRIPPER_DEPTH
    origins = detmath.transform(T[:, None], pads)  # elementwise: contacts are part of the benchmark identity
    x = T[:, :3, 0]
    dirs = np.stack([-x, x], axis=1)
    pts = np.full((n, 2, 3), np.nan)
    faces = np.full((n, 2), -1, dtype=np.int64)
    if n == 0:
        return (pts, np.zeros(0, bool), faces) if return_faces else (pts, np.zeros(0, bool))
    o = origins.reshape(-1, 3)
    d = dirs.reshape(-1, 3)
    _, ray_idx, tri_idx = mesh.ray.intersects_location(o, d, multiple_hits=False)
    if len(ray_idx):
        # the ray caster picks the triangle; the point is solved in float64 on its plane (sixdtg.detmath)
        locs = detmath.ray_plane_points(mesh.triangles[tri_idx], o[ray_idx], d[ray_idx])
        dist = detmath.norm3(locs - o[ray_idx])
        ok = dist <= max_width
        pts.reshape(-1, 3)[ray_idx[ok]] = locs[ok]
        faces.reshape(-1)[ray_idx[ok]] = tri_idx[ok]
    valid = np.isfinite(pts).all(axis=(1, 2))
    return (pts, valid, faces) if return_faces else (pts, valid)


def marker_mesh(T=None, width: float = MAX_WIDTH, color=(0, 200, 0, 255), radius: float = 0.002) -> trimesh.Trimesh:
    """A thin gripper marker (palm bar, stem and two fingers) for drawing a grasp.

    ``T`` (4, 4) places it; ``width`` opens the fingers (m); ``color`` is RGBA uint8.
    """
    h = width / 2
    segs = [
        ([0, 0, 0], [0, 0, 0.066]),
        ([-h, 0, 0.066], [h, 0, 0.066]),
        ([h, 0, 0.066], [h, 0, FINGERTIP_Z]),
        ([-h, 0, 0.066], [-h, 0, FINGERTIP_Z]),
    ]
    parts = [trimesh.creation.cylinder(radius=radius, segment=np.array(s), sections=8) for s in segs]
    m = trimesh.util.concatenate(parts)
    if T is not None:
        m.apply_transform(np.asarray(T, dtype=np.float64))
    m.visual.face_colors = np.tile(np.asarray(color, dtype=np.uint8), (len(m.faces), 1))
    return m


def markers(T, widths=None, colors=None) -> trimesh.Trimesh:
    """One mesh with a marker per grasp. T (N,4,4); widths (N,) or None; colors (N,4) uint8 or None."""
    T, _ = _as_stack(T)
    if len(T) == 0:
        return trimesh.Trimesh()
    widths = np.full(len(T), MAX_WIDTH) if widths is None else np.asarray(widths, dtype=np.float64)
    colors = np.tile([0, 200, 0, 255], (len(T), 1)) if colors is None else np.asarray(colors)
    return trimesh.util.concatenate([marker_mesh(t, w, c) for t, w, c in zip(T, widths, colors)])
