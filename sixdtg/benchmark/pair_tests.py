"""Compiled pair tests of the one-stage scorer (numba, from the optional ``fast`` extra).

The scorer's three pair tests, the match (grasp points within a distance, rotations within an angle),
the closing-region box and GT coverage, have two implementations that decide every pair the same way:

* the numpy path in :mod:`sixdtg.benchmark.metrics` (KD-trees to find the candidate pairs, then the
  exact tests on them, vectorised);
* these kernels, which loop over the pairs in compiled code and skip the ones that cannot pass.

Both compute each decision with the same float64 operations in the same order: elementwise ``+ - *``
and ``sqrt`` (each correctly rounded) and no fused multiply-add (numba contracts none without
``fastmath``, which is off; ``tests/test_pair_tests.py`` checks it). So the metrics are the same bits
whichever path runs, on every machine, and a machine without numba scores a file exactly as one with
it. The culls in front of the exact tests are conservative: they reject a pair only when it fails its
test by more than :data:`CULL_SLACK` (far above any rounding error), so they never change a decision.

:func:`use_for` says whether a submission is scored with them: numba is installed, and the file has at
least :data:`MIN_GRASPS` grasps or ``SIXDTG_KERNELS=numba`` asks for them (``numpy`` forbids them). numba
is imported only then, and the first use compiles the kernels (a few seconds; numba caches the machine
code beside the module when it can write there, and in its user cache otherwise).
"""

from __future__ import annotations

import importlib.util
import os

import numpy as np

ENV = "SIXDTG_KERNELS"
"""``numpy``: never use the kernels; ``numba``: always (when installed); unset or ``auto``: for
submissions of at least :data:`MIN_GRASPS` grasps."""
MIN_GRASPS = 200_000
"""Below this many predicted grasps the numpy path is used: importing numba and loading the kernels
costs a second or two, more than they save on a small file."""
CULL_SLACK = 1e-9
"""Metres: a cull rejects a pair only when its bound fails by more than this."""
CHUNK = 16
"""Task points per chunk of the box test's cull (KD-tree leaves: points close together)."""


def outward(r):
    """A bound ``r`` (metres; a float or an array) grown past any rounding error: ``r * (1 + 1e-9) +``
    :data:`CULL_SLACK`. Every cull and candidate search of the scorer uses it, so that it keeps every
    pair its exact test could pass."""
    return r * (1 + 1e-9) + CULL_SLACK


def available() -> bool:
    """numba is installed (checked without importing it)."""
    return importlib.util.find_spec("numba") is not None


def use_for(n_grasps: int) -> bool:
    """Whether scoring ``n_grasps`` predicted grasps uses the kernels (``SIXDTG_KERNELS``, then
    :data:`MIN_GRASPS`). Either way the scores are the same."""
    mode = os.environ.get(ENV, "auto").strip().lower() or "auto"
    if mode not in ("auto", "numba", "numpy"):
        from sixdtg.errors import ConfigError

        raise ConfigError(f"environment variable {ENV}: expected auto, numba or numpy, got {mode!r}")
    if mode == "numba" and not available():
        from sixdtg.errors import InputError

        raise InputError(f"{ENV}=numba but numba is not installed: pip install 'sixdtg[fast]' (or unset {ENV})")
    if mode == "numpy" or not available():
        return False
    return mode == "numba" or n_grasps >= MIN_GRASPS


def _k():
    from sixdtg.benchmark import pair_tests_numba

    return pair_tests_numba


def chunked(points: np.ndarray, leafsize: int = CHUNK) -> tuple:
    """The task points ordered leaf by leaf of a KD-tree, with each leaf's bounding sphere:
    ``(points (P, 3), starts (C + 1,), centres (C, 3), radii (C,))``. The order affects only which
    pairs the cull skips, never a decision."""
    from scipy.spatial import cKDTree

    pts = np.ascontiguousarray(points, np.float64)
    if len(pts) == 0:
        return pts.reshape(0, 3), np.zeros(1, np.int64), np.zeros((0, 3)), np.zeros(0)
    tree = cKDTree(pts, leafsize=leafsize)
    bounds, stack = [], [tree.tree]
    while stack:  # depth first, lesser child first: leaves in index order
        node = stack.pop()
        if node.split_dim == -1:
            bounds.append((node.start_idx, node.end_idx))
        else:
            stack.extend((node.greater, node.lesser))
    bounds.sort()
    order = tree.indices
    out = pts[order]
    starts = np.array([b[0] for b in bounds] + [len(pts)], np.int64)
    centres = np.stack([out[s:e].mean(0) for s, e in bounds])
    radii = np.array([np.sqrt(((out[s:e] - c) ** 2).sum(1)).max() for (s, e), c in zip(bounds, centres)])
    return np.ascontiguousarray(out), starts, centres, outward(radii)


def warm() -> None:
    """Compile (or load from numba's cache) every kernel now: call it before forking workers, so that
    they inherit the machine code."""
    R = np.eye(3)[None]
    t = np.zeros((1, 3))
    box_hits(R, t, chunked(np.zeros((1, 3))), np.full(3, -1.0), np.ones(3))
    match(t, R.reshape(1, 9), t, R.reshape(1, 9), np.ones(1), np.zeros(1))
    covered(t, t, 1.0)


def box_hits(R: np.ndarray, t: np.ndarray, chunks: tuple, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(n,) bool: some task point lies in the box ``lo <= (p - t) . R[:, k] <= hi`` of prediction i
    (rotation R (n, 3, 3), translation t (n, 3)); ``chunks`` from :func:`chunked`."""
    pts, starts, centres, radii = chunks
    out = np.zeros(len(R), np.bool_)
    if len(R) and len(pts):
        _k().box_hits(
            np.ascontiguousarray(R, np.float64),
            np.ascontiguousarray(t, np.float64),
            pts,
            starts,
            centres,
            radii,
            np.asarray(lo, np.float64),
            np.asarray(hi, np.float64),
            out,
        )
    return out


def match(
    gp: np.ndarray, Rp: np.ndarray, gg: np.ndarray, Rg: np.ndarray, th_d: np.ndarray, cos_th: np.ndarray
) -> np.ndarray:
    """(K, n) bool: prediction i (grasp point gp (n, 3), row-major rotation Rp (n, 9)) matches some
    ground-truth grasp (gg (m, 3), Rg (m, 9)) under tolerance k: distance <= th_d[k] and the flip-aware
    rotation cosine >= cos_th[k]."""
    th_d, cos_th = np.asarray(th_d, np.float64), np.asarray(cos_th, np.float64)
    out = np.zeros((len(th_d), len(gp)), np.bool_)
    if len(gp) and len(gg):
        reach = outward(float(th_d.max()))
        _k().match(
            np.ascontiguousarray(gp, np.float64),
            np.ascontiguousarray(Rp, np.float64),
            np.ascontiguousarray(gg, np.float64),
            np.ascontiguousarray(Rg, np.float64),
            th_d,
            cos_th,
            reach * reach,
            out,
        )
    return out


def covered(gg: np.ndarray, gp: np.ndarray, radius: float) -> np.ndarray:
    """(m,) bool: ground-truth grasp point j has a predicted grasp point within ``radius``."""
    out = np.zeros(len(gg), np.bool_)
    if len(gg) and len(gp):
        reach = outward(radius)
        _k().covered(
            np.ascontiguousarray(gg, np.float64),
            np.ascontiguousarray(gp, np.float64),
            float(radius),
            reach * reach,
            out,
        )
    return out
