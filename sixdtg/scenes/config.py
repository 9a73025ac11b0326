"""The scene stage's configs (:class:`SceneConfig`, :class:`TableConfig`) and the table they describe."""

from __future__ import annotations

import functools
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import trimesh

from sixdtg import detmath
from sixdtg.config_check import MAX_SEED, check_fields, check_keys, check_range
from sixdtg.errors import ConfigError, InputError


@dataclass(frozen=True)
class TableConfig:
    size: tuple[float, float, float] = (1.0, 1.2, 0.6)
    """Box table (x, y, z) in metres, top at z = 0 (Contact-GraspNet's table)."""
    mesh: str | None = None
    """A table mesh instead of the box; its highest upward facet is the top (never a lower shelf)."""
    mesh_scale: float = 1.0
    mesh_up: str = "z"
    """Up axis of the table mesh: ``z``, or ``y`` for ShapeNetSem meshes."""
    margin: float = 0.02
    """Objects keep this distance (m) from the edge of the top."""

    def __post_init__(self):
        check_fields(self, "scenes.table", {"mesh_scale": (0, 1e6, "lo_open"), "margin": (0, 10)})
        for i, v in enumerate(self.size):
            check_range(v, f"scenes.table.size[{i}]", 0, 1000, "lo_open")
        if len(self.size) != 3 or min(self.size) <= 0:
            raise ConfigError(f"table size must be 3 positive lengths, got {self.size}")
        if self.mesh_up not in ("z", "y"):
            raise ConfigError(f"table mesh_up must be 'z' or 'y', got {self.mesh_up!r}")


@dataclass(frozen=True)
class SceneConfig:
    n_scenes: int = 4391
    seed: int = 0
    min_objects: int = 3
    max_objects: int = 6
    sigma: float = 0.15
    """Standard deviation (m) of the placement Gaussian around the table centre, per axis."""
    max_tries: int = 100
    clearance: float = 0.002
    """Smallest gap (m) between placed objects and cubes (fcl counts touching as collision)."""
    support_gap: float = 0.001
    """An object's lowest point sits this far (m) above its support."""
    stable_threshold: float = 0.005
    lift_height: float = 0.05
    cube_xy: float = 0.04
    """Footprint (m) of the lift cube; its height is lift_height."""
    train_fraction: float = 0.7
    novel_scene_fraction: float = 0.1
    val_fraction: float = 0.1
    """Share of the would-be train scenes that become ``val`` scenes (model selection), drawn from
    ``default_rng([seed, scene, VAL_STREAM])`` so that it changes nothing else in the scene."""
    novel_object_fraction: float = 0.15
    """Procedural libraries: fraction of object instances per category held out of train. AGD
    libraries hold out the objects of AGD's own test split instead."""
    scenes_per_shard: int = 32
    table: TableConfig = field(default_factory=TableConfig)

    def __post_init__(self):
        check_fields(
            self,
            "scenes",
            {
                "n_scenes": (1, 10**8),
                "seed": (0, MAX_SEED),
                "min_objects": (1, 64),
                "max_objects": (1, 64),
                "sigma": (0, 100, "lo_open"),
                "max_tries": (1, 10**6),
                "clearance": (0, 1),
                "support_gap": (0, 1),
                "stable_threshold": (0, 1, "hi_open"),
                "lift_height": (0, 10, "lo_open"),
                "cube_xy": (0, 10, "lo_open"),
                "train_fraction": (0, 1, "open"),
                "novel_scene_fraction": (0, 1, "hi_open"),
                "val_fraction": (0, 1, "hi_open"),
                "novel_object_fraction": (0, 1, "hi_open"),
                "scenes_per_shard": (1, 10**6),
            },
        )
        if self.n_scenes < 1:
            raise ConfigError(f"n_scenes must be >= 1, got {self.n_scenes}")
        if not 1 <= self.min_objects <= self.max_objects:
            raise ConfigError(f"need 1 <= min_objects <= max_objects, got {self.min_objects}..{self.max_objects}")
        if not 0 <= self.novel_scene_fraction < 1 or not 0 < self.train_fraction < 1:
            raise ConfigError("novel_scene_fraction must be in [0, 1) and train_fraction in (0, 1)")
        if not 0 <= self.novel_object_fraction < 1:
            raise ConfigError("novel_object_fraction must be in [0, 1)")
        if not 0 <= self.val_fraction < 1:
            raise ConfigError(f"val_fraction must be in [0, 1), got {self.val_fraction}")
        if self.scenes_per_shard < 1 or self.max_tries < 1 or self.sigma <= 0:
            raise ConfigError("scenes_per_shard, max_tries and sigma must be positive")

    def to_dict(self) -> dict:
        """JSON form (tuples as lists), as stored in the dataset's root attributes."""
        return json.loads(json.dumps(asdict(self)))

    @staticmethod
    def from_dict(d: dict) -> SceneConfig:
        d = check_keys(SceneConfig, d, "scenes")
        t = check_keys(TableConfig, d.pop("table", None) or {}, "scenes.table")
        size = t.get("size", TableConfig.size)
        t["size"] = tuple(size) if isinstance(size, (list, tuple)) else size
        return SceneConfig(table=TableConfig(**t), **d)


# --- the table -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Table:
    """The support: mesh in the world frame (top at z = 0), and the top polygon for footprints."""

    mesh: trimesh.Trimesh
    top_triangles: np.ndarray  # (F, 3, 2) xy triangles of the top face
    bounds_xy: np.ndarray  # (2, 2) of the top face
    is_box: bool
    half_xy: np.ndarray  # box tables: half size in x, y
    bottom_z: float

    def contains_xy(self, xy: np.ndarray, margin: float) -> np.ndarray:
        """(N,) bool: points lie on the top, at least ``margin`` from its edge (box tables: exact;
        mesh tables: inside a top triangle and ``margin`` inside the top's bounding box)."""
        lo, hi = self.bounds_xy[0] + margin, self.bounds_xy[1] - margin
        ok = np.all((xy >= lo) & (xy <= hi), axis=1)
        if self.is_box or not ok.any():
            return ok
        inside = np.zeros(len(xy), bool)
        for tri in self.top_triangles:
            a, b, c = tri
            v0, v1, v2 = c - a, b - a, xy - a
            dot2 = lambda p, q: p[..., 0] * q[..., 0] + p[..., 1] * q[..., 1]  # noqa: E731  (no BLAS)
            d00, d01, d11 = dot2(v0, v0), dot2(v0, v1), dot2(v1, v1)
            d20, d21 = dot2(v2, v0), dot2(v2, v1)
            den = d00 * d11 - d01 * d01
            if abs(den) < 1e-18:
                continue
            u = (d11 * d20 - d01 * d21) / den
            v = (d00 * d21 - d01 * d20) / den
            inside |= (u >= -1e-9) & (v >= -1e-9) & (u + v <= 1 + 1e-9)
        return ok & inside


TOP_WINDOW = 0.1
"""A table mesh's top is looked for within this height (m) below its highest upward surface."""


def make_table(cfg: TableConfig) -> Table:
    if cfg.mesh is None:
        sx, sy, sz = cfg.size
        m = trimesh.creation.box(extents=[sx, sy, sz])
        m.apply_translation([0, 0, -sz / 2])
        tri = np.array(
            [
                [[-sx / 2, -sy / 2], [sx / 2, -sy / 2], [sx / 2, sy / 2]],
                [[-sx / 2, -sy / 2], [sx / 2, sy / 2], [-sx / 2, sy / 2]],
            ]
        )
        return Table(m, tri, np.array([[-sx / 2, -sy / 2], [sx / 2, sy / 2]]), True, np.array([sx / 2, sy / 2]), -sz)
    path = Path(cfg.mesh)
    if not path.is_file():
        raise InputError(f"{path}: table mesh not found")
    m = trimesh.load(path, force="mesh")
    if not isinstance(m, trimesh.Trimesh) or len(m.faces) == 0:
        raise InputError(f"{path}: table mesh has no triangles")
    m.apply_scale(cfg.mesh_scale)
    if cfg.mesh_up == "y":
        m.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    # top face: upward-facing triangles grouped by height (5 mm bands); the top is the largest band
    # within TOP_WINDOW of the highest upward surface, so that a lower shelf (even a larger one) never
    # wins, nor a raised lip or a bump on the top
    up = np.nonzero(m.face_normals[:, 2] > detmath.cos(np.radians(10)))[0]
    if len(up) == 0:
        raise InputError(f"{path}: table mesh has no upward-facing top face")
    zc = m.triangles_center[up, 2]
    order = np.argsort(zc)
    band = np.concatenate([[0], np.cumsum(np.diff(zc[order]) > 0.005)])
    areas = np.bincount(band, weights=m.area_faces[up][order])
    zb = np.array([zc[order][band == b].mean() for b in range(len(areas))])
    near = np.nonzero(zb >= zb.max() - TOP_WINDOW)[0]
    best = int(near[np.argmax(areas[near])])
    top = up[order][band == best]
    z = float(np.average(m.triangles_center[top, 2], weights=m.area_faces[top]))
    tri = m.triangles[top][:, :, :2]
    centre = tri.reshape(-1, 2).mean(0)
    m.apply_translation([-centre[0], -centre[1], -z])
    tri = tri - centre
    b = np.array([tri.reshape(-1, 2).min(0), tri.reshape(-1, 2).max(0)])
    return Table(m, tri, b, False, (b[1] - b[0]) / 2, float(m.bounds[0, 2]))


@functools.lru_cache(maxsize=4)
def table_from_json(table_json: str) -> Table:
    """The table of a ``TableConfig`` given as sorted JSON (cached: workers build it once per config)."""
    t = json.loads(table_json)
    t["size"] = tuple(t["size"])
    return make_table(TableConfig(**t))


def scene_table(cfg: SceneConfig) -> Table:
    """The (cached) table of a scene config."""
    return table_from_json(json.dumps(asdict(cfg.table), sort_keys=True))
