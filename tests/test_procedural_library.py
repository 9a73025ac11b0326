"""The procedural source end to end: sampled grasps, part-based task labels, the ACRONYM round trip."""

import numpy as np

from sixdtg import gripper
from sixdtg.assets.acronym import load_acronym_file, scan_acronym_dir
from sixdtg.assets.library import AssetBuildConfig, AssetLibrary, build_library
from sixdtg.vocab import procedural_parts, vocabulary

VOC = vocabulary()


def test_every_object_has_grasps_for_every_task(proc_library):
    """Every procedural library object has at least 300 grasps, at least 20 for each of its category's tasks and none
    of another category's, on a watertight mesh."""
    lib = AssetLibrary(proc_library)
    assert len(lib) == 2 * len(VOC.categories)
    for aid in lib.ids():
        a = lib[aid]
        assert len(a.grasps) >= 300, aid
        for t in VOC.tasks_of(a.category):
            assert len(a.task_grasps(t)) >= 20, (aid, t)
        # no task outside the category
        allowed = VOC.task_mask(VOC.tasks_of(a.category))
        assert not (a.task_mask & ~np.uint8(allowed)).any()
        assert a.mesh.is_watertight


def test_labels_follow_the_parts_under_the_contacts(proc_library):
    """Independent of ray casting: the nearest surface face of each stored contact decides."""
    lib = AssetLibrary(proc_library)
    for aid in lib.ids()[::3]:
        a = lib[aid]
        spec = procedural_parts()[a.category]
        ok = np.isfinite(a.contacts).all(axis=(1, 2))
        idx = np.nonzero(ok)[0][:300]
        _, _, fid = a.mesh.nearest.on_surface(a.contacts[idx].reshape(-1, 3).astype(np.float64))
        parts = a.face_parts[fid].reshape(-1, 2)
        tasks = [[spec["parts"][a.part_names[p]] for p in row] for row in parts]
        agree = 0
        for i, (t1, t2) in zip(idx, tasks):
            expect = t1 if t1 == t2 else next(t for t in spec["precedence"] if t in (t1, t2))
            agree += a.task_mask[i] == 1 << VOC.task_id(expect)
        assert agree >= 0.97 * len(idx), (aid, agree, len(idx))


def test_grasps_are_collision_free_at_the_pregrasp_opening(proc_library):
    """Sampled grasps are collision-free at the pregrasp opening (exact slow test) and their widths fit the gripper."""
    from sixdtg.collision import naive_gripper_collides

    lib = AssetLibrary(proc_library)
    a = lib[lib.ids("mug")[0]]
    rng = np.random.default_rng(0)
    idx = rng.choice(len(a.grasps), 15, replace=False)
    op = gripper.pregrasp_opening(a.width)
    assert not any(naive_gripper_collides(a.grasps[i], a.mesh, op[i]) for i in idx)
    assert (a.width[np.isfinite(a.width)] <= 0.075 + 1e-6).all()


def test_source_folder_is_acronym_layout_read_by_the_same_loader(proc_library):
    """The procedural source folder is an ACRONYM folder that the ACRONYM loader reads to the library's grasps and
    parts."""
    files = scan_acronym_dir(proc_library / "source")
    assert len(files) == 2 * len(VOC.categories)
    obj = load_acronym_file(files[0][0])
    lib = AssetLibrary(proc_library)
    a = next(lib[i] for i in lib.ids() if lib[i].metadata["grasp_file"] == files[0][0].name)
    np.testing.assert_array_equal(obj.grasps, a.grasps)
    assert obj.face_parts is not None and len(obj.face_parts) == len(a.mesh.faces)


def test_procedural_build_is_deterministic(tmp_path):
    """Two builds of the same procedural config give identical grasps, labels, task points, qualities and meshes."""
    cfg = AssetBuildConfig(per_category=1, categories=("knife",))
    build_library(tmp_path / "a", cfg)
    build_library(tmp_path / "b", cfg)
    a, b = AssetLibrary(tmp_path / "a"), AssetLibrary(tmp_path / "b")
    x, y = a[a.ids()[0]], b[b.ids()[0]]
    for f in ("grasps", "task_mask", "point_xyz", "point_mask", "quality"):
        np.testing.assert_array_equal(getattr(x, f), getattr(y, f))
    np.testing.assert_array_equal(x.mesh.vertices, y.mesh.vertices)


def test_cli_procedural_build_and_info(tmp_path):
    """`sixdtg assets build` and `assets info` on the procedural source, and an unknown category is an error naming
    it."""
    from click.testing import CliRunner

    from sixdtg.cli import main

    r = CliRunner().invoke(
        main,
        [
            "assets",
            "build",
            "--out",
            str(tmp_path / "l"),
            "--per-category",
            "1",
            "--category",
            "scissors",
            "--no-progress",
        ],
    )
    assert r.exit_code == 0, r.output
    assert "scissors" in r.output and "objects: 1" in r.output
    r = CliRunner().invoke(main, ["assets", "info", str(tmp_path / "l")])
    assert r.exit_code == 0 and "source procedural" in r.output
    r = CliRunner().invoke(main, ["assets", "build", "--out", str(tmp_path / "x"), "--category", "spoon"])
    assert r.exit_code == 2 and "unknown category 'spoon'" in r.output


def test_user_mesh_sampling_then_affordance_labels(tmp_path):
    """A user mesh without grasps: sample, build as ACRONYM, label from a 3D AffordanceNet npz."""
    import trimesh
    from click.testing import CliRunner

    from sixdtg.cli import main
    from sixdtg.vocab import affordancenet_map

    handle = trimesh.creation.box(extents=[0.1, 0.02, 0.015])
    blade = trimesh.creation.box(extents=[0.12, 0.03, 0.003])
    blade.apply_translation([0.11, 0, 0])
    import manifold3d as m3

    mk = lambda m: m3.Manifold(m3.Mesh(np.asarray(m.vertices, np.float32), np.asarray(m.faces, np.uint32)))  # noqa: E731
    mg = (mk(handle) + mk(blade)).to_mesh()
    knife = trimesh.Trimesh(mg.vert_properties[:, :3], mg.tri_verts)
    mesh_file = tmp_path / "my_knife.ply"
    knife.export(mesh_file)
    r = CliRunner().invoke(
        main,
        [
            "assets",
            "sample-grasps",
            str(mesh_file),
            "--category",
            "knife",
            "--out",
            str(tmp_path / "src"),
            "--max-grasps",
            "400",
        ],
    )
    assert r.exit_code == 0, r.output
    # per-point affordances: AffordanceNet 'grasp' on the handle (-> cut), 'cut' on the blade (-> handover)
    names = affordancenet_map()["affordances"]
    pts = knife.sample(3000, seed=1)
    lab = np.zeros((len(pts), len(names)))
    lab[pts[:, 0] < 0.05, names.index("grasp")] = 1.0
    lab[pts[:, 0] >= 0.05, names.index("cut")] = 1.0
    aff = tmp_path / "aff"
    aff.mkdir()
    np.savez(aff / "Knife_my-knife_1.0.npz", points=pts, labels=lab)
    r = CliRunner().invoke(
        main,
        [
            "assets",
            "build",
            "--source",
            "acronym",
            str(tmp_path / "src"),
            "--out",
            str(tmp_path / "lib"),
            "--affordance-dir",
            str(aff),
            "--no-progress",
        ],
    )
    assert r.exit_code == 0, r.output
    lib = AssetLibrary(tmp_path / "lib")
    a = lib[lib.ids()[0]]
    gp = gripper.to_grasp_point(a.grasps)[0]
    cut, hand = a.task_grasps("cut"), a.task_grasps("handover")
    assert len(cut) > 20 and len(hand) > 20
    assert (gp[cut, 0] < 0.06).all() and (gp[hand, 0] > 0.04).all()
    assert a.metadata["label_origin"] == "affordance"
