"""sixdtg.assets.acronym (with its HDF5 reader acronym_h5 and its writer acronym_writer): file names, the real
AGD files against the AGD reference counts, a corpus of broken copies of one real file, and the writer's
round trip. The tests marked ``agd`` need the real AGD data."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from sixdtg.assets.acronym import (
    UnknownCategoryError,
    load_acronym_dir,
    load_acronym_file,
    load_table_mesh,
    parse_grasp_filename,
    read_agd_splits,
    scan_acronym_dir,
)
from sixdtg.assets.acronym_h5 import MAX_ROWS
from sixdtg.assets.acronym_writer import write_acronym_file
from sixdtg.errors import FormatVersionError, InputError
from sixdtg.gripper import contacts, is_rigid
from sixdtg.vocab import agd_task_map

ACRONYM_CATEGORIES = ["Bottle", "Bowl", "Hat", "Knife", "Mug", "Scissors"]

# the AGD reference counts: good_* rows per AGD category and set, over all 194 object files, and files per category
AGD_GOOD_ROWS = {
    "Mug": {"good_pour": 27433, "good_grasp": 2677, "good_wrap": 1703, "good_contain": 1197},
    "Bowl": {"good_wrap": 13575, "good_grasp": 259},
    "Bottle": {"good_pour": 3451, "good_wrap": 2423, "good_contain": 1493},
    "Knife": {"good_cut": 3117, "good_grasp": 2156},
    "Hat": {"good_wear": 851, "good_grasp": 129},
    "Scissors": {"good_tooluse": 407, "good_grasp": 343},
}
AGD_FILES = {"Bottle": 33, "Bowl": 50, "Hat": 7, "Knife": 39, "Mug": 60, "Scissors": 5}


def _mapped(acr_cat: str) -> tuple[str, dict]:
    tm = agd_task_map()
    cat = tm["acronym_category_names"][acr_cat]
    return cat, {tm["sets"][cat][s]: n for s, n in AGD_GOOD_ROWS[acr_cat].items()}


def _sorted_rows(T: np.ndarray) -> np.ndarray:
    flat = np.asarray(T, dtype=np.float64).reshape(len(T), 16) + 0.0
    return flat[np.lexsort(flat.T[::-1])]


def _first_file(root: Path, acr_cat: str) -> Path:
    return next(p for p, c in scan_acronym_dir(root) if c == acr_cat)


# ------------------------------------------------------------------------------------------ names


def test_parse_grasp_filename_full_precision():
    """An AGD grasp file name parses into category, shape id and the scale at full float precision."""
    cat, sid, scale = parse_grasp_filename("Mug_10f6e09036350e92b3f21f1137c3c347_0.0008565924686492948.h5")
    assert (cat, sid) == ("Mug", "10f6e09036350e92b3f21f1137c3c347")
    assert scale == 0.0008565924686492948
    assert parse_grasp_filename(Path("a") / "Scissors_f4_5.077494894864986e-10.h5")[2] == 5.077494894864986e-10


@pytest.mark.parametrize(
    "bad",
    ["Mug.h5", "Mug_abc.h5", "Mug_abc_nan.h5", "Mug_abc_-1.0.h5", "Mug_abc_x.h5", "Mug_abc_inf.h5", "Mug__0.1.h5"],
)
def test_parse_grasp_filename_rejects(bad):
    """A file name without a shape id or with a scale that is not a positive finite number is refused, naming it."""
    with pytest.raises(InputError, match=bad.replace(".", r"\.")):
        parse_grasp_filename(bad)


# -------------------------------------------------------------------------------- real AGD files


@pytest.mark.agd
@pytest.mark.parametrize("acr_cat", ACRONYM_CATEGORIES)
def test_one_real_file_per_category(agd_root, acr_cat):
    """One real AGD file per category loads with the successful transforms_adjust rows, a mesh of object size, JSON-
    able metadata, and every good_* set mapped to its task rows."""
    path = _first_file(agd_root, acr_cat)
    obj = load_acronym_file(path)
    cat = agd_task_map()["acronym_category_names"][acr_cat]
    with h5py.File(path, "r") as f:
        adj = f["grasps/transforms_adjust"][()]
        ok = f["grasps/qualities/flex/object_in_gripper"][()]
        goods = {k[len("grasps/") :]: f[k][()] for k in (f"grasps/{n}" for n in f["grasps"]) if "/good_" in k}
        rel = f["object/file"][()].decode()
    assert obj.asset_id == path.stem and obj.category == cat
    g = len(obj.grasps)
    assert g == int(ok.sum()) > 0
    assert obj.grasps.shape == (g, 4, 4) and obj.grasps.dtype == np.float64
    assert obj.grasp_index.shape == (g,) and obj.grasp_index.dtype == np.int64
    assert obj.quality.shape == (g,) and obj.quality.dtype == np.float64
    assert np.all(np.diff(obj.grasp_index) > 0)
    assert np.all(ok[obj.grasp_index] == 1)
    np.testing.assert_array_equal(obj.grasps, adj[obj.grasp_index])
    assert is_rigid(obj.grasps).all()
    assert np.all((obj.quality >= 0) & (obj.quality <= 1))
    assert isinstance(obj.mesh, trimesh.Trimesh) and len(obj.mesh.faces) > 0
    assert 0.02 < obj.mesh.extents.max() < 0.6, "scaled mesh should be object sized (m)"
    md = obj.metadata
    assert md["mesh_file"] == rel and md["grasp_file"] == path.name and md["gripper_type"] == "panda"
    assert md["scale"] == parse_grasp_filename(path.name)[2]
    assert md["n_rows"] == 2000 and md["n_success"] == g
    json.dumps(md)  # JSON-able

    sets = agd_task_map()["sets"][cat]
    ignored = set(agd_task_map()["ignored_sets"].get(cat, []))
    expected_tasks = {sets[s] for s in goods if s in sets and s not in ignored}
    assert set(obj.task_sets) == expected_tasks
    for s, rows in goods.items():
        if s not in sets or s in ignored:
            assert s in md["ignored_sets"]
            continue
        idx = obj.task_sets[sets[s]]
        assert idx.dtype == np.int64 and np.all(np.diff(idx) > 0) and (len(idx) == 0 or idx.max() < g)
        if rows.size == 0:
            assert len(idx) == 0
            continue
        np.testing.assert_array_equal(_sorted_rows(obj.grasps[idx]), _sorted_rows(rows))
        assert md["unmatched_task_grasps"][sets[s]] == 0


@pytest.mark.agd
def test_raw_transforms_keep_the_same_task_rows(agd_root):
    """Loading the raw transforms instead of transforms_adjust keeps the same rows and task sets, with other poses."""
    path = _first_file(agd_root, "Knife")
    adj = load_acronym_file(path)
    raw = load_acronym_file(path, use_adjusted=False)
    with h5py.File(path, "r") as f:
        T = f["grasps/transforms"][()]
    np.testing.assert_array_equal(raw.grasp_index, adj.grasp_index)
    np.testing.assert_array_equal(raw.grasps, T[raw.grasp_index])
    assert raw.metadata["grasps_from"] == "grasps/transforms"
    for t in adj.task_sets:
        np.testing.assert_array_equal(raw.task_sets[t], adj.task_sets[t])
    # Adjusted grasps sit closer to the surface: the pad centre moves forward along the approach.
    assert not np.array_equal(raw.grasps, adj.grasps)


@pytest.mark.agd
def test_table_is_an_unknown_category(agd_root):
    """AGD's Table file is refused as an unknown category, naming it."""
    table = next(p for p, c in scan_acronym_dir(agd_root) if c == "Table")
    with pytest.raises(UnknownCategoryError, match="Table"):
        load_acronym_file(table)


@pytest.mark.agd
def test_scan_and_table_mesh(agd_root):
    """The AGD folder scan lists 195 files sorted, per category as the AGD reference counts, and the table mesh loads
    at table size."""
    files = scan_acronym_dir(agd_root)
    assert len(files) == 195 and files == sorted(files)
    counts = {}
    for _, c in files:
        counts[c] = counts.get(c, 0) + 1
    assert counts == {**AGD_FILES, "Table": 1}
    table = load_table_mesh(agd_root)
    assert isinstance(table, trimesh.Trimesh) and len(table.faces) > 0
    assert np.isfinite(table.vertices).all() and 0.05 < table.extents.max() < 3.0


# ------------------------------------------------------------------------------- whole AGD folder


@pytest.mark.agd
def test_whole_folder_counts(agd_library):
    """The whole AGD folder loads (within two minutes) to 194 objects, with the AGD reference counts of files and
    good_* rows per category and task, nothing unmatched."""
    objects, report, seconds = agd_library
    assert seconds < 120, f"loading the AGD folder took {seconds:.1f} s"
    assert len(objects) == report["n_loaded"] == 194 and report["n_files"] == 195
    assert [s["file"].split("_")[0] for s in report["skipped"]] == ["Table"]
    assert "unknown category" in report["skipped"][0]["reason"]
    assert len({o.asset_id for o in objects}) == 194
    names = agd_task_map()["acronym_category_names"]
    assert report["objects_per_category"] == {names[c]: n for c, n in AGD_FILES.items()}
    for acr_cat in ACRONYM_CATEGORIES:
        cat, expected = _mapped(acr_cat)
        found = {t: sum(len(o.task_sets.get(t, ())) for o in objects if o.category == cat) for t in expected}
        unmatched = {
            t: sum(o.metadata["unmatched_task_grasps"].get(t, 0) for o in objects if o.category == cat)
            for t in expected
        }
        assert report["task_grasps"][cat] == found
        # Every AGD good_* row is a successful transforms_adjust row: nothing unmatched, no duplicates.
        assert unmatched == {t: 0 for t in expected}
        assert {t: found[t] + unmatched[t] for t in expected} == expected, acr_cat
        assert not any("duplicate_task_grasps" in o.metadata for o in objects)
    assert report["ignored_sets"] == {"bottle": {"good_grasp": 0}}
    assert report["without_task_sets"] == {}  # every AGD object file has good_* sets
    for o in objects:
        assert o.metadata["split"] in ("train", "test", "unknown")
        assert is_rigid(o.grasps).all()
        for idx in o.task_sets.values():
            assert len(idx) == 0 or (idx.min() >= 0 and idx.max() < len(o.grasps))


@pytest.mark.agd
def test_whole_folder_data_quirks(agd_library):
    """The AGD data's quirks are reported, not hidden: two mugs lack a set (absent, not empty), and mugs' bad_* sets
    are listed but not read."""
    objects, report, _ = agd_library
    # Two mug files lack one set entirely (no good_wrap in one, no good_contain in another): such
    # tasks are absent from task_sets (unlabelled), not empty.
    missing = sorted((o.asset_id, s) for o in objects for s in o.metadata["missing_sets"])
    assert len(missing) == 2 and {s for _, s in missing} == {"good_wrap", "good_contain"}
    for aid, s in missing:
        o = next(o for o in objects if o.asset_id == aid)
        assert agd_task_map()["sets"]["mug"][s] not in o.task_sets
    # Mugs also carry bad_* sets (unsuccessful rows), which are reported but not read.
    assert all("bad_pour" in o.metadata["other_grasp_sets"] for o in objects if o.category == "mug")


@pytest.mark.agd
def test_knife_cut_grasps_hold_the_thick_handle(agd_library):
    """In the AGD data the knife's good_cut grasps hold the handle (thick) and its good_grasp grasps the blade
    (thin): the cut grasps' finger gap is more than twice the handover grasps'."""
    objects, _, _ = agd_library
    widths = {"cut": [], "handover": []}
    for o in objects:
        if o.category != "knife":
            continue
        for task in widths:
            pts, ok = contacts(o.grasps[o.task_sets[task]], o.mesh)
            widths[task].append(np.linalg.norm(pts[ok, 0] - pts[ok, 1], axis=1))
    cut, hand = (np.concatenate(widths[t]) for t in ("cut", "handover"))
    assert len(cut) > 1000 and len(hand) > 1000
    assert np.median(cut) > 2 * np.median(hand), (np.median(cut), np.median(hand))


@pytest.mark.agd
def test_splits_are_read(agd_root, agd_library):
    """AGD's split files are applied: category lists and mug.json, test.json winning a conflict, and objects in no
    list reported as unknown."""
    objects, report, _ = agd_library
    by_id = {o.asset_id: o for o in objects}
    knife = json.loads((agd_root / "splits" / "Knife.json").read_text())
    for name in knife["test"]:
        assert by_id[name[:-3]].metadata["split"] == "test"
    for name in knife["train"][:3]:
        if name[:-3] not in {c["asset_id"] for c in report["split_conflicts"]}:
            assert by_id[name[:-3]].metadata["split"] == "train"
    # mug.json (lower case) is read too; mugs in no list are "unknown".
    mug = json.loads((agd_root / "splits" / "mug.json").read_text())
    assert by_id[mug["train"][0][:-3]].metadata["split"] in ("train", "test")
    listed = {
        n[:-3] for p in (agd_root / "splits").glob("*.json") for v in json.loads(p.read_text()).values() for n in v
    }
    unknown = [o for o in objects if o.metadata["split"] == "unknown"]
    assert unknown and all(o.asset_id not in listed for o in unknown)
    assert report["splits"] == {k: sum(o.metadata["split"] == k for o in objects) for k in ("train", "test", "unknown")}
    # test.json wins over a category list that says train.
    split_of, conflicts = read_agd_splits(agd_root)
    for c in conflicts:
        assert "test" in c and split_of[c["asset_id"]] == "test" == by_id[c["asset_id"]].metadata["split"]


@pytest.mark.agd
def test_category_filter(agd_root):
    """Loading the AGD folder for one category loads only its objects, counts the rest as filtered, and refuses an
    unknown category."""
    objs, rep = load_acronym_dir(agd_root, categories=["Hat"])
    assert len(objs) == 7 and {o.category for o in objs} == {"hat"}
    assert rep["filtered"] == 195 - 7 - 1
    with pytest.raises(InputError, match="unknown category"):
        load_acronym_dir(agd_root, categories=["Chair"])


# ------------------------------------------------------------------------------ bad input corpus


@pytest.fixture()
def knife_copy(agd_root, tmp_path):
    """A copy of one real knife file and its mesh in ``tmp_path/data`` (mesh root), plus an outside mesh."""
    src = _first_file(agd_root, "Knife")
    data = tmp_path / "data"
    (data / "grasps").mkdir(parents=True)
    dst = data / "grasps" / src.name
    shutil.copyfile(src, dst)
    with h5py.File(src, "r") as f:
        rel = f["object/file"][()].decode()
    (data / rel).parent.mkdir(parents=True)
    shutil.copyfile(agd_root / rel, data / rel)
    trimesh.creation.box().export(tmp_path / "outside.obj")
    return dst


def _replace(f, key, data, **kw):
    del f[key]
    f.create_dataset(key, data=data, **kw)


def _bad_row7(f):
    T = f["grasps/transforms_adjust"][()]
    T[7, :3, :3] *= 2.0
    _replace(f, "grasps/transforms_adjust", T)


def _nan(f):
    T = f["grasps/transforms_adjust"][()]
    T[3, 0, 3] = np.nan
    _replace(f, "grasps/transforms_adjust", T)


def _external(f):
    target = Path(f.filename).parent.parent / "other.h5"
    with h5py.File(target, "w") as g:
        g["T"] = f["grasps/transforms_adjust"][()]
    del f["grasps/transforms_adjust"]
    f["grasps/transforms_adjust"] = h5py.ExternalLink(str(target), "T")


def _soft(f):
    del f["grasps/transforms_adjust"]
    f["grasps/transforms_adjust"] = h5py.SoftLink("/grasps/transforms")


def _huge(f):
    for k in ("grasps/transforms", "grasps/transforms_adjust"):
        del f[k]
        f.create_dataset(k, shape=(MAX_ROWS + 1, 4, 4), dtype="f8", chunks=(1024, 4, 4))
    _replace(
        f,
        "grasps/qualities/flex/object_in_gripper",
        np.zeros(MAX_ROWS + 1, np.int64),
        chunks=(65536,),
        compression="gzip",
    )


def _face_parts(f):
    f["object/face_parts"] = np.zeros(5, np.int16)
    f["object/part_names"] = np.array([b"blade"], dtype=h5py.string_dtype())


BAD_CASES = {
    "missing key": (lambda f: f.__delitem__("grasps/transforms"), "/grasps/transforms", "missing"),
    "missing success key": (
        lambda f: f.__delitem__("grasps/qualities/flex/object_in_gripper"),
        "object_in_gripper",
        "missing",
    ),
    "wrong shape": (
        lambda f: _replace(f, "grasps/transforms_adjust", np.zeros((2000, 3, 4))),
        "/grasps/transforms_adjust",
        "shape (2000, 3, 4)",
    ),
    "wrong success length": (
        lambda f: _replace(f, "grasps/qualities/flex/object_in_gripper", np.ones(1999, int)),
        "object_in_gripper",
        "shape (1999,)",
    ),
    "float strings": (
        lambda f: _replace(f, "grasps/qualities/flex/object_in_gripper", np.array([b"1.0"] * 2000, dtype="S3")),
        "object_in_gripper",
        "dtype",
    ),
    "float success": (
        lambda f: _replace(f, "grasps/qualities/flex/object_in_gripper", np.ones(2000)),
        "object_in_gripper",
        "dtype float64",
    ),
    "success not 0/1": (
        lambda f: _replace(f, "grasps/qualities/flex/object_in_gripper", np.full(2000, 2)),
        "object_in_gripper",
        "0/1",
    ),
    "NaN": (_nan, "/grasps/transforms_adjust", "non-finite values in 1 of 2000 rows (first bad row 3)"),
    "non-rigid": (
        _bad_row7,
        "/grasps/transforms_adjust",
        "1 of 2000 rows that are not rigid transforms (first bad row 7)",
    ),
    "good set shape": (lambda f: _replace(f, "grasps/good_cut", np.zeros((5, 3, 4))), "/grasps/good_cut", "shape"),
    "good set NaN": (
        lambda f: _replace(f, "grasps/good_cut", np.full((2, 4, 4), np.nan)),
        "/grasps/good_cut",
        "non-finite",
    ),
    "gripper": (
        lambda f: _replace(f, "gripper/type", b"robotiq", dtype=h5py.string_dtype()),
        "/gripper/type",
        "robotiq",
    ),
    "escape": (
        lambda f: _replace(f, "object/file", b"../../outside.obj", dtype=h5py.string_dtype()),
        "/object/file",
        "outside the mesh root",
    ),
    "escape one up": (
        lambda f: _replace(f, "object/file", b"../outside.obj", dtype=h5py.string_dtype()),
        "/object/file",
        "outside the mesh root",
    ),
    "escape through a folder": (
        lambda f: _replace(f, "object/file", b"meshes/../../outside.obj", dtype=h5py.string_dtype()),
        "/object/file",
        "outside",
    ),
    "absolute": (
        lambda f: _replace(
            f, "object/file", str(Path(f.filename).parents[2] / "outside.obj").encode(), dtype=h5py.string_dtype()
        ),
        "/object/file",
        "absolute",
    ),
    "file not a string": (lambda f: _replace(f, "object/file", np.int64(3)), "/object/file", "expected a string"),
    "external link": (_external, "grasps/transforms_adjust", "external link"),
    "soft link": (_soft, "/grasps/transforms_adjust", "is a soft link; refused"),
    "too many rows": (_huge, "/grasps/transforms", "more than the"),
    "face parts": (_face_parts, "/object/face_parts", "has 5 entries"),
    "part names alone": (
        lambda f: f.__setitem__("object/part_names", np.array([b"a"], dtype=h5py.string_dtype())),
        "/object/part_names",
        "/object/face_parts is missing",
    ),
}


@pytest.mark.agd
@pytest.mark.parametrize("case", list(BAD_CASES))
def test_bad_input(knife_copy, case):
    """Each broken copy of a real knife file is one input error that starts with the file's path and names the field
    and what is wrong."""
    mutate, field, text = BAD_CASES[case]
    with h5py.File(knife_copy, "r+") as f:
        mutate(f)
    with pytest.raises(InputError) as exc:
        load_acronym_file(knife_copy)
    msg = str(exc.value)
    assert msg.startswith(str(knife_copy)) and knife_copy.name in msg
    assert field in msg and text in msg, msg


@pytest.mark.agd
def test_the_copy_itself_loads(knife_copy, agd_root):
    """The unbroken copy of the knife file loads to the same grasps and mesh as the original (so the corpus tests the
    breakage)."""
    a = load_acronym_file(knife_copy)
    b = load_acronym_file(agd_root / "grasps" / knife_copy.name)
    np.testing.assert_array_equal(a.grasps, b.grasps)
    np.testing.assert_array_equal(a.mesh.vertices, b.mesh.vertices)


@pytest.mark.agd
def test_missing_mesh_and_missing_file(knife_copy, tmp_path):
    """A missing mesh, a missing grasp file and a file that is not HDF5 are each an input error naming the file."""
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError) as exc:
        load_acronym_file(knife_copy, mesh_root=empty)
    assert str(exc.value).startswith(str(knife_copy)) and "/object/file" in str(exc.value)
    assert "mesh not found" in str(exc.value)
    gone = knife_copy.with_name("Knife_gone_0.1.h5")
    with pytest.raises(InputError, match="file not found"):
        load_acronym_file(gone)
    junk = knife_copy.with_name("Knife_junk_0.1.h5")
    junk.write_bytes(b"not hdf5 at all")
    with pytest.raises(InputError, match="not an HDF5 file"):
        load_acronym_file(junk)


@pytest.mark.agd
def test_dir_skip_mode_reports_bad_files(knife_copy):
    """Loading a folder with a broken file fails by default, and with on_error='skip' loads the rest and reports the
    skipped file and why."""
    bad = knife_copy.with_name("Knife_broken_0.001.h5")
    shutil.copyfile(knife_copy, bad)
    with h5py.File(bad, "r+") as f:
        del f["grasps/transforms"]
    root = knife_copy.parents[1]
    with pytest.raises(InputError, match="missing key"):
        load_acronym_dir(root)
    objs, rep = load_acronym_dir(root, on_error="skip")
    assert [o.asset_id for o in objs] == [knife_copy.stem]
    assert rep["skipped"][0]["file"] == bad.name and "/grasps/transforms" in rep["skipped"][0]["reason"]
    assert objs[0].metadata["split"] == "unknown"
    # The grasp folder itself works too (its parent is the mesh root).
    objs2, rep2 = load_acronym_dir(knife_copy.parent, on_error="skip", progress=True)
    assert [o.asset_id for o in objs2] == [knife_copy.stem] and rep2["skipped"] == rep["skipped"]


# ----------------------------------------------------------------------------------------- writer


def _synthetic(n=50, seed=0):
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    T[:, :3, 3] = rng.normal(scale=0.1, size=(n, 3))
    success = (rng.random(n) < 0.6).astype(np.int64)
    success[:2] = 1
    quality = rng.random(n)
    return T, success, quality


def test_writer_round_trip(tmp_path):
    """A file written by write_acronym_file (atomically, with every field) loads back to the same grasps, qualities,
    parts, task sets and scaled mesh."""
    root = tmp_path / "lib"
    (root / "meshes" / "Mug").mkdir(parents=True)
    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    box.export(root / "meshes" / "Mug" / "box.obj")
    raw = trimesh.load(root / "meshes" / "Mug" / "box.obj", force="mesh", process=False)
    T, success, quality = _synthetic()
    scale = 0.012345678901234567
    name = f"Mug_box_{scale!r}.h5"
    rows = np.flatnonzero(success)
    good = T[rows[[1, 4, 2]]]
    fparts = np.arange(len(raw.faces)) % 2
    out = write_acronym_file(
        root / "grasps" / name,
        mesh_file="meshes/Mug/box.obj",
        scale=scale,
        transforms=T,
        success=success,
        quality=quality,
        mass=0.25,
        com=(0.1, 0.2, 0.3),
        volume=1e-4,
        face_parts=fparts,
        part_names=["body", "handle"],
        extra={"grasps/good_grasp": good, "grasps/good_wrap": np.zeros(0)},
    )
    assert out == root / "grasps" / name
    assert sorted(os.listdir(root / "grasps")) == [name], "no temp file left behind"
    with h5py.File(out, "r") as f:
        assert f.attrs["sixdtg_format"] == "acronym" and int(f.attrs["sixdtg_format_version"]) == 1
        assert f["grasps/qualities/flex/object_in_gripper"].dtype == np.int64
        assert f["gripper/type"][()] == b"panda"
        np.testing.assert_array_equal(f["gripper/configuration"][()], [0.04])
        assert f["object/file"][()] == b"meshes/Mug/box.obj"
        assert f["object/scale"][()] == scale
        assert f["object/face_parts"].dtype == np.int16
        for k in ("object/com", "object/mass", "object/volume", "object/density", "object/friction", "object/inertia"):
            assert k in f
    obj = load_acronym_file(out)
    assert obj.category == "mug" and obj.asset_id == out.stem
    np.testing.assert_array_equal(obj.grasps, T[rows])
    np.testing.assert_array_equal(obj.grasp_index, rows)
    np.testing.assert_array_equal(obj.quality, quality[rows])
    np.testing.assert_array_equal(obj.face_parts, fparts.astype(np.int16))
    assert obj.part_names == ("body", "handle")
    np.testing.assert_array_equal(obj.task_sets["grasp"], [1, 2, 4])
    assert len(obj.task_sets["wrap"]) == 0
    expected = raw.copy()
    expected.apply_scale(scale)
    np.testing.assert_array_equal(obj.mesh.vertices, expected.vertices)
    np.testing.assert_array_equal(obj.mesh.faces, raw.faces)
    md = obj.metadata
    assert md["scale"] == scale and md["mass"] == 0.25 and md["com"] == [0.1, 0.2, 0.3] and md["volume"] == 1e-4
    assert md["grasps_from"] == "grasps/transforms" and md["n_rows"] == 50 and md["n_success"] == len(rows)
    assert md["ignored_sets"] == {}


def test_writer_is_atomic_and_validates(tmp_path):
    """A failed write leaves the old file and no temporary file; non-rigid transforms, absolute mesh paths and
    overwritten keys are refused; another format version is refused on reading."""
    T, success, quality = _synthetic(10)
    path = tmp_path / "Mug_x_0.5.h5"
    write_acronym_file(path, mesh_file="m.obj", scale=0.5, transforms=T, success=success, quality=None)
    before = path.read_bytes()
    # A failure in the middle of writing (unsupported extra dtype) leaves the old file and no temp file.
    with pytest.raises(InputError, match="extra key"):
        write_acronym_file(
            path,
            mesh_file="m.obj",
            scale=0.5,
            transforms=T,
            success=success,
            extra={"grasps/notes": np.array([object()])},
        )
    assert path.read_bytes() == before and os.listdir(tmp_path) == [path.name]
    bad = T.copy()
    bad[0, :3, :3] *= 3
    with pytest.raises(InputError, match="not rigid"):
        write_acronym_file(tmp_path / "Mug_y_0.5.h5", mesh_file="m.obj", scale=0.5, transforms=bad, success=success)
    with pytest.raises(InputError, match="absolute"):
        write_acronym_file(
            tmp_path / "Mug_y_0.5.h5", mesh_file=str(tmp_path / "m.obj"), scale=0.5, transforms=T, success=success
        )
    with pytest.raises(InputError, match="overwrite"):
        write_acronym_file(
            tmp_path / "Mug_y_0.5.h5",
            mesh_file="m.obj",
            scale=0.5,
            transforms=T,
            success=success,
            extra={"grasps/transforms": T},
        )
    assert os.listdir(tmp_path) == [path.name]
    # Without antipodal quality the loader reports 1.0; another format version is refused.
    trimesh.creation.box().export(tmp_path / "m.obj")
    obj = load_acronym_file(path, mesh_root=tmp_path)
    assert np.all(obj.quality == 1.0)
    with h5py.File(path, "r+") as f:
        f.attrs["sixdtg_format_version"] = 2
    with pytest.raises(FormatVersionError, match="sixdtg_format_version"):
        load_acronym_file(path, mesh_root=tmp_path)


def test_format_attributes_are_checked_before_they_are_read(tmp_path):
    """The root attributes go through sixdtg.untrusted's checks: sizes first, never echoed when too long."""
    T, success, _ = _synthetic(5)
    trimesh.creation.box().export(tmp_path / "m.obj")
    cases = [
        ("x" * 10000, "sixdtg_format is 10000 characters"),
        (np.bytes_(b"\xff\xfe"), "sixdtg_format is not valid UTF-8"),
        (np.array([b"acronym", b"x"]), "sixdtg_format is an array of shape (2,)"),
    ]
    for value, text in cases:
        path = write_acronym_file(
            tmp_path / "Mug_a_0.5.h5", mesh_file="m.obj", scale=0.5, transforms=T, success=success
        )
        with h5py.File(path, "r+") as f:
            f.attrs["sixdtg_format"] = value
        with pytest.raises(InputError) as exc:
            load_acronym_file(path, mesh_root=tmp_path)
        msg = str(exc.value)
        assert msg.startswith(str(path)) and text in msg and "x" * 100 not in msg, msg


def test_unparsed_name_needs_a_category(tmp_path):
    """A grasp file whose name does not parse needs category=, and then loads with the given category and the file's
    scale."""
    T, success, _ = _synthetic(5)
    trimesh.creation.box().export(tmp_path / "m.obj")
    path = write_acronym_file(tmp_path / "sampled.h5", mesh_file="m.obj", scale=0.25, transforms=T, success=success)
    with pytest.raises(InputError, match="category="):
        load_acronym_file(path, mesh_root=tmp_path)
    obj = load_acronym_file(path, mesh_root=tmp_path, category="bowl")
    assert obj.category == "bowl" and obj.metadata["scale"] == 0.25 and "split" not in obj.metadata


def test_plain_acronym_files_are_counted_as_without_task_sets(tmp_path):
    """A plain ACRONYM file (no good_* sets) loads as stable grasps only, and the report counts it."""
    root = tmp_path / "data"
    (root / "meshes" / "Mug").mkdir(parents=True)
    trimesh.creation.box(extents=(0.05, 0.05, 0.05)).export(root / "meshes" / "Mug" / "box.obj")
    T, success, _ = _synthetic(20)
    write_acronym_file(
        root / "grasps" / "Mug_plain_1.0.h5", mesh_file="meshes/Mug/box.obj", scale=1.0, transforms=T, success=success
    )
    rows = np.flatnonzero(success)
    write_acronym_file(
        root / "grasps" / "Mug_agd_1.0.h5",
        mesh_file="meshes/Mug/box.obj",
        scale=1.0,
        transforms=T,
        success=success,
        extra={"grasps/good_grasp": T[rows[:2]]},
    )
    objs, rep = load_acronym_dir(root)
    by_id = {o.asset_id: o for o in objs}
    assert by_id["Mug_plain_1.0"].task_sets == {} and len(by_id["Mug_plain_1.0"].grasps) == len(rows)
    assert len(by_id["Mug_agd_1.0"].task_sets["grasp"]) == 2
    assert rep["without_task_sets"] == {"mug": 1} and rep["task_grasps"] == {"mug": {"grasp": 2}}
