"""The compiled twin of :func:`sixdtg.verdict.judge` (numba, from the optional ``fast`` extra): the same
steps, the same float64 operations in the same order, looped over grasps and triangles in compiled code.
numba contracts no multiply-add without ``fastmath`` (off), so each decision is the numpy reference's,
bit for bit; ``tests/test_verdict.py`` compares the two on random scenes. Imported only when used."""

import math

import numba
import numpy as np

OPTIONS: dict = dict(nogil=True, boundscheck=False, fastmath=False)
"""numba's options for every kernel (besides ``cache=True``)."""
_jit = numba.njit(cache=True, **OPTIONS)

INF = np.inf


@_jit
def _cross(a0, a1, a2, b0, b1, b2):  # pragma: no cover - compiled
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@_jit
def _line_hit(t, yc, zc):  # pragma: no cover - compiled
    """(x, hit) of the line {(x, yc, zc)} and triangle t (3, 3): sixdtg.verdict.line_hits."""
    n0, n1, n2 = _cross(
        t[1, 0] - t[0, 0], t[1, 1] - t[0, 1], t[1, 2] - t[0, 2], t[2, 0] - t[0, 0], t[2, 1] - t[0, 1], t[2, 2] - t[0, 2]
    )
    s0 = (t[1, 1] - t[0, 1]) * (zc - t[0, 2]) - (t[1, 2] - t[0, 2]) * (yc - t[0, 1])
    s1 = (t[2, 1] - t[1, 1]) * (zc - t[1, 2]) - (t[2, 2] - t[1, 2]) * (yc - t[1, 1])
    s2 = (t[0, 1] - t[2, 1]) * (zc - t[2, 2]) - (t[0, 2] - t[2, 2]) * (yc - t[2, 1])
    inside = (s0 >= 0 and s1 >= 0 and s2 >= 0) or (s0 <= 0 and s1 <= 0 and s2 <= 0)
    if n0 == 0.0 or not inside:
        return 0.0, False
    x = t[0, 0] - ((n1 * (yc - t[0, 1])) + n2 * (zc - t[0, 2])) / n0
    return x, math.isfinite(x)


@_jit
def _candidates(t, y0, y1, z0, z1, P, OK):  # pragma: no cover - compiled
    """The 19 candidate points of triangle t's slab piece into P (19, 3), OK (19,): slab_candidates."""
    k = 0
    for i in range(3):
        P[k, 0], P[k, 1], P[k, 2] = t[i, 0], t[i, 1], t[i, 2]
        OK[k] = t[i, 1] >= y0 and t[i, 1] <= y1 and t[i, 2] >= z0 and t[i, 2] <= z1
        k += 1
    for e in range(3):
        i, j = e, (e + 1) % 3
        for f in range(4):
            axis = 1 if f < 2 else 2
            c = (y0, y1, z0, z1)[f]
            d0, d1, d2 = t[j, 0] - t[i, 0], t[j, 1] - t[i, 1], t[j, 2] - t[i, 2]
            da = d1 if axis == 1 else d2
            aa = t[i, 1] if axis == 1 else t[i, 2]
            if da == 0.0:  # the edge is parallel to the face: the reference's u is inf or NaN, never kept
                P[k, 0], P[k, 1], P[k, 2] = math.nan, math.nan, math.nan
                OK[k] = False
                k += 1
                continue
            u = (c - aa) / da
            p0 = t[i, 0] + u * d0
            p1 = t[i, 1] + u * d1
            p2 = t[i, 2] + u * d2
            if axis == 1:
                p1 = c
            else:
                p2 = c
            P[k, 0], P[k, 1], P[k, 2] = p0, p1, p2
            OK[k] = (
                u >= 0.0
                and u <= 1.0
                and p1 >= y0
                and p1 <= y1
                and p2 >= z0
                and p2 <= z1
                and math.isfinite(p0)
                and math.isfinite(p1)
                and math.isfinite(p2)
            )
            k += 1
    for f in range(4):
        yc = y0 if f < 2 else y1
        zc = z0 if f % 2 == 0 else z1
        x, hit = _line_hit(t, yc, zc)
        P[k, 0], P[k, 1], P[k, 2] = x, yc, zc
        OK[k] = hit
        k += 1
    for q in range(19):  # a candidate counts only with finite coordinates (as the reference's isfinite)
        if OK[q] and not (math.isfinite(P[q, 0]) and math.isfinite(P[q, 1]) and math.isfinite(P[q, 2])):
            OK[q] = False


MISS = 1e-7
"""Metres: a triangle whose box lies this far outside the slab in y or z has no piece in it. Far above
any rounding of the candidate points, so skipping it decides nothing differently from the reference."""


@_jit
def _range(t, y0, y1, z0, z1, P, OK):  # pragma: no cover - compiled
    ymin = min(t[0, 1], min(t[1, 1], t[2, 1]))
    ymax = max(t[0, 1], max(t[1, 1], t[2, 1]))
    zmin = min(t[0, 2], min(t[1, 2], t[2, 2]))
    zmax = max(t[0, 2], max(t[1, 2], t[2, 2]))
    if ymax < y0 - MISS or ymin > y1 + MISS or zmax < z0 - MISS or zmin > z1 + MISS:
        return INF, -INF, False
    _candidates(t, y0, y1, z0, z1, P, OK)
    lo, hi, hit = INF, -INF, False
    for q in range(19):
        if OK[q]:
            hit = True
            if P[q, 0] < lo:
                lo = P[q, 0]
            if P[q, 0] > hi:
                hi = P[q, 0]
    return lo, hi, hit


@_jit
def _norm3(a0, a1, a2):  # pragma: no cover - compiled
    return math.sqrt((a0 * a0 + a1 * a1) + a2 * a2)


@_jit
def _gap(c, lo, hi):  # pragma: no cover - compiled
    """How far c lies outside [lo, hi] (0 inside)."""
    if c < lo:
        return lo - c
    if c > hi:
        return c - hi
    return 0.0


@_jit
def _near(R, x, y, z, r, B):  # pragma: no cover - compiled
    """Which of the palm box (bit 1) and the fingers' region (bit 2) of the gripper R (4, 4) the sphere
    (x, y, z; r) world frame reaches; B (2, 2, 3) holds their [lo, hi] corners, gripper frame."""
    d0, d1, d2 = x - R[0, 3], y - R[1, 3], z - R[2, 3]
    c0 = (d0 * R[0, 0] + d1 * R[1, 0]) + d2 * R[2, 0]
    c1 = (d0 * R[0, 1] + d1 * R[1, 1]) + d2 * R[2, 1]
    c2 = (d0 * R[0, 2] + d1 * R[1, 2]) + d2 * R[2, 2]
    rr = r * r
    out = 0
    for k in range(2):
        e0 = _gap(c0, B[k, 0, 0], B[k, 1, 0])
        e1 = _gap(c1, B[k, 0, 1], B[k, 1, 1])
        e2 = _gap(c2, B[k, 0, 2], B[k, 1, 2])
        if (e0 * e0 + e1 * e1) + e2 * e2 <= rr:
            out |= 1 << k
    return out


@_jit
def _gather(
    R, cand, near_body, B, body_centre, body_radius, order, cstart, cbody, ccentre, cradius, centre, radius
):  # pragma: no cover - compiled
    """The triangles that may touch the gripper R, into cand as ``index * 4 + (bit 1: palm, bit 2: fingers)``
    in index order (the reference's); returns how many."""
    K = 0
    for bb in range(len(body_centre)):
        near_body[bb] = 0 != _near(R, body_centre[bb, 0], body_centre[bb, 1], body_centre[bb, 2], body_radius[bb], B)
    for c in range(len(cbody)):
        if not near_body[cbody[c]] or _near(R, ccentre[c, 0], ccentre[c, 1], ccentre[c, 2], cradius[c], B) == 0:
            continue
        for q in range(cstart[c], cstart[c + 1]):
            f = order[q]
            w = _near(R, centre[f, 0], centre[f, 1], centre[f, 2], radius[f], B)
            if w:
                cand[K] = f * 4 + w
                K += 1
    cand[:K] = np.sort(cand[:K])
    return K


@_jit
def _to_gripper(R, tri, idx):  # pragma: no cover - compiled
    """(K, 3, 3) triangles idx in the frame of the gripper R: R^T (p - t), as verdict.to_gripper."""
    gt = np.empty((len(idx), 3, 3))
    for q in range(len(idx)):
        f = idx[q]
        for v in range(3):
            d0 = tri[f, v, 0] - R[0, 3]
            d1 = tri[f, v, 1] - R[1, 3]
            d2 = tri[f, v, 2] - R[2, 3]
            for j in range(3):
                gt[q, v, j] = (d0 * R[0, j] + d1 * R[1, j]) + d2 * R[2, j]
    return gt


@_jit
def _palm_hit(gt, where, B, P, OK):  # pragma: no cover - compiled
    """Some triangle overlaps the palm box B[0]."""
    for q in range(len(gt)):
        if where[q] & 1:
            lo, hi, hit = _range(gt[q], B[0, 0, 1], B[0, 1, 1], B[0, 0, 2], B[0, 1, 2], P, OK)
            if hit and lo < B[0, 1, 0] and hi > B[0, 0, 0]:
                return True
    return False


@_jit
def _pieces(gt, where, half_y, z0, z1, P, OK, los, his, keep):  # pragma: no cover - compiled
    """The finger slab pieces' x-ranges into los, his (and their triangle in keep); returns how many."""
    m = 0
    for q in range(len(gt)):
        if where[q] & 2:
            lo, hi, hit = _range(gt[q], -half_y, half_y, z0, z1, P, OK)
            if hit:
                los[m], his[m], keep[m] = lo, hi, q
                m += 1
    return m


@_jit
def _widest(los, his, m, s_max, thick):  # pragma: no cover - compiled
    """verdict.widest_inner over the first m pieces."""
    s = s_max
    while True:
        best = INF
        found = False
        for q in range(m):
            for side in range(2):
                lo_i = los[q] - thick if side == 0 else -his[q] - thick
                hi_i = his[q] if side == 0 else -los[q]
                if lo_i < s and hi_i > s:
                    found = True
                    if lo_i < best:
                        best = lo_i
        if not found:
            return s
        s = best
        if s < 0.0:
            return -1.0


@_jit
def _closing(los, his, keep, m, s, bodies, target, tie):  # pragma: no cover - compiled
    """Step (b): (code, xl, xr): 3 a finger closes on air, 4 another body is met first, else 0."""
    xl, xr = -INF, INF
    anyl, anyr = False, False
    for q in range(m):
        if his[q] > 0.0 and his[q] <= s:
            anyl = True
            xl = max(xl, his[q])
        if los[q] < 0.0 and los[q] >= -s:
            anyr = True
            xr = min(xr, los[q])
    if not anyl or not anyr:
        return 3, xl, xr
    for q in range(m):
        other = bodies[keep[q]] != target
        if other and his[q] > 0.0 and his[q] <= s and his[q] >= xl - tie:
            return 4, xl, xr
        if other and los[q] < 0.0 and los[q] >= -s and los[q] <= xr + tie:
            return 4, xl, xr
    return 0, xl, xr


@_jit
def _best_pair(PL, NL, nl, PR, NR, nr):  # pragma: no cover - compiled
    """verdict.best_pair: (largest cosine of the pair's worse cone angle, i, j); -1.0 when none."""
    best_c, bi, bj = -1.0, -1, -1
    for i in range(nl):
        for j in range(nr):
            d0, d1, d2 = PR[j, 0] - PL[i, 0], PR[j, 1] - PL[i, 1], PR[j, 2] - PL[i, 2]
            L = _norm3(d0, d1, d2)
            cl = ((d0 * NL[i, 0] + d1 * NL[i, 1]) + d2 * NL[i, 2]) / L
            cr = (-((d0 * NR[j, 0] + d1 * NR[j, 1]) + d2 * NR[j, 2])) / L
            c = cl if cl < cr else cr
            if cl != cl or cr != cr or not math.isfinite(c):
                c = -1.0
            if c > best_c:
                best_c, bi, bj = c, i, j
    return best_c, bi, bj


@_jit
def _friction(
    gt, idx, keep, los, his, m, body, target, s, xl, xr, ys, zs, pad_depth, half_y, z0, z1, mus, mu_success, P, OK, pair
):  # pragma: no cover - compiled
    """Step (c): (code 0 or 5, quality or NaN), the best pair of contacts into pair (2, 3)."""
    on = np.empty(m, np.int64)
    mo = 0
    for q in range(m):
        if body[idx[keep[q]]] == target:
            on[mo] = q
            mo += 1
    cap = len(ys) * len(zs) * mo + 1
    PL, NL, PR, NR = np.empty((cap, 3)), np.empty((cap, 3)), np.empty((cap, 3)), np.empty((cap, 3))
    nl = _patch(gt, keep, los, his, on, mo, 1.0, s, xl, ys, zs, pad_depth, half_y, z0, z1, PL, NL, P, OK)
    nr = _patch(gt, keep, los, his, on, mo, -1.0, s, xr, ys, zs, pad_depth, half_y, z0, z1, PR, NR, P, OK)
    best_c, bi, bj = _best_pair(PL, NL, nl, PR, NR, nr)
    if best_c <= 0.0:
        return 5, math.nan
    cm = min(max(best_c, 0.0), 1.0)
    tan = math.sqrt(max(0.0, 1.0 - cm * cm)) / cm
    pair[0, :] = PL[bi]
    pair[1, :] = PR[bj]
    quality = math.nan
    for mu in mus:
        if tan <= mu:
            quality = mu
            break
    if quality == quality and quality <= mu_success:
        return 0, quality
    return 5, quality


@_jit
def judge_all(T, scene, tbody, B, cfg, ys, zs, mus, reason, quality, opening, contacts):  # pragma: no cover
    """Every grasp's verdict: the steps of sixdtg.verdict.judge (codes as sixdtg.verdict.REASONS).

    scene : (tri, body, body centres, body radii, cluster order, cluster starts, cluster bodies, cluster
    centres, cluster radii, triangle centres, triangle radii); B (2, 2, 3) the palm box and the fingers'
    region; cfg the constants (half_y, z0, z1, s_max, thick, ratio, min_opening, tie, pad_depth, mu_success).
    Bodies, then triangles, whose bounding spheres reach neither box are skipped: they cannot change a
    decision (sixdtg.verdict.FINGER_REGION)."""
    tri, body, body_centre, body_radius, order, cstart, cbody, ccentre, cradius, centre, radius = scene
    half_y, z0, z1, s_max, thick, ratio, min_opening, tie, pad_depth, mu_success = (
        cfg[0],
        cfg[1],
        cfg[2],
        cfg[3],
        cfg[4],
        cfg[5],
        cfg[6],
        cfg[7],
        cfg[8],
        cfg[9],
    )
    P = np.empty((19, 3))
    OK = np.empty(19, np.bool_)
    cand = np.empty(tri.shape[0], np.int64)
    near_body = np.empty(len(body_centre), np.bool_)
    for g in range(T.shape[0]):
        R = T[g]
        K = _gather(
            R, cand, near_body, B, body_centre, body_radius, order, cstart, cbody, ccentre, cradius, centre, radius
        )
        where = cand[:K] & 3
        idx = cand[:K] >> 2
        gt = _to_gripper(R, tri, idx)
        reason[g], quality[g], opening[g] = 0, math.nan, math.nan
        contacts[g, :, :] = math.nan
        if _palm_hit(gt, where, B, P, OK):  # (a) the palm
            reason[g] = 1
            continue
        los, his, keep = np.empty(K), np.empty(K), np.empty(K, np.int64)
        m = _pieces(gt, where, half_y, z0, z1, P, OK, los, his, keep)
        s = _widest(los, his, m, s_max, thick)
        if s * ratio < min_opening:
            reason[g] = 2
            continue
        opening[g] = s * ratio
        code, xl, xr = _closing(los, his, keep, m, s, body[idx], tbody[g], tie)  # (b) closing
        if code:
            reason[g] = code
            continue
        # (c) friction: the patches of the target's slab pieces
        reason[g], quality[g] = _friction(
            gt,
            idx,
            keep,
            los,
            his,
            m,
            body,
            tbody[g],
            s,
            xl,
            xr,
            ys,
            zs,
            pad_depth,
            half_y,
            z0,
            z1,
            mus,
            mu_success,
            P,
            OK,
            contacts[g],
        )


@_jit
def _patch(
    gt, keep, los, his, on, mo, sign, s, x_first, ys, zs, pad_depth, half_y, z0, z1, PO, NO, P, OK
):  # pragma: no cover
    """One finger's contacts into PO, NO (inward unit normals); returns their count: verdict._rays. ``on``
    holds the target's pieces (indices into los/his/keep)."""
    n = 0
    for yc in ys:
        for zc in zs:
            for q in range(mo):
                t = gt[keep[on[q]]]
                x, hit = _line_hit(t, yc, zc)
                if hit and sign * x <= s and sign * x >= sign * x_first - pad_depth:
                    PO[n, 0], PO[n, 1], PO[n, 2] = x, yc, zc
                    _normal_into(t, NO, n, sign)
                    n += 1
    best, kb = -INF, 0
    for q in range(mo):
        lo, hi = los[on[q]], his[on[q]]
        if sign * (hi if sign > 0 else lo) <= s:
            e = hi if sign > 0 else -lo
            if e > best:
                best, kb = e, q
    t = gt[keep[on[kb]]]
    _candidates(t, -half_y, half_y, z0, z1, P, OK)
    bx, bq = -INF, 0
    for q in range(19):
        if OK[q] and P[q, 0] * sign > bx:
            bx, bq = P[q, 0] * sign, q
    PO[n, 0], PO[n, 1], PO[n, 2] = P[bq, 0], P[bq, 1], P[bq, 2]
    _normal_into(t, NO, n, sign)
    return n + 1


@_jit
def _normal_into(t, NO, n, sign):  # pragma: no cover - compiled
    """The unit normal of t turned along the closing direction (-x for sign +1): verdict._inward."""
    c0, c1, c2 = _cross(
        t[1, 0] - t[0, 0], t[1, 1] - t[0, 1], t[1, 2] - t[0, 2], t[2, 0] - t[0, 0], t[2, 1] - t[0, 1], t[2, 2] - t[0, 2]
    )
    L = _norm3(c0, c1, c2)
    u0, u1, u2 = c0 / L, c1 / L, c2 / L
    if u0 * (-sign) >= 0:
        NO[n, 0], NO[n, 1], NO[n, 2] = u0, u1, u2
    else:
        NO[n, 0], NO[n, 1], NO[n, 2] = -u0, -u1, -u2
