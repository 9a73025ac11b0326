"""The scene stage: shards of scenes with their grasps, written resumably (``sixdtg build-scenes``)."""

from __future__ import annotations

import hashlib
import shutil
import time
from pathlib import Path

import numpy as np

from sixdtg import detmath, store
from sixdtg import format as fmt
from sixdtg._version import __version__
from sixdtg.assets.library import AssetLibrary
from sixdtg.errors import ConfigError, InputError
from sixdtg.fileio import build_lock, check_output
from sixdtg.parallel import check_workers, run_dask, run_tasks
from sixdtg.reader import SCENE_FIELDS, Scene, StoreReader
from sixdtg.scenes.asset_table import SceneAsset, asset_table, load_scene_assets
from sixdtg.scenes.config import SceneConfig, Table, make_table, scene_table
from sixdtg.scenes.placement import generate_scene
from sixdtg.scenes.pruning import prune_grasps
from sixdtg.scenes.sweep import closing_prune
from sixdtg.vocab import count_task, task_bit, vocabulary

# --- shards ----------------------------------------------------------------------------------------


def _pack(scenes: list[Scene], grasps: list[dict], checked: list[int], assets) -> dict:
    def offs(counts):
        o = np.zeros(len(counts) + 1, np.int64)
        o[1:] = np.cumsum(counts)
        return o

    objs = [o for s in scenes for o in s.objects]
    cubes = [c for s in scenes for c in s.cubes]
    packed = {
        "scene_index": np.array([s.index for s in scenes], np.int64),
        "scene_split": np.array([s.split for s in scenes], np.int8),
        "obj_offsets": offs([len(s.objects) for s in scenes]),
        "obj_asset": np.array([o.asset for o in objs], np.int32),
        "obj_category": np.array([assets[o.asset].category for o in objs], np.int8),
        "obj_pose": np.array([o.pose for o in objs], np.float64).reshape(-1, 4, 4),
        "obj_stable": np.array([o.stable for o in objs], np.int32),
        "obj_support": np.array([o.support for o in objs], np.int8),
        "obj_cube": np.array([o.cube for o in objs], np.int32),
        "obj_pruned": np.array([n for g in grasps for n in g["pruned"]], np.int32),
        "obj_tasks_lost": np.array([n for g in grasps for n in g["tasks_lost"]], np.uint8),
        "cube_offsets": offs([len(s.cubes) for s in scenes]),
        "cube_pose": np.array([c.pose for c in cubes], np.float64).reshape(-1, 4, 4),
        "cube_extents": np.array([c.extents for c in cubes], np.float64).reshape(-1, 3),
        "skip_offsets": offs([len(s.skipped) for s in scenes]),
        "skip_asset": np.array([a for s in scenes for a in s.skipped], np.int32),
        "grasp_offsets": offs([len(g["pose"]) for g in grasps]),
        "grasp_pose": np.concatenate([g["pose"] for g in grasps]).astype(np.float32).reshape(-1, 4, 4),
        "grasp_object": np.concatenate([g["object"] for g in grasps]).astype(np.int8),
        "grasp_task_mask": np.concatenate([g["task_mask"] for g in grasps]).astype(np.uint8),
        "grasp_source": np.concatenate([g["source"] for g in grasps]).astype(np.int32),
        "grasp_width": np.concatenate([g["width"] for g in grasps]).astype(np.float32),
        "grasp_opening": np.concatenate([g["opening"] for g in grasps]).astype(np.float32),
        "n_checked": np.array(checked, np.int64),
    }
    if set(packed) != set(SCENE_FIELDS):  # the writer and format.SCENE_ARRAYS must agree, name for name
        raise AssertionError(
            f"scene shard arrays {sorted(set(packed) ^ set(SCENE_FIELDS))} differ from format.SCENE_ARRAYS"
        )
    return packed


def scene_grasps(scene: Scene, assets: list[SceneAsset], table: Table) -> tuple[dict, int]:
    """A scene's ground-truth grasps: collision-free at full opening (:func:`prune_grasps`), then opening and
    closing on their own object (:func:`sixdtg.scenes.sweep.closing_prune`), with per object the grasps
    the second step dropped (``pruned``) and the bit mask of the tasks its object-level grasps carry but
    none of its scene-level grasps does (``tasks_lost``); and the number of object-level grasps checked."""
    g, n = prune_grasps(scene, assets, table)
    g, lost = closing_prune(scene, assets, table, g)
    voc = vocabulary()
    g["pruned"], g["tasks_lost"] = [], []
    for k, o in enumerate(scene.objects):
        gm = g["task_mask"][g["object"] == k]
        bits = 0
        a = assets[o.asset]
        for t in voc.tasks_of(voc.categories[a.category]):
            if count_task(a.task_mask, t) and not count_task(gm, t):
                bits |= task_bit(t)
        g["pruned"].append(lost.get(k, 0))
        g["tasks_lost"].append(bits)
    return g, n


GRASP_CHUNK_ROWS = 8192
"""Scene-level grasp arrays are stored in chunks of this many rows, so that one scene's grasps read
without decoding the whole shard."""


def build_shard(task) -> dict:
    """Build and write one shard; module level so that process pools and Dask can run it."""
    lib_path, store_path, cfg_dict, shard = task
    cfg = SceneConfig.from_dict(cfg_dict)
    t0 = time.perf_counter()
    assets, arrays = load_scene_assets(lib_path, store_path)
    table = scene_table(cfg)
    first = shard * cfg.scenes_per_shard
    idx = range(first, min(first + cfg.scenes_per_shard, cfg.n_scenes))
    scenes, grasps, checked = [], [], []
    for i in idx:
        s = generate_scene(i, assets, arrays, table, cfg)
        g, n = scene_grasps(s, assets, table)
        scenes.append(s)
        grasps.append(g)
        checked.append(n)
    packed = _pack(scenes, grasps, checked, assets)
    store.write_group(
        Path(store_path) / fmt.SCENES_GROUP / store.shard_name(shard),
        packed,
        {"shard": shard, "first_scene": first, "n_scenes": len(scenes)},
        chunk_rows={k: GRASP_CHUNK_ROWS for k in packed if k.startswith("grasp_") and k != "grasp_offsets"},
    )
    return {
        "shard": shard,
        "scenes": len(scenes),
        "grasps": int(len(packed["grasp_pose"])),
        "checked": int(packed["n_checked"].sum()),
        "seconds": time.perf_counter() - t0,
    }


def check_config(cfg: SceneConfig, assets_arrays: dict, hulls: dict, table: Table) -> None:
    """Up-front errors for configs that cannot work."""
    voc = vocabulary()
    cats = assets_arrays["category"]
    present = {int(c) for c in np.unique(cats)}
    if cfg.max_objects > len(present):
        raise ConfigError(
            f"max_objects = {cfg.max_objects} but the library has only {len(present)} categories "
            f"({', '.join(voc.categories[c] for c in sorted(present))}); objects in a scene have different categories"
        )
    for c in present:
        if not np.any((cats == c) & ~assets_arrays["held_out"]):
            raise ConfigError(
                f"category {voc.categories[c]} has no seen (not held-out) objects; lower novel_object_fraction"
            )
    if cfg.novel_scene_fraction > 0 and not assets_arrays["held_out"].any():
        raise ConfigError(
            "novel_scene_fraction > 0 but no object is held out; set novel_scene_fraction = 0 or hold objects out"
        )
    top = table.bounds_xy[1] - table.bounds_xy[0] - 2 * cfg.table.margin
    for aid, (_cat, foot) in hulls.items():
        if foot > top.min():
            raise ConfigError(
                f"table top ({top[0]:.3f} x {top[1]:.3f} m inside the margin) is smaller than object {aid} "
                f"(footprint {foot:.3f} m in its flattest stable pose)"
            )


def _footprints(assets: list[SceneAsset]) -> dict:
    """Smallest footprint diameter over the stable poses of each asset."""
    out = {}
    for a in assets:
        best = np.inf
        for T in a.stable:
            h = detmath.rotate(T[:3, :3], a.hull)
            ext = h[:, :2].max(0) - h[:, :2].min(0)
            best = min(best, float(ext.min()))
        out[a.asset_id] = (a.category, best)
    return out


def _library_digest(lib: AssetLibrary) -> str:
    return hashlib.sha256((lib.path / fmt.MANIFEST).read_bytes()).hexdigest()[:16]


def build_scenes(
    library,
    out,
    cfg: SceneConfig,
    *,
    workers: int = 1,
    dask_scheduler: str | None = None,
    progress: bool = False,
    plan=None,
) -> dict:
    """Build (or resume) the scenes of a dataset store. Returns a summary dict.

    ``plan(n)``, when given, is called once every input has been checked and before the first shard,
    with the number of scenes still to build (the command line prints an estimate from it)."""
    lib = AssetLibrary(library)
    out = Path(out)
    workers = check_workers(workers)
    check_output(
        out,
        own=store.DATASET_ENTRIES,
        inputs={"asset library": lib.path},
        marker=("zarr.json", store.is_dataset_root),
        what="dataset",
    )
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
            attrs = {
                "format": fmt.DATASET_FORMAT,
                "format_version": fmt.DATASET_VERSION,
                "toolkit_version": __version__,
                "config": {"scenes": cfg.to_dict()},
                "library": str(lib.path.resolve()),
                "library_digest": _library_digest(lib),
            }
            store.create_or_open_root(
                out,
                attrs,
                compare_keys=("format", "format_version", "config", "library_digest"),
                reset_entries=_unfinished_scene_entries(out),
            )
            agroup = out / fmt.ASSETS_GROUP
            if not (agroup / "zarr.json").is_file():
                arrays, aattrs = asset_table(lib, cfg, workers=workers, progress=progress)
                store.write_group(agroup, arrays, aattrs)
            load_scene_assets.cache_clear()
            assets, arrays = load_scene_assets(str(lib.path), str(out))
            table = make_table(cfg.table)
            check_config(cfg, arrays, _footprints(assets), table)
            created = False  # from here on, shards are work worth keeping
            return _build_scene_shards(lib, out, cfg, workers, dask_scheduler, progress, t0, plan)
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


def _build_scene_shards(
    lib, out: Path, cfg: SceneConfig, workers: int, dask_scheduler, progress: bool, t0: float, plan=None
) -> dict:
    """The scene shards still to build, then the summary (under the build lock)."""
    sdir = out / fmt.SCENES_GROUP
    store.remove_partial(sdir)
    n_shards = -(-cfg.n_scenes // cfg.scenes_per_shard)
    done = set(store.complete_groups(sdir))
    todo = [s for s in range(n_shards) if store.shard_name(s) not in done]
    tasks = [(str(lib.path.resolve()), str(out.resolve()), cfg.to_dict(), s) for s in todo]
    if plan is not None and todo:
        plan(sum(min(cfg.scenes_per_shard, cfg.n_scenes - s * cfg.scenes_per_shard) for s in todo))
    stats = []
    if dask_scheduler and tasks:  # a complete store needs no scheduler
        stats = run_dask(build_shard, tasks, dask_scheduler, progress, desc="scene shards")
    else:
        for _, r in run_tasks(
            build_shard, tasks, workers=workers, progress=progress, desc="scene shards", unit="shard"
        ):
            stats.append(r)
    summary = summarize_scenes(out)
    summary["built_shards"] = len(todo)
    summary["seconds"] = time.perf_counter() - t0
    store.update_root_attrs(
        out, scenes_complete=True, scenes_summary={k: v for k, v in summary.items() if k != "seconds"}
    )
    return summary


def summarize_scenes(path) -> dict:
    """Counts over every complete scene shard of a store (what ``sixdtg info`` prints and the root keeps)."""
    voc = vocabulary()
    n_sc = n_obj = n_g = n_chk = n_skip = n_cube = 0
    per_task = {t: 0 for t in voc.tasks}
    per_split = {s: 0 for s in fmt.SPLITS}
    stable_only = n_lost = 0
    pruned = {c: 0 for c in voc.categories}
    for _, a in StoreReader(path).iter_scene_shards():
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
        for c, name in enumerate(voc.categories):
            pruned[name] += int(a["obj_pruned"][a["obj_category"] == c].sum())
        n_lost += int(np.unpackbits(a["obj_tasks_lost"]).sum())
        for t in voc.tasks:
            per_task[t] += count_task(m, t)
    return {
        "scenes": n_sc,
        "objects": n_obj,
        "cubes": n_cube,
        "skipped_objects": n_skip,
        "grasps_checked": n_chk,
        "grasps_kept": n_g,
        "task_grasps": sum(per_task.values()),
        "stable_only_grasps": stable_only,
        "grasps_pruned_closing": sum(pruned.values()),
        "grasps_pruned_closing_per_category": pruned,
        "object_tasks_without_grasp": n_lost,
        "task_grasps_per_task": per_task,
        "scenes_per_split": per_split,
    }
