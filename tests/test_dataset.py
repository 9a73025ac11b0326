"""Rendered views, per-point labels, triplets, the reader, resume and damage handling."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import trimesh
from click.testing import CliRunner

from sixdtg import format as fmt
from sixdtg import store
from sixdtg.cli import main
from sixdtg.dataset import dataset_summary, open_dataset
from sixdtg.errors import ConfigError, InputError
from sixdtg.reader import StoreReader
from sixdtg.render.config import RenderConfig
from sixdtg.render.views import build_render, camera_poses
from sixdtg.scenes import SceneConfig, load_scene_assets
from sixdtg.vocab import vocabulary

VOC = vocabulary()
SCFG = SceneConfig(n_scenes=4, scenes_per_shard=2, novel_object_fraction=0.5, novel_scene_fraction=0.3, seed=5)
RCFG = RenderConfig(views_per_shard=3, n_points=5000, min_target_points=50)


@pytest.fixture(scope="module")
def dataset(store_cache):
    """The store of SCFG rendered with RCFG (egl), built once per session and only read here."""
    return store_cache.get(SCFG, RCFG)


def test_views_and_arrays(dataset):
    """A rendered store has the views of its config with the stored dtypes and the RealSense intrinsics, the scene's
    seeded cameras, the triplets its summary counts, and its backend recorded."""
    path = dataset
    ds = open_dataset(path)
    s = dataset_summary(path)
    assert ds.n_views == 8 and s["views"] == 8 and len(ds) == s["triplets"] > 0
    v = ds.view(3)
    assert v["points"].shape == (5000, 3) and v["points"].dtype == np.float32
    assert v["instance"].dtype == np.int16 and v["category"].dtype == np.int8 and v["task_mask"].dtype == np.uint8
    intr = v["intrinsics"]
    assert intr.tolist() == [616.37, 616.20, 310.26, 236.60, 640, 480]
    # cameras are the scene's, drawn from its seed
    np.testing.assert_allclose(v["T_world_cam"], camera_poses(SCFG.seed, 1, RCFG)[1])
    assert store.root_attrs(path)["render_backend"] == "egl"


def test_points_lie_on_the_surfaces_their_labels_name(dataset, proc_library):
    """Every stored point lies on the surface its instance label names (table top at z = 0, objects within 2 mm) with
    that object's category and task bits."""
    path = dataset
    ds = open_dataset(path)
    assets, _ = load_scene_assets(str(proc_library), str(path))
    checked = 0
    for view in (0, 5):
        v = ds.view(view)
        sc = StoreReader(path).scene(view // 2)
        pw = v["points"] @ v["T_world_cam"][:3, :3].T + v["T_world_cam"][:3, 3]
        table = v["instance"] == fmt.INSTANCE_TABLE
        inside = table & (np.abs(pw[:, 0]) < 0.49) & (np.abs(pw[:, 1]) < 0.59)  # not the box's sides
        assert inside.sum() > 100 and np.abs(pw[inside, 2]).max() < 2e-3  # the table top is z = 0
        assert pw[table, 2].max() < 2e-3
        assert (v["category"][table] == fmt.NO_CATEGORY).all()
        for k, (ai, T, *_r) in enumerate(sc.objects):
            on = v["instance"] == fmt.OBJECT_INSTANCE_BASE + k
            if on.sum() < 20:
                continue
            a = assets[ai]
            p_obj = (pw[on] - T[:3, 3]) @ T[:3, :3]
            _, dist, _ = trimesh.proximity.closest_point(a.mesh, p_obj[:200])
            assert np.percentile(dist, 99) < 2e-3, (view, k)  # int16 millimetres: within 0.9 mm + rendering
            assert (v["category"][on] == a.category).all()
            # task bits: brute-force nearest task point, independent of the KD-tree (the stored points
            # are millimetre-rounded, so a near tie may go the other way)
            d = np.linalg.norm(p_obj[:200, None] - a.point_xyz[None], axis=-1)
            assert (v["task_mask"][on][:200] == a.point_mask[d.argmin(1)]).mean() >= 0.95
            checked += 1
    assert checked >= 3


def test_triplets_and_ground_truth(dataset, proc_library):
    """Every triplet has enough target points, a task of its category, ground truth that is the scene's task grasps
    in the camera frame, and a split that agrees with the held-out objects."""
    path = dataset
    ds = open_dataset(path)
    held = store.read_group(path / fmt.ASSETS_GROUP)[0]["held_out"]
    for i in range(len(ds)):
        t = ds[i]
        assert (t.instance_labels == t.instance).sum() >= RCFG.min_target_points
        assert t.task in VOC.tasks_of(t.category)
        assert len(t.gt_grasps) == ds.table["n_gt"][i] > 0
        assert len(t.stable_grasps) >= len(t.gt_grasps)
        sc, g = StoreReader(path).scene(t.scene), StoreReader(path).grasps(t.scene)
        world = t.T_world_cam @ t.gt_grasps
        sel = (g["object"] == t.object) & ((g["task_mask"] & (1 << VOC.task_id(t.task))) != 0)
        np.testing.assert_allclose(world, g["pose"][sel], atol=1e-5)
        ai = sc.objects[t.object][0]
        if t.split == "test_novel":
            assert held[ai]
        if t.split == "train":
            assert not held[ai] and fmt.SPLITS[sc.split] == "train"
        assert ds[t.id].index == i
    assert {"train", "test"} <= set(ds[i].split for i in range(len(ds)))


def test_iterating_a_split_streams_every_triplet_once(dataset):
    """iter_split yields every triplet of a split once; an unknown split, an unknown id and a malformed id are
    refused."""
    path = dataset
    ds = open_dataset(path)
    for split in fmt.SPLITS:
        got = [t.index for t in ds.iter_split(split)]
        assert sorted(got) == sorted(ds.split_indices(split).tolist())
    with pytest.raises(InputError, match="valid splits"):
        ds.split_indices("validation")
    with pytest.raises(InputError, match="no triplet"):
        ds["s999999-v0-o0-cut"]
    with pytest.raises(InputError, match="form"):
        ds["nonsense"]


def test_render_backends_give_the_same_labels(make_store, dataset):
    """Ray casting as the cross-check of GL, through the whole pipeline."""
    dst = make_store(SCFG, RCFG, backend="raycast", name="rc")
    a, b = open_dataset(dataset), open_dataset(dst)
    assert len(a) == len(b)
    np.testing.assert_array_equal(a.table["task"], b.table["task"])
    for v in range(a.n_views):
        va, vb = a.view(v), b.view(v)
        assert (va["instance"] == vb["instance"]).mean() > 0.995
        assert (np.abs(va["points"] - vb["points"]).max(1) <= 0.0015).mean() > 0.995


@pytest.mark.slow
def test_kill_minus_9_then_rerun_gives_the_same_content_hash(make_store, dataset, tmp_path):
    """A render killed with SIGKILL leaves a store that refuses to open as rendered, and the rerun resumes to the
    uninterrupted content hash."""
    dst = make_store(SCFG, name="killed")
    cfg = tmp_path / "r.json"
    cfg.write_text(json.dumps(RCFG.to_dict()))
    cmd = [
        sys.executable,
        "-m",
        "sixdtg",
        "render",
        str(dst),
        "--config",
        str(cfg),
        "--backend",
        "egl",
        "--no-progress",
    ]
    p = subprocess.Popen(cmd, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and not store.complete_groups(dst / fmt.VIEWS_GROUP) and p.poll() is None:
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    assert len(store.complete_groups(dst / fmt.VIEWS_GROUP)) < 3, "finished before the kill"
    with pytest.raises(InputError, match="not rendered"):
        open_dataset(dst)
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert store.root_attrs(dst)["content_hash"] == store.root_attrs(dataset)["content_hash"]


def test_damaged_shard_names_itself_and_the_rebuild_command(make_store):
    """Reading a view from a damaged shard is an error naming the shard and the command that rebuilds it; other
    shards still read."""
    dst = make_store(SCFG, RCFG, name="damaged")
    shard = dst / fmt.VIEWS_GROUP / store.shard_name(1)
    for f in (shard / "points" / "c").rglob("*"):
        if f.is_file():
            f.write_bytes(b"\x00garbage")
    ds = open_dataset(dst)
    with pytest.raises(InputError) as e:
        ds.view(4)
    assert "shard-00001" in str(e.value) and f"sixdtg render {dst}" in str(e.value)
    ds.view(0)  # other shards still read


def test_depth_noise_is_seeded_and_bounded(make_store):
    """Depth noise is seeded (two renders, one content hash), keeps the chosen pixels, and moves depths by about 1
    mm, never beyond its clip."""
    cfgn = RenderConfig(views_per_shard=8, n_points=3000, depth_noise=True)
    out = []
    for name in ("n1", "n2"):  # two renders of their own: the same noise from the same seed
        dst = make_store(SCFG, name=name)
        build_render(dst, cfgn, backend="egl")
        out.append(open_dataset(dst))
    assert out[0].content_hash == out[1].content_hash
    clean = make_store(SCFG, RenderConfig(views_per_shard=8, n_points=3000), name="clean")
    a, b = open_dataset(clean).view(0), out[0].view(0)
    np.testing.assert_array_equal(a["instance"], b["instance"])  # same pixels chosen
    dz = b["points"][:, 2] - a["points"][:, 2]
    assert 0.0005 < dz.std() < 0.0015 and np.abs(dz).max() <= 0.0051


def test_info_render_and_build_commands(make_store):
    """`sixdtg info` says a scenes-only store is not rendered, `sixdtg render` renders it, and info then shows its
    views, triplets and grasps."""
    dst = make_store(SCFG, name="cli")
    r = CliRunner().invoke(main, ["info", str(dst)])
    assert r.exit_code == 0 and "not rendered yet" in r.output
    r = CliRunner().invoke(main, ["render", str(dst), "--backend", "egl", "--no-progress"])
    assert r.exit_code == 0, r.output
    assert "triplets" in r.output and "content hash" in r.output
    r = CliRunner().invoke(main, ["info", str(dst)])
    assert r.exit_code == 0 and "views: 8" in r.output and "triplets per task" in r.output
    assert "scene-level task grasps per category" in r.output


def test_one_shot_build(tmp_path):
    """`sixdtg build --config` runs assets, scenes and render into one store, and a rerun reuses everything."""
    cfg = tmp_path / "b.json"
    cfg.write_text(
        json.dumps(
            {
                "assets": {"per_category": 1, "categories": ["knife", "mug", "bowl"]},
                "scenes": {"n_scenes": 2, "novel_scene_fraction": 0.0, "min_objects": 2, "max_objects": 3},
                "render": {"n_points": 2000, "min_target_points": 20},
            }
        )
    )
    r = CliRunner().invoke(main, ["build", "--config", str(cfg), "--out", str(tmp_path / "d"), "--no-progress"])
    assert r.exit_code == 0, r.output
    ds = open_dataset(tmp_path / "d")
    assert ds.n_views == 4 and len(ds) > 0
    r = CliRunner().invoke(main, ["build", "--config", str(cfg), "--out", str(tmp_path / "d"), "--no-progress"])
    assert r.exit_code == 0  # rerun: everything reused


def test_config_errors(make_store):
    """An unknown point encoding is a config error, and rendering a folder that is not a store is refused."""
    with pytest.raises(ConfigError, match="point_encoding"):
        RenderConfig(point_encoding="jpeg")
    with pytest.raises(InputError, match="not a sixdtg dataset store"):
        build_render(make_store(SCFG).parent, RCFG)  # the folder that holds a store


@pytest.mark.dask
def test_dask_render_equals_local(make_store, dataset):
    """Rendering on a local Dask cluster gives the content hash of the local render."""
    distributed = pytest.importorskip("distributed", reason="install sixdtg[dask] to test the Dask path")
    dst = make_store(SCFG, name="dask")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        build_render(dst, RCFG, backend="egl", dask_scheduler=cl.scheduler_address)
    assert store.root_attrs(dst)["content_hash"] == store.root_attrs(dataset)["content_hash"]
