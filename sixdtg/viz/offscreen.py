"""The offscreen 3-D drawing of the figures: cameras framed on what a figure shows, the camera a PNG
records, meshes of segments and gripper markers, and the two-pass render.

3-D figures are drawn offscreen through :class:`sixdtg.render.Renderer` (pyrender with EGL or OSMesa,
the same backend choice as ``sixdtg render``), in two passes from one camera (:func:`render`):

* **solids** (object meshes, lift cubes, the table): lit and shaded, 4x multisampled;
* **overlays** (gripper markers, camera frusta, point clouds): flat palette colours from pyrender's
  segmentation pass, so a marker or point has exactly its palette colour (no lighting, no blending).

The passes are composited by depth: an overlay shows wherever it is in front of the solids. The picture
is rendered at ``supersample`` times its size and box-filtered down (anti-aliasing). A 3-D figure's PNG
carries the text chunk ``sixdtg:camera``: JSON ``{"T_world_cam": 4x4 (OpenCV), "fx", "fy", "cx", "cy",
"width", "height"}`` at the PNG's size (:func:`read_camera`), so world points can be projected onto the
picture (:func:`project`).
"""

from __future__ import annotations

import json
import math

import numpy as np
import trimesh
from PIL import Image

from sixdtg import gripper
from sixdtg.errors import ConfigError, InputError
from sixdtg.render import CV_TO_GL, GL_BACKENDS, Camera, Intrinsics, Renderer, look_at, world_to_pixels
from sixdtg.viz.palette import BACKGROUND

_ZNEAR, _ZFAR = 0.01, 30.0
_VFOV_DEG = 40.0


# --- the camera a PNG records ----------------------------------------------------------------------


def read_camera(png) -> tuple[np.ndarray, np.ndarray]:
    """``(T_world_cam (4, 4) OpenCV, K (3, 3))`` of a 3-D figure, from its ``sixdtg:camera`` text chunk."""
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
    T, K = read_camera(png_or_camera) if not isinstance(png_or_camera, tuple) else png_or_camera
    return world_to_pixels(points_world, T, K)


# --- cameras ---------------------------------------------------------------------------------------


def view_direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """Viewing direction (eye -> target) of a camera at this azimuth and elevation around the target."""
    az, el = np.radians(azimuth_deg), np.radians(np.clip(elevation_deg, -85.0, 85.0))
    return -np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])


def azimuth_elevation(forward: np.ndarray) -> tuple[float, float]:
    """``(azimuth, elevation)`` in degrees of a camera looking along ``forward`` (:func:`view_direction`'s
    inverse)."""
    f = -np.asarray(forward, dtype=np.float64)
    f = f / np.linalg.norm(f)
    return float(np.degrees(np.arctan2(f[1], f[0]))), float(np.degrees(np.arcsin(np.clip(f[2], -1, 1))))


def _fit_distance(q: np.ndarray, tx: float, ty: float) -> float:
    """Distance back along the optical axis at which points ``q`` (camera-aligned, about the target) fit
    the half-extents ``tx``, ``ty`` (tangents) of the picture."""
    return max(
        float(np.max(np.abs(q[:, 0]) / tx - q[:, 2])),
        float(np.max(np.abs(q[:, 1]) / ty - q[:, 2])),
        float(np.max(-q[:, 2])) + 0.05,
        0.05,
    )


def frame_camera(points, forward, size, margin: float = 0.08, top: int = 0) -> Camera:
    """A camera looking along ``forward`` (world +z up in the image) that fits all ``points`` in the
    picture below its ``top`` pixel rows (kept for the caption)."""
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
        D = _fit_distance(q, tx, ty)
        z = q[:, 2] + D
        u, v = q[:, 0] / z, q[:, 1] / z
        du, dv = (u.max() + u.min()) / 2, (v.max() + v.min()) / 2
        if abs(du) < 1e-3 * tx and abs(dv) < 1e-3 * ty:
            break
        target = target + D * (du * R[:, 0] + dv * R[:, 1])
    D = _fit_distance((pts - target) @ R, tx, ty)
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = target - D * forward
    return Camera(T, Intrinsics(f, f, w / 2, top + h / 2, w, h + top))


def world_length(cam: Camera, point, pixels: float) -> float:
    """World length that spans ``pixels`` pixels at ``point`` in the figure."""
    z = float((np.asarray(point, np.float64) - cam.T_world_cam[:3, 3]) @ cam.T_world_cam[:3, 2])
    return pixels * max(z, 1e-3) / cam.fx


def auto_point_size(cam: Camera, pts) -> float:
    """Point size (pixels) that about fills the image area the points cover."""
    uv = cam.project(pts)
    ok = np.isfinite(uv).all(1) & (uv[:, 0] >= 0) & (uv[:, 0] < cam.width) & (uv[:, 1] >= 0) & (uv[:, 1] < cam.height)
    if not ok.any():
        return 3.0
    cells = np.unique(np.floor(uv[ok] / 8).astype(np.int64), axis=0)
    return float(np.clip(0.9 * math.sqrt(len(cells) * 64 / ok.sum()), 2.0, 6.0))


# --- meshes ----------------------------------------------------------------------------------------


def segment_cylinders(segs, radius: float) -> trimesh.Trimesh:
    """Thin cylinders along (S, 2, 3) world segments, as one mesh."""
    parts = []
    for a, b in np.asarray(segs, dtype=np.float64).reshape(-1, 2, 3):
        if np.linalg.norm(b - a) > 1e-9:
            parts.append(trimesh.creation.cylinder(radius=radius, segment=np.stack([a, b]), sections=8))
    return trimesh.util.concatenate(parts) if parts else trimesh.Trimesh()


def grasp_markers(T, widths, radius: float) -> trimesh.Trimesh:
    """Gripper markers (:func:`sixdtg.gripper.marker_mesh`) of grasps T (N, 4, 4), one mesh."""
    T = np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)
    if len(T) == 0:
        return trimesh.Trimesh()
    ws = gripper.pregrasp_opening(np.asarray(widths, dtype=np.float64).reshape(-1))
    return trimesh.util.concatenate(
        [gripper.marker_mesh(t, float(w), radius=radius) for t, w in zip(T, ws, strict=False)]
    )


def _plain(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh without colours or textures (materials come from the figure)."""
    return trimesh.Trimesh(vertices=np.asarray(mesh.vertices), faces=np.asarray(mesh.faces), process=False)


# --- the two passes --------------------------------------------------------------------------------


def _solids_pass(pr, off, camera, pose, solids):
    """Pass 1: ``(colour (H, W, 3) uint8, depth (H, W))`` of the lit solids ``(mesh, T_world_mesh, rgb)``."""
    scene = pr.Scene(bg_color=np.array([*BACKGROUND, 255]) / 255.0, ambient_light=(0.3, 0.3, 0.3))
    for mesh, T, rgb in solids:
        if len(mesh.faces) == 0:
            continue
        mat = pr.MetallicRoughnessMaterial(
            baseColorFactor=(*(np.asarray(rgb) / 255.0), 1.0), metallicFactor=0.0, roughnessFactor=0.9, doubleSided=True
        )
        scene.add(pr.Mesh.from_trimesh(_plain(mesh), material=mat, smooth=False), pose=np.asarray(T, np.float64))
    scene.add(camera, pose=pose)
    scene.add(pr.DirectionalLight(color=np.ones(3), intensity=1.6), pose=pose)
    top = np.eye(4)
    top[:3, :3] = trimesh.transformations.rotation_matrix(np.radians(-25), [1, 0, 0])[:3, :3]
    scene.add(pr.DirectionalLight(color=np.ones(3), intensity=0.9), pose=top)
    color, depth = off.render(scene)
    return np.array(color[..., :3], dtype=np.uint8), np.asarray(depth)


def _overlays_pass(pr, off, camera, pose, overlays, point_size: float, color, depth) -> None:
    """Pass 2: the flat overlays ``(mesh or (P, 3) points, rgb)`` painted into ``color`` wherever they are
    in front of ``depth`` (segmentation pass: exact colours, depth at pixel centres)."""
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
        off.point_size = point_size
        c2, d2 = off.render(scene2, flags=pr.RenderFlags.SEG, seg_node_map=seg)
        front = (d2 > 0) & ((depth <= 0) | (d2 <= depth * (1 + 1e-4) + 1e-5))
        color[front] = c2[..., :3][front]


def render(cam: Camera, solids, overlays, *, backend: str, supersample: int, point_size: float = 3.0):
    """Render solids ``(mesh, T_world_mesh, rgb)`` shaded and overlays ``(mesh or (P, 3) points, rgb)``
    flat; returns a PIL image of the camera's size."""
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
            raise ConfigError(
                f"figures need a GL render backend (egl or osmesa); backend {backend!r} gave "
                f"{r.backend!r} here (install the GL libraries named in docs/render.md)"
            )
        pr, off = r.gl
        camera = pr.IntrinsicsCamera(intr.fx, intr.fy, intr.cx, intr.cy, znear=_ZNEAR, zfar=_ZFAR)
        pose = cam.T_world_cam @ CV_TO_GL
        color, depth = _solids_pass(pr, off, camera, pose, solids)
        if overlays:
            _overlays_pass(pr, off, camera, pose, overlays, float(point_size) * ss, color, depth)
    img = Image.fromarray(color)
    if ss > 1:
        img = img.resize((cam.width, cam.height), Image.Resampling.BOX)
    return img
