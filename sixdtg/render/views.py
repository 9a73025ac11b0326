"""The render stage: rendered views, per-point labels and (point cloud, object, task) triplets.

``sixdtg render DATASET`` adds to a store that holds scenes (:mod:`sixdtg.scenes`):

* ``views_per_scene`` (2) cameras per scene, drawn from ``default_rng([seed, scene, CAMERA_STREAM])``
  (:func:`sixdtg.render.sample_camera_poses`), rendered offscreen (EGL, OSMesa or embree ray casting).
* Per view: the valid depth pixels as points in the OpenCV camera frame, optionally with depth noise,
  resampled to ``n_points`` (20000: the valid pixels of lowest random priority, cycled when fewer
  are valid), and per point the
  instance id, the category id and the task bit mask of the asset's task-oriented point nearest to it
  (in the object's frame).
* Triplets: for every view, every object with at least ``min_target_points`` of the resampled points
  and every task of its category with at least one surviving scene-level task grasp. The split is the
  scene's; in a ``test_novel`` scene, a target that is not held out belongs to ``test``.

The layout is in :mod:`sixdtg.format` and ``docs/formats.md``. Each view shard is written whole by one
writer and records the sha256 of its arrays; the dataset's content hash combines the scene shards,
the view shards and the triplet table, so an interrupted and resumed build has the same hash as an
uninterrupted one.
"""

from __future__ import annotations

import functools
import hashlib
import json
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from sixdtg import detmath, identity, seeds, store
from sixdtg import format as fmt
from sixdtg.dataset import dataset_summary
from sixdtg.errors import InputError
from sixdtg.fileio import atomic_write_text, build_lock, read_json
from sixdtg.parallel import check_workers, run_dask, run_tasks
from sixdtg.reader import StoreReader
from sixdtg.render.camera import Intrinsics, add_depth_noise, depth_to_points, sample_camera_poses
from sixdtg.render.config import RenderConfig, encode_points
from sixdtg.render.renderer import Renderer, available_backend
from sixdtg.scenes.asset_table import load_scene_assets
from sixdtg.scenes.config import SceneConfig, scene_table
from sixdtg.visibility import visible_ids
from sixdtg.vocab import count_task, vocabulary

# --- one view --------------------------------------------------------------------------------------


def camera_poses(seed: int, scene: int, cfg: RenderConfig) -> np.ndarray:
    """(views_per_scene, 4, 4) T_world_cam of a scene's cameras."""
    return sample_camera_poses(
        np.random.default_rng([seed, scene, seeds.CAMERA_STREAM]), cfg.camera, cfg.views_per_scene
    )


_TREES: dict = {}
_RENDERERS: dict = {}


def _tree(key: tuple, points: np.ndarray) -> cKDTree:
    """KD-tree of an asset's task-oriented points, once per worker process."""
    if key not in _TREES:
        _TREES[key] = cKDTree(points)
    return _TREES[key]


def _renderer(intr: Intrinsics, backend: str) -> Renderer:
    key = (intr, backend)
    if key not in _RENDERERS:
        _RENDERERS[key] = Renderer(intr, backend)
    return _RENDERERS[key]


@functools.lru_cache(maxsize=4)
def _reader(store_path: str) -> StoreReader:
    """The store's reader, once per worker process (its shard cache serves the views of a scene)."""
    return StoreReader(store_path)


def render_view(
    store_path: str, lib_path: str, seed: int, scene_cfg: SceneConfig, cfg: RenderConfig, backend: str, view_index: int
) -> tuple[dict, list]:
    """Render one view: its arrays (see ``VIEW_ARRAYS``) and its triplets, as rows of
    ``(view, scene, object, category, task, split, asset, n_points, n_gt)`` (``TRIPLET_ARRAYS``)."""
    voc = vocabulary()
    scene_index, j = divmod(view_index, cfg.views_per_scene)
    assets, asset_arrays = load_scene_assets(lib_path, store_path)
    table = scene_table(scene_cfg)
    reader = _reader(store_path)
    sc = reader.scene(scene_index)
    g = reader.scene_rows(scene_index, ("grasp_object", "grasp_task_mask"))
    T_wc = camera_poses(seed, scene_index, cfg)[j]
    intr = cfg.camera.resolved_intrinsics()
    meshes, poses, ids = _scene_meshes(table, sc, assets)
    depth, inst = _renderer(intr, backend).render(meshes, poses, ids, T_wc)
    # which objects are visible enough to be targets: the machine-independent float64 ray cast
    seen = visible_ids(meshes, poses, ids, T_wc, intr, cfg.visibility_stride)
    n_seen = int(np.count_nonzero(seen >= 0))
    if cfg.depth_noise:
        depth = add_depth_noise(
            depth, np.random.default_rng([seed, scene_index, j, seeds.NOISE_STREAM]), cfg.noise_sigma, cfg.noise_clip
        )
    pts, pix = depth_to_points(depth, intr)
    lab = inst.ravel()[pix]
    n_valid = len(pts)
    rng = np.random.default_rng([seed, scene_index, j, seeds.RESAMPLE_STREAM])
    N = cfg.n_points
    pts, lab = _resample(pts, lab, pix, depth.size, rng, N)
    category = np.full(N, fmt.NO_CATEGORY, np.int8)
    mask = np.zeros(N, np.uint8)
    T_cw_points = detmath.transform(T_wc, pts.astype(np.float64))  # world frame
    triplets = []
    for k, o in enumerate(sc.objects):
        ai, T_obj = o.asset, o.pose
        on = lab == fmt.OBJECT_INSTANCE_BASE + k
        a = assets[ai]
        category[on] = a.category
        if on.any():
            p_obj = detmath.rotate(T_obj[:3, :3].T, T_cw_points[on] - T_obj[:3, 3])
            _, nn = _tree((lib_path, a.asset_id), a.point_xyz).query(p_obj)
            mask[on] = a.point_mask[nn]
        n_on = int(on.sum())
        n_vis = int(np.count_nonzero(seen == fmt.OBJECT_INSTANCE_BASE + k))
        # expected resampled points n_points * n_vis / n_seen >= min_target_points, in integers
        if n_vis > 0 and n_vis * cfg.n_points >= cfg.min_target_points * n_seen:
            split = sc.split  # a seen target in a test_novel scene belongs to test
            if fmt.SPLITS[split] == "test_novel" and not asset_arrays["held_out"][ai]:
                split = fmt.SPLITS.index("test")
            gm = g["grasp_task_mask"][g["grasp_object"] == k]
            for t in voc.tasks_of(voc.categories[a.category]):
                n_gt = count_task(gm, t)
                if n_gt:
                    triplets.append((view_index, scene_index, k, a.category, voc.task_id(t), split, ai, n_on, n_gt))
    arrays = {
        "view_index": view_index,
        "scene_index": scene_index,
        "T_world_cam": T_wc,
        "intrinsics": np.array([intr.fx, intr.fy, intr.cx, intr.cy, intr.width, intr.height], np.float64),
        "points": encode_points(pts, cfg.point_encoding),
        "instance": np.where(lab < 0, -1, lab).astype(np.int16),
        "category": category,
        "task_mask": mask,
        "n_valid": n_valid,
    }
    return arrays, triplets


def _scene_meshes(table, sc, assets) -> tuple[list, list, list]:
    """(meshes, T_world_mesh poses, instance ids) of a scene: the table, its cubes, then its objects."""
    meshes, poses, ids = [table.mesh], [np.eye(4)], [fmt.INSTANCE_TABLE]
    for c, cube in enumerate(sc.cubes):
        meshes.append(_cube_mesh(tuple(cube.extents)))
        poses.append(cube.pose)
        ids.append(1 + c)
    for k, o in enumerate(sc.objects):
        meshes.append(assets[o.asset].mesh)
        poses.append(o.pose)
        ids.append(fmt.OBJECT_INSTANCE_BASE + k)
    return meshes, poses, ids


def _resample(pts: np.ndarray, lab: np.ndarray, pix: np.ndarray, n_pixels: int, rng, N: int):
    """(points (N, 3), labels (N,)) resampled from a view's valid pixels ``pix`` of ``n_pixels``.

    Resampling by a random priority per *pixel*: the N valid pixels of lowest priority (cycled when
    fewer are valid). A pixel's chance does not depend on which other pixels are valid, so two
    backends that differ on a silhouette pixel still pick the same points everywhere else."""
    priority = rng.random(n_pixels)
    if len(pts) == 0:
        return np.zeros((N, 3), np.float32), np.full(N, -1, np.int64)
    pr = priority[pix]
    if len(pts) > N:  # the N lowest priorities, in priority order (argpartition, then a small sort)
        part = np.argpartition(pr, N - 1)[:N]
        sel = part[np.argsort(pr[part], kind="stable")]
    else:
        sel = np.resize(np.argsort(pr, kind="stable"), N)
    return pts[sel], lab[sel]


@functools.lru_cache(maxsize=8)
def _cube_mesh(ext: tuple):
    import trimesh

    return trimesh.creation.box(extents=ext)


def _hash_arrays(arrays: dict) -> str:
    h = hashlib.sha256()
    for k in sorted(arrays):
        a = np.ascontiguousarray(arrays[k])
        h.update(f"{k}|{a.dtype.str}|{a.shape}|".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def render_shard(task) -> dict:
    """Render and write one view shard (module level for process pools and Dask)."""
    store_path, lib_path, seed, scene_cfg_d, cfg_d, backend, shard = task
    scene_cfg = SceneConfig.from_dict(scene_cfg_d)
    cfg = RenderConfig.from_dict(cfg_d)
    t0 = time.perf_counter()
    n_views = scene_cfg.n_scenes * cfg.views_per_scene
    first = shard * cfg.views_per_shard
    views = range(first, min(first + cfg.views_per_shard, n_views))
    rows, trips = [], []
    for v in views:
        arrays, tr = render_view(store_path, lib_path, seed, scene_cfg, cfg, backend, v)
        rows.append(arrays)
        trips.extend(tr)
    out = {k: np.stack([np.asarray(r[k]) for r in rows]) for k in rows[0]}
    tr = np.array(trips, dtype=np.int64).reshape(-1, len(fmt.TRIPLET_ARRAYS))
    for i, spec in enumerate(fmt.TRIPLET_ARRAYS):  # the column order of render_view's rows
        out[f"trip_{spec.path}"] = tr[:, i].astype(spec.dtype)
    digest = _hash_arrays(out)
    store.write_group(
        Path(store_path) / fmt.VIEWS_GROUP / store.shard_name(shard),
        out,
        {"shard": shard, "first_view": first, "n_views": len(rows), "sha256": digest},
        row_chunked=("points", "instance", "category", "task_mask"),
    )
    return {"shard": shard, "views": len(rows), "triplets": len(tr), "seconds": time.perf_counter() - t0}


# --- the build -------------------------------------------------------------------------------------


def build_render(
    dataset,
    cfg: RenderConfig = RenderConfig(),
    *,
    backend: str = "auto",
    workers: int = 1,
    dask_scheduler: str | None = None,
    progress: bool = False,
    plan=None,
) -> dict:
    """Render the views of a scene store, write triplets and the content hash. Resumable.

    ``plan(n)``, when given, is called after the checks and before the first view shard with the number
    of views still to render."""
    path = Path(dataset)
    StoreReader(path).require("scenes")
    workers = check_workers(workers)
    t0 = time.perf_counter()
    used = available_backend(backend)
    with build_lock(path / fmt.LOCK):
        attrs = store.root_attrs(path)  # as it is under the lock
        scene_cfg = SceneConfig.from_dict(attrs["config"]["scenes"])
        lib_path = str(Path(attrs["library"]))
        n_views = scene_cfg.n_scenes * cfg.views_per_scene
        n_shards = -(-n_views // cfg.views_per_shard)
        vdir = path / fmt.VIEWS_GROUP
        store.remove_partial(vdir)
        done = set(store.complete_groups(vdir))
        todo = [s for s in range(n_shards) if store.shard_name(s) not in done]
        used = _check_resume(path, attrs, cfg, used, bool(done), bool(todo))
        if plan is not None and todo:
            plan(sum(min(cfg.views_per_shard, n_views - t * cfg.views_per_shard) for t in todo))
        pending = path / fmt.RENDER_PENDING
        if todo:  # the config and backend of the views under way; the root takes them once complete
            atomic_write_text(
                pending, json.dumps({"render_config": cfg.to_dict(), "render_backend": used}, sort_keys=True)
            )
            if "render_complete" in attrs:  # views are missing again (a damaged shard deleted): not complete now
                store.update_root_attrs(path, render_complete=False)
        tasks = [
            (str(path.resolve()), lib_path, scene_cfg.seed, scene_cfg.to_dict(), cfg.to_dict(), used, s) for s in todo
        ]
        if dask_scheduler and tasks:  # a complete store needs no scheduler
            run_dask(render_shard, tasks, dask_scheduler, progress, desc="view shards")
        else:
            for _ in run_tasks(
                render_shard, tasks, workers=workers, progress=progress, desc="view shards", unit="shard"
            ):
                pass
        content, bench = finalize(path, n_shards, scene_cfg, cfg)
        store.update_root_attrs(
            path,
            render_config=cfg.to_dict(),
            render_complete=True,
            render_backend=used,
            content_hash=content,
            benchmark_hash=bench,
            identity_version=identity.IDENTITY_VERSION,
            dependencies=identity.dependency_versions(),
        )
        pending.unlink(missing_ok=True)
    s = dataset_summary(path)
    s["seconds"] = time.perf_counter() - t0
    s["backend"] = used
    s["built_shards"] = len(todo)
    return s


def _check_resume(path: Path, attrs: dict, cfg: RenderConfig, used: str, have_views: bool, have_todo: bool) -> str:
    """The backend to render with, after checking that the views already there were rendered with the same
    config and backend (from the root attributes of a finished render, or the pending record of one under
    way). Views of another config or backend are never mixed: that is refused. A run that stopped before
    its first view shard leaves nothing to keep, so any config starts again."""
    pending = path / fmt.RENDER_PENDING
    rec = None
    if attrs.get("render_complete"):
        rec = {"render_config": attrs.get("render_config"), "render_backend": attrs.get("render_backend")}
    elif pending.is_file():
        rec = read_json(pending, "pending render record")
        if not isinstance(rec, dict):
            raise InputError(f"{pending}: not a pending render record; delete it and the views folder to render again")
    if rec is None or not have_views:
        return used
    if rec.get("render_config") != cfg.to_dict():
        raise InputError(
            f"{path}: views were rendered with another render config; use a new dataset or the same config"
        )
    old = rec.get("render_backend")
    if old != used:
        if not have_todo:  # nothing left to render: the views stay as they were rendered
            return old
        raise InputError(
            f"{path}: views were rendered with backend {old!r}; resuming with {used!r} would mix two backends "
            f"in one dataset; rerun with --backend {old}"
        )
    return used


def finalize(path: Path, n_shards: int, scene_cfg: SceneConfig, cfg: RenderConfig) -> tuple[str, str]:
    """Write the triplet table and the identity group from the shards; return the dataset's content
    hash and its benchmark hash (:mod:`sixdtg.identity`)."""
    vdir = path / fmt.VIEWS_GROUP
    names = [a.path for a in fmt.TRIPLET_ARRAYS]
    parts = {n: [] for n in names}
    h = hashlib.sha256()
    for name in store.complete_groups(path / fmt.SCENES_GROUP):
        arrays, _ = store.read_group(path / fmt.SCENES_GROUP / name)
        h.update(name.encode())
        h.update(_hash_arrays(arrays).encode())
    for s in range(n_shards):
        sp = vdir / store.shard_name(s)
        arrays, attrs = store.read_group(sp, [f"trip_{n}" for n in names])
        for n in names:
            parts[n].append(arrays[f"trip_{n}"])
        h.update(store.shard_name(s).encode())
        h.update(attrs["sha256"].encode())
    table = {n: np.concatenate(parts[n]) for n in names}
    store.write_group(path / fmt.TRIPLETS_GROUP, table, {"n_triplets": int(len(table["task"]))})
    h.update(_hash_arrays(table).encode())
    digests = identity.scene_digests(
        path, scene_cfg.n_scenes, scene_cfg.scenes_per_shard, cfg.views_per_scene, cfg.views_per_shard, table
    )
    bench = identity.benchmark_hash(identity.assets_digest(path), digests)
    store.write_group(
        path / fmt.IDENTITY_GROUP,
        {"scene_digest": digests},
        {"benchmark_hash": bench, "identity_version": identity.IDENTITY_VERSION},
    )
    return h.hexdigest(), bench
