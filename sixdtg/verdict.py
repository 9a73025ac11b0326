"""The physical verdict of a parallel-jaw grasp in a scene: would the Panda gripper, placed at the grasp,
open, close on the target and hold it?

A grasp ``T_world_gripper`` (4, 4) is judged against every mesh of the scene (objects, lift cubes, the
table), all as triangles in the world frame, in four steps (``docs/benchmark.md``, "The physical
verdict"):

(a) **Collision.** The palm box must touch nothing. The fingers are opened to the widest opening, up to
    ``MAX_WIDTH`` (8 cm), at which neither finger box overlaps any triangle: the opening the ground
    truth stores. A prediction's width is not used: the gripper opens as far as the scene lets it.
(b) **Closing.** Each finger then closes along the baseline (gripper x). The first triangle each finger
    meets must belong to the target (a lift cube or a neighbour met first fails), and each finger must
    meet something (a finger that closes on air fails).
(c) **Friction.** A pad touches over an area, and the free object turns into the pads while they close.
    Each finger's contact patch is sampled along the ``PAD_GRID`` of closing lines across its pad face:
    a line holds a contact where the nearest surface in front of the pad is the target's and lies within
    ``PAD_DEPTH`` of the finger's first contact; the exact first-contact point is always one. A pair of
    contacts, one per finger, is antipodal at friction coefficient mu when the line joining them lies
    inside both friction cones: the angle between each contact's inward normal and the line is at most
    ``atan(mu)``. The grasp's quality is the smallest mu of ``MU`` at which some pair is antipodal.
(d) **Task.** Both contacts of that pair lie on the target's region for the triplet's task: the nearest
    point of the asset's surface sample (``task_points``) to each carries the task's bit.

Every decision is float64 arithmetic written out elementwise in a fixed order (:mod:`sixdtg.detmath`),
with no BLAS and no KD-tree arithmetic on a decision path, so a verdict is the same on every machine.

Geometry in the gripper frame (:mod:`sixdtg.gripper`): the palm is the box ``PALM_BOUNDS``; finger k at
inner-face position ``s`` (0 <= s <= ``FINGER_INNER_X``; the opening is ``s * MAX_WIDTH /
FINGER_INNER_X``) is the box ``x in [s, s + FINGER_THICKNESS_X]`` (the other finger mirrored in x),
``|y| <= FINGER_HALF_Y``, ``z in FINGER_Z``. A box and a triangle collide when they share a point
strictly inside both in x (touching faces do not collide), which :func:`slab_x_ranges` decides exactly.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from sixdtg import detmath
from sixdtg import gripper as G
from sixdtg.scene_meshes import FINGER_REGION, PALM, BodyBroad, SceneMeshes, body_broad

__all__ = ["FINGER_REGION", "PALM", "BodyBroad", "SceneMeshes", "body_broad"]

MU = (0.2, 0.4, 0.6, 0.8, 1.0, 1.2)
"""The friction coefficients of the verdict (GraspNet's list); a grasp's quality is the smallest that holds."""
MU_SUCCESS = 0.8
"""The coefficient at which a grasp counts as working for the physical success rates."""
PAD_DEPTH = 0.025
"""Metres: how far behind a finger's first contact the target's surface still joins its contact patch.
It stands for the pad's compliance and for the turn that the free object makes into the pads as they
close (2.5 cm over the 5.4 cm pad is a turn of about 25 degrees). Chosen on ACRONYM's simulated
successes: the smallest depth at which the AGD ground truth passes (c) at mu 0.8 with a margin over 97%
(``docs/benchmark.md``, "The physical verdict")."""
PAD_GRID = (11, 21)
"""Closing lines across the pad face (y, z): 2.1 mm by 2.7 mm apart, fine enough for a scissors blade."""
MIN_OPENING = 0.001
"""Metres: a grasp whose widest collision-free opening is narrower cannot take the object."""
TIE = 1e-9
"""Metres: first contacts of two bodies this close are met at once (neither is first)."""

S_MAX = G.FINGER_INNER_X
"""The inner-face position of a finger at the full opening (m)."""
THICK = G.FINGER_THICKNESS_X
HALF_Y = G.FINGER_HALF_Y
Z0, Z1 = G.FINGER_Z

REASONS = ("ok", "collision-palm", "collision-fingers", "closing-air", "closing-other", "friction", "task")
"""Why a verdict fails, first failing step first; ``ok`` when it passes at ``MU_SUCCESS``."""


def opening_of(s: np.ndarray) -> np.ndarray:
    """Opening (m) between the finger inner faces of inner-face position ``s`` (m)."""
    return np.asarray(s, np.float64) * (G.MAX_WIDTH / S_MAX)


def inner_of(opening: np.ndarray) -> np.ndarray:
    """Inner-face position (m) of an opening (m): :func:`opening_of` inverted."""
    return np.asarray(opening, np.float64) * (S_MAX / G.MAX_WIDTH)


# --- exact geometry ---------------------------------------------------------------------------------


def to_gripper(T: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(K, 3, 3) triangles of the world frame in the frame of the gripper ``T`` (4, 4): ``R^T (p - t)``,
    elementwise."""
    R, t = T[:3, :3], T[:3, 3]
    d = tri - t
    return (d[..., 0, None] * R[0] + d[..., 1, None] * R[1]) + d[..., 2, None] * R[2]


def slab_candidates(tri: np.ndarray, y0: float, y1: float, z0: float, z1: float):
    """The candidate extreme points of each triangle's part inside the slab ``y0 <= y <= y1, z0 <= z <= z1``.

    tri : (K, 3, 3) float64. Returns ``(P (K, 19, 3), ok (K, 19) bool)``. The part of a triangle inside
    the slab is a convex polygon; its extreme x is reached at one of its vertices, which are triangle
    vertices inside the slab, crossings of triangle edges with those of the slab's four faces that the
    triangle straddles, and crossings of the triangle with those of the slab's four edges (lines parallel
    to x) that its box holds: the 19 candidates (the others are never kept).
    """
    pts, oks = [], []

    def inside(y, z):
        return (y >= y0) & (y <= y1) & (z >= z0) & (z <= z1)

    for i in range(3):  # vertices
        p = tri[:, i]
        pts.append(p)
        oks.append(inside(p[:, 1], p[:, 2]))
    lo, hi = tri.min(1), tri.max(1)  # (K, 3) the triangles' boxes
    for i, j in ((0, 1), (1, 2), (2, 0)):  # edges against the four faces the triangle straddles
        a, b = tri[:, i], tri[:, j]
        d = b - a
        for axis, c in ((1, y0), (1, y1), (2, z0), (2, z1)):
            with np.errstate(divide="ignore", invalid="ignore"):
                u = (c - a[:, axis]) / d[:, axis]
                p = a + u[:, None] * d
            p[:, axis] = c
            pts.append(p)
            straddle = (lo[:, axis] < c) & (hi[:, axis] > c)
            oks.append(straddle & (u >= 0.0) & (u <= 1.0) & inside(p[:, 1], p[:, 2]))
    n = detmath.cross3(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    for yc in (y0, y1):  # the slab's four edges against the triangles whose boxes hold them
        for zc in (z0, z1):
            x, ok = line_hits(tri, n, yc, zc)
            pts.append(np.stack([x, np.full_like(x, yc), np.full_like(x, zc)], 1))
            oks.append(ok & (lo[:, 1] <= yc) & (hi[:, 1] >= yc) & (lo[:, 2] <= zc) & (hi[:, 2] >= zc))
    P = np.stack(pts, 1)
    OK = np.stack(oks, 1) & np.isfinite(P).all(-1)
    return P, OK


def slab_x_ranges(tri: np.ndarray, y0: float, y1: float, z0: float, z1: float):
    """The x-extent of each triangle's part inside the slab ``y0 <= y <= y1, z0 <= z <= z1``:
    ``(lo (K,), hi (K,), hit (K,) bool)``. A triangle that lies strictly inside the slab in y and z is its
    own piece: its extent is that of its vertices. Any other is clipped (:func:`slab_candidates`; exact up
    to the rounding of the candidate points)."""
    if not len(tri):
        return np.zeros(0), np.zeros(0), np.zeros(0, bool)
    y, z, x = tri[:, :, 1], tri[:, :, 2], tri[:, :, 0]
    whole = (y.min(1) > y0) & (y.max(1) < y1) & (z.min(1) > z0) & (z.max(1) < z1)
    P, OK = slab_candidates(tri, y0, y1, z0, z1)
    X = P[..., 0]
    lo = np.where(whole, x.min(1), np.where(OK, X, np.inf).min(1))
    hi = np.where(whole, x.max(1), np.where(OK, X, -np.inf).max(1))
    return lo, hi, whole | OK.any(1)


def line_hits(tri: np.ndarray, n: np.ndarray, yc, zc):
    """Where the lines ``{(x, yc, zc)}`` (parallel to x) cross the triangles: ``(x (K,), hit (K,))``.

    n : (K, 3) the triangles' (unnormalised) normals. A line hits when its (yc, zc) lies in the
    triangle's projection onto the y-z plane (edges included); a triangle parallel to x is never hit
    (its crossings are its edges', which :func:`slab_x_ranges` counts)."""
    v0, v1, v2 = tri[:, 0], tri[:, 1], tri[:, 2]

    def side(a, b):  # 2-D cross product in (y, z) of (b - a) and (q - a)
        return (b[:, 1] - a[:, 1]) * (zc - a[:, 2]) - (b[:, 2] - a[:, 2]) * (yc - a[:, 1])

    s0, s1, s2 = side(v0, v1), side(v1, v2), side(v2, v0)
    inside = ((s0 >= 0) & (s1 >= 0) & (s2 >= 0)) | ((s0 <= 0) & (s1 <= 0) & (s2 <= 0))
    with np.errstate(divide="ignore", invalid="ignore"):
        x = v0[:, 0] - ((n[:, 1] * (yc - v0[:, 1])) + n[:, 2] * (zc - v0[:, 2])) / n[:, 0]
    return x, inside & (n[:, 0] != 0.0)


def box_hits(tri: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(K,) bool: triangle k overlaps the box ``lo < p < hi`` (gripper frame) with a positive overlap in
    x (strictly inside in x; on or inside in y and z)."""
    a, b, hit = slab_x_ranges(tri, lo[1], hi[1], lo[2], hi[2])
    return hit & (a < hi[0]) & (b > lo[0])


def widest_inner(lo: np.ndarray, hi: np.ndarray) -> float:
    """The largest finger inner-face position ``s`` in [0, S_MAX] at which neither finger overlaps any
    of the slab pieces with x-ranges ``[lo, hi]`` (K,): the left finger ``[s, s + THICK]`` overlaps a
    piece when ``lo < s + THICK`` and ``hi > s``, the right finger ``[-s - THICK, -s]`` when
    ``hi > -s - THICK`` and ``lo < -s``. So s is blocked on the open intervals ``(lo - THICK, hi)`` and
    ``(-hi - THICK, -lo)``; the answer is the top of the free set below S_MAX (-1.0 when none)."""
    a = np.concatenate([lo - THICK, -hi - THICK])
    b = np.concatenate([hi, -lo])
    s = S_MAX
    while True:
        inside = (a < s) & (b > s)
        if not inside.any():
            return float(s)
        s = float(a[inside].min())  # every point between that and s is blocked: the intervals hold s
        if s < 0.0:
            return -1.0


# --- the verdict ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Verdict:
    """The verdict of one grasp. ``reason`` is one of :data:`REASONS` (at ``MU_SUCCESS``); ``quality`` the
    smallest mu of :data:`MU` that holds (None when none does, or an earlier step fails); ``opening``
    the widest collision-free opening (m; NaN when the palm collides or no opening is free); ``contacts``
    (2, 3) the pair of contacts in the gripper frame (NaN when there is none); ``on_task`` whether both
    lie on the task region (None without a task region)."""

    reason: str
    quality: float | None
    opening: float
    contacts: np.ndarray
    on_task: bool | None

    @property
    def ok(self) -> bool:
        return self.reason == "ok"

    def holds(self, mu: float) -> bool:
        """(a) to (d) pass at friction coefficient ``mu``."""
        return (
            self.quality is not None
            and self.quality <= mu + 1e-12
            and self.on_task is not False
            and self.reason in ("ok", "friction")
        )


def _no_contacts() -> np.ndarray:
    return np.full((2, 3), np.nan)


def _inward(n: np.ndarray, sign: float) -> np.ndarray:
    """Unit normals (m, 3) turned to point along the closing direction of a finger (-x for sign +1)."""
    u = n / detmath.norm3(n)[:, None]
    along = u[:, 0] * (-sign) >= 0
    return np.where(along[:, None], u, -u)


def tan_of(c: np.ndarray) -> np.ndarray:
    """The tangent of the angle whose cosine is ``c`` (clipped to [0, 1]; inf for c <= 0)."""
    c = np.asarray(c, np.float64)
    cm = np.minimum(np.maximum(c, 0.0), 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.sqrt(np.maximum(0.0, 1.0 - cm * cm)) / cm
    return np.where(c > 0.0, t, np.inf)


def level_of(tan: np.ndarray) -> np.ndarray:
    """The index into MU of the smallest coefficient whose cone holds tangent ``tan``; len(MU) when none."""
    tan = np.asarray(tan, np.float64)
    level = np.full(tan.shape, len(MU), np.int64)
    for k in range(len(MU) - 1, -1, -1):
        level = np.where(tan <= MU[k], k, level)
    return level


def best_pair(PL, NL, okL, PR, NR, okR) -> tuple[int, int, int]:
    """The pair of contacts, one per finger, that holds at the smallest mu: ``(level, i, j)``, level an
    index into MU (``len(MU)`` and -1, -1 when no pair holds at any).

    P* (C, 3) contact points, N* (C, 3) inward unit normals, ok* (C,) which slots hold a contact (slot c
    of both fingers lies on the same closing line; the last slot is the exact first contact). For a pair,
    the contact line runs from the left contact to the right one; the cosines of its angles to the left
    inward normal and (reversed) to the right one give the pair's larger cone angle. Pairs are tried in a
    fixed order: the same-line pairs from the pad centre outwards (:func:`slot_order`), then the pair of
    exact first contacts, then every pair (left slot, then right slot); the first pair at the best level
    is returned."""
    d = PR[None, :, :] - PL[:, None, :]  # (C, C, 3)
    L = detmath.norm3(d)
    with np.errstate(divide="ignore", invalid="ignore"):
        cl = detmath.dot3(d, NL[:, None, :]) / L
        cr = -detmath.dot3(d, NR[None, :, :]) / L
    c = np.minimum(cl, cr)
    c = np.where(np.isfinite(c) & okL[:, None] & okR[None, :], c, -1.0)
    level = level_of(tan_of(c))
    diag = np.diagonal(level)
    best = int(level.min(initial=len(MU)))
    if best == len(MU):
        return best, -1, -1
    for k in np.append(slot_order(), len(diag) - 1):
        if diag[k] == best:
            return best, int(k), int(k)
    i, j = divmod(int(np.argmax(level.ravel() == best)), level.shape[1])
    return best, i, j


def quality_of(level: int) -> float | None:
    """The coefficient of MU at index ``level`` (None past its end: no coefficient holds)."""
    return MU[level] if level < len(MU) else None


def judge(meshes: SceneMeshes, T: np.ndarray, target: int, *, task_region=None, closing_only: bool = False) -> Verdict:
    """The verdict of the grasp ``T`` (4, 4) world frame on scene object ``target`` (its body is
    ``meshes.objects[target]``).

    task_region : optional ``(T_world_obj (4, 4), points (P, 3) object frame, on_task (P,) bool[, tree])``:
    the asset's surface sample and which of its points carry the task (and a KD-tree over the points, to
    reuse); both contacts' nearest points must.
    closing_only : end after (b): a grasp that opens and closes on its target reads ``"ok"`` with no
    quality and no contacts (what the ground truth's pruning asks, :mod:`sixdtg.scenes.sweep`).
    """
    T = np.asarray(T, np.float64)
    idx = meshes.near(T)
    tri = to_gripper(T, meshes.tri[idx])
    body = meshes.body[idx]
    tbody = meshes.objects[target]
    if box_hits(tri, PALM[0], PALM[1]).any():
        return Verdict("collision-palm", None, float("nan"), _no_contacts(), None)
    lo, hi, hit = slab_x_ranges(tri, -HALF_Y, HALF_Y, Z0, Z1)
    tri, body, lo, hi = tri[hit], body[hit], lo[hit], hi[hit]
    s = widest_inner(lo, hi)
    if s * (G.MAX_WIDTH / S_MAX) < MIN_OPENING:
        return Verdict("collision-fingers", None, float("nan"), _no_contacts(), None)
    opening = float(opening_of(s))
    # (b) closing: the left finger meets the piece of largest hi in (0, s], the right the smallest lo
    left = (hi > 0.0) & (hi <= s)
    right = (lo < 0.0) & (lo >= -s)
    if not left.any() or not right.any():
        return Verdict("closing-air", None, opening, _no_contacts(), None)
    xl = float(hi[left].max())
    xr = float(lo[right].min())
    first_l = left & (hi >= xl - TIE)
    first_r = right & (lo <= xr + TIE)
    if (body[first_l] != tbody).any() or (body[first_r] != tbody).any():
        return Verdict("closing-other", None, opening, _no_contacts(), None)
    if closing_only:
        return Verdict("ok", None, opening, _no_contacts(), None)
    # (c) friction over the contact patches
    n = detmath.cross3(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    on = body == tbody
    PL, NL, okL = patch(tri, n, on, lo, hi, 1.0, s, xl)
    PR, NR, okR = patch(tri, n, on, lo, hi, -1.0, s, xr)
    level, i, j = best_pair(PL, NL, okL, PR, NR, okR)
    q = quality_of(level)
    contacts = np.stack([PL[i], PR[j]]) if i >= 0 else _no_contacts()
    on_task = None
    if task_region is not None and i >= 0:
        on_task = contacts_on_task(T, contacts, *task_region)
    if q is None or q > MU_SUCCESS:
        return Verdict("friction", q, opening, contacts, on_task)
    if on_task is False:
        return Verdict("task", q, opening, contacts, on_task)
    return Verdict("ok", q, opening, contacts, on_task)


def pad_lines() -> tuple[np.ndarray, np.ndarray]:
    """The closing lines that sample the pads: ``(ys (NY,), zs (NZ,))`` of the :data:`PAD_GRID` across the
    pad face; slot ``a * NZ + b`` is the line at ``(ys[a], zs[b])``."""
    ny, nz = PAD_GRID
    return np.linspace(-HALF_Y, HALF_Y, ny), np.linspace(Z0, Z1, nz)


def slot_order() -> np.ndarray:
    """The pad-line slots (:func:`pad_lines`) from the pad centre ``(0, GRIPPER_DEPTH)`` outwards: by the
    squared distance of their line from it, the lower slot first on a tie."""
    ys, zs = pad_lines()
    y, z = np.meshgrid(ys, zs, indexing="ij")
    dz = z - G.GRIPPER_DEPTH
    return np.argsort((y * y + dz * dz).ravel(), kind="stable").astype(np.int64)


def patch(tri, n, on, lo, hi, sign: float, s: float, x_first: float):
    """The contact patch of one finger: ``(points (C + 1, 3), inward unit normals (C + 1, 3), ok (C + 1,))``
    in the gripper frame, one slot per pad line (:func:`pad_lines`) and a last slot for the exact first
    contact.

    ``tri`` (k, 3, 3) are every body's slab pieces, ``n`` their normals, ``on`` which are the target's,
    ``lo``/``hi`` their x-ranges. Along each pad line the nearest surface in front of the pad face (x <= s
    for the left finger, sign +1; x >= -s for the right) is found, the first of equals in piece order; the
    line holds a contact when that surface is the target's and lies within :data:`PAD_DEPTH` of the
    finger's first contact ``x_first``. The exact first contact (the extreme point of the first target
    piece met) fills the last slot, so a patch is never empty."""
    ys, zs = pad_lines()
    C = len(ys) * len(zs)
    P, N, ok = np.full((C + 1, 3), np.nan), np.full((C + 1, 3), np.nan), np.zeros(C + 1, bool)
    for a, yc in enumerate(ys):
        for b, zc in enumerate(zs):
            x, hit = line_hits(tri, n, yc, zc)
            front = np.where(hit & (sign * x <= s), sign * x, -np.inf)
            k = int(np.argmax(front)) if len(front) else 0
            if len(front) and np.isfinite(front[k]) and on[k] and front[k] >= sign * x_first - PAD_DEPTH:
                c = a * len(zs) + b
                P[c] = (x[k], yc, zc)
                N[c] = n[k]
                ok[c] = True
    ext = np.where(on & (sign * np.where(sign > 0, hi, lo) <= s), np.where(sign > 0, hi, -lo), -np.inf)
    k = int(np.argmax(ext))
    P[C] = _extreme_point(tri[k], sign)
    N[C] = n[k]
    ok[C] = True
    N[ok] = _inward(N[ok], sign)
    return P, N, ok


def _extreme_point(tri: np.ndarray, sign: float) -> np.ndarray:
    """(3,) the point of one triangle's slab piece farthest along +x (sign +1) or -x: its first contact."""
    P, OK = slab_candidates(tri[None], -HALF_Y, HALF_Y, Z0, Z1)
    x = np.where(OK[0], P[0, :, 0] * sign, -np.inf)
    return P[0, int(np.argmax(x))]


def contacts_on_task(
    T: np.ndarray, contacts: np.ndarray, T_wo: np.ndarray, points: np.ndarray, on_task: np.ndarray, tree=None
) -> bool:
    """Both contacts (2, 3) gripper frame have, as their nearest surface-sample point, a task point."""
    return bool(task_hits(np.asarray(T)[None], np.asarray(contacts)[None], T_wo, points, on_task, tree)[0])


def task_hits(
    T: np.ndarray, contacts: np.ndarray, T_wo: np.ndarray, points: np.ndarray, on_task: np.ndarray, tree=None
) -> np.ndarray:
    """(N,) bool: for each grasp ``T`` (N, 4, 4) world frame, both of its ``contacts`` (N, 2, 3) gripper
    frame have, as their nearest point of the asset's surface sample ``points`` (P, 3) object frame (the
    object at ``T_wo``), a point with ``on_task``. A KD-tree over ``points`` (``tree``, or one made for
    the call) proposes the points within a hair of the nearest; exact distances decide among them, the
    lowest index on a tie."""
    N = len(T)
    if N == 0:
        return np.zeros(0, bool)
    T_og = detmath.matmul(detmath.inverse_rigid(np.asarray(T_wo, np.float64))[None], np.asarray(T, np.float64))
    c = detmath.transform(T_og[:, None], np.asarray(contacts, np.float64)).reshape(-1, 3)
    tree = cKDTree(points) if tree is None else tree
    k = min(2, len(points))
    d, j = tree.query(c, k=k)
    d, j = d.reshape(len(c), k), j.reshape(len(c), k)
    hair = d[:, 0] * (1 + 1e-9) + 1e-12
    ok = np.asarray(on_task, bool)[j[:, 0]]
    # only where a second point lies within a hair of the nearest can the tree's order be a rounding: there
    # exact distances decide among every point within the hair (the lowest index on a tie)
    close = np.nonzero(d[:, 1] <= hair)[0] if k > 1 else np.zeros(0, np.int64)
    for q, cand in zip(close, tree.query_ball_point(c[close], hair[close]) if len(close) else []):
        cand = np.sort(np.asarray(cand, np.int64))
        diff = points[cand] - c[q]
        dd = (diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1]) + diff[:, 2] * diff[:, 2]
        ok[q] = on_task[cand[int(np.argmin(dd))]]
    return ok.reshape(N, 2).all(1)


def others_touch(meshes: SceneMeshes, T: np.ndarray, targets, *, compiled: bool | None = None) -> np.ndarray:
    """(N,) bool: a body other than the grasp's target reaches the gripper ``T`` (N, 4, 4) world frame: one
    of its triangles overlaps the palm box (as in step (a)) or has a finger-slab piece whose x-range meets
    the fingers' region, ``|x| < S_MAX + THICK``. Where none does, no other body can change steps (a) and
    (b): a piece farther out never narrows the opening (a finger at ``s <= S_MAX`` spans ``[s, s + THICK]``)
    and is never met first, so those steps decide as they would on the target alone
    (:mod:`sixdtg.scenes.sweep`). ``compiled`` as in :func:`judge_many` (the same answers)."""
    T = np.asarray(T, np.float64).reshape(-1, 4, 4)
    tg = np.broadcast_to(np.asarray(targets, np.int64), (len(T),))
    tbody = np.asarray(meshes.objects, np.int64)[tg] if len(T) else np.zeros(0, np.int64)
    reach = S_MAX + THICK
    if compiled is None:
        compiled = has_numba()
    if not compiled:
        out = np.zeros(len(T), bool)
        for g in range(len(T)):
            idx = meshes.near(T[g])
            idx = idx[meshes.body[idx] != tbody[g]]
            tri = to_gripper(T[g], meshes.tri[idx])
            if box_hits(tri, PALM[0], PALM[1]).any():
                out[g] = True
                continue
            lo, hi, hit = slab_x_ranges(tri, -HALF_Y, HALF_Y, Z0, Z1)
            out[g] = bool((hit & (lo < reach) & (hi > -reach)).any())
        return out
    from sixdtg import verdict_numba as K

    out = np.zeros(len(T), np.int8)
    cfg = np.array([HALF_Y, Z0, Z1, S_MAX, THICK])
    boxes = np.stack([np.stack(PALM), np.stack(FINGER_REGION)])
    K.others_touch(T, meshes.broad_phase(), tbody, boxes, cfg, out, K.scratch(len(meshes.tri), *PAD_GRID))
    return out.astype(bool)


# --- many grasps ------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Verdicts:
    """The verdicts of N grasps as arrays: ``reason`` (N,) int8 index into :data:`REASONS`, ``quality``
    (N,) float64 (NaN where :attr:`Verdict.quality` is None), ``opening`` (N,) float64, ``contacts``
    (N, 2, 3) gripper frame, ``on_task`` (N,) int8 (1 yes, 0 no, -1 not asked)."""

    reason: np.ndarray
    quality: np.ndarray
    opening: np.ndarray
    contacts: np.ndarray
    on_task: np.ndarray

    def holds(self, mu: float = MU_SUCCESS) -> np.ndarray:
        """(N,) bool: (a) to (d) pass at ``mu``."""
        ok = (self.reason == 0) | (self.reason == REASONS.index("friction")) | (self.reason == REASONS.index("task"))
        with np.errstate(invalid="ignore"):
            return ok & (self.quality <= mu + 1e-12) & (self.on_task != 0)


@functools.lru_cache(maxsize=1)
def has_numba() -> bool:
    """Whether numba (the ``fast`` extra) is installed, so that the compiled path can run."""
    import importlib.util

    return importlib.util.find_spec("numba") is not None


def judge_many(
    meshes: SceneMeshes,
    T: np.ndarray,
    targets,
    *,
    task_region=None,
    compiled: bool | None = None,
    threads: int = 1,
    closing_only: bool = False,
) -> Verdicts:
    """The verdicts of grasps ``T`` (N, 4, 4) world frame on scene objects ``targets`` (N,) (or one int).

    compiled : run the steps in the numba twin (:mod:`sixdtg.verdict_numba`; the same decisions), or
    one :func:`judge` call per grasp; None uses numba when it is installed.
    task_region : as in :func:`judge`, for every grasp (one target and task).
    threads : the compiled path judges contiguous runs of the grasps in this many threads (its kernel
    releases the GIL). Each grasp is judged on its own, so the verdicts do not depend on it.
    closing_only : steps (a) and (b) only, as in :func:`judge`.
    """
    T = np.asarray(T, np.float64).reshape(-1, 4, 4)
    tg = np.broadcast_to(np.asarray(targets, np.int64), (len(T),))
    if compiled is None:
        compiled = has_numba()
    if not compiled:
        vs = [judge(meshes, t, int(k), task_region=task_region, closing_only=closing_only) for t, k in zip(T, tg)]
        return Verdicts(
            np.array([REASONS.index(v.reason) for v in vs], np.int8),
            np.array([np.nan if v.quality is None else v.quality for v in vs], np.float64),
            np.array([v.opening for v in vs], np.float64),
            np.stack([v.contacts for v in vs]) if vs else np.zeros((0, 2, 3)),
            np.array([-1 if v.on_task is None else int(v.on_task) for v in vs], np.int8),
        )
    reason, quality, opening, contacts = _judge_compiled(meshes, T, tg, threads, closing_only)
    N = len(T)
    on_task = np.full(N, -1, np.int8)
    if task_region is not None:
        has = np.nonzero(np.isfinite(contacts[:, 0, 0]))[0]
        on_task[has] = task_hits(T[has], contacts[has], *task_region)
        ok_but_off = (reason == 0) & (on_task == 0)
        reason[ok_but_off] = REASONS.index("task")
    return Verdicts(reason, quality, opening, contacts, on_task)


def _judge_compiled(meshes: SceneMeshes, T: np.ndarray, tg: np.ndarray, threads: int, closing_only: bool):
    """:func:`judge_many`'s steps in the numba kernel, in ``threads`` contiguous runs of the grasps:
    ``(reason, quality, opening, contacts)``."""
    from sixdtg import verdict_numba as K

    N = len(T)
    reason = np.zeros(N, np.int8)
    quality = np.full(N, np.nan)
    opening = np.full(N, np.nan)
    contacts = np.full((N, 2, 3), np.nan)
    tbody = np.asarray(meshes.objects, np.int32)[tg] if N else np.zeros(0, np.int32)
    ys, zs = pad_lines()
    order = slot_order()
    scene = meshes.broad_phase()
    boxes = np.stack([np.stack(PALM), np.stack(FINGER_REGION)])
    cfg = np.array(
        [
            HALF_Y,
            Z0,
            Z1,
            S_MAX,
            THICK,
            G.MAX_WIDTH / S_MAX,
            MIN_OPENING,
            TIE,
            PAD_DEPTH,
            MU_SUCCESS,
            float(closing_only),
        ]
    )
    mus = np.asarray(MU, np.float64)

    def run(a: int, b: int) -> None:
        w = K.scratch(len(meshes.tri), len(ys), len(zs))
        K.judge_all(
            T[a:b],
            scene,
            tbody[a:b],
            boxes,
            cfg,
            ys,
            zs,
            order,
            mus,
            reason[a:b],
            quality[a:b],
            opening[a:b],
            contacts[a:b],
            w,
        )

    cuts = np.linspace(0, N, max(1, min(int(threads), N)) + 1).astype(np.int64)
    if len(cuts) <= 2:
        run(0, N)
    else:
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(len(cuts) - 1) as pool:
            list(pool.map(run, cuts[:-1], cuts[1:]))
    return reason, quality, opening, contacts
