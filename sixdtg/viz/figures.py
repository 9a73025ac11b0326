"""The 3-D PNG figures of ``sixdtg show`` (``docs/figures.md``): a scene, a view's point cloud, one
object's task grasps and a submission's predictions against the ground truth (or by their physical
verdicts); one function each, returning the PNG path. The benchmark's match-tolerance figure lives in
:mod:`sixdtg.viz.tolerance_figure`.

They are drawn offscreen (:mod:`sixdtg.viz.offscreen`: framing camera, two-pass render), written with
:mod:`sixdtg.viz.draw` (text, legends, PNG text chunks) and read their dataset through
:mod:`sixdtg.viz.figure_data`. Colours come from :mod:`sixdtg.viz.palette`; ``TASK_COLORS`` is indexed by
task id (vocabulary order) and is used by every figure that shows tasks.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from PIL import ImageDraw

from sixdtg import format as fmt
from sixdtg import gripper
from sixdtg.benchmark import metrics as M
from sixdtg.benchmark.predictions import read_predictions
from sixdtg.errors import InputError
from sixdtg.render import Camera, Intrinsics
from sixdtg.scenes import make_table
from sixdtg.viz.draw import (
    DEFAULT_SIZE,
    caption_rows,
    draw_caption,
    draw_legend,
    draw_legend_band,
    load_font,
    parse_size,
    save_png,
    text_size,
)
from sixdtg.viz.figure_data import (
    as_dataset,
    box_corners,
    box_mesh,
    check_scene,
    open_store,
    outline_points,
    resolve_view,
    scene_objects,
    scene_of_view,
)
from sixdtg.viz.grasp_verdicts import COLOR_BY, judge_drawn, verdict_counts, verdict_groups, verdict_legend
from sixdtg.viz.offscreen import (
    auto_point_size,
    azimuth_elevation,
    frame_camera,
    grasp_markers,
    render,
    segment_cylinders,
    view_direction,
    world_length,
)
from sixdtg.viz.palette import (
    CUBE_COLOR,
    FRUSTUM_COLOR,
    GT_COLOR,
    MATCHED_COLOR,
    NO_TASK_COLOR,
    TABLE_COLOR,
    TABLE_POINT_COLOR,
    TEXT_COLOR,
    UNMATCHED_COLOR,
    object_color,
    shade,
    task_color,
    verdict_color,
)
from sixdtg.vocab import count_task, has_task, vocabulary

GRASP_MARKERS = 30
"""Default markers of the grasps figure: about 30 show the task regions without burying the object."""
PREDICTION_FRAME_RADIUS = 0.5
"""Metres: the prediction figure frames every drawn prediction whose grasp point is this close to the
target (the caption counts the others)."""


def _count(n: int, noun: str) -> str:
    """``"1 lift cube"``, ``"3 lift cubes"``."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


# --- 1. the scene ----------------------------------------------------------------------------------


def scene_figure(
    dataset,
    scene: int,
    out,
    *,
    size=DEFAULT_SIZE,
    backend: str = "auto",
    azimuth_deg: float = -55.0,
    elevation_deg: float = 38.0,
    frustum_depth: float = 0.2,
    legend: bool = True,
    supersample: int = 2,
    frame_margin: float = 0.06,
) -> Path:
    """Overview of a scene: object k's mesh in ``object_color(k)``, lift cubes, the table, and the scene's
    camera frusta (its views ``scene * views_per_scene + k``), seen from an oblique camera that frames
    the objects and cubes with ``frame_margin`` metres of table around them (the cameras stand farther
    out: their frusta show where they enter the picture, each labelled beside its optical axis).

    ``dataset`` is a dataset path or :class:`sixdtg.dataset.Dataset`; a store whose views are not
    rendered yet is drawn without frusta. Returns the PNG path.
    """
    size = parse_size(size)
    st = open_store(dataset)
    scene = check_scene(st, scene)
    sc = st.reader.scene(scene)
    table = make_table(st.scene_cfg.table)
    solids, frame_pts, items = _scene_solids(st, sc, table)
    frame_pts = _with_table_margin(frame_pts, np.asarray(table.mesh.bounds), frame_margin)
    overlays, cams = _scene_frusta(st.ds, scene, frustum_depth) if st.ds is not None else ([], [])
    forward = view_direction(azimuth_deg, elevation_deg)
    cam = frame_camera(np.concatenate(frame_pts), forward, size, top=caption_rows(size))
    img = render(cam, solids, overlays, backend=backend, supersample=supersample)
    scale = min(size) / 720
    if cams:
        _label_cameras(img, cam, cams, scale)
    split = fmt.SPLITS[sc.split] if 0 <= sc.split < len(fmt.SPLITS) else str(sc.split)
    draw_caption(
        img,
        [
            f"scene {scene} ({split}): {_count(len(sc.objects), 'object')}, "
            f"{_count(len(sc.cubes), 'lift cube')}, "
            f"{len(st.reader.grasps(scene, names=('object',))['object'])} scene-level grasps"
            + ("" if st.ds is not None else "; views not rendered")
        ],
        scale,
    )
    if legend:
        draw_legend(img, items + ([("lift cube", CUBE_COLOR)] if sc.cubes else []), "tr", scale)
    return save_png(img, out, "scene", cam.to_json())


def _scene_solids(st, sc, table):
    """``(solids, frame points, legend items)`` of a scene: the table, its lift cubes and its objects; the
    picture frames the objects and cubes."""
    voc = vocabulary()
    solids = [(table.mesh, np.eye(4), TABLE_COLOR)]
    frame_pts = []
    for c in sc.cubes:
        solids.append((box_mesh(c.extents), c.pose, CUBE_COLOR))
        frame_pts.append(box_corners(box_mesh(c.extents), c.pose))
    items = []
    for k, (mesh, T, cat) in enumerate(scene_objects(st, sc)):
        solids.append((mesh, T, object_color(k)))
        frame_pts.append(outline_points(mesh, T))
        items.append((f"object {k} ({voc.categories[cat]})", object_color(k)))
    return solids, frame_pts, items


def _with_table_margin(frame_pts: list, tb: np.ndarray, margin: float) -> list:
    """The frame points plus each one's footprint on the table top (bounds ``tb``) grown by ``margin`` (not
    the objects' joint box); the whole table top when there is nothing to frame."""
    if not frame_pts:
        return [np.array([[x, y, tb[1, 2]] for x in tb[:, 0] for y in tb[:, 1]])]
    for c in list(frame_pts):
        foot = c.copy()
        foot[:, 2] = tb[1, 2]
        frame_pts += [foot + [dx, dy, 0.0] for dx, dy in ((margin, 0), (-margin, 0), (0, margin), (0, -margin))]
    return frame_pts


def _scene_frusta(ds, scene: int, frustum_depth: float):
    """``(overlays, cameras)`` of a scene's views: each camera's frustum (and its optical axis down to the
    table, thinner) and ``(k, view index, centre, far point of the axis)`` to label it."""
    vps = ds.render_cfg.views_per_scene
    radius = 0.0035
    overlays, cams = [], []
    for k in range(vps):
        vi = scene * vps + k
        v = ds.view(vi)
        T_wc = np.asarray(v["T_world_cam"], np.float64)
        c = T_wc[:3, 3]
        segs = _frustum_segments(T_wc, v["intrinsics"], frustum_depth)
        z = T_wc[:3, 2]
        if z[2] < -1e-6:  # the optical axis down to the table plane, thinner
            hit = c + z * (-c[2] / z[2])
            overlays.append((segment_cylinders([(c, hit)], radius * 0.45), FRUSTUM_COLOR))
        overlays.append((segment_cylinders(segs, radius), FRUSTUM_COLOR))
        cams.append((k, vi, c, hit if z[2] < -1e-6 else c + z * frustum_depth))
    return overlays, cams


def _frustum_segments(T_wc: np.ndarray, intrinsics, depth: float) -> list:
    """World segments of a camera's frustum ``depth`` metres deep, with a small triangle on the image's
    top edge that marks "up"."""
    fx, fy, cx, cy, w, h = (float(x) for x in intrinsics)
    intr = Intrinsics(fx, fy, cx, cy, int(w), int(h))
    c = T_wc[:3, 3]
    px = np.array([[0, 0], [intr.width, 0], [intr.width, intr.height], [0, intr.height]], np.float64)
    rays = np.stack([(px[:, 0] - cx) / fx, (px[:, 1] - cy) / fy, np.ones(4)], axis=1) * depth
    corners = rays @ T_wc[:3, :3].T + c
    segs = [(c, p) for p in corners] + [(corners[i], corners[(i + 1) % 4]) for i in range(4)]
    top = (corners[0] + corners[1]) / 2
    up = -T_wc[:3, 1] * 0.25 * np.linalg.norm(corners[1] - corners[0])
    segs += [(corners[0] * 0.7 + corners[1] * 0.3, top + up), (top + up, corners[0] * 0.3 + corners[1] * 0.7)]
    return segs


def _label_cameras(img, cam: Camera, cams: list, scale: float) -> None:
    """Write "v<k> (view <i>)" beside each camera of the scene figure, off its frustum: at the camera
    when it is in the picture, else where its optical axis enters the picture, shifted to the side of the
    axis (perpendicular to it in the image) by a few pixels, in a white box."""
    d = ImageDraw.Draw(img)
    font = load_font(max(10, int(round(14 * scale))))
    W, H = img.size
    top = caption_rows((W, H)) + 4
    placed = []  # label boxes already drawn: a label that would overlap one moves on along its axis
    for k, vi, c, far in cams:
        a, b = cam.project(np.stack([c, far]))
        if not (np.isfinite(a).all() and np.isfinite(b).all()):
            continue
        qs = _label_anchors(a, b, W, H, top)
        if not qs:
            continue
        axis = (b - a) / max(1e-9, float(np.linalg.norm(b - a)))
        normal = np.array([-axis[1], axis[0]])
        label = f"v{k} (view {vi})"
        tw, th = text_size(d, label, font)
        off = 10 * scale + 0.5 * (abs(normal[0]) * tw + abs(normal[1]) * th)
        for q in qs:
            x, y = q + normal * off
            x = float(np.clip(x, tw / 2 + 4, W - tw / 2 - 4))
            y = float(np.clip(y, top + th / 2 + 2, H - th / 2 - 4))
            box = (x - tw / 2 - 3, y - th / 2 - 2, x + tw / 2 + 3, y + th / 2 + 3)
            if not any(box[0] < o[2] and o[0] < box[2] and box[1] < o[3] and o[1] < box[3] for o in placed):
                break
        placed.append(box)
        d.rectangle(
            [x - tw / 2 - 3, y - th / 2 - 2, x + tw / 2 + 3, y + th / 2 + 3],
            fill=(255, 255, 255),
            outline=FRUSTUM_COLOR,
        )
        d.text((x, y), label, fill=TEXT_COLOR, font=font, anchor="mm")


def _label_anchors(a: np.ndarray, b: np.ndarray, W: int, H: int, top: int) -> list:
    """Candidate anchors of a camera's label: the camera (pixel ``a``) when it is in the picture, then the
    points of its optical axis (camera -> table, ``a`` -> ``b``) inside the picture, from where the axis
    enters it."""
    qs = a[None] + np.linspace(0.0, 1.0, 201)[:, None] * (b - a)[None]
    qs = [q for q in qs if 12 <= q[0] < W - 12 and top + 12 <= q[1] < H - 12]
    if 0 <= a[0] < W and top <= a[1] < H:
        qs = [a] + qs
    return qs


# --- 2. a view's point cloud -----------------------------------------------------------------------


def cloud_figure(
    dataset,
    view_or_triplet,
    out,
    color_by: str = "instance",
    *,
    task: str | None = None,
    size=DEFAULT_SIZE,
    backend: str = "auto",
    yaw_deg: float = 25.0,
    pitch_deg: float = 10.0,
    legend: bool = True,
    supersample: int = 2,
) -> Path:
    """A view's point cloud as points, coloured by instance or by task.

    ``view_or_triplet``: a view index (int or digit string), a triplet id or a
    :class:`sixdtg.dataset.Triplet`. ``color_by="instance"``: the table, lift cubes and each object in
    their own colours. ``color_by="task"``: a point with task t in ``TASK_COLORS[t]`` (several tasks: the
    lowest id), others ``NO_TASK_COLOR``; ``task`` shows one task only, and for a triplet only its
    target's points of the triplet's task are coloured. The camera looks from the view's side, turned by
    ``yaw_deg`` about the vertical and raised by ``pitch_deg`` so that depth shows, and frames the objects
    (for a triplet, its target) with a border of table.
    """
    if color_by not in ("instance", "task"):
        raise InputError(f"color_by {color_by!r}: expected 'instance' or 'task'")
    size = parse_size(size)
    voc = vocabulary()
    ds = as_dataset(dataset)
    view, trip = resolve_view(ds, view_or_triplet)
    if task is not None:
        _check_cloud_task(voc, task, color_by, trip)
    if trip is not None and task is None:
        task = trip.task
    v = ds.view(view)
    T_wc = np.asarray(v["T_world_cam"], np.float64)
    pts = np.asarray(v["points"], np.float64) @ T_wc[:3, :3].T + T_wc[:3, 3]
    inst = np.asarray(v["instance"]).astype(np.int64)
    mask = np.asarray(v["task_mask"]).astype(np.int64)
    if color_by == "instance":
        groups, items = _instance_groups(ds, view, pts, inst)
    else:
        groups, items = _task_groups(pts, inst, mask, task, trip)
    az, el = azimuth_elevation(T_wc[:3, 2])
    forward = view_direction(az + yaw_deg, el + pitch_deg)
    cam = frame_camera(_cloud_framing(pts, inst, trip), forward, size, margin=0.03, top=caption_rows(size))
    img = render(cam, [], groups, backend=backend, supersample=supersample, point_size=auto_point_size(cam, pts))
    scale = min(size) / 720
    head = f"view {view} (scene {view // ds.render_cfg.views_per_scene}): {len(pts)} points, by {color_by}"
    if trip is not None:
        head = f"triplet {trip.id} ({trip.category}, {trip.task}): {len(pts)} points, by {color_by}"
    elif task is not None and color_by == "task":
        head += f" ({task})"
    draw_caption(img, [head], scale)
    if legend:
        draw_legend(img, items, "tr", scale)
    return save_png(img, out, "cloud", cam.to_json())


def _check_cloud_task(voc, task: str, color_by: str, trip) -> None:
    """InputError unless ``task`` is a task, the cloud is coloured by task and (for a triplet) its
    category has the task."""
    voc.task_id(task)
    if color_by != "task":
        raise InputError(
            f"task {task!r} colours points only with color_by='task' (--color-by task); "
            f"color_by={color_by!r} would ignore it"
        )
    if trip is not None and task not in voc.tasks_of(trip.category):
        raise InputError(
            f"triplet {trip.id} is a {trip.category}, whose tasks are "
            f"{', '.join(voc.tasks_of(trip.category))}; task {task!r} would colour nothing"
        )


def _instance_groups(ds, view: int, pts: np.ndarray, inst: np.ndarray):
    """``(point groups (points, rgb), legend items)`` of a cloud by instance: the table, the lift cubes and
    each object in its own colour."""
    voc = vocabulary()
    s = scene_of_view(ds, view)
    cats = ds.reader.assets.category
    groups, items = [], []
    for i in np.unique(inst):
        sel = inst == i
        if i < 0:
            continue
        if i == fmt.INSTANCE_TABLE:
            rgb, lab = TABLE_POINT_COLOR, "table"
        elif i < fmt.OBJECT_INSTANCE_BASE:
            rgb, lab = CUBE_COLOR, "lift cubes"
        else:
            k = int(i) - fmt.OBJECT_INSTANCE_BASE
            rgb = object_color(k)
            cat = voc.categories[int(cats[s.objects[k].asset])] if k < len(s.objects) else "?"
            lab = f"object {k} ({cat})"
        groups.append((pts[sel], rgb))
        if (lab, rgb) not in items:
            items.append((lab, rgb))
    return groups, items


def _task_groups(pts: np.ndarray, inst: np.ndarray, mask: np.ndarray, task, trip):
    """``(point groups (points, rgb), legend items)`` of a cloud by task: each point in its lowest task's
    colour (``task``: that task only; a triplet: its target's points only, its other points in the
    target's colour), the rest ``NO_TASK_COLOR``."""
    voc = vocabulary()
    tid = None if task is None else voc.task_id(task)
    col = np.full(len(pts), -1)
    if tid is not None:
        on = has_task(mask, tid)
        if trip is not None:
            on &= inst == trip.instance
        col[on] = tid
    else:
        for t in range(len(voc.tasks) - 1, -1, -1):  # the lowest task id wins
            col[has_task(mask, t)] = t
    rest = col < 0
    groups, items = [], []
    if trip is not None:  # the target's other points in the target's own colour
        tgt = rest & (inst == trip.instance)
        rest &= ~tgt
        groups.append((pts[tgt], object_color(trip.object)))
    groups.append((pts[rest], NO_TASK_COLOR))
    for t in sorted(set(col[col >= 0].tolist())):
        groups.append((pts[col == t], task_color(t)))
        items.append((voc.tasks[t], task_color(t)))
    if trip is not None:
        items.append((f"target (object {trip.object}), not {voc.tasks[tid]}", object_color(trip.object)))
    items.append(("no task" if tid is None else f"not {voc.tasks[tid]}", NO_TASK_COLOR))
    return groups, items


def _cloud_framing(pts: np.ndarray, inst: np.ndarray, trip) -> np.ndarray:
    """The points the cloud figure frames: the objects and cubes (a triplet: its target) with a border of
    table, else everything."""
    sel = (inst == trip.instance) if trip is not None else (inst > fmt.INSTANCE_TABLE)
    if sel.any() and trip is not None:  # the corners of the target's box grown by 6 cm
        lo, hi = pts[sel].min(0) - 0.06, pts[sel].max(0) + 0.06
        return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    if sel.any():
        lo, hi = pts[sel].min(0) - 0.12, pts[sel].max(0) + 0.12
        return pts[np.all((pts >= lo) & (pts <= hi), axis=1) | sel]
    return pts


# --- 3. one object's task grasps -------------------------------------------------------------------


def select_task_grasps(task_mask, tasks, max_markers: int = GRASP_MARKERS, seed: int = 0) -> list[tuple[int, int]]:
    """(grasp index, task id) pairs to draw: each grasp once, under one of its tasks, at most about
    ``max_markers`` in all, stratified by task (every task with grasps keeps at least one), drawn from
    ``default_rng(seed)``. Rarer tasks claim multi-task grasps first."""
    mask = np.asarray(task_mask).astype(np.int64)
    tids = [int(t) for t in tasks]
    idx = {t: np.nonzero(has_task(mask, t))[0] for t in tids}
    total = sum(len(v) for v in idx.values())
    if total == 0:
        return []
    rng = np.random.default_rng(seed)
    taken: set = set()
    out = []
    for t in sorted(tids, key=lambda t: (len(idx[t]), t)):
        cand = np.array([i for i in idx[t] if i not in taken], dtype=np.int64)
        if len(cand) == 0:
            continue
        quota = len(cand) if total <= max_markers else max(1, int(round(max_markers * len(idx[t]) / total)))
        pick = cand if quota >= len(cand) else np.sort(rng.choice(cand, size=quota, replace=False))
        taken.update(int(i) for i in pick)
        out += [(int(i), t) for i in pick]
    return sorted(out)


def grasps_figure(
    dataset,
    scene: int,
    object: int,
    out,
    *,
    tasks=None,
    size=DEFAULT_SIZE,
    backend: str = "auto",
    max_markers: int = GRASP_MARKERS,
    seed: int = 0,
    azimuth_deg: float = -55.0,
    elevation_deg: float = 40.0,
    marker_px: float = 2.5,
    legend: bool = True,
    supersample: int = 2,
) -> Path:
    """The scene-level task grasps of object ``object`` of scene ``scene`` as gripper markers coloured by
    task (``TASK_COLORS``), with the object mesh (and its lift cube and a patch of table).

    At most about ``max_markers`` markers (:func:`select_task_grasps`, seeded); ``tasks`` limits them to
    some of the category's tasks; markers are ``marker_px`` pixels thick at the object. Markers open to the contact width plus 1 cm a side
    (:func:`sixdtg.gripper.pregrasp_opening`).
    """
    size = parse_size(size)
    voc = vocabulary()
    st = open_store(dataset)
    scene = check_scene(st, scene)
    sc, g = st.reader.scene(scene), st.reader.grasps(scene)
    n = len(sc.objects)
    if isinstance(object, bool) or not isinstance(object, (int, np.integer)) or not 0 <= int(object) < n:
        raise InputError(f"{st.path}: scene {scene} has {n} objects (0..{n - 1}); got object {object!r}")
    k = int(object)
    mesh, T_wo, cat = scene_objects(st, sc)[k]
    cname = voc.categories[cat]
    ctasks = _object_tasks(voc, k, cname, tasks)
    mine = np.nonzero(np.asarray(g["object"]) == k)[0]
    tmask = np.asarray(g["task_mask"])[mine]
    pairs = select_task_grasps(tmask, ctasks, max_markers, seed)
    poses = np.asarray(g["pose"], np.float64)[mine]
    widths = np.asarray(g["width"], np.float64)[mine]
    frame_pts = [box_corners(mesh, T_wo)]
    shown = np.array([i for i, _ in pairs], dtype=np.int64)
    if len(shown):
        frame_pts += [poses[shown][:, :3, 3], gripper.to_grasp_point(poses[shown])[0]]
    cam = frame_camera(
        np.concatenate(frame_pts), view_direction(azimuth_deg, elevation_deg), size, top=caption_rows(size)
    )
    radius = world_length(cam, T_wo[:3, 3], marker_px / 2)
    overlays, items = [], []
    for t in sorted({t for _, t in pairs}):
        sel = np.array([i for i, tt in pairs if tt == t])
        overlays.append((grasp_markers(poses[sel], widths[sel], radius), task_color(t)))
        items.append((f"{voc.tasks[t]} ({count_task(tmask, t)})", task_color(t)))
    img = render(cam, _object_solids(sc, k, mesh, T_wo), overlays, backend=backend, supersample=supersample)
    scale = min(size) / 720
    n_task = int(np.count_nonzero(tmask))
    draw_caption(img, [f"scene {scene}, object {k} ({cname}): {n_task} task grasps, {len(pairs)} shown"], scale)
    if legend:
        draw_legend(img, items, "tr", scale)
    return save_png(img, out, "grasps", cam.to_json())


def _object_tasks(voc, k: int, cname: str, tasks) -> list[int]:
    """Task ids to draw for object ``k`` (a ``cname``): all of its category's, or ``tasks`` (a name or
    names), each of which must be one of them."""
    ctasks = [voc.task_id(t) for t in voc.tasks_of(cname)]
    if tasks is None:
        return ctasks
    tasks = [tasks] if isinstance(tasks, str) else list(tasks)
    want = []
    for t in tasks:
        tid = voc.task_id(t)
        if tid not in ctasks:
            raise InputError(
                f"task {t!r} is not a task of object {k} (a {cname}); its tasks: {', '.join(voc.tasks_of(cname))}"
            )
        want.append(tid)
    return want


def _object_solids(sc, k: int, mesh, T_wo) -> list:
    """Solids of the grasps figure: object ``k``'s mesh, its lift cube and a patch of table under it."""
    solids = [(mesh, T_wo, object_color(k))]
    cube = sc.objects[k].cube
    if 0 <= cube < len(sc.cubes):
        Tc, ext = sc.cubes[cube].pose, sc.cubes[cube].extents
        solids.append((box_mesh(ext), Tc, CUBE_COLOR))
    c = box_corners(mesh, T_wo)
    half = max(0.12, 0.75 * float(np.max(c[:, :2].max(0) - c[:, :2].min(0))))
    patch = trimesh.creation.box(extents=[2 * half, 2 * half, 0.01])
    Tp = np.eye(4)
    Tp[:2, 3] = (c[:, :2].max(0) + c[:, :2].min(0)) / 2
    Tp[2, 3] = -0.005
    solids.append((patch, Tp, TABLE_COLOR))
    return solids


# --- 4. predictions against ground truth -----------------------------------------------------------


def prediction_figure(
    dataset,
    predictions,
    triplet_id: str,
    out,
    *,
    color_by: str = "match",
    size=DEFAULT_SIZE,
    backend: str = "auto",
    max_markers: int = 200,
    max_gt: int = 150,
    seed: int = 0,
    yaw_deg: float = 15.0,
    pitch_deg: float = 10.0,
    marker_px: float = 3.0,
    legend: bool = True,
    supersample: int = 2,
) -> Path:
    """One triplet of a predictions file: its cloud (faint grey, the target darker), its predictions and
    the ground truth in ``GT_COLOR`` (thinner).

    ``color_by="match"`` (the default): the predictions that match a ground-truth task grasp in
    ``MATCHED_COLOR``, the others in ``UNMATCHED_COLOR``. Matching is the benchmark's own
    :func:`sixdtg.benchmark.metrics.match_matrix`. ``color_by="verdict"``: each drawn prediction in the
    colour of its physical verdict (``VERDICT_COLORS``: ``ok`` or the failure reason), judged by
    :func:`sixdtg.benchmark.physical.judge_triplet` (:mod:`sixdtg.viz.grasp_verdicts`); the legend names
    each verdict present with its count. The file is validated against the dataset
    (:func:`sixdtg.benchmark.predictions.read_predictions`, content hash included). The ``max_markers``
    best-scored predictions and ``max_gt`` ground-truth grasps (seeded) are drawn.
    """
    if color_by not in COLOR_BY:
        raise InputError(f"color_by {color_by!r}: expected one of {', '.join(map(repr, COLOR_BY))}")
    size = parse_size(size)
    ds = as_dataset(dataset)
    t, pred, P, S, Wd = _triplet_predictions(ds, predictions, triplet_id)
    matched = M.match_matrix(P, t.gt_grasps).any(1) if len(P) else np.zeros(0, bool)
    order = np.argsort(-S, kind="stable")[:max_markers]
    verdicts = judge_drawn(ds, t.index, P, order) if color_by == "verdict" else None
    T_wc = np.asarray(t.T_world_cam, np.float64)
    to_w = lambda X: T_wc @ np.asarray(X, np.float64)  # noqa: E731
    pts = np.asarray(t.points, np.float64) @ T_wc[:3, :3].T + T_wc[:3, 3]
    gt_sel = np.arange(len(t.gt_grasps))
    if len(gt_sel) > max_gt:
        gt_sel = np.sort(np.random.default_rng(seed).choice(gt_sel, size=max_gt, replace=False))
    GT = to_w(t.gt_grasps[gt_sel]) if len(gt_sel) else np.zeros((0, 4, 4))
    PW = to_w(P[order]) if len(order) else np.zeros((0, 4, 4))
    frame, centre, outside = _prediction_framing(t, pts, GT, PW)
    az, el = azimuth_elevation(T_wc[:3, 2])
    rows = caption_rows(size)
    bands = 1 if verdicts is None else 2  # the verdict legend takes a row of its own
    cam = frame_camera(
        np.concatenate(frame),
        view_direction(az + yaw_deg, el + pitch_deg),
        size,
        margin=0.06,
        top=(2 + bands if legend else 2) * rows,
    )
    r = world_length(cam, centre, marker_px / 2)
    overlays = _triplet_cloud(t, pts)
    overlays.append((grasp_markers(GT, t.gt_widths[gt_sel], 0.5 * r), GT_COLOR))
    marks, items = _prediction_marks(PW, Wd[order], matched[order], verdicts, r)
    overlays += marks
    img = render(cam, [], overlays, backend=backend, supersample=supersample, point_size=auto_point_size(cam, pts))
    scale = min(size) / 720
    caption = _prediction_caption(t, pred, len(P), int(matched.sum()), len(order), outside, len(gt_sel), verdicts)
    draw_caption(img, caption, scale)
    if legend:  # rows under the caption, above the picture: they never cover a marker
        target = (f"target: object {t.object} ({t.category})", shade(object_color(t.object), 0.8))
        rest = [("ground truth", GT_COLOR), target]
        if verdicts is None:
            draw_legend_band(img, items + rest, 2 * rows, rows, scale)
        else:
            draw_legend_band(img, items, 2 * rows, rows, scale)
            draw_legend_band(img, rest, 3 * rows, rows, scale)
    return save_png(img, out, "prediction", cam.to_json())


def _prediction_marks(PW: np.ndarray, widths: np.ndarray, matched: np.ndarray, verdicts, r: float):
    """``(overlays, legend items)`` of the drawn predictions ``PW`` (n, 4, 4) world frame: by match (matched,
    then unmatched) when ``verdicts`` is None, else one overlay per verdict present (:data:`VERDICT_COLORS`),
    named with its count."""
    if verdicts is None:
        overlays = [
            (grasp_markers(PW[matched], widths[matched], r), MATCHED_COLOR),
            (grasp_markers(PW[~matched], widths[~matched], r), UNMATCHED_COLOR),
        ]
        return overlays, [("matched", MATCHED_COLOR), ("unmatched", UNMATCHED_COLOR)]
    overlays = [(grasp_markers(PW[sel], widths[sel], r), verdict_color(v)) for v, sel in verdict_groups(verdicts)]
    return overlays, verdict_legend(verdicts)


def _triplet_predictions(ds, predictions, triplet_id):
    """``(triplet, predictions file, its transforms, scores, widths)`` of one triplet of a predictions file
    validated against the dataset."""
    if not isinstance(triplet_id, str):
        raise InputError(f"triplet id must be a string like s000012-v1-o3-cut, got {triplet_id!r}")
    t = ds[ds.index_of(triplet_id)]
    pred = read_predictions(predictions, dataset_hash=ds.benchmark_hash)
    try:
        j = pred.triplet_ids.index(t.id)
    except ValueError:
        raise InputError(
            f"{predictions}: no entry for triplet {t.id!r} (the file lists {len(pred.triplet_ids)} "
            f"triplets of split {pred.split!r})"
        ) from None
    P = pred.transforms[pred.of(j)]
    S = pred.scores[pred.of(j)]
    Wd = pred.widths[pred.of(j)] if pred.widths is not None else np.full(len(P), np.nan)
    return t, pred, P, S, Wd


def _prediction_framing(t, pts: np.ndarray, GT: np.ndarray, PW: np.ndarray):
    """``(frame points, target centre, predictions left out)``: the target, the ground truth and every drawn
    prediction within ``PREDICTION_FRAME_RADIUS`` of the target are in the picture."""
    on = np.asarray(t.instance_labels) == t.instance
    target = pts[on] if on.any() else pts
    centre = np.median(target, axis=0)
    frame = [target, GT[:, :3, 3], gripper.to_grasp_point(GT)[0]] if len(GT) else [target]
    outside = 0
    if len(PW):
        gp = gripper.to_grasp_point(PW)[0]
        near = np.linalg.norm(gp - centre, axis=1) <= PREDICTION_FRAME_RADIUS
        outside = int((~near).sum())
        frame += [PW[near][:, :3, 3], gp[near], gripper.control_points(PW[near]).reshape(-1, 3)]
    return frame, centre, outside


def _triplet_cloud(t, pts: np.ndarray) -> list:
    """Point overlays of a triplet's cloud: each object in its own colour (the target darker, the others
    lighter), table and cubes grey."""
    inst = np.asarray(t.instance_labels, np.int64)
    overlays = [
        (pts[inst < 1], shade(TABLE_POINT_COLOR, 1.3)),
        (pts[(inst >= 1) & (inst < fmt.OBJECT_INSTANCE_BASE)], shade(CUBE_COLOR, 1.5)),
    ]
    for i in np.unique(inst[inst >= fmt.OBJECT_INSTANCE_BASE]):
        k = int(i) - fmt.OBJECT_INSTANCE_BASE
        overlays.append((pts[inst == i], shade(object_color(k), 0.8 if k == t.object else 1.5)))
    return overlays


def _prediction_caption(
    t, pred, n_pred: int, n_matched: int, n_drawn: int, outside: int, n_gt_drawn: int, verdicts=None
) -> list:
    """The prediction figure's two caption lines (by match, or by the drawn predictions' ``verdicts``)."""
    nm = n_matched
    if verdicts is None:
        head = f"{n_pred} predictions: {nm} matched, {n_pred - nm} unmatched"
    else:
        n_ok = verdict_counts(verdicts)["ok"]
        head = f"{n_pred} predictions, physical verdict: {n_ok} ok, {n_drawn - n_ok} fail"
    return [
        f"{t.id} ({t.category}, {t.task}), {pred.method}",
        head
        + (f" (best {n_drawn} by score drawn)" if n_drawn < n_pred else "")
        + (f", {outside} of them more than {PREDICTION_FRAME_RADIUS:g} m from the target" if outside else "")
        + f"; {len(t.gt_grasps)} ground-truth grasps"
        + (f" ({n_gt_drawn} drawn)" if n_gt_drawn < len(t.gt_grasps) else ""),
    ]
