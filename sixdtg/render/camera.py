"""Cameras: intrinsics, camera poses, projection, depth images to point clouds, depth noise.

The conventions (OpenCV frames, pixel centres, depth along the optical axis) are in :mod:`sixdtg.render`.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, fields

import numpy as np

from sixdtg import detmath
from sixdtg.errors import ConfigError, InputError

log = logging.getLogger("sixdtg")

ZNEAR = 0.05
"""Near clipping distance of the camera, metres along the optical axis."""
ZFAR = 5.0
"""Far clipping distance of the camera, metres along the optical axis."""

CV_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])
"""OpenCV camera frame -> OpenGL camera frame (y and z flipped): a pyrender camera pose is
``T_world_cam @ CV_TO_GL``."""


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
    def preset(name: str) -> Intrinsics:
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
def _range(
    name: str, value, lo_bound: float | None = None, hi_bound: float | None = None, open_bounds: bool = False
) -> tuple[float, float]:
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
            raise ConfigError(
                f"camera config: distance must be < {ZFAR} m (the far clipping plane), got {self.distance!r}"
            )
        # At +-90 deg the camera looks along world z and "up" (world +z) gives no image direction.
        object.__setattr__(
            self, "elevation_deg", _range("elevation_deg", self.elevation_deg, -90.0, 90.0, open_bounds=True)
        )
        object.__setattr__(self, "azimuth_deg", _range("azimuth_deg", self.azimuth_deg))
        try:
            jitter = float(self.lookat_jitter)
        except (TypeError, ValueError):
            raise ConfigError(f"camera config: lookat_jitter must be a number, got {self.lookat_jitter!r}") from None
        if not (math.isfinite(jitter) and jitter >= 0):
            raise ConfigError(f"camera config: lookat_jitter must be >= 0 metres, got {self.lookat_jitter!r}")
        object.__setattr__(self, "lookat_jitter", jitter)
        try:
            lookat = tuple(float(v) for v in self.lookat)
        except (TypeError, ValueError):
            lookat = ()
        if len(lookat) != 3 or not all(math.isfinite(v) for v in lookat):
            raise ConfigError(f"camera config: lookat must be 3 finite numbers (x, y, z metres), got {self.lookat!r}")
        object.__setattr__(self, "lookat", lookat)
        if self.intrinsics not in PRESETS:
            raise ConfigError(
                f"camera config: unknown intrinsics preset {self.intrinsics!r}; presets are: "
                f"{', '.join(sorted(PRESETS))}"
            )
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
    # elementwise float64 (sixdtg.detmath): camera poses are part of the benchmark identity
    eye = np.asarray(eye, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - eye
    norm = float(detmath.norm3(forward))
    if norm < 1e-12:
        raise InputError("look_at: the camera position equals the look-at point")
    forward = forward / norm
    right = detmath.cross3(forward, np.asarray(up, dtype=np.float64))
    rnorm = float(detmath.norm3(right))
    if rnorm < 1e-9:
        raise InputError("look_at: the optical axis is parallel to the up vector")
    right = right / rnorm
    down = detmath.cross3(forward, right)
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
    # the C library's sin/cos per angle: numpy's AVX-512 loops round differently (sixdtg.detmath)
    ce, se = np.array([detmath.cos(e) for e in el]), np.array([detmath.sin(e) for e in el])
    ca, sa = np.array([detmath.cos(a) for a in az]), np.array([detmath.sin(a) for a in az])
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
    return np.stack(
        [intrinsics.fx * p[:, 0] / p[:, 2] + intrinsics.cx, intrinsics.fy * p[:, 1] / p[:, 2] + intrinsics.cy], axis=1
    )


def add_depth_noise(
    depth: np.ndarray, rng: np.random.Generator, sigma: float = 0.001, clip: float = 0.005
) -> np.ndarray:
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


@dataclass(frozen=True)
class Camera:
    """A posed camera: ``T_world_cam`` (4, 4) in the OpenCV convention and its :class:`Intrinsics`.

    The figures draw through it, so that they project exactly as the renderer does."""

    T_world_cam: np.ndarray
    intrinsics: Intrinsics

    fx = property(lambda self: self.intrinsics.fx)
    fy = property(lambda self: self.intrinsics.fy)
    cx = property(lambda self: self.intrinsics.cx)
    cy = property(lambda self: self.intrinsics.cy)
    width = property(lambda self: self.intrinsics.width)
    height = property(lambda self: self.intrinsics.height)

    def project(self, points_world) -> np.ndarray:
        """(P, 2) continuous pixel coordinates (u, v) of world points (pixel centres at +0.5)."""
        return world_to_pixels(points_world, self.T_world_cam, self.intrinsics.matrix())

    def to_json(self) -> dict:
        i = self.intrinsics
        return {
            "T_world_cam": np.asarray(self.T_world_cam).tolist(),
            "fx": i.fx,
            "fy": i.fy,
            "cx": i.cx,
            "cy": i.cy,
            "width": i.width,
            "height": i.height,
        }


def world_to_pixels(points_world, T_world_cam: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(P, 2) continuous pixel coordinates (u, v) of world points seen by a camera at ``T_world_cam``
    (OpenCV) with camera matrix ``K`` (3, 3): :func:`project_points` after the change of frame."""
    T = np.asarray(T_world_cam, dtype=np.float64)
    p = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
    c = (p - T[:3, 3]) @ T[:3, :3]
    return np.stack([K[0, 0] * c[:, 0] / c[:, 2] + K[0, 2], K[1, 1] * c[:, 1] / c[:, 2] + K[1, 2]], axis=1)
