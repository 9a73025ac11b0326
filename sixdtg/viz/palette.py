"""The one palette of the figures and the web pages: a colour per task and per object, the colours
that mean matched, unmatched and ground truth, and one per physical verdict."""

from __future__ import annotations

import numpy as np

from sixdtg.errors import InputError
from sixdtg.vocab import vocabulary

__all__ = [
    "TASK_COLORS",
    "OBJECT_COLORS",
    "TABLE_COLOR",
    "CUBE_COLOR",
    "TABLE_POINT_COLOR",
    "NO_TASK_COLOR",
    "BACKGROUND",
    "FRUSTUM_COLOR",
    "MATCHED_COLOR",
    "UNMATCHED_COLOR",
    "GT_COLOR",
    "CLOUD_COLOR",
    "TARGET_CLOUD_COLOR",
    "OVERALL_COLOR",
    "TEXT_COLOR",
    "VERDICT_COLORS",
    "object_color",
    "shade",
    "task_color",
    "verdict_color",
]

TASK_COLORS: tuple[tuple[int, int, int], ...] = (
    (31, 119, 180),  # task 0 (grasp): blue
    (255, 127, 14),  # task 1 (wrap): orange
    (148, 103, 189),  # task 2 (pour): purple
    (140, 86, 75),  # task 3 (contain): brown
    (23, 190, 207),  # task 4 (handover): cyan
    (188, 189, 34),  # task 5 (cut): olive
    (227, 119, 194),  # task 6 (wear): pink
    (0, 90, 160),
    (200, 80, 0),
    (90, 60, 140),  # for tasks appended to the vocabulary later
)
"""One saturated colour per task, indexed by task id (``annotations/vocabulary.json`` order); a task
id past the end reuses the palette cyclically. tab10 without its green, red and grey, which mean matched,
unmatched and ground truth in the prediction figures (the figures and the web pages share this palette). Solid
geometry uses desaturated colours, so these stand out."""
OBJECT_COLORS: tuple[tuple[int, int, int], ...] = (
    (102, 194, 165),
    (252, 141, 98),
    (141, 160, 203),
    (231, 138, 195),
    (166, 216, 84),
    (255, 217, 47),
    (229, 196, 148),
    (128, 177, 211),
    (190, 186, 218),
    (251, 128, 114),
    (253, 180, 98),
    (179, 179, 179),
)
"""Object k of a scene is drawn in ``OBJECT_COLORS[k % 12]`` in every view: its mesh in the scene,
grasp and tolerance figures and the web pages, its points in instance-coloured clouds and in the
prediction figure. Pastels (ColorBrewer Set2 and Set3), so that the saturated task, matched and
unmatched colours stand out on them."""
TABLE_COLOR = (205, 190, 165)
CUBE_COLOR = (150, 150, 160)
TABLE_POINT_COLOR = (200, 200, 200)
"""Table points in instance-coloured clouds (lift cubes use CUBE_COLOR)."""
NO_TASK_COLOR = (175, 175, 175)
"""Points without the shown task(s) in task-coloured clouds."""
BACKGROUND = (255, 255, 255)
FRUSTUM_COLOR = (40, 40, 40)
MATCHED_COLOR = (0, 170, 0)
"""Predictions that match a ground-truth grasp (:func:`sixdtg.benchmark.metrics.match_matrix`)."""
UNMATCHED_COLOR = (220, 30, 30)
GT_COLOR = (95, 95, 95)
"""Ground-truth task grasps in the prediction figure (drawn thinner than the predictions)."""
CLOUD_COLOR = (215, 215, 215)
TARGET_CLOUD_COLOR = (125, 138, 170)
"""The prediction figure's cloud: every point faint grey, the target object's points darker (also the
target's points without the task in a triplet's task-coloured cloud)."""
OVERALL_COLOR = (70, 70, 70)
"""The "all tasks" bar of the bar chart."""
TEXT_COLOR = (30, 30, 30)
VERDICT_COLORS: dict[str, tuple[int, int, int]] = {
    "ok": (0, 158, 115),  # bluish green: the grasp works
    "collision-palm": (213, 94, 0),  # vermillion
    "collision-fingers": (204, 121, 167),  # reddish purple
    "closing-air": (86, 180, 233),  # sky blue
    "closing-other": (230, 159, 0),  # orange
    "friction": (0, 114, 178),  # blue
    "task": (0, 0, 0),  # black
}
"""One colour per physical verdict (the names of :data:`sixdtg.verdict.REASONS`, in its order): ``ok``
and each failure reason. The Okabe-Ito palette, which stays apart under the common colour-vision
deficiencies; its yellow is left out, as it hardly shows on the white background."""


def task_color(task) -> tuple[int, int, int]:
    """The palette colour of a task (name or id)."""
    tid = vocabulary().task_id(task) if isinstance(task, str) else int(task)
    return TASK_COLORS[tid % len(TASK_COLORS)]


def verdict_color(reason: str) -> tuple[int, int, int]:
    """The colour of a physical verdict (a name of :data:`sixdtg.verdict.REASONS`; InputError for another)."""
    try:
        return VERDICT_COLORS[reason]
    except KeyError:
        raise InputError(f"verdict {reason!r}: expected one of {', '.join(VERDICT_COLORS)}") from None


def object_color(k: int) -> tuple[int, int, int]:
    """The colour of object k of a scene (:data:`OBJECT_COLORS`)."""
    return OBJECT_COLORS[int(k) % len(OBJECT_COLORS)]


def shade(rgb, factor: float) -> tuple[int, int, int]:
    """``rgb`` darkened (factor < 1) or blended towards white (factor > 1: 2 is halfway)."""
    c = np.asarray(rgb, np.float64)
    c = c * factor if factor <= 1 else c + (255.0 - c) * (1.0 - 1.0 / factor)
    return tuple(int(round(v)) for v in np.clip(c, 0, 255))
