"""The one palette of the figures and the web pages: a colour per task, per category, per instance, and
the colours that mean matched, unmatched and ground truth."""

from __future__ import annotations

from sixdtg.vocab import vocabulary

__all__ = ["TASK_COLORS", "CATEGORY_COLORS", "INSTANCE_COLORS", "TABLE_COLOR", "CUBE_COLOR", "TABLE_POINT_COLOR",
           "NO_TASK_COLOR", "BACKGROUND", "FRUSTUM_COLOR", "MATCHED_COLOR", "UNMATCHED_COLOR", "GT_COLOR", "CLOUD_COLOR",
           "TARGET_CLOUD_COLOR", "OVERALL_COLOR", "TEXT_COLOR", "category_color", "task_color"]

TASK_COLORS: tuple[tuple[int, int, int], ...] = (
    (31, 119, 180),   # task 0 (grasp): blue
    (255, 127, 14),   # task 1 (wrap): orange
    (148, 103, 189),  # task 2 (pour): purple
    (140, 86, 75),    # task 3 (contain): brown
    (23, 190, 207),   # task 4 (handover): cyan
    (188, 189, 34),   # task 5 (cut): olive
    (227, 119, 194),  # task 6 (wear): pink
    (0, 90, 160), (200, 80, 0), (90, 60, 140),  # for tasks appended to the vocabulary later
)
"""One saturated colour per task, indexed by task id (``annotations/vocabulary.json`` order); a task
id past the end reuses the palette cyclically. tab10 without its green, red and grey, which mean matched,
unmatched and ground truth in the prediction figures (the figures and the web pages share this palette). Solid
geometry uses desaturated colours, so these stand out."""
CATEGORY_COLORS: tuple[tuple[int, int, int], ...] = (
    (196, 170, 140), (150, 180, 196), (176, 176, 150), (196, 160, 170), (165, 190, 155), (175, 165, 196),
)
"""Pastel object colours, indexed by category id (shaded solids in the scene and grasp figures)."""
INSTANCE_COLORS: tuple[tuple[int, int, int], ...] = (
    (78, 121, 167), (242, 142, 43), (225, 87, 89), (118, 183, 178), (89, 161, 79),
    (237, 201, 72), (176, 122, 161), (255, 157, 167), (156, 117, 95), (120, 120, 200),
)
"""Object k of a scene in instance-coloured clouds gets ``INSTANCE_COLORS[k % 10]``."""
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


def task_color(task) -> tuple[int, int, int]:
    """The palette colour of a task (name or id)."""
    tid = vocabulary().task_id(task) if isinstance(task, str) else int(task)
    return TASK_COLORS[tid % len(TASK_COLORS)]


def category_color(category) -> tuple[int, int, int]:
    cid = vocabulary().category_id(category) if isinstance(category, str) else int(category)
    return CATEGORY_COLORS[cid % len(CATEGORY_COLORS)]
