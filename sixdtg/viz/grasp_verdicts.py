"""The physical verdicts of the predictions a figure or page draws, and how they are shown.

The verdict is the benchmark's own (:func:`sixdtg.benchmark.physical.judge_triplet`: in the triplet's
scene, with its object as the target and its task region; compiled with numba when it is installed, the
numpy reference otherwise, the same decisions either way). Each grasp takes the colour of its verdict
(:data:`sixdtg.viz.palette.VERDICT_COLORS`: ``ok`` or the failure reason, the names of
:data:`sixdtg.verdict.REASONS`); the legend names each verdict present with its count. Used by
``sixdtg show prediction --color-by verdict`` (:func:`sixdtg.viz.figures.prediction_figure`) and the
triplet page (:func:`sixdtg.viz.scene_pages.triplet_page`).
"""

from __future__ import annotations

import numpy as np

from sixdtg import verdict as V
from sixdtg.benchmark import physical
from sixdtg.benchmark.truth import GroundTruth
from sixdtg.viz.palette import verdict_color

COLOR_BY = ("match", "verdict")
"""How the prediction figure colours a prediction: ``match`` (the default: it matches a ground-truth task
grasp or not) or ``verdict`` (its physical verdict)."""


def judge_drawn(ds, index: int, transforms, order=None, *, compiled: bool | None = None) -> np.ndarray:
    """(n,) int8 verdicts (indices into :data:`sixdtg.verdict.REASONS`) of triplet ``index``'s predictions
    ``transforms`` (N, 4, 4) T_cam_gripper taken in ``order`` (indices; default: all, in file order), by
    :func:`sixdtg.benchmark.physical.judge_triplet`. ``ds`` is the :class:`sixdtg.dataset.Dataset`."""
    T = np.asarray(transforms, np.float64).reshape(-1, 4, 4)
    order = np.arange(len(T)) if order is None else np.asarray(order, np.int64).reshape(-1)
    if not len(order):
        return np.zeros(0, np.int8)
    v = physical.judge_triplet(GroundTruth(ds), int(index), T, order, compiled=compiled)
    return np.asarray(v.reason, np.int8)


def reason_names(reasons) -> list[str]:
    """The verdict names of ``reasons``: indices into :data:`sixdtg.verdict.REASONS` or names."""
    out = []
    for r in np.asarray(reasons).reshape(-1).tolist():
        out.append(r if isinstance(r, str) else V.REASONS[int(r)])
    return out


def verdict_colors(reasons) -> np.ndarray:
    """(N, 3) uint8: the colour of each grasp's verdict (:func:`sixdtg.viz.palette.verdict_color`)."""
    names = reason_names(reasons)
    if not names:
        return np.zeros((0, 3), np.uint8)
    return np.array([verdict_color(n) for n in names], np.uint8)


def verdict_counts(reasons) -> dict[str, int]:
    """``{verdict: count}`` over every name of :data:`sixdtg.verdict.REASONS`, in its order (0 included)."""
    out = dict.fromkeys(V.REASONS, 0)
    for n in reason_names(reasons):
        out[n] += 1
    return out


def verdict_groups(reasons) -> list[tuple[str, np.ndarray]]:
    """``[(verdict, (N,) bool which grasps have it)]`` of the verdicts present, in the order of
    :data:`sixdtg.verdict.REASONS`."""
    names = np.array(reason_names(reasons), dtype=object)
    return [(r, names == r) for r in V.REASONS if (names == r).any()]


def verdict_legend(reasons) -> list[tuple[str, tuple[int, int, int]]]:
    """Legend items ``(label, rgb)``: each verdict present, named with its count (``"ok (12)"``), in the
    order of :data:`sixdtg.verdict.REASONS`."""
    return [(f"{r} ({int(sel.sum())})", verdict_color(r)) for r, sel in verdict_groups(reasons)]
