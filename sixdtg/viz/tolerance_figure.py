"""The benchmark's match tolerance as a PNG figure (``docs/benchmark.md``): one ground-truth task grasp
of a triplet over its real object, with the closing-region box of the coverage test, rings of the
match distance and four moved copies of the grasp coloured by the scorer's own verdict.

Drawn like the figures of :mod:`sixdtg.viz.figures`: offscreen (:mod:`sixdtg.viz.offscreen`), written
with :mod:`sixdtg.viz.draw` and read through :mod:`sixdtg.viz.figure_data`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from sixdtg import gripper
from sixdtg.benchmark import metrics as M
from sixdtg.benchmark.truth import GroundTruth, ground_truth_object_frame
from sixdtg.errors import InputError
from sixdtg.viz.draw import DEFAULT_SIZE, caption_rows, draw_caption, draw_legend, parse_size, save_png
from sixdtg.viz.figure_data import as_dataset, box_corners, open_store, scene_objects
from sixdtg.viz.offscreen import frame_camera, grasp_markers, render, segment_cylinders, view_direction, world_length
from sixdtg.viz.palette import GT_COLOR, MATCHED_COLOR, UNMATCHED_COLOR, object_color, task_color
from sixdtg.vocab import vocabulary

STRICT_COLOR = (235, 160, 0)
"""The strict tolerance (1.5 cm / 15 deg) in the tolerance figure."""
BOX_COLOR = (40, 40, 40)
"""The closing-region box of the tolerance figure."""


def _box_edges(T: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(12, 2, 3) world segments of the edges of the gripper-frame box [lo, hi] of grasp T (4, 4)."""
    c = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    e = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
    w = c @ T[:3, :3].T + T[:3, 3]
    return np.array([[w[a], w[b]] for a, b in e])


def _ring(centre, normal, radius: float, n: int = 48) -> np.ndarray:
    """(n, 2, 3) segments of a circle of ``radius`` around ``centre`` in the plane normal to ``normal``."""
    normal = np.asarray(normal, np.float64) / np.linalg.norm(normal)
    u = np.cross(normal, [1.0, 0, 0] if abs(normal[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    a = np.linspace(0, 2 * np.pi, n + 1)
    p = centre + radius * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * v)
    return np.stack([p[:-1], p[1:]], axis=1)


def moved_grasp(T: np.ndarray, dist: float, deg: float, direction, axis) -> np.ndarray:
    """Grasp T with its grasp point moved ``dist`` along ``direction`` and rotated ``deg`` about ``axis``
    (through the grasp point)."""
    p = gripper.to_grasp_point(T)[0][0]
    out = T.copy()
    out[:3, :3] = Rotation.from_rotvec(np.radians(deg) * np.asarray(axis, np.float64)).as_matrix() @ T[:3, :3]
    out[:3, 3] = p + dist * np.asarray(direction, np.float64) - gripper.GRIPPER_DEPTH * out[:3, 2]
    return out


def tolerance_figure(
    dataset,
    triplet,
    out,
    *,
    size=DEFAULT_SIZE,
    backend: str = "auto",
    azimuth_deg: float = -55.0,
    elevation_deg: float = 35.0,
    marker_px: float = 2.5,
    supersample: int = 2,
) -> Path:
    """The one-stage track's geometry over a real object: one ground-truth task grasp of a triplet (grey)
    with its closing-region box (the coverage test's box between the fingers, black wire), the target's
    task-oriented points for the task (task colour; the asset's surface sample), rings of the match
    distance around the grasp point (3 cm green, strict 1.5 cm blue) and four moved copies of the grasp:
    2.9 cm / 29 deg (matches, green), 1.4 cm / 14 deg (matches strictly, blue), 3.1 cm and 31 deg (no
    match, red). ``triplet``: an id or an index; the grasp shown is the ground-truth grasp nearest the
    centre of the task points."""
    size = parse_size(size)
    ds = as_dataset(dataset)
    i = ds.index_of(triplet) if isinstance(triplet, str) else int(triplet)
    if not 0 <= i < len(ds):
        raise InputError(f"{ds.path}: triplet index {i} out of range [0, {len(ds)})")
    ctx = GroundTruth(ds)
    gt, pts, _ = ground_truth_object_frame(ctx, i)
    t = ds.table
    sc = ctx.scene(int(t["scene_index"][i]))
    k = int(t["object"][i])
    T_wo = sc["pose"][k]
    st = open_store(ds.path)
    mesh, _, cat = scene_objects(st, st.reader.scene(int(t["scene_index"][i])))[k]
    gt_w = T_wo @ gt
    pts_w = pts @ T_wo[:3, :3].T + T_wo[:3, 3]
    centre = pts_w.mean(0) if len(pts_w) else T_wo[:3, 3]
    g = gt_w[int(np.argmin(np.linalg.norm(gripper.to_grasp_point(gt_w)[0] - centre, axis=1)))]
    p = gripper.to_grasp_point(g)[0][0]
    view = view_direction(azimuth_deg, elevation_deg)
    moved = _tolerance_examples(g, view)
    frame_pts = np.concatenate(
        [
            box_corners(mesh, T_wo),
            gripper.control_points(np.stack([g] + [T for T, _ in moved])).reshape(-1, 3),
            p + M.TH_DIST * np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1.0]]),
        ]
    )
    cam = frame_camera(frame_pts, view, size, top=caption_rows(size))
    task = int(t["task"][i])
    overlays = _tolerance_overlays(g, p, view, world_length(cam, p, marker_px / 2), moved)
    if len(pts_w):
        overlays.append((pts_w, task_color(task)))
    img = render(
        cam, [(mesh, T_wo, object_color(k))], overlays, backend=backend, supersample=supersample, point_size=3.0
    )
    scale = min(size) / 720
    voc = vocabulary()
    draw_caption(
        img,
        [
            f"{ds.ids[i]}: match tolerance and closing region",
            f"box |x| <= {M.CLOSING_BOX[1][0]:.4f}, |y| <= {M.CLOSING_BOX[1][1]:.4f}, "
            f"{M.CLOSING_BOX[0][2]:.4f} <= z <= {M.CLOSING_BOX[1][2]:.4f} m (gripper frame)",
        ],
        scale,
    )
    draw_legend(
        img,
        [
            ("ground-truth grasp", GT_COLOR),
            ("closing region", BOX_COLOR),
            ("3 cm / 30 deg: 2.9 cm, 29 deg matches", MATCHED_COLOR),
            ("1.5 cm / 15 deg (strict): 1.4 cm, 14 deg", STRICT_COLOR),
            ("3.1 cm or 31 deg: no match", UNMATCHED_COLOR),
            (f"task points ({voc.tasks[task]})", task_color(task)),
        ],
        "tr",
        scale,
    )
    return save_png(img, out, "tolerance", cam.to_json())


def _tolerance_examples(g: np.ndarray, view: np.ndarray) -> list:
    """``(moved grasp, colour)``: four copies of ``g`` moved sideways in the picture and turned about the
    viewing direction, each coloured by the scorer's verdict (checked against :func:`metrics.matched`)."""
    side = np.cross(view, g[:3, 2])
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else g[:3, 0]
    examples = [
        (2.9e-2, 29.0, MATCHED_COLOR),
        (1.4e-2, 14.0, STRICT_COLOR),
        (3.1e-2, 0.0, UNMATCHED_COLOR),
        (0.0, 31.0, UNMATCHED_COLOR),
    ]
    moved = [(moved_grasp(g, d, a, side if j % 2 == 0 else -side, view), col) for j, (d, a, col) in enumerate(examples)]
    for T, col in moved:  # the colours state the scorer's verdict: check that it agrees
        hit = M.matched(T[None], g[None])
        want = {
            MATCHED_COLOR: hit[""][0] and not hit["strict_"][0],
            STRICT_COLOR: hit["strict_"][0],
            UNMATCHED_COLOR: not hit[""][0],
        }[col]
        if not want:
            raise InputError("tolerance_figure: an example grasp disagrees with the scorer's match")
    return moved


def _tolerance_overlays(g: np.ndarray, p: np.ndarray, view: np.ndarray, radius: float, moved: list) -> list:
    """The grasp ``g`` (grasp point ``p``) with its closing box, the two match-distance rings and the moved
    copies, as overlays ``radius`` metres thick."""
    overlays = [
        (grasp_markers(g[None], [np.nan], radius * 1.4), GT_COLOR),
        (segment_cylinders(_box_edges(g, M.CLOSING_BOX[0], M.CLOSING_BOX[1]), radius * 0.8), BOX_COLOR),
        (segment_cylinders(_ring(p, view, M.TH_DIST), radius * 0.6), MATCHED_COLOR),
        (segment_cylinders(_ring(p, view, M.STRICT_DIST), radius * 0.6), STRICT_COLOR),
    ]
    for col in (MATCHED_COLOR, STRICT_COLOR, UNMATCHED_COLOR):
        Ts = [T for T, c in moved if c == col]
        overlays.append((grasp_markers(np.stack(Ts), [np.nan] * len(Ts), radius), col))
    return overlays
