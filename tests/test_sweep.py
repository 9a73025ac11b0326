"""The ground truth's physical pruning (identity v2, sixdtg.scenes.sweep): the closing-only verdict, the
test of whether another body reaches a gripper, and the shortcut that reuses an object's own verdicts,
cross-checked against judging every grasp in its scene; the opening carried by the reader and the items."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from sixdtg import verdict as V
from tests.test_verdict import GP, _closing_scene, _random_scene, box, scene

needs_numba = pytest.mark.skipif(
    importlib.util.find_spec("numba") is None, reason="the compiled verdict needs numba (sixdtg[fast])"
)


@pytest.mark.parametrize("compiled", [False, pytest.param(True, marks=needs_numba)], ids=["reference", "compiled"])
def test_closing_only_stops_after_the_closing_step(compiled):
    """Steps (a) and (b) alone: the same reason as the full verdict where it fails there, "ok" where the
    full verdict goes on to friction or the task, the same opening, and no quality or contacts."""
    meshes, T, target = _closing_scene(3, n=150)
    full = V.judge_many(meshes, T, target, compiled=False)
    part = V.judge_many(meshes, T, target, compiled=compiled, closing_only=True)
    late = np.isin(full.reason, [V.REASONS.index(r) for r in ("ok", "friction", "task")])
    assert late.sum() > 20 and (~late).sum() > 5
    np.testing.assert_array_equal(part.reason, np.where(late, 0, full.reason))
    np.testing.assert_array_equal(part.opening, full.opening)
    assert np.isnan(part.quality).all() and np.isnan(part.contacts).all()


def test_a_lift_cube_in_a_fingers_sweep_is_pruned_and_the_others_kept():
    """A cube in the right finger's sweep prunes the grasp (closing-other); moved out of the sweep it no
    longer reaches the gripper and the grasp is kept with the opening of the object alone."""
    target = ("object", box((0.03, 0.02, 0.04), at=(0.005, 0.0, GP)))
    cube_in = scene(target, ("cube", box((0.01, 0.01, 0.01), at=(-0.025, 0.0, GP))))
    cube_out = scene(target, ("cube", box((0.01, 0.01, 0.01), at=(-0.025, 0.2, GP))))
    T = np.eye(4)[None]
    assert V.judge_many(cube_in, T, 0, compiled=False, closing_only=True).reason[0] == V.REASONS.index("closing-other")
    assert V.others_touch(cube_in, T, 0, compiled=False)[0]
    assert not V.others_touch(cube_out, T, 0, compiled=False)[0]
    alone = V.judge_many(scene(target), T, 0, compiled=False, closing_only=True)
    out = V.judge_many(cube_out, T, 0, compiled=False, closing_only=True)
    assert out.reason[0] == alone.reason[0] == 0 and out.opening[0] == alone.opening[0] == pytest.approx(0.08)


def test_a_body_beside_a_finger_outside_its_reach_does_not_touch():
    """A neighbour just outside the closed-out finger (x beyond s_max + thickness) cannot change the opening
    or the first contact, and is not reported; one just inside is."""
    edge = V.S_MAX + V.THICK
    target = ("object", box((0.02, 0.02, 0.04)))
    T = np.eye(4)[None]
    far = scene(target, ("object", box((0.01, 0.01, 0.01), at=(edge + 0.0051, 0.0, GP))))
    near = scene(target, ("object", box((0.01, 0.01, 0.01), at=(edge + 0.0049, 0.0, GP))))
    assert not V.others_touch(far, T, 0, compiled=False)[0]
    assert V.others_touch(near, T, 0, compiled=False)[0]


@pytest.mark.parametrize("make", [_random_scene, _closing_scene], ids=["random", "closing"])
def test_where_no_other_body_touches_the_object_alone_decides(make):
    """For every grasp that no other body reaches, steps (a) and (b) in the scene give what they give on
    the target alone (the shortcut the scene stage takes); the compiled test answers as the reference."""
    meshes, T, target = make()
    touch = V.others_touch(meshes, T, target, compiled=False)
    if importlib.util.find_spec("numba") is not None:
        np.testing.assert_array_equal(V.others_touch(meshes, T, target, compiled=True), touch)
    assert touch.sum() > 5 and (~touch).sum() > 50
    full = V.judge_many(meshes, T, target, compiled=False, closing_only=True)
    for k in np.unique(target):
        body = meshes.objects[int(k)]
        alone = V.SceneMeshes.from_parts([("object", meshes.tri[meshes.body == body])])
        sel = np.nonzero((target == k) & ~touch)[0]
        a = V.judge_many(alone, T[sel], 0, compiled=False, closing_only=True)
        np.testing.assert_array_equal(a.reason, full.reason[sel])
        np.testing.assert_array_equal(a.opening, full.opening[sel])


def _pruning_inputs(store):
    from sixdtg.reader import StoreReader
    from sixdtg.scenes.asset_table import load_scene_assets
    from sixdtg.scenes.config import SceneConfig, scene_table
    from sixdtg.scenes.placement import generate_scene
    from sixdtg.scenes.pruning import prune_grasps

    reader = StoreReader(store)
    cfg = SceneConfig.from_dict(reader.scene_config)
    assets, arrays = load_scene_assets(str(reader.assets.library), str(store))
    table = scene_table(cfg)
    for i in range(cfg.n_scenes):
        s = generate_scene(i, assets, arrays, table, cfg)
        yield s, assets, table, prune_grasps(s, assets, table)[0]


def test_the_scene_stage_keeps_exactly_what_judging_every_grasp_in_its_scene_keeps(make_store):
    """Cross-check of the shortcut on real scenes: the kept grasps and their openings are those of the
    closing-only verdict of every collision-free grasp against the whole scene, at its stored pose (some
    dropped, and the openings within a micrometre)."""
    from sixdtg.scenes import sweep

    store = make_store({"n_scenes": 4, "scenes_per_shard": 4, "novel_object_fraction": 0.5, "seed": 3})
    n_pruned = n_seen = 0
    for s, assets, table, g in _pruning_inputs(store):
        kept, lost = sweep.closing_prune(s, assets, table, g)
        meshes = sweep.scene_meshes(s, assets, table)
        T32 = np.asarray(g["pose"], np.float32).astype(np.float64)
        v = V.judge_many(meshes, T32, g["object"].astype(np.int64), closing_only=True)
        keep = v.reason == 0
        np.testing.assert_array_equal(kept["source"], g["source"][keep])
        # the shortcut's openings come from the float64 object-level pose, the scene's from the stored
        # float32 one: they differ by that rounding (tens of nanometres)
        np.testing.assert_allclose(kept["opening"], v.opening[keep], rtol=0, atol=1e-6)
        assert sum(lost.values()) == int((~keep).sum())
        n_pruned += int((~keep).sum())
        n_seen += len(keep)
    assert n_seen > 1000 and n_pruned > 0


@needs_numba
def test_the_moved_broad_phase_gives_the_verdicts_of_a_rebuilt_one():
    """A scene whose objects bring their own-frame spheres (``body_broad``, moved by the object's pose)
    gives every verdict, bit for bit, of the same scene whose spheres are rebuilt from its world
    triangles: the broad phase chooses only what the exact tests look at."""
    from scipy.spatial.transform import Rotation

    from sixdtg.assets.procedural import make_object

    rng = np.random.default_rng(4)
    objs, centres = [], []
    for cat, (x, y) in zip(("mug", "bottle", "knife", "bowl"), ((0.0, 0.0), (0.1, 0.02), (-0.09, 0.07), (0.02, -0.11))):
        mesh = make_object(cat, 1).mesh
        tri = np.asarray(mesh.vertices, np.float64)[np.asarray(mesh.faces, np.int64)]
        pose = np.eye(4)
        pose[:3, :3] = Rotation.from_euler("z", rng.uniform(0, 360), degrees=True).as_matrix()
        pose[:3, 3] = (x, y, -mesh.bounds[0][2] + 0.001)
        objs.append((tri, pose))
        centres.append(pose[:3, 3] + [0, 0, 0.03])
    table = box((1.0, 1.0, 0.02), at=(0.0, 0.0, -0.01))
    cubes = [(np.eye(4) @ np.diag([1, 1, 1, 1.0]), (0.04, 0.04, 0.05))]
    cubes[0][0][:3, 3] = (-0.09, 0.07, 0.025)
    moved = V.SceneMeshes.of_scene(table, cubes, [(t, p, V.body_broad(t)) for t, p in objs])
    rebuilt = V.SceneMeshes.of_scene(table, cubes, objs)
    np.testing.assert_array_equal(moved.tri, rebuilt.tri)
    n = 600
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=5).as_matrix()
    target = rng.integers(0, 4, n)
    T[:, :3, 3] = np.asarray(centres)[target] + rng.normal(0, 0.02, (n, 3)) - T[:, :3, 2] * GP
    a = V.judge_many(moved, T, target)
    b = V.judge_many(rebuilt, T, target)
    for name in ("reason", "quality", "opening", "contacts"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    np.testing.assert_array_equal(V.others_touch(moved, T, target), V.others_touch(rebuilt, T, target))
    assert len(np.unique(a.reason)) >= 4


def test_the_opening_reaches_the_triplets_and_the_items(ds):
    """Every ground-truth and stable grasp of a triplet carries its pre-grasp opening: at least 1 mm, at
    most 8 cm, the reader's value for the same grasp; the torch items carry the same."""
    from sixdtg.reader import StoreReader

    reader = StoreReader(ds.path)
    seen = 0
    for i in ds.split_indices("test")[:6]:
        t = ds[int(i)]
        assert t.gt_openings.shape == (len(t.gt_grasps),) and t.stable_openings.shape == (len(t.stable_grasps),)
        assert (t.stable_openings >= V.MIN_OPENING * 0.999).all() and (t.stable_openings <= 0.08 + 1e-6).all()
        g = reader.grasps(t.scene)
        mine = g["object"] == t.object
        np.testing.assert_array_equal(t.stable_openings, g["opening"][mine])
        seen += len(t.gt_openings)
    assert seen > 0
    if importlib.util.find_spec("torch") is not None:
        from sixdtg.torch import TripletDataset

        item = TripletDataset(ds.path, "test")[0]
        t0 = ds[int(ds.split_indices("test")[0])]
        np.testing.assert_array_equal(item["gt_openings"].numpy(), t0.gt_openings.astype(np.float32))


def test_info_counts_the_pruned_grasps_and_the_tasks_left_without_a_grasp(small_dataset):
    """``sixdtg info`` prints the grasps that opening and closing dropped, per category, and the (object,
    task) pairs left with no task grasp; each lost task bit is one the object's asset carries and none of
    its scene-level grasps does, and every task the asset carries that a scene keeps is not marked."""
    from click.testing import CliRunner

    from sixdtg.cli import main
    from sixdtg.reader import StoreReader
    from sixdtg.scenes import summarize_scenes
    from sixdtg.scenes.asset_table import load_scene_assets
    from sixdtg.vocab import count_task, vocabulary

    voc = vocabulary()
    reader = StoreReader(small_dataset)
    assets, _ = load_scene_assets(str(reader.assets.library), str(small_dataset))
    n_lost = 0
    for _, a in reader.iter_scene_shards():
        for s in range(len(a["scene_index"])):
            o0, o1 = a["obj_offsets"][s], a["obj_offsets"][s + 1]
            g0, g1 = a["grasp_offsets"][s], a["grasp_offsets"][s + 1]
            for k in range(o1 - o0):
                asset = assets[int(a["obj_asset"][o0 + k])]
                gm = a["grasp_task_mask"][g0:g1][a["grasp_object"][g0:g1] == k]
                for t in voc.tasks_of(voc.categories[asset.category]):
                    lost = bool(int(a["obj_tasks_lost"][o0 + k]) >> voc.task_id(t) & 1)
                    assert lost == (count_task(asset.task_mask, t) > 0 and count_task(gm, t) == 0)
                    n_lost += lost
    s = summarize_scenes(small_dataset)
    assert s["object_tasks_without_grasp"] == n_lost
    assert s["grasps_pruned_closing"] == sum(s["grasps_pruned_closing_per_category"].values())
    r = CliRunner().invoke(main, ["info", str(small_dataset)])
    assert r.exit_code == 0, r.output
    assert f"first: {s['grasps_pruned_closing']} (" in r.output
    assert f"so no triplet: {n_lost}" in r.output


def _ground_truth_pass(store) -> tuple[int, int, dict]:
    """(grasps, passing at mu 0.8, {category: (grasps, passing)}) of every scene-level grasp of a scenes-only
    store, judged by the verdict on its own object in its scene."""
    from sixdtg.reader import StoreReader
    from sixdtg.scenes import sweep
    from sixdtg.scenes.asset_table import load_scene_assets
    from sixdtg.scenes.config import SceneConfig, scene_table
    from sixdtg.vocab import vocabulary

    reader = StoreReader(store)
    assets, _ = load_scene_assets(str(reader.assets.library), str(store))
    table = scene_table(SceneConfig.from_dict(reader.scene_config))
    per: dict = {}
    n = n_pass = 0
    for i in range(SceneConfig.from_dict(reader.scene_config).n_scenes):
        s, g = reader.scene(i), reader.grasps(i)
        v = V.judge_many(
            sweep.scene_meshes(s, assets, table), np.asarray(g["pose"], np.float64), g["object"].astype(np.int64)
        )
        assert (v.reason != V.REASONS.index("closing-other")).all() and (
            v.reason != V.REASONS.index("closing-air")
        ).all()
        holds = v.holds()
        for k, o in enumerate(s.objects):
            c = vocabulary().categories[assets[o.asset].category]
            a, b = per.get(c, (0, 0))
            per[c] = (a + int((g["object"] == k).sum()), b + int(holds[g["object"] == k].sum()))
        n += len(holds)
        n_pass += int(holds.sum())
    return n, n_pass, per


@pytest.mark.agd
@pytest.mark.slow
def test_the_agd_ground_truth_holds_at_97_percent_or_more(agd_assets, tmp_path):
    """On the AGD meshes the pruned ground truth opens and closes on its object everywhere, and at least 97%
    of it passes friction at mu 0.8 (ACRONYM simulated all of it as a success); per category in the
    message."""
    from sixdtg.scenes import SceneConfig, build_scenes

    store = tmp_path / "agd"
    build_scenes(agd_assets, store, SceneConfig(n_scenes=6, seed=1), workers=2)
    n, n_pass, per = _ground_truth_pass(store)
    assert n > 2000 and n_pass >= 0.97 * n, (n_pass / n, per)


def test_the_procedural_ground_truth_holds_at_99_5_percent_or_more(make_store):
    """The pruned procedural ground truth: no grasp closes on another body or on air, and at least 99.5%
    passes friction at mu 0.8."""
    store = make_store({"n_scenes": 4, "scenes_per_shard": 4, "novel_object_fraction": 0.5, "seed": 3})
    n, n_pass, per = _ground_truth_pass(store)
    assert n > 1000 and n_pass >= 0.995 * n, (n_pass / n, per)
