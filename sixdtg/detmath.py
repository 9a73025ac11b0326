"""Machine-independent float64 arithmetic for every value that defines the benchmark.

A dataset's identity (its benchmark hash, :mod:`sixdtg.identity`) must not depend on the machine that
built it. Three things make plain numpy code machine-dependent:

* BLAS. ``@``, ``np.dot``, ``np.matmul`` and ``np.linalg`` call OpenBLAS, whose kernel is chosen for
  the CPU (or by ``OPENBLAS_CORETYPE``): kernels sum in different orders and some fuse multiply-adds,
  so the last bits of a product differ between machines.
* numpy's SIMD dispatch. Transcendental float64 loops (``np.sin``, ``np.exp``, ...) have AVX-512
  variants with other rounding than the C library.
* Reductions whose order is an implementation detail.

The functions here use only elementwise IEEE-754 float64 operations (``+ - * /`` and ``sqrt``, each
correctly rounded, so every machine gives the same bits) in a fixed order, and the C library through
:mod:`math` for the few scalar angles. They are slower than BLAS for large matrices but the matrices
on these paths are 3 x 3 and 4 x 4, where the difference does not matter.

Values that come out of arithmetic with many terms (stable-pose probabilities, facet normals) are
also put on a documented grid with :func:`quantize` before they feed anything else.
"""

from __future__ import annotations

import math

import numpy as np


def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for (..., n, k) and (..., k, m) float64 arrays (broadcast), summed over k in order.

    Each output element is ``((a0 b0 + a1 b1) + a2 b2) + ...``: no BLAS and no fused multiply-add.
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape[-1] != b.shape[-2]:
        raise ValueError(f"matmul: shapes {a.shape} and {b.shape} do not align")
    out = a[..., :, 0, None] * b[..., None, 0, :]
    for k in range(1, a.shape[-1]):
        out = out + a[..., :, k, None] * b[..., None, k, :]
    return out


def rotate(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Points ``p`` (..., 3) rotated by ``R`` (..., 3, 3), broadcast: ``R p`` in a fixed order."""
    R = np.asarray(R, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    return np.stack(
        [
            R[..., 0, 0] * x + R[..., 0, 1] * y + R[..., 0, 2] * z,
            R[..., 1, 0] * x + R[..., 1, 1] * y + R[..., 1, 2] * z,
            R[..., 2, 0] * x + R[..., 2, 1] * y + R[..., 2, 2] * z,
        ],
        axis=-1,
    )


def transform(T: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Points ``p`` (..., 3) mapped by rigid transforms ``T`` (..., 4, 4), broadcast."""
    T = np.asarray(T, dtype=np.float64)
    return rotate(T[..., :3, :3], p) + T[..., :3, 3]


def inverse_rigid(T: np.ndarray) -> np.ndarray:
    """(..., 4, 4) inverse of rigid transforms: ``[R^T, -R^T t]``."""
    T = np.asarray(T, dtype=np.float64)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out = np.zeros(T.shape, dtype=np.float64)
    out[..., :3, :3] = Rt
    t = T[..., :3, 3]
    out[..., :3, 3] = -(
        Rt[..., :, 0] * t[..., 0, None] + Rt[..., :, 1] * t[..., 1, None] + Rt[..., :, 2] * t[..., 2, None]
    )
    out[..., 3, 3] = 1.0
    return out


def dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(...,) dot products of (..., 3) vectors, ``(a0 b0 + a1 b1) + a2 b2``."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 3) cross products."""
    return np.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


def ray_triangle(d: np.ndarray, v0: np.ndarray, e1: np.ndarray, e2: np.ndarray, o: np.ndarray | None = None):
    """Moller-Trumbore for broadcastable rays ``o + t d`` and triangles ``(v0, v0 + e1, v0 + e2)``, all
    (..., 3) float64; ``o`` None is the origin. Returns ``(det, u, v, t)``: a hit has ``det != 0``,
    ``u >= 0``, ``v >= 0``, ``u + v <= 1`` and ``t`` in the caller's range. The one ray-triangle routine of
    the toolkit (visibility, the sampler's and the collision test's slow references), elementwise in a
    fixed order like the rest of this module."""
    h = cross3(d, e2)
    det = dot3(e1, h)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = 1.0 / det
        s = -v0 if o is None else o - v0
        u = dot3(s, h) * inv
        q = cross3(s, e1)
        v = dot3(d, q) * inv
        t = dot3(e2, q) * inv
    return det, u, v, t


def norm3(a: np.ndarray) -> np.ndarray:
    """(...,) Euclidean norms of (..., 3) vectors."""
    return np.sqrt(dot3(a, a))


def _libm(fn, x):
    """``fn`` of the C library (through :mod:`math`) on a float or on each element of an array."""
    if np.ndim(x) == 0:
        return fn(float(x))
    a = np.asarray(x, dtype=np.float64)
    return np.fromiter(map(fn, a.ravel().tolist()), np.float64, a.size).reshape(a.shape)


def cos(x):
    """Cosine by the C library, of a float or elementwise (numpy's AVX-512 loops round differently)."""
    return _libm(math.cos, x)


def sin(x):
    """Sine by the C library, of a float or elementwise."""
    return _libm(math.sin, x)


def arccos(x):
    """Arc cosine by the C library, of a float or elementwise (inputs in [-1, 1])."""
    return _libm(math.acos, x)


def arctan(x):
    """Arc tangent by the C library, of a float or elementwise."""
    return _libm(math.atan, x)


def power(x, y: float):
    """``x ** y`` by the C library for a non-integer exponent ``y`` (x >= 0), elementwise."""
    y = float(y)
    return _libm(lambda v: math.pow(v, y), x)


def rot_z(yaw: float) -> np.ndarray:
    """(4, 4) rotation about world z by ``yaw`` radians."""
    c, s = cos(yaw), sin(yaw)
    R = np.eye(4)
    R[0, 0], R[0, 1], R[1, 0], R[1, 1] = c, -s, s, c
    return R


def quantize(x: np.ndarray, step: float) -> np.ndarray:
    """``x`` rounded to the nearest multiple of ``step`` (float64; -0.0 becomes 0.0).

    A value that differs between machines only in its last bits lands on the same grid point unless
    it lies within those bits of a half-step; with the steps used here (1e-6 and coarser against
    values of order 1) that is a chance of about 1e-10 per value.
    """
    q = np.rint(np.asarray(x, dtype=np.float64) / step) * step
    return q + 0.0


def rotation_to_down(n: np.ndarray) -> np.ndarray:
    """(3, 3) rotation that maps the unit vector ``n`` onto (0, 0, -1), by Rodrigues' formula.

    Written out elementwise; for ``n`` within 1e-12 of +z (the formula's singular case) it is the
    half turn about x.
    """
    a, b, c = (float(v) for v in n)
    if c > 1.0 - 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    # axis n x (0, 0, -1) = (-b, a, 0), cosine -c; R = I + K + K^2 / (1 - c)
    k = 1.0 / (1.0 - c)
    return np.array([[1.0 - a * a * k, -a * b * k, a], [-a * b * k, 1.0 - b * b * k, b], [-a, -b, -c]])


def fsum(x: np.ndarray) -> float:
    """The correctly rounded sum of the values of ``x`` (:func:`math.fsum`): independent of order."""
    return math.fsum(np.asarray(x, dtype=np.float64).ravel().tolist())


def center_mass(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(3,) centre of mass of the solid bounded by a closed triangle mesh of uniform density.

    Sum over triangles of the signed tetrahedra (origin, v0, v1, v2): volume ``v0 . (v1 x v2) / 6``
    at centroid ``(v0 + v1 + v2) / 4``, each sum correctly rounded (:func:`fsum`). For a mesh that is
    not closed or has no volume it returns the mean of its vertices.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return np.array([fsum(v[:, i]) / len(v) for i in range(3)]) if len(v) else np.zeros(3)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    vol6 = dot3(a, cross3(b, c))
    total = fsum(vol6)
    if not np.isfinite(total) or abs(total) < 1e-18:
        return np.array([fsum(v[:, i]) / len(v) for i in range(3)])
    s = (a + b) + c
    return np.array([fsum(vol6 * s[:, i]) / (4.0 * total) for i in range(3)])


def ray_plane_points(triangles: np.ndarray, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """(H, 3) points where rays meet the planes of their hit triangles, in float64.

    triangles (H, 3, 3), origins and directions (H, 3). A ray caster (embree: float32, with a kernel
    per instruction set) says which triangle a ray hits; where on it is solved here, so that the stored
    point depends only on that choice.
    """
    v0 = np.asarray(triangles[:, 0], dtype=np.float64)
    n = cross3(triangles[:, 1] - v0, triangles[:, 2] - v0)
    o = np.asarray(origins, dtype=np.float64)
    d = np.asarray(directions, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = dot3(n, v0 - o) / dot3(n, d)
    return o + t[:, None] * d


PAIRWISE_BLOCK = 128
"""Block length of :func:`pairwise_sum` (numpy's ``PW_BLOCKSIZE``)."""


def pairwise_sum(a: np.ndarray) -> np.ndarray:
    """Sums over the last axis of a float64 array in numpy's pairwise order, written out here.

    The order is numpy's own for a contiguous row, so the result has the same bits as ``a.sum(-1)``
    on numpy 2.x. It is spelled out so that it never changes with numpy's version or build:
    * rows shorter than 8 are summed left to right from 0;
    * rows of up to ``PAIRWISE_BLOCK`` values go into 8 running sums (element ``i`` into sum
      ``i % 8``), combined as ``((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))``, then the
      ``n % 8`` last values are added one by one;
    * longer rows are split at ``n2 = n // 2`` rounded down to a multiple of 8, and the two halves'
      sums added.
    """
    a = np.asarray(a, dtype=np.float64)
    n = a.shape[-1]
    if n < 8:
        res = np.zeros(a.shape[:-1])
        for i in range(n):
            res = res + a[..., i]
        return res
    if n <= PAIRWISE_BLOCK:
        r = a[..., 0:8]
        stop = n - n % 8
        for i in range(8, stop, 8):
            r = r + a[..., i : i + 8]
        res = ((r[..., 0] + r[..., 1]) + (r[..., 2] + r[..., 3])) + ((r[..., 4] + r[..., 5]) + (r[..., 6] + r[..., 7]))
        for i in range(stop, n):
            res = res + a[..., i]
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return pairwise_sum(a[..., :n2]) + pairwise_sum(a[..., n2:])


def volume_center_mass(triangles: np.ndarray) -> np.ndarray:
    """(3,) centre of mass of a closed triangle mesh by the divergence theorem, in a fixed order.

    This is the integral that trimesh's mass properties evaluate (the stable-pose search was defined
    with that centre, so the toolkit keeps its bits): coordinates are first offset by the centre of the
    bounding box of every ``len // 10 + 1``-th triangle; per triangle, with the edge cross product ``c``
    of ``(v1 - v0, v2 - v1)`` (taken before the offset), ``f1 = (v0 + v1) + v2`` and ``f2 = (v0^2 + v1^2) + v0 v1 + v2 f1``; the
    volume is ``sum(c_x f1_x) / 6`` and the centre ``sum(c f2) / 24 / volume`` plus the offset. Sums
    are :func:`pairwise_sum`. Elementwise otherwise, so every machine gives the same bits.
    """
    t = np.asarray(triangles, dtype=np.float64)
    c = cross3(t[:, 1] - t[:, 0], t[:, 2] - t[:, 1])  # of the triangles as given, before the offset
    sample = t[:: len(t) // 10 + 1].reshape(-1, 3)
    offset = (sample.min(axis=0) + sample.max(axis=0)) / 2.0
    t = t - offset
    v0, v1, v2 = t[:, 0], t[:, 1], t[:, 2]
    f1 = v0 + v1 + v2
    f2 = (v0 * v0 + v1 * v1) + v0 * v1 + v2 * f1
    rows = np.concatenate([(c[:, 0] * f1[:, 0])[None], (c * f2).T])
    s = pairwise_sum(np.ascontiguousarray(rows))
    volume = s[0] / 6.0
    return s[1:4] / 24.0 / volume + offset
