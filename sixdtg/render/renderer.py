"""The renderer: depth and instance-id images of mesh scenes (EGL, OSMesa or embree ray casting).

This module knows nothing of datasets or zarr: it takes meshes, poses and instance ids and returns arrays.
"""

from __future__ import annotations

import functools
import logging
import os
import subprocess
import sys

import numpy as np
import trimesh

from sixdtg.errors import ConfigError, InputError, MissingDependencyError
from sixdtg.render.camera import CV_TO_GL, ZFAR, ZNEAR, Intrinsics

log = logging.getLogger("sixdtg")

BACKENDS = ("egl", "osmesa", "raycast")
"""Backends a :class:`Renderer` can use; ``"auto"`` picks the first that works, in this order."""
GL_BACKENDS = ("egl", "osmesa")

MAX_INSTANCE_ID = 2**24 - 2
"""Largest instance id: ids are drawn as RGB colours id + 1 (8 bits a channel; black is background)."""


# --- backends ------------------------------------------------------------------------------------
_PROBE_SCRIPT = r"""
import numpy as np, pyrender, trimesh
r = pyrender.OffscreenRenderer(16, 16)
try:
    scene = pyrender.Scene()
    scene.add(pyrender.Mesh.from_trimesh(trimesh.creation.box((1.0, 1.0, 1.0)), smooth=False))
    pose = np.eye(4)
    pose[2, 3] = 2.0
    scene.add(pyrender.IntrinsicsCamera(16.0, 16.0, 8.0, 8.0, znear=0.05, zfar=5.0), pose=pose)
    depth = r.render(scene, flags=pyrender.RenderFlags.DEPTH_ONLY)
finally:
    r.delete()
d = float(depth[8, 8])
print("SIXDTG_PROBE_OK" if abs(d - 1.5) < 1e-3 else "SIXDTG_PROBE_BAD centre depth %r, expected 1.5" % d)
"""
_PROBE_TIMEOUT_S = 120.0
probe_cache: dict[str, tuple[bool, str]] = {}


def gl_platform_in_process() -> str | None:
    """The platform PyOpenGL was initialised with in this process ("egl", "osmesa", "glx", ...), or None."""
    module = sys.modules.get("OpenGL.platform")
    if module is None:
        return None
    name = type(getattr(module, "PLATFORM", None)).__name__.lower()
    for known in ("osmesa", "egl", "glx", "wgl", "darwin"):
        if known in name:
            return known
    return name.removesuffix("platform") or "unknown"


def _probe_gl(platform: str) -> tuple[bool, str]:
    """Render a 16x16 box in a subprocess with PYOPENGL_PLATFORM=platform; (works, reason). Cached."""
    if platform in probe_cache:
        return probe_cache[platform]
    env = dict(os.environ, PYOPENGL_PLATFORM=platform)
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _PROBE_SCRIPT], env=env, capture_output=True, text=True, timeout=_PROBE_TIMEOUT_S
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        result = (False, f"probe failed: {exc}")
    else:
        out = proc.stdout.strip().splitlines()
        if proc.returncode == 0 and out and out[-1] == "SIXDTG_PROBE_OK":
            result = (True, "ok")
        else:
            lines = [ln for ln in (proc.stderr.strip().splitlines() + out) if ln.strip()]
            result = (False, lines[-1] if lines else f"probe exited with status {proc.returncode}")
    probe_cache[platform] = result
    log.debug("render backend probe %s: %s", platform, result[1])
    return result


def _mixed_platform_message(wanted: str, current: str) -> str:
    return (
        f"render backend {wanted!r}: this process already initialised PyOpenGL with {current!r}; "
        "PyOpenGL picks one platform per process, so egl and osmesa cannot both be used in one "
        f"process (use backend={current!r} or 'raycast' here, or another process for {wanted!r})"
    )


def available_backend(preferred: str = "auto") -> str:
    """Name of the backend that works here: ``preferred`` itself, or for "auto" the first that works.

    "auto" tries EGL, then OSMesa, then ray casting. GL backends are probed by rendering a tiny scene
    in a short subprocess (answers are cached per process), so this process's PyOpenGL is not
    initialised with a platform that does not work. If this process already initialised PyOpenGL,
    only that platform can be used: "auto" takes it when it is EGL or OSMesa, else falls back to
    ray casting. An explicit backend that cannot work raises ConfigError (or MissingDependencyError
    when pyrender is missing) with the reason.
    """
    return _resolve_backend(preferred, probe_explicit=True)


def _resolve_backend(preferred: str, probe_explicit: bool) -> str:
    if not isinstance(preferred, str) or (preferred not in BACKENDS and preferred != "auto"):
        raise ConfigError(f"unknown render backend {preferred!r}; choose one of: auto, {', '.join(BACKENDS)}")
    if preferred == "raycast":
        return "raycast"
    current = gl_platform_in_process()
    if preferred in GL_BACKENDS:
        if current is not None and current != preferred:
            raise ConfigError(_mixed_platform_message(preferred, current))
        _require_pyrender()
        if probe_explicit and current is None:
            ok, reason = _probe_gl(preferred)
            if not ok:
                raise ConfigError(f"render backend {preferred!r} does not work here: {reason}")
        return preferred
    # auto
    if current is not None:
        if current in GL_BACKENDS:
            return current
        log.info("render: PyOpenGL already initialised with %r in this process; using raycast", current)
        return "raycast"
    try:
        _require_pyrender()
    except MissingDependencyError as exc:
        log.info("render: %s; using raycast", exc)
        return "raycast"
    reasons = []
    for platform in GL_BACKENDS:
        ok, reason = _probe_gl(platform)
        if ok:
            return platform
        reasons.append(f"{platform}: {reason}")
    log.info("render: no GL backend works here (%s); using raycast", "; ".join(reasons))
    return "raycast"


def _require_pyrender():
    import importlib.util

    if importlib.util.find_spec("pyrender") is None:
        raise MissingDependencyError(
            "pyrender is required for the GL render backends; install it with: "
            "pip install scikit-robot-pyrender pyopengl==3.1.10"
        )


def _import_pyrender(platform: str):
    """Import pyrender with PyOpenGL on ``platform`` ("egl" or "osmesa")."""
    current = gl_platform_in_process()
    if current is not None and current != platform:
        raise ConfigError(_mixed_platform_message(platform, current))
    # PyOpenGL reads this once, when OpenGL.platform is first imported; pyrender's OffscreenRenderer
    # reads it again whenever it creates a context, so it must name the in-process platform.
    os.environ["PYOPENGL_PLATFORM"] = platform
    import pyrender

    return pyrender


# --- renderer ------------------------------------------------------------------------------------
def _egl_destroy_context_only(platform) -> None:
    """Destroy a pyrender EGLPlatform's context without terminating the shared EGL display."""
    from OpenGL.EGL import EGL_NO_CONTEXT, EGL_NO_SURFACE, eglDestroyContext, eglMakeCurrent

    if platform._egl_display is not None and platform._egl_context is not None:
        eglMakeCurrent(platform._egl_display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT)
        eglDestroyContext(platform._egl_display, platform._egl_context)
    platform._egl_context = None
    platform._egl_display = None


def _check_transform(T, what: str) -> np.ndarray:
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise InputError(f"{what} has shape {T.shape}, expected (4, 4)")
    if not np.all(np.isfinite(T)):
        raise InputError(f"{what} has non-finite entries")
    return T


class Renderer:
    """Renders depth (H,W) float32 metres (0 = no surface) and instance ids (H,W) int32 (-1 = background).

    intrinsics : the camera; images are (intrinsics.height, intrinsics.width).
    ``backend`` is "egl", "osmesa", "raycast" or "auto" (see :func:`available_backend`); the attribute
    ``.backend`` is the one actually used, and it is logged on the "sixdtg" logger. A GL renderer keeps
    one pyrender ``OffscreenRenderer`` (slow to create) and the GL meshes of the last meshes it drew, so
    re-rendering the same meshes from another camera uploads nothing. Call :meth:`close` (or use it as
    a context manager) to free the GL context.
    """

    _MESH_CACHE_SIZE = 64

    def __init__(self, intrinsics: Intrinsics, backend: str = "auto"):
        if not isinstance(intrinsics, Intrinsics):
            raise InputError(f"Renderer: intrinsics must be an Intrinsics, got {type(intrinsics).__name__}")
        self.intrinsics = intrinsics
        requested = backend
        # An explicit GL backend is tried in this process directly (a failure raises ConfigError);
        # only "auto" needs the subprocess probes, to avoid initialising PyOpenGL with a bad platform.
        self.backend = _resolve_backend(backend, probe_explicit=False)
        self._offscreen = None
        self._pyrender = None
        self._gl_meshes: dict[int, tuple[trimesh.Trimesh, int, object]] = {}
        self._ray_key = None
        self._ray_scene = None
        self._closed = False
        if self.backend in GL_BACKENDS:
            try:
                self._pyrender = _import_pyrender(self.backend)
                self._offscreen = self._pyrender.OffscreenRenderer(intrinsics.width, intrinsics.height)
            except ConfigError:
                raise
            except Exception as exc:
                if requested != "auto":
                    raise ConfigError(f"render backend {self.backend!r} failed to start: {exc}") from exc
                log.warning("render: %s failed to start (%s); using raycast", self.backend, exc)
                self.backend = "raycast"
                self._offscreen = None
        if self.backend == "raycast" and not trimesh.ray.has_embree:
            log.warning(
                "render: embreex is not installed; ray casting uses trimesh's slow pure-numpy "
                "intersector (pip install embreex)"
            )
        log.info("render backend: %s (%dx%d)", self.backend, intrinsics.width, intrinsics.height)

    @property
    def gl(self):
        """``(pyrender module, OffscreenRenderer)`` of a GL renderer, None for ray casting: the figures
        draw their own lit scenes with the same context, camera convention and clipping."""
        return None if self._offscreen is None else (self._pyrender, self._offscreen)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self):
        """Free the GL context (if any). The renderer cannot render afterwards; closing twice is fine."""
        if self._offscreen is not None:
            platform = getattr(self._offscreen, "_platform", None)
            if self.backend == "egl" and hasattr(platform, "_egl_display"):
                # pyrender's EGL teardown calls eglTerminate on the display, which every EGL context of
                # the process shares, so it would break the other open Renderers (EGL_BAD_DISPLAY; see
                # mmatl/pyrender issues #148 and #223). Destroy only this renderer's context.
                platform.delete_context = functools.partial(_egl_destroy_context_only, platform)
            self._offscreen.delete()
            self._offscreen = None
        self._gl_meshes.clear()
        self._ray_key = self._ray_scene = None
        self._closed = True

    def render(
        self, meshes: list[trimesh.Trimesh], poses: list[np.ndarray], instance_ids: list[int], T_world_cam: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Render a depth image and an instance-id image.

        meshes : M triangle meshes, each in its own frame, metres.
        poses : M (4, 4) T_world_mesh.
        instance_ids : M ints in [0, MAX_INSTANCE_ID]; several meshes may share an id.
        T_world_cam : (4, 4) camera pose, OpenCV convention.
        Returns ``depth`` (H, W) float32 metres along the optical axis (0 = no surface) and ``ids``
        (H, W) int32 (-1 = background).
        """
        if self._closed:
            raise InputError("Renderer.render: the renderer is closed")
        meshes = list(meshes)
        poses = [_check_transform(p, f"poses[{i}]") for i, p in enumerate(poses)]
        ids = list(instance_ids)
        if not (len(meshes) == len(poses) == len(ids)):
            raise InputError(
                f"Renderer.render: got {len(meshes)} meshes, {len(poses)} poses and "
                f"{len(ids)} instance ids; expected one of each per mesh"
            )
        for i, (m, inst) in enumerate(zip(meshes, ids)):
            if not isinstance(m, trimesh.Trimesh):
                raise InputError(f"Renderer.render: meshes[{i}] is a {type(m).__name__}, expected trimesh.Trimesh")
            is_int = isinstance(inst, (int, np.integer)) and not isinstance(inst, bool)
            if not is_int or not 0 <= inst <= MAX_INSTANCE_ID:
                raise InputError(
                    f"Renderer.render: instance_ids[{i}] = {inst!r}, expected an int in [0, {MAX_INSTANCE_ID}]"
                )
        ids = [int(i) for i in ids]
        T_world_cam = _check_transform(T_world_cam, "T_world_cam")
        if not np.allclose(T_world_cam[:3, :3] @ T_world_cam[:3, :3].T, np.eye(3), atol=1e-6):
            raise InputError("T_world_cam: the rotation part is not orthonormal")
        keep = [i for i, m in enumerate(meshes) if len(m.faces) > 0]
        meshes, poses, ids = [meshes[i] for i in keep], [poses[i] for i in keep], [ids[i] for i in keep]
        if self.backend == "raycast":
            return self._render_raycast(meshes, poses, ids, T_world_cam)
        return self._render_gl(meshes, poses, ids, T_world_cam)

    # GL ------------------------------------------------------------------------------------------
    def _gl_mesh(self, mesh: trimesh.Trimesh):
        """The cached pyrender mesh of ``mesh`` (double-sided, positions only)."""
        key = id(mesh)
        h = hash(mesh)  # trimesh caches it until the arrays change
        entry = self._gl_meshes.get(key)
        if entry is not None and entry[0] is mesh and entry[1] == h:
            self._gl_meshes[key] = self._gl_meshes.pop(key)  # most recently used last
            return entry[2]
        pr = self._pyrender
        faces = np.asarray(mesh.faces, dtype=np.uint32)
        # Both windings: pyrender culls back faces, a camera sees a surface from either side.
        both = np.concatenate([faces, faces[:, ::-1]], axis=0)
        prim = pr.Primitive(
            positions=np.asarray(mesh.vertices, dtype=np.float32), indices=both, mode=pr.constants.GLTF.TRIANGLES
        )
        gl_mesh = pr.Mesh(primitives=[prim])
        self._gl_meshes[key] = (mesh, h, gl_mesh)  # holding mesh keeps id(mesh) unique
        while len(self._gl_meshes) > self._MESH_CACHE_SIZE:
            self._gl_meshes.pop(next(iter(self._gl_meshes)))
        return gl_mesh

    def _render_gl(self, meshes, poses, ids, T_world_cam):
        pr = self._pyrender
        intr = self.intrinsics
        scene = pr.Scene(bg_color=(0.0, 0.0, 0.0, 1.0))
        seg_map = {}
        for mesh, pose, inst in zip(meshes, poses, ids):
            node = scene.add(self._gl_mesh(mesh), pose=pose)
            code = inst + 1  # 0 (black) is the background
            seg_map[node] = (code & 255, (code >> 8) & 255, (code >> 16) & 255)
        camera = pr.IntrinsicsCamera(intr.fx, intr.fy, intr.cx, intr.cy, znear=ZNEAR, zfar=ZFAR)
        scene.add(camera, pose=T_world_cam @ CV_TO_GL)
        # One SEG pass gives both images: pyrender disables multisampling for SEG, so colour and depth
        # are both sampled at the pixel centre. A DEPTH_ONLY pass is 4x multisampled and its resolved
        # depth comes from off-centre samples: millimetres off on sloped surfaces (docs/render.md).
        color, depth = self._offscreen.render(scene, flags=pr.RenderFlags.SEG, seg_node_map=seg_map)
        c = color.astype(np.int32)
        inst_img = (c[..., 0] | (c[..., 1] << 8) | (c[..., 2] << 16)) - 1
        depth = np.ascontiguousarray(depth, dtype=np.float32)
        # The clear colour and the far depth mark the background alike; keep the two images consistent.
        inst_img[depth <= 0] = -1
        depth[inst_img < 0] = 0.0
        return depth, inst_img.astype(np.int32)

    # ray casting ---------------------------------------------------------------------------------
    def _ray_union(self, meshes, poses, ids):
        """(intersector, face instance ids (F,) int32, face normals (F, 3), n . p0 (F,)), world frame, cached."""
        key = (tuple((id(m), hash(m)) for m in meshes), b"".join(p.tobytes() for p in poses), tuple(ids))
        if self._ray_key is not None and self._ray_key[0] == key:
            return self._ray_scene
        verts, faces, face_inst = [], [], []
        offset = 0
        for mesh, pose, inst in zip(meshes, poses, ids):
            v = np.asarray(mesh.vertices, dtype=np.float64) @ pose[:3, :3].T + pose[:3, 3]
            verts.append(v)
            faces.append(np.asarray(mesh.faces, dtype=np.int64) + offset)
            face_inst.append(np.full(len(mesh.faces), inst, dtype=np.int32))
            offset += len(v)
        if not verts:
            scene = None
        else:
            union = trimesh.Trimesh(np.concatenate(verts), np.concatenate(faces), process=False)
            tri = union.triangles
            normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # unnormalised is fine
            offsets = np.einsum("ij,ij->i", normals, tri[:, 0])
            scene = (union.ray, np.concatenate(face_inst), normals, offsets)
        # Hold the meshes so their ids stay unique while the key is cached.
        self._ray_key = (key, list(meshes))
        self._ray_scene = scene
        return scene

    def _render_raycast(self, meshes, poses, ids, T_world_cam):
        intr = self.intrinsics
        h, w = intr.height, intr.width
        depth = np.zeros(h * w, dtype=np.float32)
        inst_img = np.full(h * w, -1, dtype=np.int32)
        scene = self._ray_union(meshes, poses, ids)
        if scene is not None:
            intersector, face_inst, plane_normal, plane_offset = scene
            R, c = T_world_cam[:3, :3], T_world_cam[:3, 3]
            # Ray through each pixel centre with unit z in the camera frame, so the ray parameter of a
            # hit is its depth. Built by broadcasting: an (N, 3) @ (3, 3) matmul is far slower here.
            u = (np.arange(w) + 0.5 - intr.cx) / intr.fx
            v = (np.arange(h) + 0.5 - intr.cy) / intr.fy
            # float32 like embree itself; the hit depth is then solved in float64 for this ray.
            r32 = R.astype(np.float32)
            u = u.astype(np.float32)[None, :, None]
            v = v.astype(np.float32)[:, None, None]
            d_world = (u * r32[:, 0] + v * r32[:, 1] + r32[:, 2]).reshape(-1, 3)
            # Rays start on the near plane, as GL clips what is nearer.
            origins = c.astype(np.float32) + np.float32(ZNEAR) * d_world
            # Single-hit query (intersects_id with multiple_hits=False without its location pass).
            first = intersector.intersects_first(origins, d_world)
            ray = np.flatnonzero(first >= 0)
            tri = first[ray]
            # Depth of the hit from the triangle's plane n . p = n . p0, in float64.
            num = (plane_offset - plane_normal @ c)[tri]
            den = np.einsum("ij,ij->i", plane_normal[tri], d_world[ray])
            with np.errstate(divide="ignore", invalid="ignore"):
                t = num / den
            ok = np.isfinite(t) & (t >= ZNEAR) & (t <= ZFAR)
            depth[ray[ok]] = t[ok]
            inst_img[ray[ok]] = face_inst[tri[ok]]
        return depth.reshape(h, w), inst_img.reshape(h, w)
