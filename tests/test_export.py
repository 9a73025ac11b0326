"""Ground-truth exports (`sixdtg export`): GraspNet rows per view and ACRONYM files per target object read back
to the dataset's own ground truth, and an output folder that is not an earlier export is never written into."""

from __future__ import annotations

import json
import re

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from sixdtg.cli import main
from sixdtg.dataset import open_dataset
from sixdtg.errors import InputError
from sixdtg.export import export_acronym, export_graspnet
from sixdtg.gripper import from_graspnet
from sixdtg.vocab import has_task, vocabulary

EXPORTS = {"graspnet": export_graspnet, "acronym": export_acronym}


@pytest.fixture(scope="module")
def exported(small_dataset, tmp_path_factory):
    """Both exports of the test split of the small dataset, into one folder (read only)."""
    out = tmp_path_factory.mktemp("export")
    return out, export_graspnet(small_dataset, out), export_acronym(small_dataset, out)


def _listing(path):
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


def test_graspnet_rows_read_back_to_the_triplets_ground_truth(small_dataset, exported):
    """Each view's rows, parsed back with from_graspnet, are the T_cam_gripper of its triplets' ground truth (all the
    target's grasps, the task's grasps among them), with column 1 the grasps' openings and the object's index."""
    out, summary, _ = exported
    ds = open_dataset(small_dataset)
    voc = vocabulary()
    index = json.loads((out / "graspnet" / "index.json").read_text())
    assert index["format"] == "sixdtg-graspnet-export" and index["format_version"] == 1 and index["complete"]
    assert index["benchmark_hash"] == ds.benchmark_hash and index["split"] == "test"
    by_view = {e["view"]: e for e in index["files"]}
    test = ds.split_indices("test")
    assert set(by_view) == {int(ds.table["view_index"][i]) for i in test} and summary["files"] == len(by_view)
    checked = 0
    for t in ds.iter_split("test"):
        e = by_view[t.view]
        assert e["scene"] == t.scene
        rows = np.load(out / "graspnet" / e["file"])
        assert rows.dtype == np.float32 and rows.shape == (e["rows"], 17)
        back = from_graspnet(rows)
        mine = back["object_ids"] == t.object
        # every grasp of the target, in the store's order: the task's grasps are those with its bit
        np.testing.assert_allclose(back["transforms"][mine], t.stable_grasps, atol=1e-5)
        task = has_task(ds.reader.grasps(t.scene, object=t.object)["task_mask"], voc.tasks.index(t.task))
        np.testing.assert_allclose(back["transforms"][mine][task], t.gt_grasps, atol=1e-5)
        np.testing.assert_allclose(rows[mine][task, 1], t.gt_openings, atol=1e-7)
        np.testing.assert_allclose(rows[mine, 1], t.stable_openings, atol=1e-7)
        assert (rows[:, 0] == 1.0).all()
        checked += 1
    assert checked == len(test) > 0
    # only the view's targets: the rows are exactly their grasps
    for e in index["files"]:
        objs = np.load(out / "graspnet" / e["file"])[:, 16].astype(int)
        assert sorted(set(objs.tolist())) == e["objects"]
        assert len(objs) == sum(len(ds.reader.grasps(e["scene"], object=k)["pose"]) for k in e["objects"])


def test_acronym_files_read_back_to_the_stored_world_poses(small_dataset, exported):
    """Each target's file holds T_obj_gripper that the scene's object pose takes back to the stored world poses, the
    reader's openings and task masks, and a mesh file of the object beside it."""
    out, _, summary = exported
    ds = open_dataset(small_dataset)
    r = ds.reader
    index = json.loads((out / "acronym" / "index.json").read_text())
    assert index["format"] == "sixdtg-acronym-export" and index["benchmark_hash"] == ds.benchmark_hash
    test = ds.split_indices("test")
    targets = {(int(ds.table["scene_index"][i]), int(ds.table["object"][i])) for i in test}
    assert {(e["scene"], e["object"]) for e in index["files"]} == targets and summary["files"] == len(targets)
    for e in index["files"]:
        g = r.grasps(e["scene"], object=e["object"])
        T_world_obj = r.scene(e["scene"]).objects[e["object"]].pose
        with h5py.File(out / "acronym" / e["file"], "r") as f:
            T = f["grasps/transforms"][()]
            assert T.dtype == np.float64 and len(T) == len(g["pose"]) == e["grasps"]
            np.testing.assert_allclose(T_world_obj @ T, g["pose"], atol=1e-6)
            np.testing.assert_allclose(f["grasps/scene_pose"][()], g["pose"], atol=1e-7)
            np.testing.assert_array_equal(f["grasps/opening"][()], g["opening"].astype(np.float64))
            np.testing.assert_array_equal(f["grasps/task_mask"][()], g["task_mask"])
            assert (f["grasps/qualities/flex/object_in_gripper"][()] == 1).all()
            mesh_file = f["object/file"][()].decode()
        assert mesh_file == f"meshes/{e['asset_id']}.ply" and (out / "acronym" / mesh_file).is_file()
    assert {m["file"] for m in index["meshes"]} == {f"meshes/{e['asset_id']}.ply" for e in index["files"]}


@pytest.mark.parametrize("kind", ["graspnet", "acronym"])
def test_a_folder_that_is_not_an_earlier_export_is_refused_and_nothing_is_written(small_dataset, tmp_path, kind):
    """A foreign file in the output folder, or in the export's own folder, or another tool's index.json there: the
    export is refused naming the folder, and the folder is left exactly as it was."""
    cases = {
        "top": {"notes.txt": "mine"},
        "inside": {f"{kind}/000001.txt": "mine"},
        "no index": {f"{kind}/000001.npy": "mine"},
        "other index": {f"{kind}/index.json": json.dumps({"format": "someone-else"})},
    }
    for name, files in cases.items():
        out = tmp_path / name.replace(" ", "-")
        for rel, text in files.items():
            (out / rel).parent.mkdir(parents=True, exist_ok=True)
            (out / rel).write_text(text)
        before = _listing(out)
        with pytest.raises(InputError, match="refusing") as exc:
            EXPORTS[kind](small_dataset, out)
        assert str(out) in str(exc.value), name
        assert _listing(out) == before, f"{name}: files were written"
        assert all((out / rel).read_text() == text for rel, text in files.items())


def test_a_bad_split_or_dataset_is_refused_naming_it(small_dataset, tmp_path):
    """An unknown split is refused naming it (by the library and the command), a folder that is no dataset naming
    its path; nothing is written."""
    out = tmp_path / "out"
    for fn in EXPORTS.values():
        with pytest.raises(InputError, match="'bogus'"):
            fn(small_dataset, out, split="bogus")
        with pytest.raises(InputError, match=re.escape(str(tmp_path / "nothing"))):
            fn(tmp_path / "nothing", out)
    r = CliRunner().invoke(
        main, ["export", str(small_dataset), "--format", "acronym", "--out", str(out), "--split", "x"]
    )
    assert r.exit_code == 2 and "'x'" in r.output, r.output
    assert not out.exists()


def test_a_rerun_replaces_its_own_export_and_keeps_the_other_kind(small_dataset, tmp_path):
    """Exporting again into an earlier export (with the other kind beside it) replaces its files and removes those it
    no longer writes; the command prints one summary line."""
    out = tmp_path / "out"
    export_acronym(small_dataset, out, split="test")
    first = set(_listing(out / "acronym"))
    s = export_acronym(small_dataset, out, split="test_novel")
    index = json.loads((out / "acronym" / "index.json").read_text())
    now = {e["file"] for e in index["files"]} | {m["file"] for m in index["meshes"]} | {"index.json", "meshes"}
    assert (
        set(_listing(out / "acronym")) == now and s["files"] == len(index["files"]) and index["split"] == "test_novel"
    )
    assert first != now
    r = CliRunner().invoke(
        main, ["export", str(small_dataset), "--format", "graspnet", "--out", str(out), "--no-progress"]
    )
    assert r.exit_code == 0, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and "graspnet files" in lines[0] and "grasps" in lines[0] and str(out) in lines[0]
    assert set(_listing(out / "acronym")) == now, "the other kind's export is left alone"
    # a file dropped into an earlier export is not the export's: the next run refuses and leaves everything
    (out / "graspnet" / "000000.npy.notes").write_text("mine")
    before = {p: p.read_bytes() for p in (out / "graspnet").iterdir()}
    with pytest.raises(InputError, match=r"000000\.npy\.notes"):
        export_graspnet(small_dataset, out)
    assert {p: p.read_bytes() for p in (out / "graspnet").iterdir()} == before
