"""The numba kernels behind :mod:`sixdtg.benchmark.pair_tests` (imported only when they are used: numba
takes seconds to import). Each decision is the numpy path's arithmetic; see that module."""

import math

import numba
import numpy as np

OPTIONS: dict = dict(nogil=True, boundscheck=False, fastmath=False)
"""numba's options for every kernel (besides ``cache=True``); the machine-code test recompiles with them."""
_jit = numba.njit(cache=True, **OPTIONS)


@_jit
def box_hits(R, t, pts, starts, centres, radii, lo, hi, out):  # pragma: no cover - compiled
    n = R.shape[0]
    nk = np.empty(3)
    for i in range(n):
        t0, t1, t2 = t[i, 0], t[i, 1], t[i, 2]
        hit = False
        # column norms bound how far a point's box coordinate can move within a chunk
        for k in range(3):
            nk[k] = math.sqrt(R[i, 0, k] * R[i, 0, k] + R[i, 1, k] * R[i, 1, k] + R[i, 2, k] * R[i, 2, k])
        for c in range(centres.shape[0]):
            d0, d1, d2 = centres[c, 0] - t0, centres[c, 1] - t1, centres[c, 2] - t2
            far = False
            for k in (1, 2, 0):
                loc = d0 * R[i, 0, k] + d1 * R[i, 1, k] + d2 * R[i, 2, k]
                reach = radii[c] * nk[k] * (1 + 1e-9) + 1e-9
                if loc < lo[k] - reach or loc > hi[k] + reach:
                    far = True
                    break
            if far:
                continue
            for j in range(starts[c], starts[c + 1]):
                # exactly metrics.in_box: d = p - t, loc = d0 R0k + d1 R1k + d2 R2k, bounds inclusive
                e0, e1, e2 = pts[j, 0] - t0, pts[j, 1] - t1, pts[j, 2] - t2
                inside = True
                for k in (1, 2, 0):
                    loc = e0 * R[i, 0, k] + e1 * R[i, 1, k] + e2 * R[i, 2, k]
                    if not (loc >= lo[k] and loc <= hi[k]):
                        inside = False
                        break
                if inside:
                    hit = True
                    break
            if hit:
                break
        out[i] = hit


@_jit
def match(gp, Rp, gg, Rg, th_d, cos_th, reach2, out):  # pragma: no cover - compiled
    n, m, K = gp.shape[0], gg.shape[0], th_d.shape[0]
    for i in range(n):
        left = K
        for j in range(m):
            dx, dy, dz = gp[i, 0] - gg[j, 0], gp[i, 1] - gg[j, 1], gp[i, 2] - gg[j, 2]
            s = dx * dx + dy * dy + dz * dz
            if s > reach2:
                continue
            d = math.sqrt(s)
            # exactly metrics.matched: products of the row-major rotations, summed left to right
            a = Rp[i, 0] * Rg[j, 0] + Rp[i, 1] * Rg[j, 1]
            a = a + Rp[i, 3] * Rg[j, 3]
            a = a + Rp[i, 4] * Rg[j, 4]
            a = a + Rp[i, 6] * Rg[j, 6]
            a = a + Rp[i, 7] * Rg[j, 7]
            c = Rp[i, 2] * Rg[j, 2] + Rp[i, 5] * Rg[j, 5]
            c = c + Rp[i, 8] * Rg[j, 8]
            cos = (abs(a) + c - 1.0) / 2.0
            for k in range(K):
                if not out[k, i] and d <= th_d[k] and cos >= cos_th[k]:
                    out[k, i] = True
                    left -= 1
            if left == 0:
                break


@_jit
def covered(gg, gp, radius, reach2, out):  # pragma: no cover - compiled
    for j in range(gg.shape[0]):
        for i in range(gp.shape[0]):
            dx, dy, dz = gg[j, 0] - gp[i, 0], gg[j, 1] - gp[i, 1], gg[j, 2] - gp[i, 2]
            s = dx * dx + dy * dy + dz * dz
            if s <= reach2 and math.sqrt(s) <= radius:
                out[j] = True
                break
