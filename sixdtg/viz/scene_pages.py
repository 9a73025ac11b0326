"""Interactive 3-D pages: one self-contained HTML file per scene or triplet.

``scene_page(dataset, scene, out)`` draws a scene in the world frame: object meshes (vertex-clustered
to a triangle budget), lift cubes, the table, the point clouds of its views and its scene-level grasps
as gripper line markers, one layer per task. ``triplet_page(dataset, triplet_id, out, predictions=None)``
draws one triplet: its point cloud (target, the target's task-oriented points, the rest), the scene's
meshes, the ground-truth task grasps and, with a predictions file, the top-scored predictions coloured
by their physical verdict (:mod:`sixdtg.viz.grasp_verdicts`; a table counts each verdict) and, hidden at
first, split into those that match a ground-truth grasp (the benchmark's match) and the others.

Everything is inline: the data as JSON (typed arrays as base64 little-endian), the viewer
(``viewer.js``: WebGL, or a canvas 2D painter's-algorithm fallback) and its CSS, so the page works
offline and from ``file://``. Nothing is fetched from the network.
"""

from __future__ import annotations

import base64
import html
import json
import math
from importlib import resources
from pathlib import Path

import numpy as np
import trimesh

from sixdtg import format as fmt
from sixdtg import gripper
from sixdtg.assets.library import AssetLibrary
from sixdtg.benchmark.metrics import match_matrix
from sixdtg.benchmark.predictions import Predictions, read_predictions
from sixdtg.errors import InputError
from sixdtg.scenes import make_table
from sixdtg.viz.figure_data import as_dataset
from sixdtg.viz.grasp_verdicts import judge_drawn, verdict_counts, verdict_groups
from sixdtg.viz.leaderboard_page import ERROR_HOOK, page_head
from sixdtg.viz.palette import (
    CUBE_COLOR,
    GT_COLOR,
    MATCHED_COLOR,
    OBJECT_COLORS,
    TABLE_COLOR,
    UNMATCHED_COLOR,
    object_color,
    shade,
    task_color,
    verdict_color,
)
from sixdtg.vocab import has_task, vocabulary

MAX_TRIANGLES = 60000
"""Default triangle budget of all meshes of a page together (objects, cubes, table)."""
MAX_GRASPS = 200
"""Default number of grasps drawn per grasp layer (an even subsample when there are more)."""
MAX_PREDICTIONS = 100
"""Default number of predictions drawn (the top-scored)."""
TRIPLET_GRASPS = 60
"""Default number of ground-truth grasps drawn on a triplet page (more bury the target)."""

STABLE_COLOR = (120, 120, 120)
CAMERA_COLOR = (40, 40, 40)
TABLE_EDGE = 0.06
"""The table mesh is subdivided to edges of at most this (m) for the canvas painter's algorithm."""
TABLE_DROP = 0.002
"""The table mesh is drawn this far (m) below z = 0 so that the cloud's table points stay visible."""


# --- geometry helpers ----------------------------------------------------------------------------


def decimate(vertices: np.ndarray, faces: np.ndarray, max_faces: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering to at most ``max_faces`` triangles (the unchanged mesh when it fits).

    Vertices are snapped to a cubic grid and merged (mean position); faces that collapse are dropped
    and duplicates removed. The cell size is found by bisection, so the result is deterministic.
    """
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64).reshape(-1, 3)
    if len(f) <= max_faces or len(v) == 0:
        return v, f
    lo_v = v.min(0)
    ext = float((v.max(0) - lo_v).max()) or 1.0

    def cluster(cell):
        key = np.floor((v - lo_v) / cell).astype(np.int64)
        key = (key[:, 0] << 42) | (key[:, 1] << 21) | key[:, 2]
        _, inv = np.unique(key, return_inverse=True)
        inv = inv.reshape(-1)
        cnt = np.bincount(inv)
        nv = np.stack([np.bincount(inv, v[:, i]) for i in range(3)], 1) / cnt[:, None]
        nf = inv[f]
        keep = (nf[:, 0] != nf[:, 1]) & (nf[:, 1] != nf[:, 2]) & (nf[:, 0] != nf[:, 2])
        nf = nf[keep]
        _, first = np.unique(np.sort(nf, axis=1), axis=0, return_index=True)
        nf = nf[np.sort(first)]
        used, nf = np.unique(nf, return_inverse=True)
        return nv[used], nf.reshape(-1, 3)

    lo, hi = ext / 4096, ext / 2
    best = cluster(hi)
    for _ in range(14):
        mid = (lo * hi) ** 0.5
        nv, nf = cluster(mid)
        if len(nf) > max_faces:
            lo = mid
        else:
            hi, best = mid, (nv, nf)
    return best


def grasp_segments(T: np.ndarray, widths=None) -> np.ndarray:
    """Line segments of gripper markers (the shape of :func:`sixdtg.gripper.marker_mesh`): (N*4, 2, 3).

    T (N, 4, 4) in the frame to draw in; widths (N,) open the fingers (NaN or None: full opening).
    """
    T = np.asarray(T, np.float64).reshape(-1, 4, 4)
    n = len(T)
    w = np.full(n, gripper.MAX_WIDTH) if widths is None else np.asarray(widths, np.float64).reshape(-1)
    w = np.where(np.isfinite(w) & (w > 0), np.minimum(w, gripper.MAX_WIDTH), gripper.MAX_WIDTH)
    h = w / 2
    z0, z1 = 0.066, gripper.FINGERTIP_Z
    loc = np.zeros((n, 4, 2, 3))
    loc[:, 0, 1, 2] = z0  # stem
    loc[:, 1, 0] = np.stack([-h, 0 * h, np.full(n, z0)], 1)  # palm bar
    loc[:, 1, 1] = np.stack([h, 0 * h, np.full(n, z0)], 1)
    for k, s in ((2, 1.0), (3, -1.0)):  # fingers
        loc[:, k, 0] = np.stack([s * h, 0 * h, np.full(n, z0)], 1)
        loc[:, k, 1] = np.stack([s * h, 0 * h, np.full(n, z1)], 1)
    out = np.einsum("nij,nksj->nksi", T[:, :3, :3], loc) + T[:, None, None, :3, 3]
    return out.reshape(-1, 2, 3)


def camera_segments(T_world_cam: np.ndarray, intrinsics, depth: float = 0.12) -> np.ndarray:
    """A camera frustum (OpenCV frame: z forward, y down) as (8, 2, 3) world-frame segments."""
    fx, fy, cx, cy, w, h = [float(x) for x in intrinsics[:6]]
    corners = (
        np.array(
            [
                [(0 - cx) / fx, (0 - cy) / fy, 1],
                [(w - cx) / fx, (0 - cy) / fy, 1],
                [(w - cx) / fx, (h - cy) / fy, 1],
                [(0 - cx) / fx, (h - cy) / fy, 1],
            ]
        )
        * depth
    )
    c = corners @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
    o = T_world_cam[:3, 3]
    segs = [(o, c[i]) for i in range(4)] + [(c[i], c[(i + 1) % 4]) for i in range(4)]
    return np.array(segs)


def _subsample(n: int, k: int) -> np.ndarray:
    """At most k of range(n), evenly spread (deterministic)."""
    if n <= k:
        return np.arange(n)
    return np.unique(np.linspace(0, n - 1, k).round().astype(np.int64))


def _to_world(T_world_cam: np.ndarray, p: np.ndarray) -> np.ndarray:
    return np.asarray(p, np.float64) @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]


# --- layers --------------------------------------------------------------------------------------


def _b64(a: np.ndarray, dtype: str) -> dict:
    np_dtype = {"f4": "<f4", "u4": "<u4", "u2": "<u2", "u1": "u1"}[dtype]
    return {"b64": base64.b64encode(np.ascontiguousarray(a, dtype=np_dtype).tobytes()).decode("ascii"), "dtype": dtype}


def mesh_layer(layer_id: str, group: str, label: str, parts: list, visible: bool = True) -> dict:
    """One mesh layer from ``[(vertices (V,3), faces (F,3), rgb), ...]`` (per-vertex colours)."""
    vs, fs, cs, off = [], [], [], 0
    for v, f, rgb in parts:
        vs.append(np.asarray(v, np.float32).reshape(-1, 3))
        fs.append(np.asarray(f, np.int64).reshape(-1, 3) + off)
        cs.append(np.tile(np.asarray(rgb, np.uint8), (len(vs[-1]), 1)))
        off += len(vs[-1])
    v = np.concatenate(vs) if vs else np.zeros((0, 3), np.float32)
    f = np.concatenate(fs) if fs else np.zeros((0, 3), np.int64)
    c = np.concatenate(cs) if cs else np.zeros((0, 3), np.uint8)
    swatch = list(parts[0][2]) if len(parts) == 1 else None
    return {
        "id": layer_id,
        "group": group,
        "label": label,
        "type": "mesh",
        "visible": visible,
        "positions": _b64(v, "f4"),
        "indices": _b64(f, "u4"),
        "colors": _b64(c, "u1"),
        "swatch": swatch,
        "n_triangles": int(len(f)),
    }


def points_layer(
    layer_id: str,
    group: str,
    label: str,
    points: np.ndarray,
    colors: np.ndarray,
    visible: bool = True,
    size: float = 1.0,
) -> dict:
    p = np.asarray(points, np.float32).reshape(-1, 3)
    c = np.broadcast_to(np.asarray(colors, np.uint8), (len(p), 3))
    return {
        "id": layer_id,
        "group": group,
        "label": label,
        "type": "points",
        "visible": visible,
        "size": size,
        "positions": _b64(p, "f4"),
        "colors": _b64(c, "u1"),
        "n_points": int(len(p)),
    }


def lines_layer(layer_id: str, group: str, label: str, segments: np.ndarray, color, visible: bool = True) -> dict:
    s = np.asarray(segments, np.float32).reshape(-1, 3)
    return {
        "id": layer_id,
        "group": group,
        "label": label,
        "type": "lines",
        "visible": visible,
        "positions": _b64(s, "f4"),
        "color": [int(x) for x in color],
        "n_segments": int(len(s) // 2),
    }


# --- reading a scene's geometry ------------------------------------------------------------------


def scene_meshes(ds, scene_obj, max_triangles: int = MAX_TRIANGLES, highlight: int | None = None) -> tuple[list, list]:
    """Mesh layers of a scene in the world frame (objects, lift cubes, table) and notes.

    The object meshes share ``max_triangles`` (minus the cubes' and table's) in proportion to their
    size; ``highlight`` (an object index) puts that object in its own layer ("target object").
    """
    notes = []
    table = make_table(ds.scene_cfg.table).mesh
    tv, tf = decimate(table.vertices, table.faces, max(200, max_triangles // 10))
    if len(tf) < 2000:  # small triangles on top keep the canvas painter's algorithm from hiding what is on it
        n = trimesh.triangles.normals(tv[tf])[0] if len(tf) else np.zeros((0, 3))
        up = n[:, 2] > 0.9 if len(n) == len(tf) else np.ones(len(tf), bool)
        a = trimesh.remesh.subdivide_to_size(tv, tf[up], max_edge=TABLE_EDGE, max_iter=12)
        b = trimesh.remesh.subdivide_to_size(tv, tf[~up], max_edge=4 * TABLE_EDGE, max_iter=12)
        tv, tf = np.concatenate([a[0], b[0]]), np.concatenate([a[1], b[1] + len(a[0])])
    tv = tv - [0.0, 0.0, TABLE_DROP]
    cubes = []
    for c in scene_obj.cubes:
        b = trimesh.creation.box(extents=np.asarray(c.extents, np.float64))
        b.apply_transform(np.asarray(c.pose, np.float64))
        cubes.append((b.vertices, b.faces, CUBE_COLOR))
    layers = []
    objs = []
    lib_path = ds.attrs.get("library")
    try:
        lib = AssetLibrary(lib_path)
        ids = ds.reader.assets.ids
        for k, o in enumerate(scene_obj.objects):
            a = lib[ids[o.asset]]
            T = np.asarray(o.pose, np.float64)
            objs.append(
                (
                    k,
                    a.category,
                    np.asarray(a.mesh.vertices, np.float64) @ T[:3, :3].T + T[:3, 3],
                    np.asarray(a.mesh.faces, np.int64),
                )
            )
    except Exception as exc:  # noqa: BLE001 - a moved library leaves the clouds and grasps usable
        notes.append(
            f"object meshes not shown: asset library {lib_path!r} (dataset attribute 'library') "
            f"could not be read ({exc})"
        )
        objs = []
    budget = max(1000, max_triangles - len(tf) - sum(len(c[1]) for c in cubes))
    total = sum(len(o[3]) for o in objs) or 1
    parts, target = [], []
    for k, _cat, v, f in objs:
        share = max(200, int(budget * len(f) / total)) if total > budget else len(f)
        dv, df = decimate(v, f, share)
        (target if k == highlight else parts).append((dv, df, object_color(k)))
    if target:
        layers.append(mesh_layer("mesh-target", "meshes", "target object", target))
    if parts:
        layers.append(
            mesh_layer("mesh-objects", "meshes", "other objects" if highlight is not None else "objects", parts)
        )
    if cubes:
        layers.append(mesh_layer("mesh-cubes", "meshes", f"lift cubes ({len(cubes)})", cubes))
    layers.append(mesh_layer("mesh-table", "meshes", "table", [(tv, tf, TABLE_COLOR)]))
    return layers, notes


def instance_colors(instance: np.ndarray, dim: float = 0.8) -> np.ndarray:
    """(N, 3) uint8 point colours by instance id: table, cubes, objects (darker than their meshes)."""
    inst = np.asarray(instance, np.int64)
    c = np.tile(np.array(TABLE_COLOR, np.float64) * 0.85, (len(inst), 1))
    c[(inst >= 1) & (inst < fmt.OBJECT_INSTANCE_BASE)] = np.array(CUBE_COLOR) * 0.85
    obj = inst >= fmt.OBJECT_INSTANCE_BASE
    pal = np.array(OBJECT_COLORS, np.float64) * dim
    c[obj] = pal[(inst[obj] - fmt.OBJECT_INSTANCE_BASE) % len(pal)]
    c[inst < 0] = (90, 90, 90)
    return c.astype(np.uint8)


def _bounds(layers_pts: list, pad: float = 0.05) -> list:
    pts = [np.asarray(p).reshape(-1, 3) for p in layers_pts if len(p)]
    if not pts:
        return [[-0.5, -0.5, 0.0], [0.5, 0.5, 0.3]]
    a = np.concatenate(pts)
    lo, hi = np.percentile(a, 1, axis=0) - pad, np.percentile(a, 99, axis=0) + pad
    return [lo.round(4).tolist(), hi.round(4).tolist()]


# --- pages ---------------------------------------------------------------------------------------


def scene_data(dataset, scene: int, *, max_triangles: int = MAX_TRIANGLES, max_grasps: int = MAX_GRASPS) -> dict:
    """The viewer payload of a scene (see :func:`scene_page`)."""
    ds = as_dataset(dataset)
    voc = vocabulary()
    try:
        scene = int(scene)
    except (TypeError, ValueError):
        raise InputError(f"scene must be an integer index, got {scene!r}") from None
    if not 0 <= scene < ds.n_scenes:
        raise InputError(f"{ds.path}: scene {scene} out of range [0, {ds.n_scenes}) (SCENE argument)")
    sc, g = ds.reader.scene(scene), ds.reader.grasps(scene)
    layers, notes = scene_meshes(ds, sc, max_triangles)
    vps = ds.render_cfg.views_per_scene
    cams, cloud_pts = [], []
    for j in range(vps):
        vw = ds.view(scene * vps + j)
        p = _to_world(vw["T_world_cam"], vw["points"])
        cloud_pts.append(p[vw["instance"] >= fmt.OBJECT_INSTANCE_BASE])
        layers.append(
            points_layer(f"cloud-v{j}", "cloud", f"view {j} ({len(p)} points)", p, instance_colors(vw["instance"]))
        )
        cams.append(camera_segments(vw["T_world_cam"], vw["intrinsics"]))
    layers.append(lines_layer("cameras", "cameras", f"cameras ({vps})", np.concatenate(cams), CAMERA_COLOR))
    legend = []
    pose, mask, width = np.asarray(g["pose"]), np.asarray(g["task_mask"]), np.asarray(g["width"])
    for t in voc.tasks:
        sel = np.nonzero(has_task(mask, t))[0]
        if not len(sel):
            continue
        pick = sel[_subsample(len(sel), max_grasps)]
        layers.append(
            lines_layer(
                f"grasps-{t}",
                "grasps",
                f"{t} ({len(pick)} of {len(sel)})",
                grasp_segments(pose[pick], width[pick]),
                task_color(t),
            )
        )
        legend.append({"label": f"{t} grasps", "color": list(task_color(t))})
    stable = np.nonzero(mask == 0)[0]
    if len(stable):
        pick = stable[_subsample(len(stable), max_grasps)]
        layers.append(
            lines_layer(
                "grasps-stable",
                "grasps",
                f"stable, no task ({len(pick)} of {len(stable)})",
                grasp_segments(pose[pick], width[pick]),
                STABLE_COLOR,
                visible=False,
            )
        )
    ids = ds.reader.assets.ids
    objs = [f"o{k}: {ids[o.asset]}" for k, o in enumerate(sc.objects)]
    obj_pts = [np.asarray(o.pose)[:3, 3][None] for o in sc.objects] + cloud_pts
    info = [
        ("dataset", ds.path.name),
        ("benchmark hash", ds.benchmark_hash[:16]),
        ("scene", str(scene)),
        ("split", fmt.SPLITS[sc.split]),
        ("objects", ", ".join(objs)),
        ("lift cubes", str(len(sc.cubes))),
        ("scene grasps", str(len(pose))),
    ]
    return {
        "title": f"scene {scene}",
        "subtitle": f"benchmark {ds.benchmark_hash[:12]}, split {fmt.SPLITS[sc.split]}",
        "info": info,
        "notes": notes,
        "bounds": _bounds(obj_pts, 0.12),
        "layers": layers,
        "legend": legend,
    }


def _load_predictions(predictions, ds, tid: str):
    """(transforms (n,4,4) camera frame, scores (n,), widths or None, label) of one triplet."""
    if isinstance(predictions, (str, Path)):
        pred = read_predictions(predictions, dataset_hash=ds.benchmark_hash)
    elif isinstance(predictions, Predictions):
        pred = predictions
    elif isinstance(predictions, dict):
        T = np.asarray(predictions.get("transforms"), np.float64).reshape(-1, 4, 4)
        s = np.asarray(predictions.get("scores", np.ones(len(T))), np.float64).reshape(-1)
        if len(s) != len(T):
            raise InputError(f"predictions: {len(T)} transforms but {len(s)} scores")
        w = predictions.get("widths")
        return (
            T,
            s,
            (None if w is None else np.asarray(w, np.float64).reshape(-1)),
            str(predictions.get("method", "predictions")),
        )
    else:
        raise InputError(f"predictions must be a predictions file path, got {type(predictions).__name__}")
    try:
        i = list(pred.triplet_ids).index(tid)
    except ValueError:
        raise InputError(f"{pred.path}: triplet {tid!r} is not in its triplet_ids (split {pred.split!r})") from None
    sl = pred.of(i)
    w = None if pred.widths is None else np.asarray(pred.widths[sl])
    return np.asarray(pred.transforms[sl], np.float64), np.asarray(pred.scores[sl], np.float64), w, pred.method


def triplet_data(
    dataset,
    triplet_id,
    predictions=None,
    *,
    max_triangles: int = MAX_TRIANGLES,
    max_grasps: int = TRIPLET_GRASPS,
    max_predictions: int = MAX_PREDICTIONS,
) -> dict:
    """The viewer payload of a triplet (see :func:`triplet_page`)."""
    ds = as_dataset(dataset)
    t = _resolve_triplet(ds, triplet_id)
    T_wc = np.asarray(t.T_world_cam, np.float64)
    sc = ds.reader.scene(t.scene)
    layers, notes = scene_meshes(ds, sc, max_triangles, highlight=t.object)
    p = _to_world(T_wc, t.points)
    on = np.asarray(t.instance_labels, np.int64) == t.instance
    task_pts = on & has_task(t.task_mask, t.task)
    tc = task_color(t.task)
    oc = shade(object_color(t.object), 0.8)  # the target's colour, a little darker than its mesh
    layers += _triplet_cloud_layers(t, p, on, task_pts, oc, tc)
    layers.append(
        lines_layer("camera", "cameras", "camera", camera_segments(T_wc, t.intrinsics), CAMERA_COLOR, visible=False)
    )
    gt = np.asarray(t.gt_grasps, np.float64)
    layers += _triplet_grasp_layers(t, T_wc, gt, max_grasps)
    legend = [
        {"label": f"ground-truth grasps ({t.task})", "color": list(GT_COLOR)},
        {"label": f"task-oriented points ({t.task})", "color": list(tc)},
        {"label": f"target: object {t.object} ({t.category})", "color": list(oc)},
    ]
    info = _triplet_info(ds, t, on, task_pts, len(gt))
    verdicts = None
    if predictions is not None:
        pred = _prediction_layers(predictions, ds, t, T_wc, gt, max_predictions)
        layers += pred[0]
        legend += pred[1]
        info += pred[2]
        notes += pred[3]
        verdicts = pred[4]
    centre = p[on].mean(0) if on.any() else p.mean(0)
    eye = oblique_eye(centre, T_wc[:3, 3], p[on] if on.any() else p)
    return {
        "title": t.id,
        "subtitle": f"{t.category}, task {t.task}, split {t.split}",
        "info": info,
        "notes": notes,
        "bounds": _bounds([p[on]], 0.15),
        "camera": {"eye": eye.round(4).tolist(), "target": centre.round(4).tolist()},
        "layers": layers,
        "legend": legend,
        "point_size": 2,
        **({} if verdicts is None else {"verdicts": verdicts}),
    }


def _resolve_triplet(ds, triplet_id):
    """The triplet of ``triplet_id``: an id, an index, or an index written in digits (checked against the
    dataset's length)."""
    key = triplet_id
    if isinstance(key, str) and key.strip().isdigit():
        key = int(key)
    if isinstance(key, (int, np.integer)) and not 0 <= int(key) < len(ds):
        raise InputError(f"{ds.path}: triplet index {key} out of range [0, {len(ds)}) (TRIPLET_ID argument)")
    return ds[key]


def _triplet_cloud_layers(t, p: np.ndarray, on: np.ndarray, task_pts: np.ndarray, target_rgb, task_rgb) -> list:
    """Point layers of a triplet's cloud ``p`` (world frame): the rest of the scene (``~on``), the target's
    other points (``target_rgb``) and its task-oriented points ``task_pts`` (``task_rgb``)."""
    inst = np.asarray(t.instance_labels, np.int64)
    rest = ~on
    scene = points_layer(
        "cloud-rest", "cloud", f"scene ({int(rest.sum())} points)", p[rest], instance_colors(inst[rest], dim=0.55)
    )
    target = points_layer(
        "cloud-target",
        "cloud",
        f"target object ({int((on & ~task_pts).sum())} points)",
        p[on & ~task_pts],
        target_rgb,
        size=1.5,
    )
    target["swatch"] = list(target_rgb)
    task = points_layer(
        "cloud-task",
        "cloud",
        f"task-oriented points for {t.task} ({int(task_pts.sum())})",
        p[task_pts],
        task_rgb,
        size=2.0,
    )
    task["swatch"] = list(task_rgb)
    return [scene, target, task]


def _triplet_grasp_layers(t, T_wc: np.ndarray, gt: np.ndarray, max_grasps: int) -> list:
    """Line layers of a triplet's ground-truth task grasps ``gt`` and (hidden) all grasps of its target, at
    most ``max_grasps`` of each, in the world frame."""
    pick = _subsample(len(gt), max_grasps)
    layers = [
        lines_layer(
            "grasps-gt",
            "grasps",
            f"ground truth: {t.task} ({len(pick)} of {len(gt)})",
            grasp_segments(T_wc @ gt[pick] if len(pick) else np.zeros((0, 4, 4)), np.asarray(t.gt_widths)[pick]),
            GT_COLOR,
        )
    ]
    st = np.asarray(t.stable_grasps, np.float64)
    if len(st):
        sp = _subsample(len(st), max_grasps)
        layers.append(
            lines_layer(
                "grasps-stable",
                "grasps",
                f"all grasps of the target ({len(sp)} of {len(st)})",
                grasp_segments(T_wc @ st[sp], np.asarray(t.stable_widths)[sp]),
                STABLE_COLOR,
                visible=False,
            )
        )
    return layers


def _triplet_info(ds, t, on: np.ndarray, task_pts: np.ndarray, n_gt: int) -> list:
    """The triplet page's ``(name, value)`` info rows."""
    return [
        ("dataset", ds.path.name),
        ("benchmark hash", ds.benchmark_hash[:16]),
        ("triplet", t.id),
        ("index", str(t.index)),
        ("split", t.split),
        ("scene / view", f"{t.scene} / {t.view}"),
        ("target", f"object {t.object}, {t.category}"),
        ("task", t.task),
        ("target points", str(int(on.sum()))),
        ("task-oriented points", str(int(task_pts.sum()))),
        ("ground-truth grasps", str(n_gt)),
    ]


def _prediction_layers(predictions, ds, t, T_wc: np.ndarray, gt: np.ndarray, max_predictions: int) -> tuple:
    """``(layers, legend items, info rows, notes, verdict counts or None)`` of a triplet's top
    ``max_predictions`` predictions by score: one layer per physical verdict present (shown), and the
    same grasps split into those that match a ground-truth grasp of ``gt`` (the benchmark's match) and
    the others (hidden at first; shown when the verdicts cannot be computed)."""
    T, s, w, method = _load_predictions(predictions, ds, t.id)
    order = np.argsort(-s, kind="stable")[:max_predictions]
    T, s = T[order], s[order]
    w = None if w is None else w[order]
    try:
        v_layers, v_legend, counts = _verdict_layers(ds, t, T_wc, T, w)
        notes = []
    except (InputError, OSError, KeyError) as exc:  # a moved asset library: the match layers stay usable
        v_layers, v_legend, counts = [], [], None
        notes = [f"physical verdicts not shown: the scene's meshes could not be read ({exc})"]
    matched = match_matrix(T, gt).any(1) if len(T) else np.zeros(0, bool)
    layers, legend = list(v_layers), list(v_legend)
    for name, sel, col in (
        ("matching ground truth", matched, MATCHED_COLOR),
        ("not matching", ~matched, UNMATCHED_COLOR),
    ):
        layers.append(
            lines_layer(
                "pred-" + ("match" if col == MATCHED_COLOR else "miss"),
                "predictions",
                f"{name} ({int(sel.sum())})",
                grasp_segments(T_wc @ T[sel] if sel.any() else np.zeros((0, 4, 4)), None if w is None else w[sel]),
                col,
                visible=counts is None,
            )
        )
        legend.append({"label": f"prediction {name}", "color": list(col)})
    info = [
        ("predictions", f"{method}: top {len(T)} by score"),
        ("matched", f"{int(matched.sum())} of {len(T)}"),
        ("top-1 matches", "yes" if len(T) and matched[0] else "no"),
    ]
    if counts is not None:
        info.append(("physical verdict ok", f"{counts['ok']} of {len(T)}"))
    return layers, legend, info, notes, counts


def _verdict_layers(ds, t, T_wc: np.ndarray, T: np.ndarray, w) -> tuple:
    """``(layers, legend items, {verdict: count})`` of the drawn predictions ``T`` (n, 4, 4) T_cam_gripper:
    their physical verdicts (:func:`sixdtg.viz.grasp_verdicts.judge_drawn`), one line layer per verdict
    present in its colour (``VERDICT_COLORS``), named with its count."""
    reasons = judge_drawn(ds, t.index, T)
    layers, legend = [], []
    for reason, sel in verdict_groups(reasons):
        n = int(sel.sum())
        layers.append(
            lines_layer(
                f"verdict-{reason}",
                "verdicts",
                f"{reason} ({n})",
                grasp_segments(T_wc @ T[sel], None if w is None else w[sel]),
                verdict_color(reason),
            )
        )
        legend.append({"label": f"verdict {reason} ({n})", "color": list(verdict_color(reason))})
    return layers, legend, verdict_counts(reasons)


def oblique_eye(
    target: np.ndarray, camera: np.ndarray, points: np.ndarray, azimuth_deg: float = 40.0, elevation_deg: float = 40.0
) -> np.ndarray:
    """Where the triplet page's viewer starts: turned ``azimuth_deg`` about the vertical from the
    camera's side of the target and looking down at ``elevation_deg``, far enough that the target's
    points (and a margin) fill about half of the view."""
    d = np.asarray(camera, np.float64) - target
    az = math.atan2(d[1], d[0]) + math.radians(azimuth_deg)
    el = math.radians(elevation_deg)
    extent = float(np.linalg.norm(np.ptp(points, axis=0))) if len(points) else 0.2
    dist = max(0.6, 4.0 * extent)
    return target + dist * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])


def scene_page(dataset, scene: int, out, *, max_triangles: int = MAX_TRIANGLES, max_grasps: int = MAX_GRASPS) -> Path:
    """Write the interactive 3-D page of a scene (world frame) to ``out``; returns the path."""
    return write_page(scene_data(dataset, scene, max_triangles=max_triangles, max_grasps=max_grasps), out)


def triplet_page(
    dataset,
    triplet_id,
    out,
    predictions=None,
    *,
    max_triangles: int = MAX_TRIANGLES,
    max_grasps: int = TRIPLET_GRASPS,
    max_predictions: int = MAX_PREDICTIONS,
) -> Path:
    """Write the interactive 3-D page of a triplet (id or index) to ``out``; returns the path.

    ``predictions``: a predictions file (``docs/benchmark.md``; its dataset hash must be this dataset's),
    a read :class:`~sixdtg.benchmark.predictions.Predictions`, or a dict with ``transforms`` (n,4,4)
    ``T_cam_gripper`` and ``scores`` (n,). The top ``max_predictions`` by score are drawn, coloured by
    their physical verdict (a legend and a table count each verdict), and, hidden at first, by the match.
    """
    return write_page(
        triplet_data(
            dataset,
            triplet_id,
            predictions,
            max_triangles=max_triangles,
            max_grasps=max_grasps,
            max_predictions=max_predictions,
        ),
        out,
    )


# --- the HTML ------------------------------------------------------------------------------------

_CSS = """
* { box-sizing: border-box; }
html, body { margin: 0; height: 100%; font: 14px/1.4 system-ui, -apple-system, "Segoe UI", sans-serif; color: #222; }
#app { display: flex; height: 100vh; }
#view { flex: 1; min-width: 0; height: 100%; display: block; cursor: grab; background: #f6f7f9; }
aside { width: 320px; overflow-y: auto; padding: 12px 14px; border-left: 1px solid #ddd; background: #fff; }
h1 { font-size: 16px; margin: 0 0 2px; word-break: break-all; }
.sub { color: #666; margin: 0 0 10px; }
fieldset { border: 1px solid #e2e2e2; border-radius: 6px; margin: 0 0 8px; padding: 4px 8px 6px; }
legend { font-weight: 600; padding: 0 4px; }
.layer { margin: 2px 0; }
.swatch { display: inline-block; width: 12px; height: 12px; border-radius: 2px; margin: 0 6px -1px 2px; border: 1px solid rgba(0,0,0,.2); }
#legend { margin: 8px 0; font-size: 13px; }
dl { display: grid; grid-template-columns: auto 1fr; gap: 2px 8px; font-size: 12px; margin: 8px 0; }
dt { color: #666; } dd { margin: 0; word-break: break-word; }
.note { background: #fff6e0; border: 1px solid #f0d890; padding: 6px; border-radius: 4px; font-size: 12px; }
.help { color: #666; font-size: 12px; }
button { font: inherit; }
"""


def render_html(data: dict) -> str:
    """The complete page for a viewer payload (see :func:`scene_data`, :func:`triplet_data`)."""
    js = resources.files("sixdtg.viz").joinpath("viewer.js").read_text(encoding="utf-8")
    if "</script" in js.lower():  # pragma: no cover - a broken edit of viewer.js
        raise InputError("sixdtg/viz/viewer.js contains '</script' and cannot be inlined")
    payload = {k: v for k, v in data.items() if k not in ("info", "notes", "verdicts")}
    # "<" only occurs inside JSON strings, where \u003c means the same: nothing can close the script
    blob = json.dumps(payload, separators=(",", ":")).replace("<", "\\u003c")
    e = html.escape
    info = "".join(f"<dt>{e(str(k))}</dt><dd>{e(str(v))}</dd>" for k, v in data.get("info", []))
    notes = "".join(f'<p class="note">{e(str(n))}</p>' for n in data.get("notes", []))
    raw_title = str(data.get("title", "sixdtg"))
    title = e(raw_title)
    return (
        page_head(f"{raw_title} - sixdtg", _CSS)
        + f"""<body data-status="loading" data-errors="">
<script>{ERROR_HOOK}</script>
<div id="app">
<canvas id="view" aria-label="3-D view"></canvas>
<aside>
<h1>{title}</h1>
<p class="sub">{e(str(data.get("subtitle", "")))}</p>
{notes}
<div id="layers"></div>
<div id="legend"></div>{verdict_table(data.get("verdicts"))}
<p><button id="reset" type="button">Reset view</button>
<label>point size <input id="psize" type="range" min="1" max="8" step="0.5" value="2"></label></p>
<p class="help">Drag to orbit, right-drag or shift-drag to pan, wheel to zoom, double-click to reset.
World frame, z up, metres.</p>
<dl id="info">{info}</dl>
<p class="help" id="renderer"></p>
</aside>
</div>
<script type="application/json" id="sixdtg-data">{blob}</script>
<script>{js}</script>
</body>
</html>
"""
    )


def verdict_table(counts: dict | None) -> str:
    """The triplet page's table of how many drawn predictions got each physical verdict (every verdict,
    0 included, with its colour), or nothing without predictions (its styles are inline, so that a page
    without predictions is unchanged)."""
    if counts is None:
        return ""
    e = html.escape
    cell = ' style="padding:1px 10px 1px 0;text-align:left"'
    rows = "".join(
        f'<tr data-verdict="{e(r)}" data-count="{int(n)}"><td{cell}>'
        f'<span class="swatch" style="background:rgb{verdict_color(r)}"></span>{e(r)}</td>'
        f"<td{cell}>{int(n)}</td></tr>"
        for r, n in counts.items()
    )
    total = sum(int(n) for n in counts.values())
    return (
        f'<table id="verdicts" style="border-collapse:collapse;font-size:12px;margin:8px 0">'
        f'<caption style="text-align:left;color:#666">physical verdicts of the {total} drawn predictions</caption>'
        f"<thead><tr><th{cell}>verdict</th><th{cell}>grasps</th></tr></thead><tbody>{rows}</tbody></table>"
    )


def write_page(data: dict, out) -> Path:
    out = Path(out)
    if out.is_dir():
        raise InputError(f"{out}: is a folder; --out needs an HTML file name")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(render_html(data), encoding="utf-8")
    return out
