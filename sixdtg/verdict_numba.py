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
def _line_hit_n(t, n0, n1, n2, yc, zc):  # pragma: no cover - compiled
    """_line_hit with the triangle's normal (n0 != 0) given: the same arithmetic."""
    s0 = (t[1, 1] - t[0, 1]) * (zc - t[0, 2]) - (t[1, 2] - t[0, 2]) * (yc - t[0, 1])
    s1 = (t[2, 1] - t[1, 1]) * (zc - t[1, 2]) - (t[2, 2] - t[1, 2]) * (yc - t[1, 1])
    s2 = (t[0, 1] - t[2, 1]) * (zc - t[2, 2]) - (t[0, 2] - t[2, 2]) * (yc - t[2, 1])
    if not ((s0 >= 0 and s1 >= 0 and s2 >= 0) or (s0 <= 0 and s1 <= 0 and s2 <= 0)):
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
    ymin, ymax = min(t[0, 1], min(t[1, 1], t[2, 1])), max(t[0, 1], max(t[1, 1], t[2, 1]))
    zmin, zmax = min(t[0, 2], min(t[1, 2], t[2, 2])), max(t[0, 2], max(t[1, 2], t[2, 2]))
    for e in range(3):
        i, j = e, (e + 1) % 3
        for f in range(4):
            axis = 1 if f < 2 else 2
            c = (y0, y1, z0, z1)[f]
            d0, d1, d2 = t[j, 0] - t[i, 0], t[j, 1] - t[i, 1], t[j, 2] - t[i, 2]
            da = d1 if axis == 1 else d2
            aa = t[i, 1] if axis == 1 else t[i, 2]
            straddle = (ymin < c and ymax > c) if axis == 1 else (zmin < c and zmax > c)
            if da == 0.0 or not straddle:  # parallel to the face, or the triangle lies on one side of it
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
        if ymin <= yc and ymax >= yc and zmin <= zc and zmax >= zc:
            x, hit = _line_hit(t, yc, zc)
        else:
            x, hit = math.nan, False
        P[k, 0], P[k, 1], P[k, 2] = x, yc, zc
        OK[k] = hit
        k += 1
    for q in range(19):  # a candidate counts only with finite coordinates (as the reference's isfinite)
        if OK[q] and not (math.isfinite(P[q, 0]) and math.isfinite(P[q, 1]) and math.isfinite(P[q, 2])):
            OK[q] = False


MISS = 1e-7
"""Metres: a triangle whose box lies this far outside the slab in y or z has no piece in it. Far above
any rounding of the candidate points, so skipping it decides nothing differently from the reference."""


COS_SLACK = 1e-7
"""The margin of :func:`_cos_bound` (a cosine)."""
SKIP = 1e-9
"""Metres: the patch step passes over a piece whose x-range lies this far beyond where it could matter
(deeper than the patch, or behind the pad face). Far above the rounding of a line's crossing of a piece
(within its candidate points' range), so what it passes over decides nothing."""
LINE_SLACK = 1e-3
"""Pad-line spacings: a piece is tested against the lines whose index lies this close to its y and z
extent. Far above any rounding of the indices, so the lines it skips cannot meet it."""


@_jit
def _range(t, y0, y1, z0, z1, P, OK):  # pragma: no cover - compiled
    ymin = min(t[0, 1], min(t[1, 1], t[2, 1]))
    ymax = max(t[0, 1], max(t[1, 1], t[2, 1]))
    zmin = min(t[0, 2], min(t[1, 2], t[2, 2]))
    zmax = max(t[0, 2], max(t[1, 2], t[2, 2]))
    if ymax < y0 - MISS or ymin > y1 + MISS or zmax < z0 - MISS or zmin > z1 + MISS:
        return INF, -INF, False
    if ymin > y0 and ymax < y1 and zmin > z0 and zmax < z1:  # the whole triangle is its piece
        return min(t[0, 0], min(t[1, 0], t[2, 0])), max(t[0, 0], max(t[1, 0], t[2, 0])), True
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
def _gather(R, cand, near_body, B, scene, skip=-1):  # pragma: no cover - compiled
    """The triangles that may touch the gripper R, into cand as ``index * 4 + (bit 1: palm, bit 2: fingers)``
    in index order (the reference's); returns how many. Bodies, groups of clusters, clusters, then
    triangles whose spheres reach neither box are passed over, and every triangle of body ``skip``.
    ``scene``: judge_all's."""
    body_centre, body_radius, order, cstart, cbody, ccentre, cradius = scene[2:9]
    centre, radius = scene[9], scene[10]
    gstart, gcentre, gradius = scene[11], scene[12], scene[13]
    K = 0
    for bb in range(len(body_centre)):
        near_body[bb] = 0 != _near(R, body_centre[bb, 0], body_centre[bb, 1], body_centre[bb, 2], body_radius[bb], B)
    if skip >= 0:
        near_body[skip] = False
    for h in range(len(gradius)):
        if not near_body[cbody[gstart[h]]] or _near(R, gcentre[h, 0], gcentre[h, 1], gcentre[h, 2], gradius[h], B) == 0:
            continue
        for c in range(gstart[h], gstart[h + 1]):
            if _near(R, ccentre[c, 0], ccentre[c, 1], ccentre[c, 2], cradius[c], B) == 0:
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
def _to_gripper(R, tri, idx, buf):  # pragma: no cover - compiled
    """(K, 3, 3) triangles idx in the frame of the gripper R: R^T (p - t), as verdict.to_gripper (into the
    first K rows of buf)."""
    gt = buf[: len(idx)]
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
def _pair_level(PL, NL, i, PR, NR, j, mus):  # pragma: no cover - compiled
    """verdict.best_pair's level of the pair (i, j): the index into mus of the smallest coefficient whose
    cone holds both of its angles (len(mus) when none)."""
    d0, d1, d2 = PR[j, 0] - PL[i, 0], PR[j, 1] - PL[i, 1], PR[j, 2] - PL[i, 2]
    L = _norm3(d0, d1, d2)
    cl = ((d0 * NL[i, 0] + d1 * NL[i, 1]) + d2 * NL[i, 2]) / L
    cr = (-((d0 * NR[j, 0] + d1 * NR[j, 1]) + d2 * NR[j, 2])) / L
    c = cl if cl < cr else cr
    if cl != cl or cr != cr or not math.isfinite(c):
        c = -1.0
    if c <= 0.0:
        return len(mus)
    cm = min(max(c, 0.0), 1.0)
    tan = math.sqrt(max(0.0, 1.0 - cm * cm)) / cm
    for k in range(len(mus)):
        if tan <= mus[k]:
            return k
    return len(mus)


@_jit
def _normal_of(gt, pc, NO, done, i, sign):  # pragma: no cover - compiled
    """Slot i's inward normal, from its piece, computed the first time it is needed."""
    if not done[i]:
        _normal_into(gt[pc[i]], NO, i, sign)
        done[i] = True


@_jit
def _best_pair(gt, PL, NL, okL, pcL, doneL, PR, NR, okR, pcR, doneR, mus, order):  # pragma: no cover
    """verdict.best_pair: the same-line pairs in ``order`` (from the pad centre outwards), the pair of
    first contacts (the last slot), then every pair; a pair replaces the best only when strictly better,
    and the search stops at level 0. A slot's normal is computed from its piece (pc*) when a pair first
    needs it: the values the reference computes for every slot."""
    best, bi, bj = len(mus), -1, -1
    C = len(okL)
    for k in range(len(order) + 1):
        c = order[k] if k < len(order) else C - 1
        if okL[c] and okR[c]:
            _normal_of(gt, pcL, NL, doneL, c, 1.0)
            _normal_of(gt, pcR, NR, doneR, c, -1.0)
            lv = _pair_level(PL, NL, c, PR, NR, c, mus)
            if lv < best:
                best, bi, bj = lv, c, c
                if best == 0:
                    return best, bi, bj
    thr = _cos_bound(mus, best)
    for i in range(C):
        if not okL[i]:
            continue
        _normal_of(gt, pcL, NL, doneL, i, 1.0)
        for j in range(C):
            if not okR[j]:
                continue
            d0, d1, d2 = PR[j, 0] - PL[i, 0], PR[j, 1] - PL[i, 1], PR[j, 2] - PL[i, 2]
            cl = ((d0 * NL[i, 0] + d1 * NL[i, 1]) + d2 * NL[i, 2]) / _norm3(d0, d1, d2)
            if cl < thr:  # the left cone alone rules the pair out of a better level
                continue
            _normal_of(gt, pcR, NR, doneR, j, -1.0)
            lv = _pair_level(PL, NL, i, PR, NR, j, mus)
            if lv < best:
                best, bi, bj = lv, i, j
                if best == 0:
                    return best, bi, bj
                thr = _cos_bound(mus, best)
    return best, bi, bj


@_jit
def _cos_bound(mus, best):  # pragma: no cover - compiled
    """A cosine below which a pair's left angle rules it out of every level better than ``best``: that of
    atan(mus[best - 1]) lowered by COS_SLACK, far more than the rounding of the level's arithmetic."""
    mu = mus[best - 1] if best > 0 else mus[0]
    return 1.0 / math.sqrt(1.0 + mu * mu) - COS_SLACK


def scratch(n_tri: int, ny: int, nz: int) -> tuple:
    """The work arrays of :func:`judge_all`, made once per call: the gathered triangles and their pieces
    (n_tri of each), and both fingers' pad-line slots (ny * nz lines and the first contact)."""
    C = ny * nz + 1
    slots = tuple(np.empty((C, 3)) for _ in range(4))  # PL, NL, PR, NR
    flags = tuple(np.zeros(C, np.bool_) for _ in range(4))  # okL, doneL, okR, doneR
    pieces = (np.empty(C, np.int64), np.empty(C, np.int64))  # pcL, pcR
    lines = (np.empty(C), np.empty(C), np.empty(C, np.int64), np.empty(C, np.int64), np.empty(C), np.empty(C))
    work = (np.empty((n_tri, 3, 3)), np.empty(n_tri), np.empty(n_tri), np.empty(n_tri, np.int64))
    return slots + flags + pieces + lines + work


@_jit
def _friction(gt, idx, keep, los, his, m, body, target, s, xl, xr, lines, cfg, mus, P, OK, pair, w):  # pragma: no cover
    """Step (c): (code 0 or 5, quality or NaN), the best pair of contacts into pair (2, 3). w: scratch()."""
    half_y, z0, z1, pad_depth, mu_success = cfg[0], cfg[1], cfg[2], cfg[8], cfg[9]
    ys, zs, order = lines
    PL, NL, PR, NR, okL, doneL, okR, doneR, pcL, pcR = w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7], w[8], w[9]
    C = len(ys) * len(zs)
    okL[:] = False
    okR[:] = False
    doneL[:] = False
    doneR[:] = False
    _extreme(gt, idx, keep, los, his, m, body, target, 1.0, s, half_y, z0, z1, PL, okL, pcL, C, P, OK)
    _extreme(gt, idx, keep, los, his, m, body, target, -1.0, s, half_y, z0, z1, PR, okR, pcR, C, P, OK)
    _patches(gt, idx, keep, los, his, m, body, target, s, xl, xr, ys, zs, pad_depth, PL, okL, pcL, PR, okR, pcR, w)
    level, bi, bj = _best_pair(gt, PL, NL, okL, pcL, doneL, PR, NR, okR, pcR, doneR, mus, order)
    if level == len(mus):
        return 5, math.nan
    pair[0, :] = PL[bi]
    pair[1, :] = PR[bj]
    quality = mus[level] if level < len(mus) else math.nan
    if quality == quality and quality <= mu_success:
        return 0, quality
    return 5, quality


@_jit
def _buffers(n_tri, n_body):  # pragma: no cover - compiled
    """A kernel's per-call buffers: a triangle's 19 candidate points and their flags, the gathered
    triangles (n_tri) and the bodies' near flags (n_body)."""
    return np.empty((19, 3)), np.empty(19, np.bool_), np.empty(n_tri, np.int64), np.empty(n_body, np.bool_)


@_jit
def judge_all(T, scene, tbody, B, cfg, ys, zs, order, mus, reason, quality, opening, contacts, w):  # pragma: no cover
    """Every grasp's verdict: the steps of sixdtg.verdict.judge (codes as sixdtg.verdict.REASONS).

    scene : (tri, body, body centres, body radii, cluster order, cluster starts, cluster bodies, cluster
    centres, cluster radii, triangle centres, triangle radii); B (2, 2, 3) the palm box and the fingers'
    region; cfg the constants (half_y, z0, z1, s_max, thick, ratio, min_opening, tie, pad_depth, mu_success
    [, closing_only]): with an eleventh constant above 0.5 the steps end after (b), a grasp that closes on
    its target reading 0 with no quality or contacts (the ground truth's pruning).
    Bodies, then triangles, whose bounding spheres reach neither box are skipped: they cannot change a
    decision (sixdtg.verdict.FINGER_REGION)."""
    tri, body = scene[0], scene[1]
    half_y, z0, z1, s_max, thick, ratio, min_opening, tie = (
        cfg[0],
        cfg[1],
        cfg[2],
        cfg[3],
        cfg[4],
        cfg[5],
        cfg[6],
        cfg[7],
    )
    closing_only = cfg.shape[0] > 10 and cfg[10] > 0.5
    P, OK, cand, near_body = _buffers(tri.shape[0], len(scene[2]))
    for g in range(T.shape[0]):
        R = T[g]
        K = _gather(R, cand, near_body, B, scene)
        where = cand[:K] & 3
        idx = cand[:K] >> 2
        gt = _to_gripper(R, tri, idx, w[16])
        reason[g], quality[g], opening[g] = 0, math.nan, math.nan
        contacts[g, :, :] = math.nan
        if _palm_hit(gt, where, B, P, OK):  # (a) the palm
            reason[g] = 1
            continue
        los, his, keep = w[17], w[18], w[19]
        m = _pieces(gt, where, half_y, z0, z1, P, OK, los, his, keep)
        s = _widest(los, his, m, s_max, thick)
        if s * ratio < min_opening:
            reason[g] = 2
            continue
        opening[g] = s * ratio
        code, xl, xr = _closing(los, his, keep, m, s, body[idx], tbody[g], tie)  # (b) closing
        if code or closing_only:
            reason[g] = code
            continue
        # (c) friction: the patches of the target's slab pieces
        reason[g], quality[g] = _friction(
            gt, idx, keep, los, his, m, body, tbody[g], s, xl, xr, (ys, zs, order), cfg, mus, P, OK, contacts[g], w
        )


@_jit
def others_touch(T, scene, tbody, B, cfg, out, w):  # pragma: no cover - compiled
    """out[g] = 1 where a triangle of a body other than tbody[g] overlaps the palm box or has a finger-slab
    piece within the fingers' region (x within s_max + thick of the centre), else 0: sixdtg.verdict.
    others_touch. Where none does, steps (a) and (b) decide on the target alone."""
    tri = scene[0]
    half_y, z0, z1, reach = cfg[0], cfg[1], cfg[2], cfg[3] + cfg[4]
    P, OK, cand, near_body = _buffers(tri.shape[0], len(scene[2]))
    for g in range(T.shape[0]):
        R = T[g]
        K = _gather(R, cand, near_body, B, scene, tbody[g])
        out[g] = 0
        if K == 0:
            continue
        where = cand[:K] & 3
        gt = _to_gripper(R, tri, cand[:K] >> 2, w[16])
        if _palm_hit(gt, where, B, P, OK):
            out[g] = 1
            continue
        los, his, keep = w[17], w[18], w[19]
        m = _pieces(gt, where, half_y, z0, z1, P, OK, los, his, keep)
        for q in range(m):
            if los[q] < reach and his[q] > -reach:
                out[g] = 1
                break


@_jit
def _patches(
    gt, idx, keep, los, his, m, body, target, s, xl, xr, ys, zs, pad_depth, PL, okL, pcL, PR, okR, pcR, w
):  # pragma: no cover - compiled
    """Both fingers' pad-line slots: verdict.patch. Each piece is tested only against the pad lines whose
    (y, z) lies near its projection (a superset: the exact test decides); pieces are visited in index
    order and a nearer surface replaces a farther one strictly, so the first of equals stays, as in the
    reference."""
    ny, nz = len(ys), len(zs)
    nearL, nearR, pieceL, pieceR, xsL, xsR = w[10], w[11], w[12], w[13], w[14], w[15]
    nearL[:] = -INF
    nearR[:] = -INF
    pieceL[:] = -1
    pieceR[:] = -1
    dy = (ys[ny - 1] - ys[0]) / (ny - 1) if ny > 1 else 1.0
    dz = (zs[nz - 1] - zs[0]) / (nz - 1) if nz > 1 else 1.0
    for q in range(m):
        # a piece wholly deeper than the patch, or behind the pad, can neither hold a contact nor hide one
        useL = his[q] >= xl - pad_depth - SKIP and los[q] <= s + SKIP
        useR = los[q] <= xr + pad_depth + SKIP and his[q] >= -s - SKIP
        if not useL and not useR:
            continue
        t = gt[keep[q]]
        ymin, ymax = min(t[0, 1], min(t[1, 1], t[2, 1])), max(t[0, 1], max(t[1, 1], t[2, 1]))
        zmin, zmax = min(t[0, 2], min(t[1, 2], t[2, 2])), max(t[0, 2], max(t[1, 2], t[2, 2]))
        a0 = max(0, int(math.ceil((ymin - ys[0]) / dy - LINE_SLACK)))
        a1 = min(ny - 1, int(math.floor((ymax - ys[0]) / dy + LINE_SLACK)))
        b0 = max(0, int(math.ceil((zmin - zs[0]) / dz - LINE_SLACK)))
        b1 = min(nz - 1, int(math.floor((zmax - zs[0]) / dz + LINE_SLACK)))
        if a0 > a1 or b0 > b1:  # between the lines
            continue
        n0, n1, n2 = _cross(
            t[1, 0] - t[0, 0],
            t[1, 1] - t[0, 1],
            t[1, 2] - t[0, 2],
            t[2, 0] - t[0, 0],
            t[2, 1] - t[0, 1],
            t[2, 2] - t[0, 2],
        )
        if n0 == 0.0:  # parallel to the closing direction: no line crosses it
            continue
        for a in range(a0, a1 + 1):
            for b in range(b0, b1 + 1):
                x, hit = _line_hit_n(t, n0, n1, n2, ys[a], zs[b])
                if not hit:
                    continue
                c = a * nz + b
                if useL and x <= s and x > nearL[c]:
                    nearL[c], pieceL[c], xsL[c] = x, q, x
                if useR and x >= -s and -x > nearR[c]:
                    nearR[c], pieceR[c], xsR[c] = -x, q, x
    for a in range(ny):
        for b in range(nz):
            c = a * nz + b
            q = pieceL[c]
            if q >= 0 and body[idx[keep[q]]] == target and xsL[c] >= xl - pad_depth:
                PL[c, 0], PL[c, 1], PL[c, 2] = xsL[c], ys[a], zs[b]
                pcL[c] = keep[q]
                okL[c] = True
            q = pieceR[c]
            if q >= 0 and body[idx[keep[q]]] == target and -xsR[c] >= -xr - pad_depth:
                PR[c, 0], PR[c, 1], PR[c, 2] = xsR[c], ys[a], zs[b]
                pcR[c] = keep[q]
                okR[c] = True


@_jit
def _extreme(
    gt, idx, keep, los, his, m, body, target, sign, s, half_y, z0, z1, PO, ok, pc, C, P, OK
):  # pragma: no cover - compiled
    """The exact first contact of one finger into slot C: the extreme point of the first target piece."""
    best, kb = -INF, -1
    for q in range(m):
        if body[idx[keep[q]]] != target:
            continue
        lo, hi = los[q], his[q]
        if sign * (hi if sign > 0 else lo) <= s:
            e = hi if sign > 0 else -lo
            if e > best or kb < 0:
                best, kb = e, q
    t = gt[keep[kb]]
    _candidates(t, -half_y, half_y, z0, z1, P, OK)
    bx, bq = -INF, 0
    for q in range(19):
        if OK[q] and P[q, 0] * sign > bx:
            bx, bq = P[q, 0] * sign, q
    PO[C, 0], PO[C, 1], PO[C, 2] = P[bq, 0], P[bq, 1], P[bq, 2]
    pc[C] = keep[kb]
    ok[C] = True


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
