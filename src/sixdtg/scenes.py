"""Cluttered tabletop scenes: object placement, lift cubes, and collision-free scene-level grasps.

Recipe (the paper's, "following ACRONYM", with Contact-GraspNet's table and stable-pose choice):

* Scene i draws all its randomness from ``default_rng([seed, i])``, so any scene can be rebuilt alone
  and the result does not depend on the number of workers.
* Its split is drawn first: ``test_novel`` with probability ``novel_scene_fraction``, else ``train``
  or ``test`` by ``train_fraction``. train/test scenes use only seen objects; ``test_novel`` scenes
  use held-out objects where the category has them.
* 3-6 objects (``min_objects``..``max_objects``) of different categories are placed one by one. Each
  gets a stable pose (``trimesh.poses.compute_stable_poses``, probability > ``stable_threshold``,
  chosen uniformly as in Contact-GraspNet), a uniform yaw, and a centre of mass at a position drawn
  from a 2-D Gaussian (``sigma``) around the table centre. A position is rejected when the object's
  footprint leaves the table top (minus ``margin``) or when it comes closer than ``clearance`` to an
  object or cube placed before (python-fcl distance). After ``max_tries`` rejections the object is
  skipped and the skip is recorded.
* Objects of lifted categories (``annotations/vocabulary.json``: knife, scissors) rest on a cube that
  puts their lowest point ``lift_height`` (5 cm) above the table, centred under their centre of mass.
* Every object-level grasp is moved into the world frame. It is dropped when the gripper, as fcl boxes
  at full opening, touches the table, a cube or another object. The object itself is not checked
  again: a rigid motion does not change gripper-object contact, so the object-level check
  (collision-free at full opening for sampled grasps, the source's own check for ACRONYM/AGD) is the
  tolerance, unchanged.

The world frame has z up, the table top at z = 0 and its centre at the origin.
"""

from __future__ import annotations

import functools
import hashlib
import json
import shutil
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import fcl
import numpy as np
import trimesh

from sixdtg import __version__, exact, gripper
from sixdtg import format as fmt
from sixdtg import store
from sixdtg.assets.library import AssetLibrary
from sixdtg.collision import GeometryCollider, bvh
from sixdtg.config_check import MAX_SEED, check_fields, check_keys, check_range
from sixdtg.errors import ConfigError, InputError
from sixdtg.parallel import check_workers, run_tasks
from sixdtg.util import build_lock, check_output
from sixdtg.vocab import vocabulary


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
        check_fields(self, "scenes", {
            "n_scenes": (1, 10**8), "seed": (0, MAX_SEED), "min_objects": (1, 64), "max_objects": (1, 64),
            "sigma": (0, 100, "lo_open"), "max_tries": (1, 10**6), "clearance": (0, 1), "support_gap": (0, 1),
            "stable_threshold": (0, 1, "hi_open"), "lift_height": (0, 10, "lo_open"), "cube_xy": (0, 10, "lo_open"),
            "train_fraction": (0, 1, "open"), "novel_scene_fraction": (0, 1, "hi_open"), "val_fraction": (0, 1, "hi_open"),
            "novel_object_fraction": (0, 1, "hi_open"), "scenes_per_shard": (1, 10**6)})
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
    def from_dict(d: dict) -> "SceneConfig":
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
        tri = np.array([[[-sx / 2, -sy / 2], [sx / 2, -sy / 2], [sx / 2, sy / 2]], [[-sx / 2, -sy / 2], [sx / 2, sy / 2], [-sx / 2, sy / 2]]])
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
    up = np.nonzero(m.face_normals[:, 2] > exact.cos(np.radians(10)))[0]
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


# --- assets as the scene builder sees them -------------------------------------------------------

@dataclass
class SceneAsset:
    asset_id: str
    category: int
    mesh: trimesh.Trimesh
    hull: np.ndarray  # (H, 3) convex hull vertices
    com: np.ndarray
    model: fcl.BVHModel
    stable: np.ndarray  # (S, 4, 4)
    grasps: np.ndarray  # (G, 4, 4)
    task_mask: np.ndarray
    width: np.ndarray
    point_xyz: np.ndarray  # (P, 3) task-oriented surface points, object frame
    point_mask: np.ndarray  # (P,) their task masks


STABLE_NORMAL_GRID = 1e-6
"""Stable resting facets are identified by their outward normal (object frame) rounded to this grid."""
STABLE_PROB_GRID = 1e-6
"""Stable-pose probabilities are rounded to this grid before the threshold and the order."""


def stable_poses(mesh: trimesh.Trimesh, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Stable resting rotations (S, 4, 4) with probability > threshold (renormalised), machine-independent.

    trimesh's quasi-static search (``compute_stable_poses`` with ``sigma = 0``) finds the resting facets
    and their probabilities. It uses LAPACK and numpy reductions, so its last bits vary between
    machines and its order of equally likely poses varies with them. Only the facets are kept from it:
    each pose is rebuilt from its facet's outward normal ``n`` on a ``STABLE_NORMAL_GRID`` grid as the
    rotation taking ``n`` to -z (:func:`sixdtg.exact.rotation_to_down`, no translation: the scene
    builder places the object), probabilities are put on a ``STABLE_PROB_GRID`` grid, and the poses are
    ordered by probability (highest first), then by normal.
    """
    with np.errstate(divide="ignore", invalid="ignore"):  # degenerate hull facets give NaN, then p = 0
        T, p = trimesh.poses.compute_stable_poses(mesh, sigma=0.0, n_samples=1, threshold=0.0)
    p = exact.quantize(np.nan_to_num(np.asarray(p, dtype=np.float64)), STABLE_PROB_GRID)
    T = np.asarray(T, dtype=np.float64).reshape(-1, 4, 4)
    # the facet that rests on the table: R n = (0, 0, -1), so n = -(third row of R)
    normals = exact.quantize(-T[:, 2, :3], STABLE_NORMAL_GRID)
    normals = normals / exact.norm3(normals)[:, None]
    order = np.lexsort((normals[:, 2], normals[:, 1], normals[:, 0], -p))
    p, normals = p[order], normals[order]
    keep = p > threshold
    if not keep.any():
        keep = p >= p.max()
    poses = np.tile(np.eye(4), (int(keep.sum()), 1, 1))
    for i, n in enumerate(normals[keep]):
        poses[i, :3, :3] = exact.rotation_to_down(n)
    return poses, p[keep] / exact.fsum(p[keep])


def _stable_task(task):
    lib_path, asset_id, threshold = task
    a = AssetLibrary(lib_path)[asset_id]
    return stable_poses(a.mesh, threshold)


def asset_table(lib: AssetLibrary, cfg: SceneConfig, *, workers=1, progress=False) -> tuple[dict, dict]:
    """Arrays and attrs of the asset table (held-out flags and stable poses of every asset)."""
    voc = vocabulary()
    ids = lib.ids()
    cats = np.array([voc.category_id(lib.entry(a)["category"]) for a in ids], dtype=np.int8)
    held = np.zeros(len(ids), bool)
    if lib.manifest["source"] == "acronym":
        held = np.array([lib.entry(a).get("split") == "test" for a in ids])
    else:
        for c in np.unique(cats):
            idx = np.nonzero(cats == c)[0]
            k = int(round(cfg.novel_object_fraction * len(idx)))
            rng = np.random.default_rng([cfg.seed, 104729, int(c)])
            held[rng.permutation(idx)[:k]] = True
    res: list = [None] * len(ids)
    tasks = [(str(lib.path), a, cfg.stable_threshold) for a in ids]
    for i, r in run_tasks(_stable_task, tasks, workers=workers, progress=progress, desc="stable poses", unit="obj"):
        res[i] = r
    offs = np.zeros(len(ids) + 1, dtype=np.int64)
    offs[1:] = np.cumsum([len(r[1]) for r in res])
    arrays = {"category": cats, "held_out": held, "stable_offsets": offs,
              "stable_poses": np.concatenate([r[0] for r in res]).astype(np.float64),
              "stable_probs": np.concatenate([r[1] for r in res]).astype(np.float64)}
    return arrays, {"asset_ids": ids, "library": str(lib.path)}


@functools.lru_cache(maxsize=4)
def _load_assets(lib_path: str, store_path: str) -> tuple[list[SceneAsset], dict]:
    """Every asset of the library with its stable poses, once per worker process."""
    lib = AssetLibrary(lib_path)
    arrays, attrs = store.read_group(Path(store_path) / fmt.ASSETS_GROUP)
    out = []
    for i, aid in enumerate(attrs["asset_ids"]):
        a = lib[aid]
        s0, s1 = arrays["stable_offsets"][i], arrays["stable_offsets"][i + 1]
        hull = a.mesh.convex_hull.vertices if len(a.mesh.vertices) > 3 else a.mesh.vertices
        com = exact.center_mass(a.mesh.vertices, a.mesh.faces)
        out.append(SceneAsset(aid, int(arrays["category"][i]), a.mesh, np.asarray(hull, dtype=np.float64), com,
                              bvh(a.mesh), arrays["stable_poses"][s0:s1], a.grasps, a.task_mask, a.width,
                              a.point_xyz, a.point_mask))
    return out, arrays


# --- one scene -------------------------------------------------------------------------------------

@dataclass
class Scene:
    index: int
    split: int
    objects: list  # (asset index, T_world_obj (4,4), stable index, support, cube index)
    cubes: list  # (T_world_cube (4,4), extents (3,))
    skipped: list  # asset indices


def _fcl_obj(model, T):
    return fcl.CollisionObject(model, fcl.Transform(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3])))


def _too_close(new_objs, placed, clearance: float) -> bool:
    req = fcl.DistanceRequest()
    creq = fcl.CollisionRequest()
    for a in new_objs:
        for b in placed:
            if fcl.collide(a, b, creq, fcl.CollisionResult()) > 0:
                return True
            if fcl.distance(a, b, req, fcl.DistanceResult()) < clearance:
                return True
    return False


VAL_STREAM = 7004
"""Seed stream of the val draw of a scene (the other streams: sixdtg.dataset, 7001-7003)."""


def generate_scene(index: int, assets: list[SceneAsset], arrays: dict, table: Table, cfg: SceneConfig) -> Scene:
    """Place the objects of scene ``index`` (randomness from ``default_rng([seed, index])``)."""
    voc = vocabulary()
    rng = np.random.default_rng([cfg.seed, index])
    u = rng.random()
    split = 2 if u < cfg.novel_scene_fraction else (0 if rng.random() < cfg.train_fraction else 1)
    if split == 0 and np.random.default_rng([cfg.seed, index, VAL_STREAM]).random() < cfg.val_fraction:
        split = fmt.SPLITS.index("val")  # seen objects, like train
    held = arrays["held_out"]
    cats = arrays["category"]
    by_cat = {}
    for c in np.unique(cats):
        seen = np.nonzero((cats == c) & ~held)[0]
        novel = np.nonzero((cats == c) & held)[0]
        pool = novel if split == 2 and len(novel) else seen
        if len(pool):
            by_cat[int(c)] = pool
    avail = sorted(by_cat)
    n = int(rng.integers(cfg.min_objects, cfg.max_objects + 1))
    n = min(n, len(avail))
    chosen = rng.choice(avail, size=n, replace=False)
    lifted = {voc.category_id(c) for c in voc.lifted}
    placed_fcl: list = []
    table_obj = None if table.is_box else _fcl_obj(_table_model(table), np.eye(4))
    objects, cubes, skipped = [], [], []
    for c in chosen:
        ai = int(rng.choice(by_cat[int(c)]))
        a = assets[ai]
        lift = int(c) in lifted
        ok = False
        for _ in range(cfg.max_tries):
            si = int(rng.integers(len(a.stable)))
            # all pose arithmetic elementwise (sixdtg.exact): placement decisions must not depend on BLAS
            R = exact.matmul(exact.rot_z(rng.uniform(0, 2 * np.pi)), a.stable[si])
            xy = rng.normal(0.0, cfg.sigma, 2)
            hull = exact.transform(R, a.hull)
            com = exact.transform(R, a.com)
            support = cfg.lift_height if lift else 0.0
            T = R.copy()
            T[:2, 3] += xy - com[:2]
            T[2, 3] += support + cfg.support_gap - hull[:, 2].min()
            foot = hull[:, :2] + (xy - com[:2])
            if not table.contains_xy(foot, cfg.table.margin).all():
                continue
            new = [_fcl_obj(a.model, T)]
            cube = None
            if lift:
                h = cfg.cube_xy / 2
                cube_foot = xy + np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
                if not table.contains_xy(cube_foot, cfg.table.margin).all():
                    continue
                Tc = np.eye(4)
                Tc[:3, 3] = [xy[0], xy[1], cfg.lift_height / 2]
                ext = np.array([cfg.cube_xy, cfg.cube_xy, cfg.lift_height])
                cube = (Tc, ext)
                new.append(_fcl_obj(_box_model(tuple(ext)), Tc))
            if _too_close(new, placed_fcl, cfg.clearance):
                continue
            if table_obj is not None and any(fcl.collide(o, table_obj, fcl.CollisionRequest(), fcl.CollisionResult()) for o in new):
                continue  # a mesh table's lip, bump or frame
            placed_fcl.extend(new)
            ci = -1
            if cube is not None:
                ci = len(cubes)
                cubes.append(cube)
            objects.append((ai, T, si, fmt.SUPPORT_CUBE if lift else fmt.SUPPORT_TABLE, ci))
            ok = True
            break
        if not ok:
            skipped.append(ai)
    return Scene(index, split, objects, cubes, skipped)


_TABLE_MODELS: dict = {}


def _table_model(table: Table) -> fcl.BVHModel:
    key = id(table)
    if key not in _TABLE_MODELS:
        _TABLE_MODELS[key] = bvh(table.mesh)
    return _TABLE_MODELS[key]


@functools.lru_cache(maxsize=8)
def _box_model(ext: tuple) -> fcl.BVHModel:
    return bvh(trimesh.creation.box(extents=ext))


_BOX_CORNERS = None


def _gripper_corners() -> np.ndarray:
    """(24, 3) corners of the three gripper boxes at full opening, gripper frame."""
    global _BOX_CORNERS
    if _BOX_CORNERS is None:
        sgn = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
        _BOX_CORNERS = np.concatenate([c + sgn * e / 2 for e, c in gripper.collision_boxes(gripper.MAX_WIDTH)])
    return _BOX_CORNERS


def scene_geometry(scene: Scene, assets: list[SceneAsset], table: Table):
    """Meshes and poses of everything in the scene: [(kind, index, mesh, T_world_mesh)], table first."""
    out = [("table", 0, table.mesh, np.eye(4))]
    for j, (Tc, ext) in enumerate(scene.cubes):
        out.append(("cube", j, trimesh.creation.box(extents=ext), Tc))
    for k, (ai, T, *_rest) in enumerate(scene.objects):
        out.append(("object", k, assets[ai].mesh, T))
    return out


def prune_grasps(scene: Scene, assets: list[SceneAsset], table: Table):
    """Collision-free scene-level grasps of every object.

    Returns dict of arrays (pose (G,4,4) f64, object (G,), source (G,), task_mask, width) and the
    number of grasps checked. A vectorised broad phase settles the clear cases exactly (no gripper
    box corner below the table top and no overlap of the gripper's bounding box with any other
    geometry's -> free; a box corner inside a box table -> collides); fcl decides the rest.
    """
    corners = _gripper_corners()
    geo = scene_geometry(scene, assets, table)
    models = [_table_model(table)] + [_box_model(tuple(ext)) for _, ext in scene.cubes] + [assets[o[0]].model for o in scene.objects]
    poses = [g[3] for g in geo]
    aabbs = []
    for kind, _, mesh, T in geo:
        v = exact.transform(T, mesh.vertices if kind != "object" else assets[scene.objects[_][0]].hull)
        aabbs.append((v.min(0), v.max(0)))
    out = {k: [] for k in ("pose", "object", "source", "task_mask", "width")}
    n_checked = 0
    for k, (ai, T_obj, *_r) in enumerate(scene.objects):
        a = assets[ai]
        if len(a.grasps) == 0:
            continue
        Tw = exact.matmul(T_obj, a.grasps)
        n_checked += len(Tw)
        cw = exact.transform(Tw[:, None], corners)  # (N, 24, 3)
        lo, hi = cw.min(1), cw.max(1)
        below = cw[:, :, 2] < 1e-9
        any_below = below.any(1)
        certain = np.zeros(len(Tw), bool)
        if table.is_box:
            inside = below & (cw[:, :, 2] > table.bottom_z) & (np.abs(cw[:, :, 0]) < table.half_xy[0]) & (np.abs(cw[:, :, 1]) < table.half_xy[1])
            certain = inside.any(1)
        others = [g for g in range(1, len(geo)) if not (geo[g][0] == "object" and geo[g][1] == k)]
        overlap = np.zeros(len(Tw), bool)
        for g in others:
            glo, ghi = aabbs[g]
            overlap |= np.all((lo <= ghi) & (hi >= glo), axis=1)
        undecided = ~certain & (any_below | overlap)
        free = ~certain & ~undecided
        if undecided.any():
            sel = [0] + others
            col = GeometryCollider.from_models([models[g] for g in sel], [poses[g] for g in sel])
            idx = np.nonzero(undecided)[0]
            free[idx] = ~col.gripper_collides(Tw[idx])
        idx = np.nonzero(free)[0]
        out["pose"].append(Tw[idx])
        out["object"].append(np.full(len(idx), k, np.int8))
        out["source"].append(idx.astype(np.int32))
        out["task_mask"].append(a.task_mask[idx])
        out["width"].append(a.width[idx])
    if not out["pose"]:
        return {"pose": np.zeros((0, 4, 4)), "object": np.zeros(0, np.int8), "source": np.zeros(0, np.int32),
                "task_mask": np.zeros(0, np.uint8), "width": np.zeros(0, np.float32)}, n_checked
    return {k: np.concatenate(v) for k, v in out.items()}, n_checked


# --- shards ----------------------------------------------------------------------------------------

def _pack(scenes: list[Scene], grasps: list[dict], checked: list[int], assets) -> dict:
    def offs(counts):
        o = np.zeros(len(counts) + 1, np.int64)
        o[1:] = np.cumsum(counts)
        return o

    objs = [o for s in scenes for o in s.objects]
    cubes = [c for s in scenes for c in s.cubes]
    return {
        "scene_index": np.array([s.index for s in scenes], np.int64),
        "scene_split": np.array([s.split for s in scenes], np.int8),
        "obj_offsets": offs([len(s.objects) for s in scenes]),
        "obj_asset": np.array([o[0] for o in objs], np.int32),
        "obj_category": np.array([assets[o[0]].category for o in objs], np.int8),
        "obj_pose": np.array([o[1] for o in objs], np.float64).reshape(-1, 4, 4),
        "obj_stable": np.array([o[2] for o in objs], np.int32),
        "obj_support": np.array([o[3] for o in objs], np.int8),
        "obj_cube": np.array([o[4] for o in objs], np.int32),
        "cube_offsets": offs([len(s.cubes) for s in scenes]),
        "cube_pose": np.array([c[0] for c in cubes], np.float64).reshape(-1, 4, 4),
        "cube_extents": np.array([c[1] for c in cubes], np.float64).reshape(-1, 3),
        "skip_offsets": offs([len(s.skipped) for s in scenes]),
        "skip_asset": np.array([a for s in scenes for a in s.skipped], np.int32),
        "grasp_offsets": offs([len(g["pose"]) for g in grasps]),
        "grasp_pose": np.concatenate([g["pose"] for g in grasps]).astype(np.float32).reshape(-1, 4, 4),
        "grasp_object": np.concatenate([g["object"] for g in grasps]).astype(np.int8),
        "grasp_task_mask": np.concatenate([g["task_mask"] for g in grasps]).astype(np.uint8),
        "grasp_source": np.concatenate([g["source"] for g in grasps]).astype(np.int32),
        "grasp_width": np.concatenate([g["width"] for g in grasps]).astype(np.float32),
        "n_checked": np.array(checked, np.int64),
    }


GRASP_CHUNK_ROWS = 8192
"""Scene-level grasp arrays are stored in chunks of this many rows, so that one scene's grasps read
without decoding the whole shard."""


def scene_grasps(path, index: int, scenes_per_shard: int) -> dict:
    """The grasp arrays of one scene (``pose``, ``object``, ``task_mask``, ``source``, ``width``),
    reading only the chunks that hold them."""
    shard, k = divmod(index, scenes_per_shard)
    h = _grasp_handles(str(Path(path).resolve()), shard)
    g0, g1 = int(h["offsets"][k]), int(h["offsets"][k + 1])
    return {n: h[n][g0:g1] for n in ("pose", "object", "task_mask", "source", "width")}


@functools.lru_cache(maxsize=64)
def _grasp_handles(path: str, shard: int) -> dict:
    sp = Path(path) / fmt.SCENES_GROUP / store.shard_name(shard)
    arrs = store.open_arrays(sp, ["grasp_offsets", "grasp_pose", "grasp_object", "grasp_task_mask", "grasp_source", "grasp_width"])
    out = {n.replace("grasp_", ""): a for n, a in arrs.items()}
    out["offsets"] = out["offsets"][...]
    return out


def build_shard(task) -> dict:
    """Build and write one shard; module level so that process pools and Dask can run it."""
    lib_path, store_path, cfg_dict, shard = task
    cfg = SceneConfig.from_dict(cfg_dict)
    t0 = time.perf_counter()
    assets, arrays = _load_assets(lib_path, store_path)
    table = _table(json.dumps(asdict(cfg.table), sort_keys=True))
    first = shard * cfg.scenes_per_shard
    idx = range(first, min(first + cfg.scenes_per_shard, cfg.n_scenes))
    scenes, grasps, checked = [], [], []
    for i in idx:
        s = generate_scene(i, assets, arrays, table, cfg)
        g, n = prune_grasps(s, assets, table)
        scenes.append(s)
        grasps.append(g)
        checked.append(n)
    packed = _pack(scenes, grasps, checked, assets)
    store.write_group(Path(store_path) / fmt.SCENES_GROUP / store.shard_name(shard), packed,
                      {"shard": shard, "first_scene": first, "n_scenes": len(scenes)},
                      chunk_rows={k: GRASP_CHUNK_ROWS for k in packed if k.startswith("grasp_") and k != "grasp_offsets"})
    return {"shard": shard, "scenes": len(scenes), "grasps": int(len(packed["grasp_pose"])),
            "checked": int(packed["n_checked"].sum()), "seconds": time.perf_counter() - t0}


@functools.lru_cache(maxsize=4)
def _table(table_json: str) -> Table:
    t = json.loads(table_json)
    t["size"] = tuple(t["size"])
    return make_table(TableConfig(**t))


def check_config(cfg: SceneConfig, assets_arrays: dict, hulls: dict, table: Table) -> None:
    """Up-front errors for configs that cannot work."""
    voc = vocabulary()
    cats = assets_arrays["category"]
    present = {int(c) for c in np.unique(cats)}
    if cfg.max_objects > len(present):
        raise ConfigError(f"max_objects = {cfg.max_objects} but the library has only {len(present)} categories "
                          f"({', '.join(voc.categories[c] for c in sorted(present))}); objects in a scene have different categories")
    for c in present:
        if not np.any((cats == c) & ~assets_arrays["held_out"]):
            raise ConfigError(f"category {voc.categories[c]} has no seen (not held-out) objects; lower novel_object_fraction")
    if cfg.novel_scene_fraction > 0 and not assets_arrays["held_out"].any():
        raise ConfigError("novel_scene_fraction > 0 but no object is held out; set novel_scene_fraction = 0 or hold objects out")
    top = table.bounds_xy[1] - table.bounds_xy[0] - 2 * cfg.table.margin
    for aid, (cat, foot) in hulls.items():
        if foot > top.min():
            raise ConfigError(f"table top ({top[0]:.3f} x {top[1]:.3f} m inside the margin) is smaller than object {aid} "
                              f"(footprint {foot:.3f} m in its flattest stable pose)")


def _footprints(assets: list[SceneAsset]) -> dict:
    """Smallest footprint diameter over the stable poses of each asset."""
    out = {}
    for a in assets:
        best = np.inf
        for T in a.stable:
            h = exact.rotate(T[:3, :3], a.hull)
            ext = h[:, :2].max(0) - h[:, :2].min(0)
            best = min(best, float(ext.min()))
        out[a.asset_id] = (a.category, best)
    return out


def _library_digest(lib: AssetLibrary) -> str:
    return hashlib.sha256((lib.path / fmt.MANIFEST).read_bytes()).hexdigest()[:16]


def build_scenes(library, out, cfg: SceneConfig, *, workers: int = 1, dask_scheduler: str | None = None,
                 progress: bool = False) -> dict:
    """Build (or resume) the scenes of a dataset store. Returns a summary dict."""
    lib = AssetLibrary(library)
    out = Path(out)
    workers = check_workers(workers)
    check_output(out, own=store.DATASET_ENTRIES, inputs={"asset library": lib.path},
                 marker=("zarr.json", store.is_dataset_root), what="dataset")
    existed = out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{out}: cannot create the dataset folder ({exc.strerror or exc})") from None
    t0 = time.perf_counter()
    created = False
    try:
        with build_lock(out / fmt.LOCK):
            created = not (out / "zarr.json").is_file()
            attrs = {"format": fmt.DATASET_FORMAT, "format_version": fmt.DATASET_VERSION, "toolkit_version": __version__,
                     "config": {"scenes": cfg.to_dict()}, "seed": cfg.seed, "library": str(lib.path.resolve()),
                     "library_digest": _library_digest(lib)}
            store.create_or_open_root(out, attrs, compare_keys=("format", "format_version", "config", "library_digest"),
                                      reset_entries=_unfinished_scene_entries(out))
            agroup = out / fmt.ASSETS_GROUP
            if not (agroup / "zarr.json").is_file():
                arrays, aattrs = asset_table(lib, cfg, workers=workers, progress=progress)
                store.write_group(agroup, arrays, aattrs)
            _load_assets.cache_clear()
            assets, arrays = _load_assets(str(lib.path), str(out))
            table = make_table(cfg.table)
            check_config(cfg, arrays, _footprints(assets), table)
            created = False  # from here on, shards are work worth keeping
            return _build_scene_shards(lib, out, cfg, workers, dask_scheduler, progress, t0)
    except BaseException:
        if created:  # a store this run started and that holds no scenes: leave nothing behind
            for n in ("zarr.json", fmt.ASSETS_GROUP, fmt.SCENES_GROUP):
                p = out / n
                if p.is_dir():
                    shutil.rmtree(p, ignore_errors=True)
                else:
                    p.unlink(missing_ok=True)
            if not existed and out.is_dir() and not any(out.iterdir()):
                out.rmdir()
        raise


def _unfinished_scene_entries(out: Path):
    """For :func:`sixdtg.store.create_or_open_root`: a store of another config that holds no complete
    scene shard (a run refused or stopped before its first shard) is started again; one with shards is
    refused."""
    def reset(old: dict):
        if old.get("format") != fmt.DATASET_FORMAT or old.get("scenes_complete"):
            return None
        if store.complete_groups(out / fmt.SCENES_GROUP):
            return None
        return [fmt.ASSETS_GROUP, fmt.SCENES_GROUP]
    return reset


def _build_scene_shards(lib, out: Path, cfg: SceneConfig, workers: int, dask_scheduler, progress: bool, t0: float) -> dict:
    """The scene shards still to build, then the summary (under the build lock)."""
    sdir = out / fmt.SCENES_GROUP
    store.remove_partial(sdir)
    n_shards = -(-cfg.n_scenes // cfg.scenes_per_shard)
    done = set(store.complete_groups(sdir))
    todo = [s for s in range(n_shards) if store.shard_name(s) not in done]
    tasks = [(str(lib.path.resolve()), str(out.resolve()), cfg.to_dict(), s) for s in todo]
    stats = []
    if dask_scheduler and tasks:  # a complete store needs no scheduler
        stats = _run_dask(tasks, dask_scheduler, progress)
    else:
        for _, r in run_tasks(build_shard, tasks, workers=workers, progress=progress, desc="scene shards", unit="shard"):
            stats.append(r)
    summary = summarize_scenes(out)
    summary["built_shards"] = len(todo)
    summary["seconds"] = time.perf_counter() - t0
    store.update_root_attrs(out, scenes_complete=True, scenes_summary={k: v for k, v in summary.items() if k != "seconds"})
    return summary


def _run_dask(tasks, address: str, progress: bool, fn=None, desc: str = "scene shards"):
    """Run per-shard tasks on an existing Dask cluster (the same functions as the local pool)."""
    from sixdtg.errors import require

    distributed = require("distributed", "dask")
    from sixdtg.parallel import progress_bar

    try:
        client = distributed.Client(address, timeout=DASK_CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError, TypeError) as exc:
        raise InputError(f"cannot reach the Dask scheduler {address!r} within {DASK_CONNECT_TIMEOUT} s "
                         f"({type(exc).__name__}: {exc})") from None
    with client:
        futs = client.map(fn or build_shard, tasks, pure=False)
        out = []
        with progress_bar(len(futs), desc, "shard", progress) as bar:
            for f in distributed.as_completed(futs):
                out.append(f.result())
                bar.update(1)
    return out


DASK_CONNECT_TIMEOUT = 10
"""Seconds to wait for a Dask scheduler before the build stops with an error."""


# --- reading scenes --------------------------------------------------------------------------------

def iter_shards(path):
    """Yield ``(shard name, arrays)`` of every complete scene shard."""
    sdir = Path(path) / fmt.SCENES_GROUP
    for name in store.complete_groups(sdir):
        arrays, _ = store.read_group(sdir / name)
        yield name, arrays


def summarize_scenes(path) -> dict:
    voc = vocabulary()
    n_sc = n_obj = n_g = n_chk = n_skip = n_cube = 0
    per_task = {t: 0 for t in voc.tasks}
    per_split = {s: 0 for s in fmt.SPLITS}
    stable_only = 0
    for _, a in iter_shards(path):
        n_sc += len(a["scene_index"])
        n_obj += len(a["obj_asset"])
        n_g += len(a["grasp_pose"])
        n_chk += int(a["n_checked"].sum())
        n_skip += len(a["skip_asset"])
        n_cube += len(a["cube_pose"])
        for i, s in enumerate(fmt.SPLITS):
            per_split[s] += int(np.count_nonzero(a["scene_split"] == i))
        m = a["grasp_task_mask"]
        stable_only += int(np.count_nonzero(m == 0))
        for t in voc.tasks:
            per_task[t] += int(np.count_nonzero(m & (1 << voc.task_id(t))))
    return {"scenes": n_sc, "objects": n_obj, "cubes": n_cube, "skipped_objects": n_skip, "grasps_checked": n_chk,
            "grasps_kept": n_g, "task_grasps": sum(per_task.values()), "stable_only_grasps": stable_only,
            "task_grasps_per_task": per_task, "scenes_per_split": per_split}


@functools.lru_cache(maxsize=4)
def _scene_shard(path: str, shard: int) -> dict:
    return store.read_group(Path(path) / fmt.SCENES_GROUP / store.shard_name(shard))[0]


def load_scene(path, index: int, scenes_per_shard: int | None = None) -> tuple[Scene, dict]:
    """Scene ``index`` of a store and its grasp arrays (the shard is cached)."""
    path = Path(path)
    if scenes_per_shard is None:
        scenes_per_shard = SceneConfig.from_dict(store.root_attrs(path)["config"]["scenes"]).scenes_per_shard
    shard, k = divmod(index, scenes_per_shard)
    a = _scene_shard(str(path.resolve()), shard)
    o0, o1 = a["obj_offsets"][k], a["obj_offsets"][k + 1]
    c0, c1 = a["cube_offsets"][k], a["cube_offsets"][k + 1]
    q0, q1 = a["skip_offsets"][k], a["skip_offsets"][k + 1]
    g0, g1 = a["grasp_offsets"][k], a["grasp_offsets"][k + 1]
    objs = [(int(a["obj_asset"][i]), a["obj_pose"][i], int(a["obj_stable"][i]), int(a["obj_support"][i]), int(a["obj_cube"][i])) for i in range(o0, o1)]
    cubes = [(a["cube_pose"][j], a["cube_extents"][j]) for j in range(c0, c1)]
    s = Scene(int(a["scene_index"][k]), int(a["scene_split"][k]), objs, cubes, [int(x) for x in a["skip_asset"][q0:q1]])
    g = {n: a[f"grasp_{n}"][g0:g1] for n in ("pose", "object", "task_mask", "source", "width")}
    return s, g
