"""The render stage's configuration (:class:`RenderConfig`: cameras, points per view, noise, targets,
shards) and the point encodings a view's points are stored in."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field

import numpy as np

from sixdtg import format as fmt
from sixdtg.config_check import check_fields, check_keys
from sixdtg.errors import ConfigError
from sixdtg.render.camera import CameraConfig


@dataclass(frozen=True)
class RenderConfig:
    camera: CameraConfig = field(default_factory=CameraConfig)
    views_per_scene: int = 2
    n_points: int = 20000
    depth_noise: bool = False
    noise_sigma: float = 0.001
    noise_clip: float = 0.005
    min_target_points: int = 100
    """A visible object is a triplet target when it is expected to hold this many of the ``n_points``
    resampled points: its share of the surface rays of the visibility grid (:mod:`sixdtg.visibility`)
    times ``n_points``. Decided from that machine-independent ray cast, never from the GL image."""
    visibility_stride: int = 8
    """The visibility grid casts a ray through every ``visibility_stride``-th pixel in each direction."""
    views_per_shard: int = 64
    point_encoding: str = "int16_mm"
    """``float32``, ``float16`` or ``int16_mm`` (the default, chosen by scripts/perf/bench_dataset.py)."""

    def __post_init__(self):
        check_fields(
            self,
            "render",
            {
                "views_per_scene": (1, 1000),
                "n_points": (1, 10**7),
                "noise_sigma": (0, 1),
                "noise_clip": (0, 1),
                "min_target_points": (1, 10**7),
                "visibility_stride": (1, 1000),
                "views_per_shard": (1, 10**5),
            },
        )
        if (
            self.views_per_scene < 1
            or self.n_points < 1
            or self.views_per_shard < 1
            or self.min_target_points < 1
            or self.visibility_stride < 1
        ):
            raise ConfigError(
                "views_per_scene, n_points, views_per_shard, min_target_points and visibility_stride must be >= 1"
            )
        if self.point_encoding not in fmt.POINT_ENCODINGS:
            raise ConfigError(
                f"unknown point_encoding {self.point_encoding!r}; valid: {', '.join(fmt.POINT_ENCODINGS)}"
            )
        if self.noise_sigma < 0 or self.noise_clip < 0:
            raise ConfigError("noise_sigma and noise_clip must be >= 0")

    def to_dict(self) -> dict:
        return json.loads(json.dumps(asdict(self)))

    @staticmethod
    def from_dict(d: dict) -> RenderConfig:
        d = check_keys(RenderConfig, d, "render")
        cam = check_keys(CameraConfig, d.pop("camera", None) or {}, "render.camera")
        for k in ("distance", "elevation_deg", "azimuth_deg", "lookat"):
            if k in cam and isinstance(cam[k], (list, tuple)):
                cam[k] = tuple(cam[k])
        return RenderConfig(camera=CameraConfig(**cam), **d)


# --- point encodings -----------------------------------------------------------------------------


def encode_points(p: np.ndarray, encoding: str) -> np.ndarray:
    if encoding == "float32":
        return p.astype(np.float32)
    if encoding == "float16":
        return p.astype(np.float16)
    return np.clip(np.round(p * 1000.0), -32768, 32767).astype(np.int16)


def decode_points(p: np.ndarray, encoding: str) -> np.ndarray:
    if encoding == "int16_mm":
        return p.astype(np.float32) / 1000.0
    return p.astype(np.float32)
