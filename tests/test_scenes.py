"""Scenes: placement predicates, lift cubes, collision-free grasps, determinism, resume, Dask."""

import os
import signal
import subprocess
import sys
import time

import manifold3d as m3
import numpy as np
import pytest
import trimesh
from click.testing import CliRunner

from sixdtg import format as fmt
from sixdtg import store
from sixdtg.cli import main
from sixdtg.collision import naive_gripper_collides
from sixdtg.errors import ConfigError, InputError
from sixdtg.reader import StoreReader
from sixdtg.scenes import SceneConfig, TableConfig, build_scenes, load_scene_assets, make_table
from sixdtg.vocab import vocabulary

VOC = vocabulary()
CFG = SceneConfig(n_scenes=12, scenes_per_shard=4, novel_object_fraction=0.5, seed=3)


@pytest.fixture(scope="module")
def built(proc_library, tmp_path_factory):
    out = tmp_path_factory.mktemp("scenes")
    summary = build_scenes(proc_library, out, CFG, workers=1)
    return out, summary


def _scenes(out):
    assets, _ = load_scene_assets(str(store.root_attrs(out)["library"]), str(out))
    r = StoreReader(out)
    return [(r.scene(i), r.grasps(i)) for i in range(CFG.n_scenes)], assets


def _world(mesh, T):
    m = mesh.copy()
    m.apply_transform(T)
    return m


def test_summary_and_root_attrs(built):
    """A scene build's summary counts scenes, kept and task grasps, and the store's root attributes hold the format,
    the config (with the seed once) and completion."""
    out, s = built
    assert s["scenes"] == 12 and s["grasps_kept"] > 0 and s["task_grasps"] > 0
    attrs = store.root_attrs(out)
    assert attrs["format"] == fmt.DATASET_FORMAT and attrs["format_version"] == fmt.DATASET_VERSION
    assert (
        attrs["config"]["scenes"] == CFG.to_dict()
        and attrs["config"]["scenes"]["seed"] == 3
        and attrs["toolkit_version"]
    )
    assert "seed" not in attrs, "the seed is stored once, in the config"
    assert attrs["scenes_complete"] is True
    assert sum(s["scenes_per_split"].values()) == 12


def test_objects_rest_on_their_support_within_the_table(built):
    """Every placed object rests on the table or its lift cube within 3 mm and inside the table's margin."""
    out, _ = built
    scenes, assets = _scenes(out)
    half = np.array(CFG.table.size[:2]) / 2
    n = 0
    for sc, _ in scenes:
        assert CFG.min_objects <= len(sc.objects) + len(sc.skipped) <= CFG.max_objects or len(sc.objects) == len(
            set(VOC.categories)
        )
        for ai, T, _si, support, _ci in sc.objects:
            w = _world(assets[ai].mesh, T)
            z0 = CFG.lift_height if support == fmt.SUPPORT_CUBE else 0.0
            assert abs(w.bounds[0, 2] - z0) < 3e-3
            assert (np.abs(w.vertices[:, :2]) <= half - CFG.table.margin + 1e-9).all()
            n += 1
    assert n >= 12 * CFG.min_objects * 0.8


def test_objects_have_distinct_categories_and_no_two_intersect(built):
    """A scene's objects have distinct categories, and no two objects or cubes intersect."""
    out, _ = built
    scenes, assets = _scenes(out)
    for sc, _ in scenes:
        cats = [assets[o[0]].category for o in sc.objects]
        assert len(cats) == len(set(cats))
        solids = [_world(assets[o[0]].mesh, o[1]) for o in sc.objects]
        solids += [_world(trimesh.creation.box(extents=e), T) for T, e in sc.cubes]
        mans = [
            m3.Manifold(m3.Mesh(np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.uint32))) for m in solids
        ]
        for i in range(len(mans)):
            for j in range(i + 1, len(mans)):
                assert (mans[i] ^ mans[j]).volume() < 1e-9, (sc.index, i, j)


def test_lift_cube_exactly_for_lifted_categories(built):
    """Exactly the objects of lifted categories stand on a lift cube of the configured height, centred under their
    centre of mass."""
    out, _ = built
    scenes, assets = _scenes(out)
    lifted = {VOC.category_id(c) for c in VOC.lifted}
    seen_lifted = 0
    for sc, _ in scenes:
        assert len(sc.cubes) == sum(assets[o[0]].category in lifted for o in sc.objects)
        for ai, T, _si, support, ci in sc.objects:
            is_l = assets[ai].category in lifted
            seen_lifted += is_l
            assert (ci >= 0) == is_l and (support == fmt.SUPPORT_CUBE) == is_l
            if is_l:
                Tc, ext = sc.cubes[ci]
                assert ext[2] == pytest.approx(CFG.lift_height)
                assert Tc[2, 3] - ext[2] / 2 == pytest.approx(0.0)
                w = _world(assets[ai].mesh, T)
                com = w.center_mass
                assert np.allclose(Tc[:2, 3], com[:2], atol=1e-6)  # the cube sits under the centre of mass
    assert seen_lifted > 0


def test_kept_grasps_are_collision_free_and_some_dropped_collide(built, proc_library):
    """Kept scene grasps are collision-free against the table, cubes and other objects and are the object pose times
    the asset grasp; some dropped ones do collide."""
    out, _ = built
    scenes, assets = _scenes(out)
    table = make_table(CFG.table)
    rng = np.random.default_rng(0)
    dropped_hits = 0
    for sc, g in scenes[:4]:
        others_of = {}
        for k in range(len(sc.objects)):
            geo = [table.mesh] + [_world(trimesh.creation.box(extents=e), Tc) for Tc, e in sc.cubes]
            geo += [_world(assets[o[0]].mesh, o[1]) for j, o in enumerate(sc.objects) if j != k]
            others_of[k] = geo
        kept = rng.choice(len(g["pose"]), min(8, len(g["pose"])), replace=False)
        for i in kept:
            k = int(g["object"][i])
            Tw = g["pose"][i].astype(np.float64)
            assert not any(naive_gripper_collides(Tw, m) for m in others_of[k]), (sc.index, i)
            # and the stored pose is the object pose times the object-level grasp
            a = assets[sc.objects[k][0]]
            np.testing.assert_allclose(Tw, sc.objects[k][1] @ a.grasps[g["source"][i]], atol=1e-5)
            assert g["task_mask"][i] == a.task_mask[g["source"][i]]
        for k, (ai, T, *_r) in enumerate(sc.objects):
            keep = set(g["source"][g["object"] == k].tolist())
            drop = [j for j in range(len(assets[ai].grasps)) if j not in keep]
            for j in rng.choice(drop, min(3, len(drop)), replace=False) if drop else []:
                Tw = T @ assets[ai].grasps[j]
                dropped_hits += any(naive_gripper_collides(Tw, m) for m in others_of[k])
        assert dropped_hits >= 0
    assert dropped_hits > 0


@pytest.mark.slow
def test_same_config_same_scenes_whatever_the_workers(built, proc_library, tmp_path):
    """One config gives identical scene shards with one worker and with two."""
    out, _ = built
    build_scenes(proc_library, tmp_path / "w2", CFG, workers=2)
    _assert_same(out, tmp_path / "w2")


def _assert_same(a, b):
    sa, sb = dict(StoreReader(a).iter_scene_shards()), dict(StoreReader(b).iter_scene_shards())
    assert sa.keys() == sb.keys() and len(sa) == 3
    for name in sa:
        for k in sa[name]:
            np.testing.assert_array_equal(sa[name][k], sb[name][k], err_msg=f"{name}/{k}")


@pytest.mark.slow
def test_resume_after_kill_minus_9_equals_uninterrupted(built, proc_library, tmp_path):
    """A scene build killed with SIGKILL resumes to the uninterrupted build's shards, leaving no temporary file."""
    out, _ = built
    dst = tmp_path / "killed"
    cmd = [
        sys.executable,
        "-m",
        "sixdtg",
        "build-scenes",
        "--assets",
        str(proc_library),
        "--out",
        str(dst),
        "--n-scenes",
        "12",
        "--scenes-per-shard",
        "4",
        "--seed",
        "3",
        "--no-progress",
    ]
    env = dict(os.environ)
    cfg_file = tmp_path / "cfg.json"
    cfg_file.write_text('{"novel_object_fraction": 0.5}')
    cmd += ["--config", str(cfg_file)]
    p = subprocess.Popen(cmd, env=env, start_new_session=True)
    deadline = time.time() + 120
    while time.time() < deadline and len(store.complete_groups(dst / fmt.SCENES_GROUP)) < 1 and p.poll() is None:
        time.sleep(0.05)
    os.killpg(p.pid, signal.SIGKILL)
    p.wait()
    n_done = len(store.complete_groups(dst / fmt.SCENES_GROUP))
    assert n_done < 3, "the build finished before it could be killed"
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    _assert_same(out, dst)
    assert not any(p.name.startswith(".tmp-") for p in (dst / fmt.SCENES_GROUP).iterdir())


def test_second_build_while_one_runs_is_refused(proc_library, tmp_path):
    """A scene build into a folder locked by a running build is refused."""
    (tmp_path / fmt.LOCK).write_text(str(os.getppid()))
    with pytest.raises(InputError, match="another build"):
        build_scenes(proc_library, tmp_path, CFG)


@pytest.mark.dask
def test_dask_local_cluster_equals_local_build(built, proc_library, tmp_path):
    """A scene build on a local Dask cluster gives the local build's shards."""
    distributed = pytest.importorskip("distributed", reason="install sixdtg[dask] to test the Dask path")
    out, _ = built
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl:
        build_scenes(proc_library, tmp_path / "dask", CFG, dask_scheduler=cl.scheduler_address)
    _assert_same(out, tmp_path / "dask")


def test_novel_scenes_use_held_out_objects_only_there(built):
    """Held-out objects appear only in test_novel scenes, and both held-out and seen objects exist."""
    out, _ = built
    arrays, _ = store.read_group(out / fmt.ASSETS_GROUP)
    held = arrays["held_out"]
    assert held.any() and (~held).any()
    for _, a in StoreReader(out).iter_scene_shards():
        for k in range(len(a["scene_index"])):
            objs = a["obj_asset"][a["obj_offsets"][k] : a["obj_offsets"][k + 1]]
            if fmt.SPLITS[a["scene_split"][k]] != "test_novel":
                assert not held[objs].any()


def test_impossible_configs_fail_up_front(proc_library, tmp_path):
    """Configs that cannot be built (too many categories, a table too small, no seen objects, min above max) fail
    before any scene is built."""
    with pytest.raises(ConfigError, match="only 6 categories"):
        build_scenes(
            proc_library,
            tmp_path / "a",
            SceneConfig(n_scenes=2, min_objects=3, max_objects=7, novel_object_fraction=0.5),
        )
    with pytest.raises(ConfigError, match="smaller than object"):
        build_scenes(
            proc_library,
            tmp_path / "b",
            SceneConfig(n_scenes=2, novel_object_fraction=0.5, table=TableConfig(size=(0.1, 0.1, 0.1))),
        )
    with pytest.raises(ConfigError, match="no seen"):
        build_scenes(proc_library, tmp_path / "c", SceneConfig(n_scenes=2, novel_object_fraction=0.9))
    with pytest.raises(ConfigError, match="min_objects"):
        SceneConfig(min_objects=4, max_objects=3)


def test_table_mesh_uses_the_top_face_not_a_larger_lower_shelf(tmp_path):
    """A table mesh's support is its top face, not a larger shelf below, with the top at z = 0."""
    top = trimesh.creation.box(extents=[0.8, 0.6, 0.04])
    top.apply_translation([0, 0, 0.75])
    shelf = trimesh.creation.box(extents=[1.2, 1.0, 0.04])
    shelf.apply_translation([0.1, 0, 0.2])
    leg = trimesh.creation.box(extents=[0.05, 0.05, 0.75])
    leg.apply_translation([0, 0, 0.375])
    path = tmp_path / "table.ply"
    trimesh.util.concatenate([top, shelf, leg]).export(path)
    t = make_table(TableConfig(mesh=str(path)))
    np.testing.assert_allclose(t.bounds_xy, [[-0.4, -0.3], [0.4, 0.3]], atol=1e-9)
    assert t.mesh.bounds[1, 2] == pytest.approx(0.0, abs=1e-9)
    assert t.contains_xy(np.array([[0.0, 0.0], [0.39, 0.0], [0.5, 0.0]]), 0.02).tolist() == [True, False, False]


def test_cli_build_scenes_and_info(proc_library, tmp_path):
    """`sixdtg build-scenes` and `info` report the scenes and grasps, and another config into the same store is
    refused."""
    cfg = tmp_path / "c.json"
    cfg.write_text('{"novel_object_fraction": 0.5, "scenes_per_shard": 2}')
    r = CliRunner().invoke(
        main,
        [
            "build-scenes",
            "--assets",
            str(proc_library),
            "--out",
            str(tmp_path / "d"),
            "--n-scenes",
            "2",
            "--config",
            str(cfg),
            "--no-progress",
        ],
    )
    assert r.exit_code == 0, r.output
    assert "scenes: 2" in r.output and "grasps checked" in r.output
    r = CliRunner().invoke(main, ["info", str(tmp_path / "d")])
    assert r.exit_code == 0 and f"sixdtg-dataset v{fmt.DATASET_VERSION}" in r.output
    r = CliRunner().invoke(
        main,
        [
            "build-scenes",
            "--assets",
            str(proc_library),
            "--out",
            str(tmp_path / "e"),
            "--config",
            str(cfg),
            "--n-scenes",
            "2",
            "--seed",
            "1",
            "--no-progress",
        ],
    )
    assert r.exit_code == 0
    r = CliRunner().invoke(
        main,
        [
            "build-scenes",
            "--assets",
            str(proc_library),
            "--out",
            str(tmp_path / "e"),
            "--config",
            str(cfg),
            "--n-scenes",
            "3",
            "--no-progress",
        ],
    )
    assert r.exit_code == 2 and "another config" in r.output


def _lipped_table(tmp_path):
    """A tray-topped table: a 0.9 x 1.0 m top with a 3 cm lip, a larger shelf below, one leg."""
    top = trimesh.creation.box(extents=[0.9, 1.0, 0.03])
    top.apply_translation([0, 0, 0.735])
    lips = []
    for x, y, ex, ey in [(0.44, 0, 0.02, 1.0), (-0.44, 0, 0.02, 1.0), (0, 0.49, 0.9, 0.02), (0, -0.49, 0.9, 0.02)]:
        b = trimesh.creation.box(extents=[ex, ey, 0.03])
        b.apply_translation([x, y, 0.765])
        lips.append(b)
    shelf = trimesh.creation.box(extents=[1.3, 1.3, 0.03])
    shelf.apply_translation([0, 0, 0.2])
    leg = trimesh.creation.box(extents=[0.05, 0.05, 0.72])
    leg.apply_translation([0, 0, 0.36])
    path = tmp_path / "tray_table.ply"
    trimesh.util.concatenate([top, shelf, leg] + lips).export(path)
    return path


def test_scenes_on_a_table_mesh_with_a_lip_and_a_shelf(proc_library, tmp_path):
    """On a tray table with a lip and a shelf, objects rest on the tray floor inside it, clear of the lip."""
    tcfg = TableConfig(mesh=str(_lipped_table(tmp_path)), margin=0.0)
    t = make_table(tcfg)
    ext = t.bounds_xy[1] - t.bounds_xy[0]
    assert (ext > 0.85).all() and (ext < 1.01).all()  # the tray's floor, not the 1.3 m shelf
    assert t.mesh.bounds[1, 2] == pytest.approx(0.03, abs=1e-6)  # the lip stands 3 cm above the top
    cfg = SceneConfig(n_scenes=3, scenes_per_shard=3, novel_object_fraction=0.5, sigma=0.3, table=tcfg)
    build_scenes(proc_library, tmp_path / "d", cfg)
    assets, _ = load_scene_assets(str(proc_library), str(tmp_path / "d"))
    table_man = m3.Manifold(m3.Mesh(np.asarray(t.mesh.vertices, np.float32), np.asarray(t.mesh.faces, np.uint32)))
    assert table_man.volume() > 0.05  # a valid solid, so the intersection test below can fail
    for i in range(3):
        sc, g = StoreReader(tmp_path / "d").scene(i), StoreReader(tmp_path / "d").grasps(i)
        assert len(sc.objects) >= 2 and len(g["pose"]) > 0
        for ai, T, _si, support, _ci in sc.objects:
            w = _world(assets[ai].mesh, T)
            z0 = cfg.lift_height if support == fmt.SUPPORT_CUBE else 0.0
            assert abs(w.bounds[0, 2] - z0) < 3e-3
            assert t.contains_xy(w.vertices[:, :2], 0.0).all()
            obj = m3.Manifold(m3.Mesh(np.asarray(w.vertices, np.float32), np.asarray(w.faces, np.uint32)))
            assert (obj ^ table_man).volume() < 1e-9  # clear of the lip


def test_box_prechecks_give_the_same_collisions_as_asking_fcl_everything(built):
    """The world-box pre-checks (GeometryCollider boxes, placement's clearance) only skip pairs that
    cannot touch: on real scenes every asset grasp gets the same verdict with and without them, and a
    gripper box touching a cube face (gap 0) or a hair (0.5 um) away is still asked."""
    from sixdtg import detmath, gripper
    from sixdtg.collision import GeometryCollider, bvh
    from sixdtg.scenes.pruning import box_model, table_model

    out, _ = built
    scenes, assets = _scenes(out)
    r = StoreReader(out)
    cfg = SceneConfig.from_dict(r.scene_config)
    lib_assets, _arr = load_scene_assets(r.attrs["library"], out)
    table = make_table(cfg.table)
    compared = hits = 0
    for sc, _g in scenes[:3]:
        scene = r.scene(sc.index)
        models = [table_model(table)] + [box_model(tuple(c.extents)) for c in scene.cubes]
        poses = [np.eye(4)] + [c.pose for c in scene.cubes]
        boxes = [(table.mesh.vertices.min(0), table.mesh.vertices.max(0))]
        boxes += [
            (c.pose[:3, 3] - np.asarray(c.extents) / 2, c.pose[:3, 3] + np.asarray(c.extents) / 2) for c in scene.cubes
        ]
        for o in scene.objects:
            a = lib_assets[o.asset]
            models.append(a.model)
            poses.append(o.pose)
            v = detmath.transform(o.pose, a.hull)
            boxes.append((v.min(0), v.max(0)))
        for k, o in enumerate(scene.objects):
            sel = [g for g in range(len(models)) if g != 1 + len(scene.cubes) + k]
            Tw = detmath.matmul(o.pose, lib_assets[o.asset].grasps)
            every = GeometryCollider.from_models([models[g] for g in sel], [poses[g] for g in sel]).gripper_collides(Tw)
            pre = GeometryCollider.from_models(
                [models[g] for g in sel], [poses[g] for g in sel], [boxes[g] for g in sel]
            ).gripper_collides(Tw)
            np.testing.assert_array_equal(pre, every)
            compared += len(Tw)
            hits += int(every.sum())
    assert compared > 1000 and 0 < hits < compared
    # the palm's lowest face exactly on a cube's top face (touching counts as a collision), then 0.5 um
    # (inside the pre-check's margin: fcl is asked) and 3 um above it (skipped); fingers point away
    cube = trimesh.creation.box(extents=[0.1, 0.1, 0.1])
    ext, c = gripper.collision_boxes(gripper.MAX_WIDTH)[0]
    for gap in (0.0, 0.5e-6, 3e-6):
        T = np.eye(4)
        T[2, 3] = 0.05 + gap - (c[2] - ext[2] / 2)
        plain = GeometryCollider.from_models([bvh(cube)], [np.eye(4)]).gripper_collides(T[None])
        boxed = GeometryCollider.from_models(
            [bvh(cube)], [np.eye(4)], [(np.full(3, -0.05), np.full(3, 0.05))]
        ).gripper_collides(T[None])
        assert plain[0] == boxed[0], gap
        assert plain[0] == (gap == 0.0), (gap, plain)
