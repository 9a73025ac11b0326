"""The asset library (sixdtg.assets.library) built from the real AGD data: counts, the round trip of an
object's grasps and task sets, resume, refusals, the verification list, the reader's errors and the
`sixdtg assets build|info` commands. The tests marked ``agd`` need the real AGD data."""

import json
import os
import shutil

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from sixdtg import gripper
from sixdtg.assets.acronym_writer import write_acronym_file
from sixdtg.assets.library import AssetBuildConfig, AssetLibrary, build_library, read_asset, summarize
from sixdtg.cli import main
from sixdtg.errors import ConfigError, FormatVersionError, InputError
from sixdtg.vocab import vocabulary

VOC = vocabulary()


@pytest.fixture(scope="module")
def agd_small(agd_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("agdlib")
    cfg = AssetBuildConfig(source="acronym", path=str(agd_root), categories=("scissors", "hat"))
    return out, cfg, build_library(out, cfg)


@pytest.mark.agd
def test_agd_library_counts_and_round_trip(agd_small, agd_root):
    """An AGD library of scissors and hats has the AGD reference task-grasp counts, and an object's grasps, task
    sets, task points and widths round-trip from its AGD file."""
    out, cfg, manifest = agd_small
    assert manifest["format"] == "sixdtg-assets" and manifest["format_version"] == 1
    assert manifest["config"] == cfg.to_dict()
    lib = AssetLibrary(out)
    assert len(lib.ids("scissors")) == 5 and len(lib.ids("hat")) == 7
    s = lib.summary()
    # the AGD reference counts: scissors tooluse 407 -> cut, grasp 343 -> handover; hat wear 851, grasp 129
    assert s["task_grasps"] == {"hat/grasp": 129, "hat/wear": 851, "scissors/cut": 407, "scissors/handover": 343}
    a = lib[lib.ids("scissors")[0]]
    with h5py.File(agd_root / "grasps" / f"{a.asset_id}.h5") as f:
        succ = np.nonzero(f["grasps/qualities/flex/object_in_gripper"][()] == 1)[0]
        np.testing.assert_array_equal(a.source_index, succ)
        np.testing.assert_array_equal(a.grasps, f["grasps/transforms_adjust"][()][succ])
        good = f["grasps/good_tooluse"][()]
    cut = a.task_grasps("cut")
    assert len(cut) == len(good)
    np.testing.assert_array_equal(
        np.sort(a.grasps[cut].reshape(len(cut), -1), 0), np.sort(good.reshape(len(good), -1), 0)
    )
    assert a.point_xyz.shape == (2048, 3) and a.point_mask.dtype == np.uint8
    # task points near cut-grasp contacts carry the cut bit
    assert (a.point_mask & (1 << VOC.task_id("cut"))).any()
    assert set(np.unique(a.point_mask)) <= set(range(1 << len(VOC.tasks)))
    # widths come from the pad contacts and fit the gripper
    w = a.width[np.isfinite(a.width)]
    assert len(w) > 0 and (w <= gripper.MAX_WIDTH + 1e-6).all()
    assert manifest["report"]["skipped"] == [] or all("Table" in r["file"] for r in manifest["report"]["skipped"])


@pytest.mark.agd
def test_resume_reuses_finished_objects(agd_small):
    """Rebuilding after an object file was lost (and a temporary file left by a kill) rebuilds only that object, to
    the same arrays."""
    out, cfg, manifest = agd_small
    victim = out / manifest["objects"][0]["file"]
    before = read_asset(victim)
    os.remove(victim)
    (out / "objects" / "partial.h5.tmp").write_bytes(b"junk")  # as left by a kill -9 mid-write
    other = out / manifest["objects"][1]["file"]
    mtime = other.stat().st_mtime_ns
    m2 = build_library(out, cfg)
    assert m2["objects"] == manifest["objects"]
    after = read_asset(victim)
    np.testing.assert_array_equal(before.grasps, after.grasps)
    np.testing.assert_array_equal(before.point_xyz, after.point_xyz)
    np.testing.assert_array_equal(before.task_mask, after.task_mask)
    assert other.stat().st_mtime_ns == mtime  # not rebuilt


@pytest.mark.agd
def test_other_config_into_same_output_is_refused(agd_small, agd_root):
    """Building another config into an existing library is refused."""
    out, _, _ = agd_small
    with pytest.raises(InputError, match="another config"):
        build_library(out, AssetBuildConfig(source="acronym", path=str(agd_root), categories=("hat",)))


@pytest.mark.agd
def test_concurrent_build_is_refused(tmp_path, agd_root):
    """A lock held by a live process refuses a second build; a lock left by a dead process is taken over and removed."""
    (tmp_path / ".lock").write_text(str(os.getppid()))  # a live process holds the lock
    with pytest.raises(InputError, match="another build"):
        build_library(tmp_path, AssetBuildConfig(source="acronym", path=str(agd_root), categories=("hat",)))
    (tmp_path / ".lock").write_text("999999999")  # a dead process: taken over
    build_library(tmp_path, AssetBuildConfig(source="acronym", path=str(agd_root), categories=("hat",)))
    assert not (tmp_path / ".lock").exists()


@pytest.mark.agd
def test_verification_list_is_applied(tmp_path, agd_root, agd_small):
    """A verification CSV rejects and accepts task labels of single grasps, and the object records how many it
    changed."""
    lib0 = AssetLibrary(agd_small[0])
    aid = lib0.ids("scissors")[0]
    a = lib0[aid]
    cut = int(a.task_grasps("cut")[0])
    stable = int(np.nonzero(a.task_mask == 0)[0][0])
    v = tmp_path / "v.csv"
    v.write_text(f"asset_id,grasp_index,task,decision,note\n{aid},{cut},cut,reject,\n{aid},{stable},handover,accept,\n")
    out = tmp_path / "lib"
    build_library(
        out, AssetBuildConfig(source="acronym", path=str(agd_root), categories=("scissors",), verification=str(v))
    )
    b = AssetLibrary(out)[aid]
    assert not b.task_mask[cut] & (1 << VOC.task_id("cut"))
    assert b.task_mask[stable] == 1 << VOC.task_id("handover")
    assert b.metadata["n_verified"] == 2


@pytest.mark.agd
def test_reader_errors(tmp_path, agd_small):
    """Opening a folder that is no library, or a manifest of another format version, is refused naming why."""
    with pytest.raises(InputError, match="not an asset library"):
        AssetLibrary(tmp_path)
    out, _, manifest = agd_small
    m = json.loads((out / "manifest.json").read_text())
    m["format_version"] = 99
    (tmp_path / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(FormatVersionError, match="version 99"):
        AssetLibrary(tmp_path)


def test_config_errors():
    """An unknown source, an ACRONYM source without a folder and an unknown category are refused at config time."""
    with pytest.raises(ConfigError, match="valid sources"):
        AssetBuildConfig(source="shapenet")
    with pytest.raises(ConfigError, match="needs the folder"):
        AssetBuildConfig(source="acronym")
    with pytest.raises(InputError, match="valid categories"):
        AssetBuildConfig(categories=("spoon",))


@pytest.mark.agd
def test_cli_assets_build_and_info(tmp_path, agd_root):
    """`sixdtg assets build --source acronym` and `assets info` print the task counts, the skipped Table file and the
    grasps without contacts, and a missing PATH is one error line."""
    r = CliRunner().invoke(
        main,
        [
            "assets",
            "build",
            "--source",
            "acronym",
            str(agd_root),
            "--out",
            str(tmp_path / "l"),
            "--category",
            "hat",
            "--no-progress",
        ],
    )
    assert r.exit_code == 0, r.output
    assert "hat" in r.output and "wear 851" in r.output
    r = CliRunner().invoke(main, ["assets", "info", str(tmp_path / "l")])
    assert r.exit_code == 0 and "objects: 7" in r.output and "grasp 129" in r.output
    # AGD's Table is not a 6DTG category: printed, not only listed in the manifest
    table = next(p.name for p in (agd_root / "grasps").glob("Table_*.h5"))
    assert "skipped 1 file (not in the library):" in r.output
    assert f"  {table}: category 'Table' is not a 6DTG category" in r.output
    # a few hat successes have no contacts: counted, with the reason
    n = AssetLibrary(tmp_path / "l").summary()["n_no_contacts"]
    assert 0 < n < 100 and f"stable grasps without contacts or width: {n} of " in r.output
    assert "no task labels" not in r.output
    r = CliRunner().invoke(main, ["assets", "build", "--source", "acronym", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and "Error: --source acronym needs PATH" in r.output


@pytest.mark.agd
def test_summary_counts_grasps_without_contacts(agd_small):
    """The summary counts exactly the grasps whose pad line misses the mesh (NaN widths and contacts), per category,
    and says unknown from a manifest alone."""
    out, _, manifest = agd_small
    lib = AssetLibrary(out)
    s = lib.summary()
    expected = {}
    for aid in lib.ids():
        a = lib[aid]
        nan = ~np.isfinite(a.width)
        # the NaN widths are exactly the grasps whose pad rays miss the mesh (full opening for AGD)
        _, valid = gripper.contacts(a.grasps, a.mesh)
        np.testing.assert_array_equal(nan, ~valid)
        assert np.isnan(a.contacts[nan]).all()
        expected[a.category] = expected.get(a.category, 0) + int(nan.sum())
    assert s["no_contacts"] == expected and s["n_no_contacts"] == sum(expected.values())
    assert expected["scissors"] > 0  # thin blades: AGD scissors grasps often miss the pad line
    assert s["unlabelled"] == {} and s["source"] == "acronym"
    # from the manifest alone the count is unknown, not 0
    assert summarize(manifest)["n_no_contacts"] is None


@pytest.fixture()
def plain_acronym(agd_root, tmp_path):
    """An ACRONYM folder without task sets: one real AGD mug written as a plain ACRONYM file (its
    successes in the mesh frame, no good_* sets), a Table and a category outside 6DTG."""
    src = next(p for p in sorted((agd_root / "grasps").glob("Mug_*.h5")))
    with h5py.File(src, "r") as f:
        T = f["grasps/transforms_adjust"][()]
        success = f["grasps/qualities/flex/object_in_gripper"][()]
        rel = f["object/file"][()].decode()
        scale = float(src.stem.rsplit("_", 1)[1])
    root = tmp_path / "plain"
    (root / rel).parent.mkdir(parents=True)
    shutil.copyfile(agd_root / rel, root / rel)
    write_acronym_file(root / "grasps" / src.name, mesh_file=rel, scale=scale, transforms=T, success=success)
    for name in ("Table_t1_0.01.h5", "Chair_c1_0.01.h5"):
        write_acronym_file(root / "grasps" / name, mesh_file=rel, scale=scale, transforms=T[:4], success=success[:4])
    return root, src


@pytest.mark.agd
def test_cli_plain_acronym_without_task_sets(plain_acronym, tmp_path):
    """A plain ACRONYM folder (no good_* sets) builds stable grasps only, and build and info say so, count the grasps
    without contacts and list the skipped files."""
    root, src = plain_acronym
    out = tmp_path / "lib"
    r = CliRunner().invoke(
        main, ["assets", "build", "--source", "acronym", str(root), "--out", str(out), "--no-progress"]
    )
    assert r.exit_code == 0, r.output
    a = AssetLibrary(out)[src.stem]
    assert not a.task_mask.any() and a.metadata["label_origin"] == "none"
    n_nan = int((~np.isfinite(a.width)).sum())
    assert 0 < n_nan < len(a.grasps)
    for res in (r, CliRunner().invoke(main, ["assets", "info", str(out)])):
        assert res.exit_code == 0, res.output
        row = next(line for line in res.output.splitlines() if line.startswith("mug "))
        assert row.endswith("no task labels (no good_* sets)") and "grasp 0" not in res.output, res.output
        assert "1 object has no task labels (no good_* sets): stable grasps only." in res.output
        pct = 100 * n_nan / len(a.grasps)
        assert (
            f"stable grasps without contacts or width: {n_nan} of {len(a.grasps)} ({pct:.1f}%; mug {n_nan})"
            in res.output
        )
        assert "why: the line joining the two finger-pad centres (z = 0.1034 m) misses the object" in res.output
        assert "skipped 2 files (not in the library):" in res.output
        assert "  Chair_c1_0.01.h5: category 'Chair' is not a 6DTG category" in res.output
        assert "  Table_t1_0.01.h5: category 'Table' is not a 6DTG category" in res.output


def test_missing_optional_dependency_names_the_extra():
    """A missing optional dependency is an error that names the pip extra to install."""
    from sixdtg.errors import MissingDependencyError, require

    with pytest.raises(MissingDependencyError, match=r"pip install 'sixdtg\[baselines\]'"):
        require("a_module_that_is_not_installed", "baselines")
