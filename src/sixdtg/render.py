"""Rendering: cameras (intrinsics, poses), depth and instance-id images of mesh scenes, point clouds.

This module knows nothing of datasets or zarr: it takes meshes, poses and instance ids and returns
arrays. ``docs/render.md`` explains the choices in prose.

Conventions (Contact-GraspNet's renderer, pyrender's OpenGL cameras):

* Units are metres; angles are degrees, in config fields named ``*_deg`` only. A transform ``T_a_b`` (4, 4)
  float64 maps points in frame b into frame a. The world has z up and the table top at z = 0.
* Camera poses are ``T_world_cam`` in the **OpenCV** convention: x right, y down, z forward (the
  optical axis). pyrender (OpenGL) cameras look along -z with y up, so the pyrender camera pose is
  ``T_world_cam @ diag(1, -1, -1, 1)``.
* **Pixel centres.** Pixel (u, v) (column, row) covers the continuous image square
  [u, u + 1) x [v, v + 1); its centre is (u + 0.5, v + 0.5) and its ray is
  ``((u + 0.5 - cx) / fx, (v + 0.5 - cy) / fy, 1)`` in the camera frame. This is what pyrender's
  projection matrix and OpenGL's rasteriser sample (``IntrinsicsCamera`` maps x/z to
  ``fx x / z + cx`` in window coordinates, and GL samples at window pixel centres), so the ray-cast
  backend and :func:`depth_to_points` use the same rule. A point projects to pixel
  ``floor(fx x / z + cx)``.
* Depth images are (H, W) float32 metres along the optical axis (z in the camera frame, not the ray
  length); 0 marks no surface. Instance-id images are (H, W) int32; -1 marks background.
* Surfaces are double-sided: a depth camera sees a face from either side, so the GL backends draw
  every triangle in both windings (pyrender culls back faces) and the ray caster accepts any hit.
  Only surfaces between ``ZNEAR`` and ``ZFAR`` along the optical axis are seen, in both backends.
"""

from __future__ import annotations

import functools
import logging
import math
import os
import subprocess
import sys
from dataclasses import dataclass, fields

import numpy as np
import trimesh

from sixdtg import exact
from sixdtg.errors import ConfigError, InputError, MissingDependencyError

log = logging.getLogger("sixdtg")

ZNEAR = 0.05
"""Near clipping distance of the camera, metres along the optical axis."""
ZFAR = 5.0
"""Far clipping distance of the camera, metres along the optical axis."""

BACKENDS = ("egl", "osmesa", "raycast")
"""Backends a :class:`Renderer` can use; ``"auto"`` picks the first that works, in this order."""
GL_BACKENDS = ("egl", "osmesa")

MAX_INSTANCE_ID = 2**24 - 2
"""Largest instance id: ids are drawn as RGB colours id + 1 (8 bits a channel; black is background)."""

# OpenCV camera frame -> OpenGL camera frame (y and z flipped).
_CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


# --- intrinsics ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics: focal lengths and principal point in pixels, image size in pixels.

    The pixel-centre convention is in the module docstring: pixel (u, v) has its centre at
    (u + 0.5, v + 0.5).
    """

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def __post_init__(self):
        for name in ("fx", "fy", "cx", "cy"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
                raise InputError(f"intrinsics: {name} must be a number, got {value!r}")
            if not math.isfinite(float(value)):
                raise InputError(f"intrinsics: {name} must be finite, got {value!r}")
            object.__setattr__(self, name, float(value))
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value <= 0:
                raise InputError(f"intrinsics: {name} must be a positive integer (pixels), got {value!r}")
            object.__setattr__(self, name, int(value))
        for name in ("fx", "fy"):
            if getattr(self, name) <= 0:
                raise InputError(f"intrinsics: {name} must be > 0 pixels, got {getattr(self, name)!r}")

    @staticmethod
    def preset(name: str) -> "Intrinsics":
        """The intrinsics of a named camera (see ``PRESETS``); an unknown name raises InputError."""
        try:
            return PRESETS[name]
        except (KeyError, TypeError):
            raise InputError(
                f"unknown camera intrinsics preset {name!r}; presets are: {', '.join(sorted(PRESETS))}"
            ) from None

    def matrix(self) -> np.ndarray:
        """(3, 3) float64 camera matrix K = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


PRESETS: dict[str, Intrinsics] = {
    # Contact-GraspNet's cameras (RealSense and Kinect Azure).
    "realsense": Intrinsics(fx=616.37, fy=616.20, cx=310.26, cy=236.60, width=640, height=480),
    "kinect_azure": Intrinsics(fx=631.55, fy=631.21, cx=638.44, cy=366.50, width=1280, height=720),
}


# --- camera poses --------------------------------------------------------------------------------
def _range(name: str, value, lo_bound: float | None = None, hi_bound: float | None = None,
           open_bounds: bool = False) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ConfigError(f"camera config: {name} must be a pair (min, max) of numbers, got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi)):
        raise ConfigError(f"camera config: {name} must be finite, got {value!r}")
    if lo > hi:
        raise ConfigError(f"camera config: {name} has min {lo} > max {hi}")
    if lo_bound is not None and (lo <= lo_bound if open_bounds else lo < lo_bound):
        op = ">" if open_bounds else ">="
        raise ConfigError(f"camera config: {name} must be {op} {lo_bound}, got {value!r}")
    if hi_bound is not None and (hi >= hi_bound if open_bounds else hi > hi_bound):
        op = "<" if open_bounds else "<="
        raise ConfigError(f"camera config: {name} must be {op} {hi_bound}, got {value!r}")
    return lo, hi


@dataclass(frozen=True)
class CameraConfig:
    """How cameras are placed around the table (defaults: Contact-GraspNet's)."""

    distance: tuple[float, float] = (0.7, 1.3)
    """Range of the camera's distance from the (jittered) look-at point, metres."""
    elevation_deg: tuple[float, float] = (10.0, 50.0)
    """Range of the camera's elevation above the horizontal plane through the look-at point, degrees."""
    azimuth_deg: tuple[float, float] = (0.0, 360.0)
    """Range of the azimuth around world +z, degrees from world +x."""
    lookat_jitter: float = 0.05
    """Half-width of the uniform box the look-at point is drawn from: +-j in x, y and +-j/2 in z, metres."""
    lookat: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Nominal look-at point in the world frame, metres (the table centre)."""
    intrinsics: str = "realsense"
    """Name of an intrinsics preset (``PRESETS``)."""
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None
    width: int | None = None
    height: int | None = None
    """Explicit overrides of the preset's intrinsics (None keeps the preset's value)."""

    def __post_init__(self):
        from sixdtg.config_check import check_fields

        check_fields(self, "render.camera")  # types first; the ranges below
        object.__setattr__(self, "distance", _range("distance", self.distance, 0.0, open_bounds=True))
        if self.distance[1] >= ZFAR:
            raise ConfigError(f"camera config: distance must be < {ZFAR} m (the far clipping plane), "
                              f"got {self.distance!r}")
        # At +-90 deg the camera looks along world z and "up" (world +z) gives no image direction.
        object.__setattr__(self, "elevation_deg",
                           _range("elevation_deg", self.elevation_deg, -90.0, 90.0, open_bounds=True))
        object.__setattr__(self, "azimuth_deg", _range("azimuth_deg", self.azimuth_deg))
        try:
            jitter = float(self.lookat_jitter)
        except (TypeError, ValueError):
            raise ConfigError(
                f"camera config: lookat_jitter must be a number, got {self.lookat_jitter!r}"
            ) from None
        if not (math.isfinite(jitter) and jitter >= 0):
            raise ConfigError(f"camera config: lookat_jitter must be >= 0 metres, got {self.lookat_jitter!r}")
        object.__setattr__(self, "lookat_jitter", jitter)
        try:
            lookat = tuple(float(v) for v in self.lookat)
        except (TypeError, ValueError):
            lookat = ()
        if len(lookat) != 3 or not all(math.isfinite(v) for v in lookat):
            raise ConfigError(
                f"camera config: lookat must be 3 finite numbers (x, y, z metres), got {self.lookat!r}"
            )
        object.__setattr__(self, "lookat", lookat)
        if self.intrinsics not in PRESETS:
            raise ConfigError(f"camera config: unknown intrinsics preset {self.intrinsics!r}; presets are: "
                              f"{', '.join(sorted(PRESETS))}")
        try:
            self.resolved_intrinsics()
        except InputError as exc:
            raise ConfigError(f"camera config: {exc}") from None

    def resolved_intrinsics(self) -> Intrinsics:
        """The preset's intrinsics with the explicit overrides applied."""
        base = PRESETS[self.intrinsics]
        values = {f.name: getattr(base, f.name) for f in fields(Intrinsics)}
        for name in values:
            override = getattr(self, name)
            if override is not None:
                values[name] = override
        return Intrinsics(**values)


def look_at(eye: np.ndarray, target: np.ndarray, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """(4, 4) float64 T_world_cam (OpenCV) of a camera at ``eye`` whose optical axis points at ``target``.

    Image "up" (-y) is the projection of ``up`` (world +z): x = z x up (right), y = z x x (down).
    Raises InputError when the optical axis is parallel to ``up`` or ``eye == target``.
    """
    # elementwise float64 (sixdtg.exact): camera poses are part of the benchmark identity
    eye = np.asarray(eye, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - eye
    norm = float(exact.norm3(forward))
    if norm < 1e-12:
        raise InputError("look_at: the camera position equals the look-at point")
    forward = forward / norm
    right = exact.cross3(forward, np.asarray(up, dtype=np.float64))
    rnorm = float(exact.norm3(right))
    if rnorm < 1e-9:
        raise InputError("look_at: the optical axis is parallel to the up vector")
    right = right / rnorm
    down = exact.cross3(forward, right)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = right, down, forward, eye
    return T


def sample_camera_poses(rng: np.random.Generator, cfg: CameraConfig, n: int = 2) -> np.ndarray:
    """(n, 4, 4) float64 T_world_cam (OpenCV: x right, y down, z forward) of n random cameras.

    Each camera draws a look-at point uniformly in the box ``cfg.lookat +- (j, j, j/2)``
    (j = ``cfg.lookat_jitter``), then a distance, elevation and azimuth uniformly in their ranges, sits
    at ``target + distance * (cos(el) cos(az), cos(el) sin(az), sin(el))`` and looks at the target with
    world +z as image up. The draws are vectorised in a fixed order, so a given ``rng`` state gives the
    same poses.
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise InputError(f"sample_camera_poses: n must be a non-negative integer, got {n!r}")
    j = cfg.lookat_jitter
    jitter = rng.uniform(-1.0, 1.0, size=(n, 3)) * np.array([j, j, 0.5 * j])
    targets = np.asarray(cfg.lookat, dtype=np.float64) + jitter
    dist = rng.uniform(*cfg.distance, size=n)
    el = np.deg2rad(rng.uniform(*cfg.elevation_deg, size=n))
    az = np.deg2rad(rng.uniform(*cfg.azimuth_deg, size=n))
    # the C library's sin/cos per angle: numpy's AVX-512 loops round differently (sixdtg.exact)
    ce, se = np.array([exact.cos(e) for e in el]), np.array([exact.sin(e) for e in el])
    ca, sa = np.array([exact.cos(a) for a in az]), np.array([exact.sin(a) for a in az])
    offsets = dist[:, None] * np.stack([ce * ca, ce * sa, se], axis=1)
    poses = np.empty((n, 4, 4))
    for i in range(n):
        poses[i] = look_at(targets[i] + offsets[i], targets[i])
    return poses


# --- point clouds and noise ----------------------------------------------------------------------
def _check_depth(depth, intrinsics: Intrinsics | None = None, what: str = "depth") -> np.ndarray:
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise InputError(f"{what} has shape {depth.shape}, expected (H, W)")
    if not np.issubdtype(depth.dtype, np.floating):
        raise InputError(f"{what} has dtype {depth.dtype}, expected a float array of metres")
    if intrinsics is not None and depth.shape != (intrinsics.height, intrinsics.width):
        raise InputError(
            f"{what} has shape {depth.shape}, expected ({intrinsics.height}, {intrinsics.width}) "
            "from the intrinsics (height, width)"
        )
    return depth


def depth_to_points(depth: np.ndarray, intrinsics: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """Back-project a depth image into the OpenCV camera frame.

    depth : (H, W) float, metres along the optical axis; 0 (or non-finite) = no surface.
    Returns ``points`` (P, 3) float32 metres, camera frame, one per valid pixel in row-major order, and
    ``pixels`` (P,) int64, the index of each point's pixel in ``depth.ravel()`` (v * W + u). Pixel
    (u, v) is back-projected through its centre: x = (u + 0.5 - cx) / fx * z, y = (v + 0.5 - cy) / fy * z.
    """
    depth = _check_depth(depth, intrinsics)
    flat = depth.ravel()
    pixels = np.flatnonzero(np.isfinite(flat) & (flat > 0)).astype(np.int64)
    z = flat[pixels].astype(np.float32)
    w = intrinsics.width
    # Per-column and per-row ray slopes, so the per-point work is two gathers and two products.
    xs = ((np.arange(w) + 0.5 - intrinsics.cx) / intrinsics.fx).astype(np.float32)
    ys = ((np.arange(intrinsics.height) + 0.5 - intrinsics.cy) / intrinsics.fy).astype(np.float32)
    points = np.empty((len(pixels), 3), dtype=np.float32)
    points[:, 0] = xs[pixels % w] * z
    points[:, 1] = ys[pixels // w] * z
    points[:, 2] = z
    return points, pixels


def project_points(points: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """(P, 2) float64 continuous image coordinates (u, v) of camera-frame points (P, 3) with z > 0.

    The pixel containing a point is ``floor(u), floor(v)`` (pixel centres at +0.5, module docstring).
    """
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"points has shape {p.shape}, expected (P, 3)")
    return np.stack([intrinsics.fx * p[:, 0] / p[:, 2] + intrinsics.cx,
                     intrinsics.fy * p[:, 1] / p[:, 2] + intrinsics.cy], axis=1)


def add_depth_noise(depth: np.ndarray, rng: np.random.Generator, sigma: float = 0.001,
                    clip: float = 0.005) -> np.ndarray:
    """(H, W) float32 copy of ``depth`` with Gaussian noise on the valid (> 0) pixels.

    Contact-GraspNet's recipe: noise ~ N(0, sigma^2) metres, clipped to
    [-clip, clip], added along the optical axis. Pixels without a surface (0) stay 0.
    """
    depth = _check_depth(depth)
    for name, value in (("sigma", sigma), ("clip", clip)):
        if not (isinstance(value, (int, float, np.number)) and math.isfinite(value) and value >= 0):
            raise InputError(f"add_depth_noise: {name} must be a finite number >= 0 metres, got {value!r}")
    out = depth.astype(np.float32, copy=True)
    valid = np.isfinite(out) & (out > 0)
    noise = np.clip(rng.normal(0.0, sigma, size=int(valid.sum())), -clip, clip)
    out[valid] += noise.astype(np.float32)
    return out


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
_probe_cache: dict[str, tuple[bool, str]] = {}


def _gl_platform_in_process() -> str | None:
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
    if platform in _probe_cache:
        return _probe_cache[platform]
    env = dict(os.environ, PYOPENGL_PLATFORM=platform)
    try:
        proc = subprocess.run([sys.executable, "-c", _PROBE_SCRIPT], env=env, capture_output=True,
                              text=True, timeout=_PROBE_TIMEOUT_S)
    except (OSError, subprocess.TimeoutExpired) as exc:
        result = (False, f"probe failed: {exc}")
    else:
        out = proc.stdout.strip().splitlines()
        if proc.returncode == 0 and out and out[-1] == "SIXDTG_PROBE_OK":
            result = (True, "ok")
        else:
            lines = [ln for ln in (proc.stderr.strip().splitlines() + out) if ln.strip()]
            result = (False, lines[-1] if lines else f"probe exited with status {proc.returncode}")
    _probe_cache[platform] = result
    log.debug("render backend probe %s: %s", platform, result[1])
    return result


def _mixed_platform_message(wanted: str, current: str) -> str:
    return (f"render backend {wanted!r}: this process already initialised PyOpenGL with {current!r}; "
            "PyOpenGL picks one platform per process, so egl and osmesa cannot both be used in one "
            f"process (use backend={current!r} or 'raycast' here, or another process for {wanted!r})")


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
    current = _gl_platform_in_process()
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
    current = _gl_platform_in_process()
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
            log.warning("render: embreex is not installed; ray casting uses trimesh's slow pure-numpy "
                        "intersector (pip install embreex)")
        log.info("render backend: %s (%dx%d)", self.backend, intrinsics.width, intrinsics.height)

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

    def render(self, meshes: list[trimesh.Trimesh], poses: list[np.ndarray], instance_ids: list[int],
               T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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
            raise InputError(f"Renderer.render: got {len(meshes)} meshes, {len(poses)} poses and "
                             f"{len(ids)} instance ids; expected one of each per mesh")
        for i, (m, inst) in enumerate(zip(meshes, ids)):
            if not isinstance(m, trimesh.Trimesh):
                raise InputError(
                    f"Renderer.render: meshes[{i}] is a {type(m).__name__}, expected trimesh.Trimesh"
                )
            is_int = isinstance(inst, (int, np.integer)) and not isinstance(inst, bool)
            if not is_int or not 0 <= inst <= MAX_INSTANCE_ID:
                raise InputError(f"Renderer.render: instance_ids[{i}] = {inst!r}, expected an int in "
                                 f"[0, {MAX_INSTANCE_ID}]")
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
        prim = pr.Primitive(positions=np.asarray(mesh.vertices, dtype=np.float32), indices=both,
                            mode=pr.constants.GLTF.TRIANGLES)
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
        scene.add(camera, pose=T_world_cam @ _CV_TO_GL)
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
