"""PNG figures of a dataset, its grasps and a scored submission (``sixdtg show``; ``docs/figures.md``).

3-D figures are drawn offscreen through :class:`sixdtg.render.Renderer` (pyrender with EGL or OSMesa,
the same backend choice as ``sixdtg render``), in two passes from one camera:

* **solids** (object meshes, lift cubes, the table): lit and shaded, 4x multisampled;
* **overlays** (gripper markers, camera frusta, point clouds): flat palette colours from pyrender's
  segmentation pass, so a marker or point has exactly its palette colour (no lighting, no blending).

The passes are composited by depth: an overlay shows wherever it is in front of the solids. The picture
is rendered at ``supersample`` times its size and box-filtered down (anti-aliasing); text is drawn with
Pillow. Every PNG carries the text chunk ``sixdtg:figure`` (its kind), and 3-D figures also
``sixdtg:camera``: JSON ``{"T_world_cam": 4x4 (OpenCV), "fx", "fy", "cx", "cy", "width", "height"}`` at
the PNG's size (:func:`read_camera`), so world points can be projected onto the picture.

Colours (RGB, 0-255) are module constants; :data:`TASK_COLORS` is indexed by task id (vocabulary order)
and is used by every figure that shows tasks.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from sixdtg import format as fmt
from sixdtg import gripper
from sixdtg.benchmark.leaderboard import metric_label
from sixdtg.errors import ConfigError, InputError
from sixdtg.render.camera import CV_TO_GL, Camera, Intrinsics
from sixdtg.vocab import count_task, has_task, vocabulary
from sixdtg.fileio import atomic_write
from sixdtg.viz.palette import TASK_COLORS  # noqa: F401  (re-exported: figures.TASK_COLORS)
from sixdtg.viz.palette import (BACKGROUND, CUBE_COLOR, FRUSTUM_COLOR, GT_COLOR, MATCHED_COLOR, NO_TASK_COLOR,
                                OVERALL_COLOR, TABLE_COLOR, TABLE_POINT_COLOR,
                                TEXT_COLOR, UNMATCHED_COLOR, object_color, shade, task_color)

DEFAULT_SIZE = (960, 720)
MAX_SIZE = 8192
DEFAULT_METRICS = ("success_rate@1", "success_rate@10", "precision", "success_rate@all", "coverage@all")
"""Metrics of :func:`task_bar_chart` unless ``metrics`` is given."""

_ZNEAR, _ZFAR = 0.01, 30.0
_VFOV_DEG = 40.0


# --- small helpers ---------------------------------------------------------------------------------

def parse_size(size) -> tuple[int, int]:
    """``(w, h)`` from a pair or a ``"WxH"`` string; InputError unless both are in 16..8192 pixels."""
    if isinstance(size, str):
        parts = size.lower().split("x")
        try:
            w, h = (int(p) for p in parts)
        except ValueError:
            raise InputError(f"size {size!r}: expected WxH in pixels, e.g. 960x720") from None
    else:
        try:
            w, h = (int(v) for v in size)
        except (TypeError, ValueError):
            raise InputError(f"size {size!r}: expected (width, height) in pixels") from None
    if not (16 <= w <= MAX_SIZE and 16 <= h <= MAX_SIZE):
        raise InputError(f"size {w}x{h}: width and height must be in [16, {MAX_SIZE}] pixels")
    return w, h


@functools.lru_cache(maxsize=16)
def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except (TypeError, ImportError, OSError):  # Pillow without FreeType: the fixed bitmap font
        return ImageFont.load_default()


def _text_size(draw, text: str, font) -> tuple[int, int]:
    l, t, r, b = draw.textbbox((0, 0), text, font=font)
    return r - l, b - t


def _legend(img, items, corner: str = "tr", scale: float = 1.0) -> None:
    """Draw a legend box of ``(label, rgb)`` items in a corner of a PIL image."""
    if not items:
        return
    from PIL import ImageDraw

    d = ImageDraw.Draw(img)
    font = _font(max(10, int(round(13 * scale))))
    sw = max(8, int(round(12 * scale)))
    pad, gap = int(6 * scale) + 2, int(4 * scale) + 2
    sizes = [_text_size(d, lab, font) for lab, _ in items]
    lh = max(sw, max(h for _, h in sizes)) + gap
    bw = pad * 2 + sw + gap + max(w for w, _ in sizes)
    bh = pad * 2 + lh * len(items) - gap
    W, H = img.size
    x0 = W - bw - 8 if corner[1] == "r" else 8
    y0 = 8 if corner[0] == "t" else H - bh - 8
    d.rectangle([x0, y0, x0 + bw, y0 + bh], fill=(255, 255, 255), outline=(160, 160, 160))
    for i, (lab, rgb) in enumerate(items):
        y = y0 + pad + i * lh
        d.rectangle([x0 + pad, y, x0 + pad + sw, y + sw], fill=tuple(int(c) for c in rgb))
        d.text((x0 + pad + sw + gap, y + sw / 2), lab, fill=TEXT_COLOR, font=font, anchor="lm")


def _caption(img, lines, scale: float = 1.0) -> None:
    from PIL import ImageDraw

    d = ImageDraw.Draw(img)
    font = _font(max(10, int(round(14 * scale))))
    y = 8
    for line in lines:
        d.text((10, y), line, fill=TEXT_COLOR, font=font, stroke_width=2, stroke_fill=(255, 255, 255))
        y += _text_size(d, line, font)[1] + 6


def _save(img, out, kind: str, camera: dict | None = None) -> Path:
    from PIL.PngImagePlugin import PngInfo

    out = Path(out)
    if out.parent and not out.parent.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
    info = PngInfo()
    info.add_text("sixdtg:format", f"{fmt.FIGURE_FORMAT} v{fmt.FIGURE_VERSION}")
    info.add_text("sixdtg:figure", kind)
    if camera is not None:
        info.add_text("sixdtg:camera", json.dumps(camera))
    with atomic_write(out, "wb") as fh:
        img.save(fh, format="PNG", pnginfo=info)
    return out


def read_camera(png) -> tuple[np.ndarray, np.ndarray]:
    """``(T_world_cam (4, 4) OpenCV, K (3, 3))`` of a 3-D figure, from its ``sixdtg:camera`` text chunk."""
    from PIL import Image

    with Image.open(png) as im:
        text = im.text.get("sixdtg:camera")
    if text is None:
        raise InputError(f"{png}: no sixdtg:camera text chunk (not a 3-D sixdtg figure)")
    c = json.loads(text)
    K = np.array([[c["fx"], 0.0, c["cx"]], [0.0, c["fy"], c["cy"]], [0.0, 0.0, 1.0]])
    return np.array(c["T_world_cam"], dtype=np.float64), K


def project(png_or_camera, points_world) -> np.ndarray:
    """(P, 2) pixel coordinates (u, v) of world points in a 3-D figure (pixel centres at +0.5): the
    renderer's own projection (:func:`sixdtg.render.world_to_pixels`) with the camera the PNG records."""
    from sixdtg.render import world_to_pixels

    T, K = read_camera(png_or_camera) if not isinstance(png_or_camera, tuple) else png_or_camera
    return world_to_pixels(points_world, T, K)


# --- cameras ---------------------------------------------------------------------------------------

def _direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Viewing direction (eye -> target) of a camera at this azimuth and elevation around the target."""
    az, el = np.radians(azimuth_deg), np.radians(np.clip(elevation_deg, -85.0, 85.0))
    return -np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def _az_el(forward: np.ndarray) -> tuple[float, float]:
    f = -np.asarray(forward, dtype=np.float64)
    f = f / np.linalg.norm(f)
    return float(np.degrees(np.arctan2(f[1], f[0]))), float(np.degrees(np.arcsin(np.clip(f[2], -1, 1))))


def _frame(points, forward, size, margin: float = 0.08, top: int = 0) -> Camera:
    """A camera looking along ``forward`` (world +z up in the image) that fits all ``points`` in the
    picture below its ``top`` pixel rows (kept for the caption)."""
    from sixdtg.render import look_at

    w, h = size[0], size[1] - top
    f = (h / 2) / math.tan(math.radians(_VFOV_DEG / 2))
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(1)]
    if len(pts) == 0:
        pts = np.zeros((1, 3))
    forward = np.asarray(forward, dtype=np.float64) / np.linalg.norm(forward)
    target = (pts.min(0) + pts.max(0)) / 2
    R = look_at(target - forward, target)[:3, :3]
    tx, ty = (w / 2) * (1 - margin) / f, (h / 2) * (1 - margin) / f
    for _ in range(3):  # fit, then re-centre the picture on the points' image extent
        q = (pts - target) @ R
        D = max(float(np.max(np.abs(q[:, 0]) / tx - q[:, 2])), float(np.max(np.abs(q[:, 1]) / ty - q[:, 2])),
                float(np.max(-q[:, 2])) + 0.05, 0.05)
        z = q[:, 2] + D
        u, v = q[:, 0] / z, q[:, 1] / z
        du, dv = (u.max() + u.min()) / 2, (v.max() + v.min()) / 2
        if abs(du) < 1e-3 * tx and abs(dv) < 1e-3 * ty:
            break
        target = target + D * (du * R[:, 0] + dv * R[:, 1])
    q = (pts - target) @ R
    D = max(float(np.max(np.abs(q[:, 0]) / tx - q[:, 2])), float(np.max(np.abs(q[:, 1]) / ty - q[:, 2])),
            float(np.max(-q[:, 2])) + 0.05, 0.05)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = target - D * forward
    return Camera(T, Intrinsics(f, f, w / 2, top + h / 2, w, h + top))


def _px(cam: Camera, point, pixels: float) -> float:
    """World length that spans ``pixels`` pixels at ``point`` in the figure."""
    z = float((np.asarray(point, np.float64) - cam.T_world_cam[:3, 3]) @ cam.T_world_cam[:3, 2])
    return pixels * max(z, 1e-3) / cam.fx


def _auto_point_size(cam: Camera, pts) -> float:
    """Point size (pixels) that about fills the image area the points cover."""
    uv = cam.project(pts)
    ok = np.isfinite(uv).all(1) & (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
    if not ok.any():
        return 3.0
    cells = np.unique(np.floor(uv[ok] / 8).astype(np.int64), axis=0)
    return float(np.clip(0.9 * math.sqrt(len(cells) * 64 / ok.sum()), 2.0, 6.0))


def _caption_rows(size) -> int:
    return int(round(34 * min(size) / 720))


# --- drawing ---------------------------------------------------------------------------------------

def _segments(segs, radius: float) -> trimesh.Trimesh:
    """Thin cylinders along (S, 2, 3) world segments, as one mesh."""
    parts = []
    for a, b in np.asarray(segs, dtype=np.float64).reshape(-1, 2, 3):
        if np.linalg.norm(b - a) > 1e-9:
            parts.append(trimesh.creation.cylinder(radius=radius, segment=np.stack([a, b]), sections=8))
    return trimesh.util.concatenate(parts) if parts else trimesh.Trimesh()


def _markers(T, widths, radius: float) -> trimesh.Trimesh:
    """Gripper markers (:func:`sixdtg.gripper.marker_mesh`) of grasps T (N, 4, 4), one mesh."""
    T = np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)
    if len(T) == 0:
        return trimesh.Trimesh()
    ws = gripper.pregrasp_opening(np.asarray(widths, dtype=np.float64).reshape(-1))
    return trimesh.util.concatenate([gripper.marker_mesh(t, float(w), radius=radius) for t, w in zip(T, ws)])


def _render(cam: Camera, solids, overlays, *, backend: str, supersample: int, point_size: float = 3.0):
    """Render solids ``(mesh, T_world_mesh, rgb)`` shaded and overlays ``(mesh or (P, 3) points, rgb)``
    flat; returns a PIL image of the camera's size."""
    from PIL import Image

    from sixdtg.render import GL_BACKENDS, Intrinsics, Renderer

    ss = int(supersample)
    if ss < 1 or ss > 4:
        raise InputError(f"supersample {supersample!r}: expected 1, 2, 3 or 4")
    W, H = cam.width * ss, cam.height * ss
    if max(W, H) > 16384:
        ss = 1
        W, H = cam.width, cam.height
    intr = Intrinsics(cam.fx * ss, cam.fy * ss, cam.cx * ss, cam.cy * ss, W, H)
    with Renderer(intr, backend) as r:
        if r.backend not in GL_BACKENDS:
            raise ConfigError(f"figures need a GL render backend (egl or osmesa); backend {backend!r} gave "
                              f"{r.backend!r} here (install the GL libraries named in docs/render.md)")
        pr, off = r.gl
        camera = pr.IntrinsicsCamera(intr.fx, intr.fy, intr.cx, intr.cy, znear=_ZNEAR, zfar=_ZFAR)
        pose = cam.T_world_cam @ CV_TO_GL
        # pass 1: lit solids
        scene = pr.Scene(bg_color=np.array([*BACKGROUND, 255]) / 255.0, ambient_light=(0.3, 0.3, 0.3))
        for mesh, T, rgb in solids:
            if len(mesh.faces) == 0:
                continue
            mat = pr.MetallicRoughnessMaterial(baseColorFactor=(*(np.asarray(rgb) / 255.0), 1.0), metallicFactor=0.0,
                                               roughnessFactor=0.9, doubleSided=True)
            scene.add(pr.Mesh.from_trimesh(_plain(mesh), material=mat, smooth=False), pose=np.asarray(T, np.float64))
        scene.add(camera, pose=pose)
        scene.add(pr.DirectionalLight(color=np.ones(3), intensity=1.6), pose=pose)
        top = np.eye(4)
        top[:3, :3] = trimesh.transformations.rotation_matrix(np.radians(-25), [1, 0, 0])[:3, :3]
        scene.add(pr.DirectionalLight(color=np.ones(3), intensity=0.9), pose=top)
        color, depth = off.render(scene)
        color = np.array(color[..., :3], dtype=np.uint8)
        depth = np.asarray(depth)
        # pass 2: flat overlays (segmentation pass: exact colours, depth at pixel centres)
        if overlays:
            scene2 = pr.Scene()
            seg = {}
            for geom, rgb in overlays:
                if isinstance(geom, trimesh.Trimesh):
                    if len(geom.faces) == 0:
                        continue
                    node = scene2.add(pr.Mesh.from_trimesh(_plain(geom), smooth=False))
                else:
                    p = np.asarray(geom, dtype=np.float32).reshape(-1, 3)
                    if len(p) == 0:
                        continue
                    node = scene2.add(pr.Mesh.from_points(p))
                seg[node] = tuple(int(c) for c in rgb)
            if seg:
                scene2.add(camera, pose=pose)
                off.point_size = float(point_size) * ss
                c2, d2 = off.render(scene2, flags=pr.RenderFlags.SEG, seg_node_map=seg)
                front = (d2 > 0) & ((depth <= 0) | (d2 <= depth * (1 + 1e-4) + 1e-5))
                color[front] = c2[..., :3][front]
    img = Image.fromarray(color)
    if ss > 1:
        img = img.resize((cam.width, cam.height), Image.Resampling.BOX)
    return img


def _plain(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh without colours or textures (materials come from the figure)."""
    return trimesh.Trimesh(vertices=np.asarray(mesh.vertices), faces=np.asarray(mesh.faces), process=False)


# --- dataset access --------------------------------------------------------------------------------

@dataclass
class _Store:
    path: Path
    reader: object  # sixdtg.reader.StoreReader
    scene_cfg: object
    ds: object  # Dataset, or None when the views are not rendered

    @property
    def attrs(self) -> dict:
        return self.reader.attrs


def _store(dataset) -> _Store:
    """The figure's view of a store: its reader (scenes must be complete) and, once rendered, its Dataset."""
    from sixdtg.dataset import Dataset, open_dataset
    from sixdtg.reader import StoreReader
    from sixdtg.scenes import SceneConfig

    if isinstance(dataset, Dataset):
        return _Store(dataset.path, dataset.reader, dataset.scene_cfg, dataset)
    reader = StoreReader(Path(dataset)).require("scenes")
    ds = open_dataset(reader.path) if reader.attrs.get("render_complete") else None
    return _Store(reader.path, reader, SceneConfig.from_dict(reader.scene_config), ds)


def _dataset(dataset):
    from sixdtg.dataset import Dataset, open_dataset

    return dataset if isinstance(dataset, Dataset) else open_dataset(dataset)


def _check_scene(st: _Store, scene) -> int:
    n = st.scene_cfg.n_scenes
    if isinstance(scene, bool) or not isinstance(scene, (int, np.integer)):
        raise InputError(f"{st.path}: scene must be an integer index, got {scene!r}")
    if not 0 <= int(scene) < n:
        raise InputError(f"{st.path}: scene {scene} out of range: the dataset has {n} scenes (0..{n - 1})")
    return int(scene)


@functools.lru_cache(maxsize=64)
def _asset_mesh(lib_path: str, asset_id: str) -> trimesh.Trimesh:
    from sixdtg.assets.library import AssetLibrary

    return AssetLibrary(lib_path)[asset_id].mesh


def _scene_objects(st: _Store, sc) -> list[tuple[trimesh.Trimesh, np.ndarray, int]]:
    """(mesh, T_world_obj, category id) of every object of a scene."""
    table = st.reader.assets
    lib = st.attrs.get("library", table.library)
    return [(_asset_mesh(str(lib), table.ids[o.asset]), np.asarray(o.pose, np.float64), int(table.category[o.asset]))
            for o in sc.objects]


def _box(ext) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=np.asarray(ext, dtype=np.float64))


def _outline(mesh: trimesh.Trimesh, T, n: int = 256) -> np.ndarray:
    """Up to ``n`` vertices of the mesh's convex hull in the world frame: its extent as seen from any
    side (the corners of its own bounding box, rotated, can stand far off a tilted object)."""
    v = np.asarray(mesh.convex_hull.vertices, np.float64)
    if len(v) > n:
        v = v[np.linspace(0, len(v) - 1, n).round().astype(np.int64)]
    return v @ np.asarray(T)[:3, :3].T + np.asarray(T)[:3, 3]


def _corners(mesh: trimesh.Trimesh, T) -> np.ndarray:
    b = np.asarray(mesh.bounds)
    c = np.array([[b[i, 0], b[j, 1], b[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    return c @ np.asarray(T)[:3, :3].T + np.asarray(T)[:3, 3]


# --- 1. the scene ----------------------------------------------------------------------------------

def scene_figure(dataset, scene: int, out, *, size=DEFAULT_SIZE, backend: str = "auto", azimuth_deg: float = -55.0,
                 elevation_deg: float = 38.0, frustum_depth: float = 0.2, legend: bool = True,
                 supersample: int = 2, frame_margin: float = 0.06) -> Path:
    """Overview of a scene: object k's mesh in ``object_color(k)``, lift cubes, the table, and the scene's
    camera frusta (its views ``scene * views_per_scene + k``), seen from an oblique camera that frames
    the objects and cubes with ``frame_margin`` metres of table around them (the cameras stand farther
    out: their frusta show where they enter the picture, each labelled beside its optical axis).

    ``dataset`` is a dataset path or :class:`sixdtg.dataset.Dataset`; a store whose views are not
    rendered yet is drawn without frusta. Returns the PNG path.
    """
    from sixdtg.render import Intrinsics
    from sixdtg.scenes import make_table

    size = parse_size(size)
    st = _store(dataset)
    scene = _check_scene(st, scene)
    voc = vocabulary()
    sc = st.reader.scene(scene)
    table = make_table(st.scene_cfg.table)
    solids = [(table.mesh, np.eye(4), TABLE_COLOR)]
    # the picture frames the objects and cubes with a border of table; the cameras stand farther out
    # and show as the parts of their frusta that enter the picture
    frame_pts = []
    for c in sc.cubes:
        solids.append((_box(c.extents), c.pose, CUBE_COLOR))
        frame_pts.append(_corners(_box(c.extents), c.pose))
    items = []
    for k, (mesh, T, cat) in enumerate(_scene_objects(st, sc)):
        solids.append((mesh, T, object_color(k)))
        frame_pts.append(_outline(mesh, T))
        items.append((f"object {k} ({voc.categories[cat]})", object_color(k)))
    tb = np.asarray(table.mesh.bounds)
    if frame_pts:  # each footprint on the table top, grown by the margin (not the objects' joint box)
        for c in list(frame_pts):
            foot = c.copy()
            foot[:, 2] = tb[1, 2]
            frame_pts += [foot + [dx, dy, 0.0] for dx, dy in ((frame_margin, 0), (-frame_margin, 0),
                                                               (0, frame_margin), (0, -frame_margin))]
    else:
        frame_pts = [np.array([[x, y, tb[1, 2]] for x in tb[:, 0] for y in tb[:, 1]])]
    overlays, cams = [], []
    if st.ds is not None:
        vps = st.ds.render_cfg.views_per_scene
        radius = 0.0035
        for k in range(vps):
            vi = scene * vps + k
            v = st.ds.view(vi)
            T_wc = np.asarray(v["T_world_cam"], np.float64)
            fx, fy, cx, cy, w, h = (float(x) for x in v["intrinsics"])
            intr = Intrinsics(fx, fy, cx, cy, int(w), int(h))
            c = T_wc[:3, 3]
            px = np.array([[0, 0], [intr.width, 0], [intr.width, intr.height], [0, intr.height]], np.float64)
            rays = np.stack([(px[:, 0] - cx) / fx, (px[:, 1] - cy) / fy, np.ones(4)], axis=1) * frustum_depth
            corners = rays @ T_wc[:3, :3].T + c
            segs = [(c, p) for p in corners] + [(corners[i], corners[(i + 1) % 4]) for i in range(4)]
            # a small triangle on the image's top edge marks "up"
            top = (corners[0] + corners[1]) / 2
            up = -T_wc[:3, 1] * 0.25 * np.linalg.norm(corners[1] - corners[0])
            segs += [(corners[0] * 0.7 + corners[1] * 0.3, top + up), (top + up, corners[0] * 0.3 + corners[1] * 0.7)]
            z = T_wc[:3, 2]
            if z[2] < -1e-6:  # the optical axis down to the table plane, thinner
                hit = c + z * (-c[2] / z[2])
                overlays.append((_segments([(c, hit)], radius * 0.45), FRUSTUM_COLOR))
            overlays.append((_segments(segs, radius), FRUSTUM_COLOR))
            cams.append((k, vi, c, hit if z[2] < -1e-6 else c + z * frustum_depth))
    forward = _direction(azimuth_deg, elevation_deg)
    cam = _frame(np.concatenate(frame_pts), forward, size, top=_caption_rows(size))
    img = _render(cam, solids, overlays, backend=backend, supersample=supersample)
    scale = min(size) / 720
    if cams:
        _label_cameras(img, cam, cams, scale)
    split = fmt.SPLITS[sc.split] if 0 <= sc.split < len(fmt.SPLITS) else str(sc.split)
    _caption(img, [f"scene {scene} ({split}): {_count(len(sc.objects), 'object')}, {_count(len(sc.cubes), 'lift cube')}, "
                   f"{len(st.reader.grasps(scene, names=('object',))['object'])} scene-level grasps"
                   + ("" if st.ds is not None else "; views not rendered")],
             scale)
    if legend:
        _legend(img, items + ([("lift cube", CUBE_COLOR)] if sc.cubes else []), "tr", scale)
    return _save(img, out, "scene", cam.to_json())


def _label_cameras(img, cam: Camera, cams: list, scale: float) -> None:
    """Write "v<k> (view <i>)" beside each camera of the scene figure, off its frustum: at the camera
    when it is in the picture, else where its optical axis enters the picture, shifted to the side of the
    axis (perpendicular to it in the image) by a few pixels, in a white box."""
    from PIL import ImageDraw

    d = ImageDraw.Draw(img)
    font = _font(max(10, int(round(14 * scale))))
    W, H = img.size
    top = _caption_rows((W, H)) + 4
    placed = []  # label boxes already drawn: a label that would overlap one moves on along its axis
    for k, vi, c, far in cams:
        a, b = cam.project(np.stack([c, far]))
        if not (np.isfinite(a).all() and np.isfinite(b).all()):
            continue
        inside = lambda q: 0 <= q[0] < W and top <= q[1] < H  # noqa: E731
        # candidate anchors: the camera when it is in the picture, else the points of its optical axis
        # (camera -> table) inside the picture, from where the axis enters it
        qs = a[None] + np.linspace(0.0, 1.0, 201)[:, None] * (b - a)[None]
        qs = [q for q in qs if 12 <= q[0] < W - 12 and top + 12 <= q[1] < H - 12]
        if inside(a):
            qs = [a] + qs
        if not qs:
            continue
        axis = (b - a) / max(1e-9, float(np.linalg.norm(b - a)))
        normal = np.array([-axis[1], axis[0]])
        label = f"v{k} (view {vi})"
        tw, th = _text_size(d, label, font)
        off = 10 * scale + 0.5 * (abs(normal[0]) * tw + abs(normal[1]) * th)
        for q in qs:
            x, y = q + normal * off
            x = float(np.clip(x, tw / 2 + 4, W - tw / 2 - 4))
            y = float(np.clip(y, top + th / 2 + 2, H - th / 2 - 4))
            box = (x - tw / 2 - 3, y - th / 2 - 2, x + tw / 2 + 3, y + th / 2 + 3)
            if not any(box[0] < o[2] and o[0] < box[2] and box[1] < o[3] and o[1] < box[3] for o in placed):
                break
        placed.append(box)
        d.rectangle([x - tw / 2 - 3, y - th / 2 - 2, x + tw / 2 + 3, y + th / 2 + 3], fill=(255, 255, 255),
                    outline=FRUSTUM_COLOR)
        d.text((x, y), label, fill=TEXT_COLOR, font=font, anchor="mm")


# --- 2. a view's point cloud -----------------------------------------------------------------------

def _resolve_view(ds, view_or_triplet):
    """(view index, Triplet or None) from a view index, a triplet id, a triplet index string or a Triplet."""
    from sixdtg.dataset import Triplet

    if isinstance(view_or_triplet, Triplet):
        return view_or_triplet.view, view_or_triplet
    if isinstance(view_or_triplet, (int, np.integer)) and not isinstance(view_or_triplet, bool):
        v = int(view_or_triplet)
    elif isinstance(view_or_triplet, str) and view_or_triplet.strip().isdigit():
        v = int(view_or_triplet)
    elif isinstance(view_or_triplet, str):
        t = ds[ds.index_of(view_or_triplet.strip())]
        return t.view, t
    else:
        raise InputError(f"expected a view index or a triplet id, got {view_or_triplet!r}")
    if not 0 <= v < ds.n_views:
        raise InputError(f"{ds.path}: view {v} out of range: the dataset has {ds.n_views} views (0..{ds.n_views - 1})")
    return v, None


def cloud_figure(dataset, view_or_triplet, out, color_by: str = "instance", *, task: str | None = None,
                 size=DEFAULT_SIZE, backend: str = "auto", yaw_deg: float = 25.0, pitch_deg: float = 10.0,
                 legend: bool = True, supersample: int = 2) -> Path:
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
    ds = _dataset(dataset)
    view, trip = _resolve_view(ds, view_or_triplet)
    if task is not None:
        voc.task_id(task)
        if color_by != "task":
            raise InputError(f"task {task!r} colours points only with color_by='task' (--color-by task); "
                             f"color_by={color_by!r} would ignore it")
        if trip is not None and task not in voc.tasks_of(trip.category):
            raise InputError(f"triplet {trip.id} is a {trip.category}, whose tasks are "
                             f"{', '.join(voc.tasks_of(trip.category))}; task {task!r} would colour nothing")
    if trip is not None and task is None:
        task = trip.task
    v = ds.view(view)
    T_wc = np.asarray(v["T_world_cam"], np.float64)
    pts = np.asarray(v["points"], np.float64) @ T_wc[:3, :3].T + T_wc[:3, 3]
    inst = np.asarray(v["instance"]).astype(np.int64)
    mask = np.asarray(v["task_mask"]).astype(np.int64)
    groups, items = [], []
    if color_by == "instance":
        s = _scene_of_view(ds, view)
        cats = ds.reader.assets.category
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
    else:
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
    az, el = _az_el(T_wc[:3, 2])
    forward = _direction(az + yaw_deg, el + pitch_deg)
    # frame the objects and cubes (a triplet: its target) with a border of table, else everything
    sel = (inst == trip.instance) if trip is not None else (inst > fmt.INSTANCE_TABLE)
    if sel.any() and trip is not None:  # the corners of the target's box grown by 6 cm
        lo, hi = pts[sel].min(0) - 0.06, pts[sel].max(0) + 0.06
        framed = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    elif sel.any():
        lo, hi = pts[sel].min(0) - 0.12, pts[sel].max(0) + 0.12
        framed = pts[np.all((pts >= lo) & (pts <= hi), axis=1) | sel]
    else:
        framed = pts
    cam = _frame(framed, forward, size, margin=0.03, top=_caption_rows(size))
    img = _render(cam, [], groups, backend=backend, supersample=supersample, point_size=_auto_point_size(cam, pts))
    scale = min(size) / 720
    head = f"view {view} (scene {view // ds.render_cfg.views_per_scene}): {len(pts)} points, by {color_by}"
    if trip is not None:
        head = f"triplet {trip.id} ({trip.category}, {trip.task}): {len(pts)} points, by {color_by}"
    elif task is not None and color_by == "task":
        head += f" ({task})"
    _caption(img, [head], scale)
    if legend:
        _legend(img, items, "tr", scale)
    return _save(img, out, "cloud", cam.to_json())


def _scene_of_view(ds, view: int):
    return ds.reader.scene(view // ds.render_cfg.views_per_scene)


# --- 3. one object's task grasps -------------------------------------------------------------------

def _count(n: int, noun: str) -> str:
    """``"1 lift cube"``, ``"3 lift cubes"``."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


GRASP_MARKERS = 30
"""Default markers of the grasps figure: about 30 show the task regions without burying the object."""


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


def grasps_figure(dataset, scene: int, object: int, out, *, tasks=None, size=DEFAULT_SIZE, backend: str = "auto",
                  max_markers: int = GRASP_MARKERS, seed: int = 0, azimuth_deg: float = -55.0, elevation_deg: float = 40.0,
                  marker_px: float = 2.5, legend: bool = True, supersample: int = 2) -> Path:
    """The scene-level task grasps of object ``object`` of scene ``scene`` as gripper markers coloured by
    task (``TASK_COLORS``), with the object mesh (and its lift cube and a patch of table).

    At most about ``max_markers`` markers (:func:`select_task_grasps`, seeded); ``tasks`` limits them to
    some of the category's tasks; markers are ``marker_px`` pixels thick at the object. Markers open to the contact width plus 1 cm a side
    (:func:`sixdtg.gripper.pregrasp_opening`).
    """
    size = parse_size(size)
    voc = vocabulary()
    st = _store(dataset)
    scene = _check_scene(st, scene)
    sc, g = st.reader.scene(scene), st.reader.grasps(scene)
    n = len(sc.objects)
    if isinstance(object, bool) or not isinstance(object, (int, np.integer)) or not 0 <= int(object) < n:
        raise InputError(f"{st.path}: scene {scene} has {n} objects (0..{n - 1}); got object {object!r}")
    k = int(object)
    mesh, T_wo, cat = _scene_objects(st, sc)[k]
    cname = voc.categories[cat]
    ctasks = [voc.task_id(t) for t in voc.tasks_of(cname)]
    if tasks is not None:
        tasks = [tasks] if isinstance(tasks, str) else list(tasks)
        want = []
        for t in tasks:
            tid = voc.task_id(t)
            if tid not in ctasks:
                raise InputError(f"task {t!r} is not a task of object {k} (a {cname}); its tasks: "
                                 f"{', '.join(voc.tasks_of(cname))}")
            want.append(tid)
        ctasks = want
    mine = np.nonzero(np.asarray(g["object"]) == k)[0]
    tmask = np.asarray(g["task_mask"])[mine]
    pairs = select_task_grasps(tmask, ctasks, max_markers, seed)
    poses = np.asarray(g["pose"], np.float64)[mine]
    widths = np.asarray(g["width"], np.float64)[mine]
    frame_pts = [_corners(mesh, T_wo)]
    shown = np.array([i for i, _ in pairs], dtype=np.int64)
    if len(shown):
        frame_pts += [poses[shown][:, :3, 3], gripper.to_grasp_point(poses[shown])[0]]
    cam = _frame(np.concatenate(frame_pts), _direction(azimuth_deg, elevation_deg), size, top=_caption_rows(size))
    radius = _px(cam, T_wo[:3, 3], marker_px / 2)
    overlays, items = [], []
    for t in sorted({t for _, t in pairs}):
        sel = np.array([i for i, tt in pairs if tt == t])
        overlays.append((_markers(poses[sel], widths[sel], radius), task_color(t)))
        items.append((f"{voc.tasks[t]} ({count_task(tmask, t)})",
                      task_color(t)))
    solids = [(mesh, T_wo, object_color(k))]
    cube = sc.objects[k].cube
    if 0 <= cube < len(sc.cubes):
        Tc, ext = sc.cubes[cube].pose, sc.cubes[cube].extents
        solids.append((_box(ext), Tc, CUBE_COLOR))
    c = _corners(mesh, T_wo)
    half = max(0.12, 0.75 * float(np.max(c[:, :2].max(0) - c[:, :2].min(0))))
    patch = trimesh.creation.box(extents=[2 * half, 2 * half, 0.01])
    Tp = np.eye(4)
    Tp[:2, 3] = (c[:, :2].max(0) + c[:, :2].min(0)) / 2
    Tp[2, 3] = -0.005
    solids.append((patch, Tp, TABLE_COLOR))
    img = _render(cam, solids, overlays, backend=backend, supersample=supersample)
    scale = min(size) / 720
    n_task = int(np.count_nonzero(tmask))
    _caption(img, [f"scene {scene}, object {k} ({cname}): {n_task} task grasps, {len(pairs)} shown"], scale)
    if legend:
        _legend(img, items, "tr", scale)
    return _save(img, out, "grasps", cam.to_json())


# --- 4. predictions against ground truth -----------------------------------------------------------

PREDICTION_FRAME_RADIUS = 0.5
"""Metres: the prediction figure frames every drawn prediction whose grasp point is this close to the
target (the caption counts the others)."""


def prediction_figure(dataset, predictions, triplet_id: str, out, *, size=DEFAULT_SIZE, backend: str = "auto",
                      max_markers: int = 200, max_gt: int = 150, seed: int = 0, yaw_deg: float = 15.0,
                      pitch_deg: float = 10.0, marker_px: float = 3.0, legend: bool = True,
                      supersample: int = 2) -> Path:
    """One triplet of a predictions file: its cloud (faint grey, the target darker), the predictions
    that match a ground-truth task grasp in ``MATCHED_COLOR``, the others in ``UNMATCHED_COLOR``, and the
    ground truth in ``GT_COLOR`` (thinner).

    Matching is the benchmark's own :func:`sixdtg.benchmark.metrics.match_matrix`. The file is validated
    against the dataset (:func:`sixdtg.benchmark.predictions.read_predictions`, content hash included).
    The ``max_markers`` best-scored predictions and ``max_gt`` ground-truth grasps (seeded) are drawn.
    """
    from sixdtg.benchmark import metrics as M
    from sixdtg.benchmark.predictions import read_predictions

    size = parse_size(size)
    ds = _dataset(dataset)
    if not isinstance(triplet_id, str):
        raise InputError(f"triplet id must be a string like s000012-v1-o3-cut, got {triplet_id!r}")
    t = ds[ds.index_of(triplet_id)]
    pred = read_predictions(predictions, dataset_hash=ds.benchmark_hash)
    try:
        j = pred.triplet_ids.index(t.id)
    except ValueError:
        raise InputError(f"{predictions}: no entry for triplet {t.id!r} (the file lists {len(pred.triplet_ids)} "
                         f"triplets of split {pred.split!r})") from None
    P = pred.transforms[pred.of(j)]
    S = pred.scores[pred.of(j)]
    Wd = pred.widths[pred.of(j)] if pred.widths is not None else np.full(len(P), np.nan)
    matched = M.match_matrix(P, t.gt_grasps).any(1) if len(P) else np.zeros(0, bool)
    order = np.argsort(-S, kind="stable")[:max_markers]
    T_wc = np.asarray(t.T_world_cam, np.float64)
    to_w = lambda X: T_wc @ np.asarray(X, np.float64)  # noqa: E731
    pts = np.asarray(t.points, np.float64) @ T_wc[:3, :3].T + T_wc[:3, 3]
    on = np.asarray(t.instance_labels) == t.instance
    gt_sel = np.arange(len(t.gt_grasps))
    if len(gt_sel) > max_gt:
        gt_sel = np.sort(np.random.default_rng(seed).choice(gt_sel, size=max_gt, replace=False))
    GT = to_w(t.gt_grasps[gt_sel]) if len(gt_sel) else np.zeros((0, 4, 4))
    PW = to_w(P[order]) if len(order) else np.zeros((0, 4, 4))
    m_sh = matched[order]
    target = pts[on] if on.any() else pts
    centre = np.median(target, axis=0)
    frame = [target, GT[:, :3, 3], gripper.to_grasp_point(GT)[0]] if len(GT) else [target]
    outside = 0
    if len(PW):  # every drawn prediction within FRAME_RADIUS of the target is in the picture
        gp = gripper.to_grasp_point(PW)[0]
        near = np.linalg.norm(gp - centre, axis=1) <= PREDICTION_FRAME_RADIUS
        outside = int((~near).sum())
        frame += [PW[near][:, :3, 3], gp[near], gripper.control_points(PW[near]).reshape(-1, 3)]
    az, el = _az_el(T_wc[:3, 2])
    rows = _caption_rows(size)
    cam = _frame(np.concatenate(frame), _direction(az + yaw_deg, el + pitch_deg), size, margin=0.06,
                 top=(3 if legend else 2) * rows)
    r = _px(cam, centre, marker_px / 2)
    # the cloud: each object in its own colour (the target darker, the others lighter), table and cubes grey
    inst = np.asarray(t.instance_labels, np.int64)
    overlays = [(pts[inst < 1], shade(TABLE_POINT_COLOR, 1.3)),
                (pts[(inst >= 1) & (inst < fmt.OBJECT_INSTANCE_BASE)], shade(CUBE_COLOR, 1.5))]
    for i in np.unique(inst[inst >= fmt.OBJECT_INSTANCE_BASE]):
        k = int(i) - fmt.OBJECT_INSTANCE_BASE
        overlays.append((pts[inst == i], shade(object_color(k), 0.8 if k == t.object else 1.5)))
    overlays.append((_markers(GT, t.gt_widths[gt_sel], 0.5 * r), GT_COLOR))
    overlays.append((_markers(PW[m_sh], Wd[order][m_sh], r), MATCHED_COLOR))
    overlays.append((_markers(PW[~m_sh], Wd[order][~m_sh], r), UNMATCHED_COLOR))
    img = _render(cam, [], overlays, backend=backend, supersample=supersample, point_size=_auto_point_size(cam, pts))
    scale = min(size) / 720
    nm = int(matched.sum())
    _caption(img, [f"{t.id} ({t.category}, {t.task}), {pred.method}",
                   f"{len(P)} predictions: {nm} matched, {len(P) - nm} unmatched"
                   + (f" (best {len(order)} by score drawn)" if len(order) < len(P) else "")
                   + (f", {outside} of them more than {PREDICTION_FRAME_RADIUS:g} m from the target" if outside else "")
                   + f"; {len(t.gt_grasps)} ground-truth grasps" + (f" ({len(gt_sel)} drawn)" if len(gt_sel) < len(t.gt_grasps) else "")],
             scale)
    if legend:  # a row under the caption, above the picture: it never covers a marker
        from PIL import ImageDraw

        d = ImageDraw.Draw(img)
        font = _font(max(10, int(round(13 * scale))))
        sw = max(8, int(round(12 * scale)))
        _legend_row(d, [("matched", MATCHED_COLOR), ("unmatched", UNMATCHED_COLOR), ("ground truth", GT_COLOR),
                        (f"target: object {t.object} ({t.category})", shade(object_color(t.object), 0.8))],
                    img.size[0], 2 * rows + (rows - sw) / 2, sw, scale, font)
    return _save(img, out, "prediction", cam.to_json())


# --- 5. per-task bar chart -------------------------------------------------------------------------

def _load_result(result) -> tuple[dict, str]:
    if isinstance(result, dict):
        return result, "result"
    path = Path(result)
    if not path.is_file():
        raise InputError(f"{path}: result file not found (write one with 'sixdtg score ... --out result.json')")
    try:
        return json.loads(path.read_text()), str(path)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not valid JSON ({exc})") from None


def _legend_row(d, items, W: int, ly: float, sw: int, s: float, font) -> None:
    """One centred row of (label, colour) swatches at height ``ly`` (swatch ``sw`` px, scale ``s``)."""
    widths = [sw + 6 + _text_size(d, lab, font)[0] + int(16 * s) for lab, _ in items]
    x = (W - sum(widths)) / 2
    for (lab, rgb), w in zip(items, widths):
        d.rectangle([x, ly, x + sw, ly + sw], fill=rgb)
        d.text((x + sw + 6, ly + sw / 2), lab, fill=TEXT_COLOR, font=font, anchor="lm")
        x += w


def _chart_frame(size, title: str, legend: list, what: str):
    """A bar chart's canvas: the title, a legend row under it and a 0-100 % axis with grid lines.
    Returns (image, its drawer, the scale, (label font, value font), (left, right, top, bottom) of the
    plot area)."""
    from PIL import Image, ImageDraw

    W, H = size
    s = min(W / 960, H / 720)
    img = Image.new("RGB", size, BACKGROUND)
    d = ImageDraw.Draw(img)
    f_title, f_lab, f_val = _font(max(10, int(17 * s))), _font(max(9, int(13 * s))), _font(max(8, int(11 * s)))
    d.text((W / 2, 10 * s), title, fill=TEXT_COLOR, font=f_title, anchor="mt")
    sw = max(8, int(12 * s))
    ly = 10 * s + _text_size(d, title, f_title)[1] + 12 * s
    _legend_row(d, legend, W, ly, sw, s, f_lab)
    left, right = int(70 * s), W - int(20 * s)
    top, bottom = int(ly + sw + 24 * s), H - int(60 * s)
    if bottom - top < 40:
        raise InputError(f"size {W}x{H} is too small for {what}")
    d.line([(left, top), (left, bottom), (right, bottom)], fill=TEXT_COLOR, width=max(1, int(s)))
    for pct in range(0, 101, 20):
        y = bottom - (bottom - top) * pct / 100
        if pct:
            d.line([(left + 1, y), (right, y)], fill=(225, 225, 225), width=1)
        d.line([(left - 5, y), (left, y)], fill=TEXT_COLOR, width=1)
        d.text((left - 8, y), f"{pct}", fill=TEXT_COLOR, font=f_lab, anchor="rm")
    return img, d, s, (f_lab, f_val), (left, right, top, bottom)


def task_bar_chart(result, out, *, metrics=None, size=DEFAULT_SIZE) -> Path:
    """Per-task bar chart of a score result (``sixdtg score --out result.json``, or its dict).

    One group of bars per metric (``DEFAULT_METRICS`` unless ``metrics``), one bar per task of
    ``breakdowns.task`` in ``TASK_COLORS`` (vocabulary order) plus the overall value in
    ``OVERALL_COLOR``; values in percent above the bars.
    """
    from PIL import Image, ImageDraw

    size = parse_size(size)
    res, where = _load_result(result)
    voc = vocabulary()
    try:
        per_task = res["breakdowns"]["task"]
    except (KeyError, TypeError):
        raise InputError(f"{where}: no field breakdowns.task (expected a result of 'sixdtg score')") from None
    if not isinstance(per_task, dict) or not per_task:
        raise InputError(f"{where}: breakdowns.task is empty; expected {{task: {{metric: value}}}}")
    overall = res.get("metrics", {}) if isinstance(res.get("metrics"), dict) else {}
    tasks = [t for t in voc.tasks if t in per_task]
    unknown = sorted(set(per_task) - set(voc.tasks))
    if unknown:
        raise InputError(f"{where}: breakdowns.task has unknown tasks {unknown}; valid tasks: {', '.join(voc.tasks)}")
    if metrics is None:
        first = per_task[tasks[0]]
        metrics = [m for m in DEFAULT_METRICS if m in first] or sorted(first)
    metrics = list(metrics)
    if not metrics:
        raise InputError(f"{where}: no metrics to draw")
    vals = np.zeros((len(metrics), len(tasks) + 1))
    for i, m in enumerate(metrics):
        for j, t in enumerate(tasks):
            v = per_task[t].get(m) if isinstance(per_task[t], dict) else None
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                have = ", ".join(sorted(per_task[t])) if isinstance(per_task[t], dict) else "nothing"
                raise InputError(f"{where}: breakdowns.task.{t}.{m} is {v!r}, expected a number in [0, 1] "
                                 f"(metrics there: {have})")
            vals[i, j] = v
        o = overall.get(m, {})
        o = o.get("mean") if isinstance(o, dict) else o
        vals[i, -1] = o if isinstance(o, (int, float)) and not isinstance(o, bool) else np.nan
    title = f"per-task scores: {res.get('method', '?')} on {res.get('split', '?')} ({res.get('n_triplets', '?')} triplets)"
    labels = [(t, task_color(t)) for t in tasks] + [("all tasks", OVERALL_COLOR)]
    img, d, s, (f_lab, f_val), (left, right, top, bottom) = _chart_frame(size, title, labels, "the bar chart")
    W, H = size
    ylab = Image.new("RGB", _text_size(d, "score (%)", f_lab), BACKGROUND)
    ImageDraw.Draw(ylab).text((0, 0), "score (%)", fill=TEXT_COLOR, font=f_lab, anchor="lt")
    ylab = ylab.rotate(90, expand=True)
    img.paste(ylab, (int(8 * s), int((top + bottom) / 2 - ylab.size[1] / 2)))
    # bars
    n_bars = len(tasks) + 1
    group = (right - left) / len(metrics)
    slot = group * 0.86 / n_bars
    bar = max(1.0, slot * 0.82)
    for i, m in enumerate(metrics):
        g0 = left + i * group + group * 0.07
        for j in range(n_bars):
            v = vals[i, j]
            x0 = g0 + j * slot + (slot - bar) / 2
            rgb = task_color(tasks[j]) if j < len(tasks) else OVERALL_COLOR
            if not np.isfinite(v):
                continue
            y = bottom - (bottom - top) * float(np.clip(v, 0, 1))
            d.rectangle([x0, min(y, bottom - 1), x0 + bar, bottom - 1], fill=rgb)
            txt = f"{100 * v:.0f}" if v >= 0.1 or v == 0 else f"{100 * v:.1f}"
            tw = _text_size(d, txt, f_val)[0]
            if tw <= slot + 2:
                d.text((x0 + bar / 2, y - 2), txt, fill=TEXT_COLOR, font=f_val, anchor="mb")
            else:  # too narrow: write the value upwards
                t_img = Image.new("RGB", (tw + 2, _text_size(d, txt, f_val)[1] + 4), BACKGROUND)
                ImageDraw.Draw(t_img).text((1, 1), txt, fill=TEXT_COLOR, font=f_val, anchor="lt")
                t_img = t_img.rotate(90, expand=True)
                img.paste(t_img, (int(x0 + bar / 2 - t_img.size[0] / 2), int(y - 2 - t_img.size[1])))
        d.text((left + (i + 0.5) * group, bottom + 8 * s), metric_label(m), fill=TEXT_COLOR, font=f_lab, anchor="mt")
    return _save(img, out, "chart")


METHOD_COLORS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
                 (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207))
"""One colour per method in :func:`methods_chart` (tab10, in the order the results are given)."""


def _result_metric(res: dict, m: str, where: str):
    """(mean, (lo, hi) or None) of metric ``m`` of a score result; (None, None) when it lacks it."""
    v = res.get("metrics", {}).get(m) if isinstance(res.get("metrics"), dict) else None
    if v is None:
        return None, None
    if not isinstance(v, dict) or not isinstance(v.get("mean"), (int, float)) or isinstance(v.get("mean"), bool):
        raise InputError(f"{where}: metrics.{m} is {v!r}, expected {{'mean': number, 'ci95': [lo, hi]}}")
    ci = v.get("ci95")
    ok = isinstance(ci, (list, tuple)) and len(ci) == 2 and all(isinstance(c, (int, float)) for c in ci)
    return float(v["mean"]), (tuple(float(c) for c in ci) if ok else None)


def methods_chart(results, out, *, metrics=None, size=DEFAULT_SIZE) -> Path:
    """Several score results side by side: one group of bars per metric (``DEFAULT_METRICS`` of the
    result's track unless ``metrics``), one bar per result in ``METHOD_COLORS``, with its 95% bootstrap
    interval as a whisker and the value in percent above it; metrics under their human names
    (:func:`sixdtg.benchmark.leaderboard.metric_label`). ``results``: result JSON paths or dicts
    (``sixdtg score ... --out result.json``), all of one track."""
    size = parse_size(size)
    loaded = [_load_result(r) for r in results]
    if not loaded:
        raise InputError("methods_chart: no result given")
    tracks = {r.get("track", "one-stage") for r, _ in loaded}
    if len(tracks) > 1:
        raise InputError(f"results of both tracks given ({', '.join(w for _, w in loaded)}): their metrics differ; "
                         "chart one track at a time")
    if metrics is None:
        have = set.intersection(*[set(r.get("metrics", {})) for r, _ in loaded])
        metrics = [m for m in DEFAULT_METRICS if m in have] or sorted(have)
    metrics = list(metrics)
    if not metrics:
        raise InputError("methods_chart: the results share no metric")
    vals = [[_result_metric(r, m, w) for m in metrics] for r, w in loaded]
    names = []
    for r, w in loaded:
        n = str(r.get("method") or Path(w).stem)
        names.append(n if n not in names else f"{n} ({Path(w).name})")
    splits = sorted({str(r.get("split", "?")) for r, _ in loaded})
    title = f"{len(loaded)} methods on {', '.join(splits)} (bars: mean; whiskers: 95% bootstrap interval)"
    img, d, s, (f_lab, f_val), (left, right, top, bottom) = _chart_frame(
        size, title, [(n, METHOD_COLORS[i % len(METHOD_COLORS)]) for i, n in enumerate(names)], "the chart")
    group = (right - left) / len(metrics)
    slot = group * 0.86 / len(loaded)
    bar = max(1.0, slot * 0.78)
    to_y = lambda v: bottom - (bottom - top) * float(np.clip(v, 0, 1))  # noqa: E731
    for i, m in enumerate(metrics):
        g0 = left + i * group + group * 0.07
        for j in range(len(loaded)):
            mean, ci = vals[j][i]
            if mean is None:
                continue
            x0 = g0 + j * slot + (slot - bar) / 2
            d.rectangle([x0, min(to_y(mean), bottom - 1), x0 + bar, bottom - 1], fill=METHOD_COLORS[j % len(METHOD_COLORS)])
            y_text = to_y(mean)
            if ci is not None:
                xc, cap = x0 + bar / 2, max(2.0, bar / 4)
                d.line([(xc, to_y(ci[0])), (xc, to_y(ci[1]))], fill=TEXT_COLOR, width=max(1, int(s)))
                for c in ci:
                    d.line([(xc - cap, to_y(c)), (xc + cap, to_y(c))], fill=TEXT_COLOR, width=max(1, int(s)))
                y_text = min(y_text, to_y(ci[1]))
            txt = f"{100 * mean:.1f}"
            if _text_size(d, txt, f_val)[0] <= slot + 2:
                d.text((x0 + bar / 2, y_text - 3), txt, fill=TEXT_COLOR, font=f_val, anchor="mb")
        d.text((left + (i + 0.5) * group, bottom + 8 * s), metric_label(m), fill=TEXT_COLOR, font=f_lab, anchor="mt")
    return _save(img, out, "chart")


# --- 6. the benchmark's match tolerance and closing region -----------------------------------------

STRICT_COLOR = (235, 160, 0)
"""The strict tolerance (1.5 cm / 15 deg) in the tolerance figure."""
BOX_COLOR = (40, 40, 40)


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
    from scipy.spatial.transform import Rotation

    p = gripper.to_grasp_point(T)[0][0]
    out = T.copy()
    out[:3, :3] = Rotation.from_rotvec(np.radians(deg) * np.asarray(axis, np.float64)).as_matrix() @ T[:3, :3]
    out[:3, 3] = p + dist * np.asarray(direction, np.float64) - gripper.GRIPPER_DEPTH * out[:3, 2]
    return out


def tolerance_figure(dataset, triplet, out, *, size=DEFAULT_SIZE, backend: str = "auto", azimuth_deg: float = -55.0,
                     elevation_deg: float = 35.0, marker_px: float = 2.5, supersample: int = 2) -> Path:
    """The one-stage track's geometry over a real object: one ground-truth task grasp of a triplet (grey)
    with its closing-region box (the coverage test's box between the fingers, black wire), the target's
    task-oriented points for the task (task colour; the asset's surface sample), rings of the match
    distance around the grasp point (3 cm green, strict 1.5 cm blue) and four moved copies of the grasp:
    2.9 cm / 29 deg (matches, green), 1.4 cm / 14 deg (matches strictly, blue), 3.1 cm and 31 deg (no
    match, red). ``triplet``: an id or an index; the grasp shown is the ground-truth grasp nearest the
    centre of the task points."""
    from sixdtg.benchmark import metrics as M
    from sixdtg.benchmark.truth import GroundTruth, ground_truth_object_frame

    size = parse_size(size)
    ds = _dataset(dataset)
    i = ds.index_of(triplet) if isinstance(triplet, str) else int(triplet)
    if not 0 <= i < len(ds):
        raise InputError(f"{ds.path}: triplet index {i} out of range [0, {len(ds)})")
    ctx = GroundTruth(ds)
    gt, pts, _ = ground_truth_object_frame(ctx, i)
    t = ds.table
    sc = ctx.scene(int(t["scene_index"][i]))
    k = int(t["object"][i])
    T_wo = sc["pose"][k]
    st = _store(ds.path)
    mesh, _, cat = _scene_objects(st, _scene_struct(st, int(t["scene_index"][i])))[k]
    gt_w = T_wo @ gt
    pts_w = pts @ T_wo[:3, :3].T + T_wo[:3, 3]
    centre = pts_w.mean(0) if len(pts_w) else T_wo[:3, 3]
    g = gt_w[int(np.argmin(np.linalg.norm(gripper.to_grasp_point(gt_w)[0] - centre, axis=1)))]
    p = gripper.to_grasp_point(g)[0][0]
    view = _direction(azimuth_deg, elevation_deg)
    side = np.cross(view, g[:3, 2])
    side = side / np.linalg.norm(side) if np.linalg.norm(side) > 1e-6 else g[:3, 0]
    examples = [(2.9e-2, 29.0, MATCHED_COLOR), (1.4e-2, 14.0, STRICT_COLOR), (3.1e-2, 0.0, UNMATCHED_COLOR),
                (0.0, 31.0, UNMATCHED_COLOR)]
    moved = [(moved_grasp(g, d, a, side if j % 2 == 0 else -side, view), col) for j, (d, a, col) in enumerate(examples)]
    for T, col in moved:  # the colours state the scorer's verdict: check that it agrees
        hit = M.matched(T[None], g[None])
        want = {MATCHED_COLOR: hit[""][0] and not hit["strict_"][0], STRICT_COLOR: hit["strict_"][0],
                UNMATCHED_COLOR: not hit[""][0]}[col]
        if not want:
            raise InputError("tolerance_figure: an example grasp disagrees with the scorer's match")
    frame_pts = np.concatenate([_corners(mesh, T_wo), gripper.control_points(np.stack([g] + [T for T, _ in moved])).reshape(-1, 3),
                                p + M.TH_DIST * np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1.0]])])
    cam = _frame(frame_pts, view, size, top=_caption_rows(size))
    radius = _px(cam, p, marker_px / 2)
    overlays = [(_markers(g[None], [np.nan], radius * 1.4), GT_COLOR),
                (_segments(_box_edges(g, M.CLOSING_BOX[0], M.CLOSING_BOX[1]), radius * 0.8), BOX_COLOR),
                (_segments(_ring(p, view, M.TH_DIST), radius * 0.6), MATCHED_COLOR),
                (_segments(_ring(p, view, M.STRICT_DIST), radius * 0.6), STRICT_COLOR)]
    for col in (MATCHED_COLOR, STRICT_COLOR, UNMATCHED_COLOR):
        Ts = [T for T, c in moved if c == col]
        overlays.append((_markers(np.stack(Ts), [np.nan] * len(Ts), radius), col))
    if len(pts_w):
        overlays.append((pts_w, task_color(int(t["task"][i]))))
    img = _render(cam, [(mesh, T_wo, object_color(k))], overlays, backend=backend, supersample=supersample,
                  point_size=3.0)
    scale = min(size) / 720
    voc = vocabulary()
    _caption(img, [f"{ds.ids[i]}: match tolerance and closing region",
                   f"box |x| <= {M.CLOSING_BOX[1][0]:.4f}, |y| <= {M.CLOSING_BOX[1][1]:.4f}, "
                   f"{M.CLOSING_BOX[0][2]:.4f} <= z <= {M.CLOSING_BOX[1][2]:.4f} m (gripper frame)"], scale)
    _legend(img, [("ground-truth grasp", GT_COLOR), ("closing region", BOX_COLOR),
                  ("3 cm / 30 deg: 2.9 cm, 29 deg matches", MATCHED_COLOR),
                  ("1.5 cm / 15 deg (strict): 1.4 cm, 14 deg", STRICT_COLOR),
                  ("3.1 cm or 31 deg: no match", UNMATCHED_COLOR),
                  (f"task points ({voc.tasks[int(t['task'][i])]})", task_color(int(t["task"][i])))], "tr", scale)
    return _save(img, out, "tolerance", cam.to_json())


def _scene_struct(st, scene: int):
    return st.reader.scene(scene)


# --- 6. training curves ----------------------------------------------------------------------------

LOSS_COLOR = (40, 90, 200)
"""Training loss per step (thin) and its moving average (thick)."""
VAL_LOSS_COLOR = (230, 120, 0)
"""Validation loss, one marker per validation."""
CURVE_METRIC_COLORS: tuple[tuple[int, int, int], ...] = ((200, 30, 120), (20, 150, 90), (120, 60, 200), (150, 110, 20))
"""Validation metrics (in the order the history lists them, loss excluded), cycled."""
HISTORY_FORMAT = fmt.HISTORY_FORMAT
"""The ``format`` of a training history (written by :func:`sixdtg.baselines.train.train`)."""


def _load_history(history) -> tuple[dict, str]:
    if isinstance(history, dict):
        h, where = history, "history"
    else:
        path = Path(history)
        if not path.is_file():
            raise InputError(f"{path}: training history not found (training writes NAME.history.json beside NAME.pt)")
        try:
            h, where = json.loads(path.read_text()), str(path)
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise InputError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(h, dict) or h.get("format") != HISTORY_FORMAT:
        raise InputError(f"{where}: not a training history (field 'format' should be '{HISTORY_FORMAT}')")
    loss = h.get("loss")
    if not isinstance(loss, dict) or not isinstance(loss.get("step"), list) or not isinstance(loss.get("total"), list) \
            or len(loss["step"]) != len(loss["total"]):
        raise InputError(f"{where}: field loss should hold equally long lists 'step' and 'total'")
    if not isinstance(h.get("val", []), list):
        raise InputError(f"{where}: field val should be a list of {{step, loss, metric: value}}")
    return h, where


def _polyline(d, xs, ys, to_px, rgb, width: int) -> None:
    pts = [to_px(x, y) for x, y in zip(xs, ys) if y is not None and math.isfinite(y)]
    if len(pts) >= 2:
        d.line(pts, fill=rgb, width=width, joint="curve")
    for p in pts if len(pts) < 2 else []:
        d.ellipse([p[0] - width, p[1] - width, p[0] + width, p[1] + width], fill=rgb)


def training_curve(history, out, *, size=DEFAULT_SIZE, legend: bool = True) -> Path:
    """Loss and validation metrics of one training run against step, as a PNG.

    ``history``: a ``NAME.history.json`` file (or its dict). Top panel: the training loss of every step
    in ``LOSS_COLOR`` (thin) with its moving average (thick) and the validation loss as markers in
    ``VAL_LOSS_COLOR``, on a log scale; bottom panel: each validation metric in percent, in
    ``CURVE_METRIC_COLORS``. Both panels share the step axis.
    """
    from PIL import Image, ImageDraw

    size = parse_size(size)
    h, where = _load_history(history)
    steps = [float(s) for s in h["loss"]["step"]]
    total = [float(v) for v in h["loss"]["total"]]
    val = [v for v in h.get("val", []) if isinstance(v, dict) and isinstance(v.get("step"), (int, float))]
    names = [m for m in (h.get("validation", {}) or {}).get("metrics", []) if m != "loss"]
    names = names or sorted({k for v in val for k in v if k not in ("step", "loss")})
    if not steps and not val:
        raise InputError(f"{where}: the history has no steps to draw")
    W, H = size
    s = min(W / 960, H / 720)
    img = Image.new("RGB", size, BACKGROUND)
    d = ImageDraw.Draw(img)
    f_title, f_lab = _font(max(10, int(17 * s))), _font(max(9, int(13 * s)))
    cfg = h.get("train_config", {}) or {}
    title = f"{h.get('method', '?')}: seed {cfg.get('seed', '?')}, batch {cfg.get('batch_size', '?')}, {len(steps)} steps"
    d.text((W / 2, 8 * s), title, fill=TEXT_COLOR, font=f_title, anchor="mt")
    left, right = int(80 * s), W - int(24 * s)
    top = int(8 * s + _text_size(d, title, f_title)[1] + 34 * s)
    bottom = H - int(44 * s)
    mid = (top + bottom) // 2
    if bottom - top < 80 or right - left < 80:
        raise InputError(f"size {W}x{H} is too small for the training curve")
    panels = ((top, mid - int(14 * s)), (mid + int(14 * s), bottom))
    x_max = max([steps[-1] if steps else 1.0] + [float(v["step"]) for v in val])

    def xpx(x):
        return left + (right - left) * x / max(x_max, 1.0)

    for y0, y1 in panels:
        d.line([(left, y0), (left, y1), (right, y1)], fill=TEXT_COLOR, width=max(1, int(s)))
    for k in range(6):  # step ticks under the lower panel
        x = x_max * k / 5
        d.line([(xpx(x), bottom), (xpx(x), bottom + 5)], fill=TEXT_COLOR, width=1)
        d.text((xpx(x), bottom + 8 * s), f"{x:.0f}", fill=TEXT_COLOR, font=f_lab, anchor="mt")
    d.text((right, bottom + 24 * s), "step", fill=TEXT_COLOR, font=f_lab, anchor="rt")
    # loss panel, log scale
    y0, y1 = panels[0]
    val_loss = [(float(v["step"]), float(v["loss"])) for v in val if isinstance(v.get("loss"), (int, float))]
    pos = [v for v in total + [l for _, l in val_loss] if v > 0 and math.isfinite(v)]
    if pos:
        lo, hi = math.log10(min(pos)), math.log10(max(pos))
        lo, hi = (lo - 0.05, hi + 0.05) if hi - lo > 1e-6 else (lo - 0.5, hi + 0.5)

        def lpx(x, y):
            return xpx(x), y1 - (y1 - y0) * (math.log10(y) - lo) / (hi - lo)

        for k in range(math.floor(lo), math.ceil(hi) + 1):
            for m in (1, 2, 5):
                v = m * 10.0 ** k
                if lo <= math.log10(v) <= hi:
                    yy = lpx(0, v)[1]
                    d.line([(left + 1, yy), (right, yy)], fill=(228, 228, 228), width=1)
                    d.text((left - 6, yy), f"{v:g}", fill=TEXT_COLOR, font=f_lab, anchor="rm")
        ok = [(x, y) for x, y in zip(steps, total) if y > 0 and math.isfinite(y)]
        _polyline(d, [x for x, _ in ok], [y for _, y in ok], lpx, LOSS_COLOR, 1)
        win = max(1, len(ok) // 50)
        ys = np.array([y for _, y in ok])
        if len(ys):
            smooth = np.convolve(ys, np.ones(win) / win, mode="valid")
            _polyline(d, [ok[i + win - 1][0] for i in range(len(smooth))], list(smooth), lpx, LOSS_COLOR, max(2, int(3 * s)))
        r = max(3, int(4 * s))
        for x, y in val_loss:
            if y > 0:
                px, py = lpx(x, y)
                d.ellipse([px - r, py - r, px + r, py + r], fill=VAL_LOSS_COLOR)
    d.text((left + 8, y0 + 4), "loss (log scale)", fill=TEXT_COLOR, font=f_lab, anchor="lt")
    # validation metrics panel, percent
    y0, y1 = panels[1]
    for pct in range(0, 101, 25):
        yy = y1 - (y1 - y0) * pct / 100
        if pct:
            d.line([(left + 1, yy), (right, yy)], fill=(228, 228, 228), width=1)
        d.text((left - 6, yy), f"{pct}%", fill=TEXT_COLOR, font=f_lab, anchor="rm")

    def mpx(x, y):
        return xpx(x), y1 - (y1 - y0) * float(np.clip(y, 0, 1))

    for i, name in enumerate(names):
        pts = [(float(v["step"]), v.get(name)) for v in val]
        pts = [(x, float(y)) for x, y in pts if isinstance(y, (int, float)) and not isinstance(y, bool)]
        _polyline(d, [x for x, _ in pts], [y for _, y in pts], mpx, CURVE_METRIC_COLORS[i % len(CURVE_METRIC_COLORS)],
                  max(2, int(3 * s)))
    if not val:
        d.text(((left + right) / 2, (y0 + y1) / 2), "no validation recorded", fill=TEXT_COLOR, font=f_lab, anchor="mm")
    how = (h.get("validation", {}) or {}).get("how")
    d.text((left + 8, y0 + 4), "validation" + (f" ({how})" if how else ""), fill=TEXT_COLOR, font=f_lab, anchor="lt")
    if not legend:
        return _save(img, out, "curve")
    # legend row under the title
    items = [("train loss", LOSS_COLOR), ("val loss", VAL_LOSS_COLOR)]
    items += [(metric_label(n), CURVE_METRIC_COLORS[i % len(CURVE_METRIC_COLORS)]) for i, n in enumerate(names)]
    _legend_row(d, items, W, 8 * s + _text_size(d, title, f_title)[1] + 10 * s, max(8, int(12 * s)), s, f_lab)
    return _save(img, out, "curve")
