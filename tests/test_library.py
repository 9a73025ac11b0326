import json
import os

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from sixdtg import gripper
from sixdtg.assets.library import AssetBuildConfig, AssetLibrary, build_library, read_asset
from sixdtg.cli import main
from sixdtg.errors import ConfigError, FormatVersionError, InputError
from sixdtg.vocab import vocabulary

VOC = vocabulary()


@pytest.fixture(scope="module")
def agd_small(agd_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("agdlib")
    cfg = AssetBuildConfig(source="acronym", path=str(agd_root), categories=("scissors", "hat"))
    return out, cfg, build_library(out, cfg)


def test_agd_library_counts_and_round_trip(agd_small, agd_root):
    out, cfg, manifest = agd_small
    assert manifest["format"] == "sixdtg-assets" and manifest["format_version"] == 1
    assert manifest["config"] == cfg.to_dict()
    lib = AssetLibrary(out)
    assert len(lib.ids("scissors")) == 5 and len(lib.ids("hat")) == 7
    s = lib.summary()
    # facts.md section 4: scissors tooluse 407 -> cut, grasp 343 -> handover; hat wear 851, grasp 129
    assert s["task_grasps"] == {"hat/grasp": 129, "hat/wear": 851, "scissors/cut": 407, "scissors/handover": 343}
    a = lib[lib.ids("scissors")[0]]
    with h5py.File(agd_root / "grasps" / f"{a.asset_id}.h5") as f:
        succ = np.nonzero(f["grasps/qualities/flex/object_in_gripper"][()] == 1)[0]
        np.testing.assert_array_equal(a.source_index, succ)
        np.testing.assert_array_equal(a.grasps, f["grasps/transforms_adjust"][()][succ])
        good = f["grasps/good_tooluse"][()]
    cut = a.task_grasps("cut")
    assert len(cut) == len(good)
    np.testing.assert_array_equal(np.sort(a.grasps[cut].reshape(len(cut), -1), 0), np.sort(good.reshape(len(good), -1), 0))
    assert a.point_xyz.shape == (2048, 3) and a.point_mask.dtype == np.uint8
    # task points near cut-grasp contacts carry the cut bit
    assert (a.point_mask & (1 << VOC.task_id("cut"))).any()
    assert set(np.unique(a.point_mask)) <= set(range(1 << len(VOC.tasks)))
    # widths come from the pad contacts and fit the gripper
    w = a.width[np.isfinite(a.width)]
    assert len(w) > 0 and (w <= gripper.MAX_WIDTH + 1e-6).all()
    assert manifest["report"]["skipped"] == [] or all("Table" in r["file"] for r in manifest["report"]["skipped"])


def test_resume_reuses_finished_objects(agd_small):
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


def test_other_config_into_same_output_is_refused(agd_small, agd_root):
    out, _, _ = agd_small
    with pytest.raises(InputError, match="another config"):
        build_library(out, AssetBuildConfig(source="acronym", path=str(agd_root), categories=("hat",)))


def test_concurrent_build_is_refused(tmp_path, agd_root):
    (tmp_path / ".lock").write_text(str(os.getppid()))  # a live process holds the lock
    with pytest.raises(InputError, match="another build"):
        build_library(tmp_path, AssetBuildConfig(source="acronym", path=str(agd_root), categories=("hat",)))
    (tmp_path / ".lock").write_text("999999999")  # a dead process: taken over
    build_library(tmp_path, AssetBuildConfig(source="acronym", path=str(agd_root), categories=("hat",)))
    assert not (tmp_path / ".lock").exists()


def test_verification_list_is_applied(tmp_path, agd_root, agd_small):
    lib0 = AssetLibrary(agd_small[0])
    aid = lib0.ids("scissors")[0]
    a = lib0[aid]
    cut = int(a.task_grasps("cut")[0])
    stable = int(np.nonzero(a.task_mask == 0)[0][0])
    v = tmp_path / "v.csv"
    v.write_text(f"asset_id,grasp_index,task,decision,note\n{aid},{cut},cut,reject,\n{aid},{stable},handover,accept,\n")
    out = tmp_path / "lib"
    build_library(out, AssetBuildConfig(source="acronym", path=str(agd_root), categories=("scissors",), verification=str(v)))
    b = AssetLibrary(out)[aid]
    assert not b.task_mask[cut] & (1 << VOC.task_id("cut"))
    assert b.task_mask[stable] == 1 << VOC.task_id("handover")
    assert b.metadata["n_verified"] == 2


def test_reader_errors(tmp_path, agd_small):
    with pytest.raises(InputError, match="not an asset library"):
        AssetLibrary(tmp_path)
    out, _, manifest = agd_small
    m = json.loads((out / "manifest.json").read_text())
    m["format_version"] = 99
    (tmp_path / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(FormatVersionError, match="version 99"):
        AssetLibrary(tmp_path)


def test_config_errors():
    with pytest.raises(ConfigError, match="valid sources"):
        AssetBuildConfig(source="shapenet")
    with pytest.raises(ConfigError, match="needs the folder"):
        AssetBuildConfig(source="acronym")
    with pytest.raises(InputError, match="valid categories"):
        AssetBuildConfig(categories=("spoon",))


def test_cli_assets_build_and_info(tmp_path, agd_root):
    r = CliRunner().invoke(main, ["assets", "build", "--source", "acronym", str(agd_root), "--out", str(tmp_path / "l"),
                                  "--category", "hat", "--no-progress"])
    assert r.exit_code == 0, r.output
    assert "hat" in r.output and "wear 851" in r.output
    r = CliRunner().invoke(main, ["assets", "info", str(tmp_path / "l")])
    assert r.exit_code == 0 and "objects: 7" in r.output and "grasp 129" in r.output
    r = CliRunner().invoke(main, ["assets", "build", "--source", "acronym", "--out", str(tmp_path / "x")])
    assert r.exit_code == 2 and "Error: --source acronym needs PATH" in r.output


def test_missing_optional_dependency_names_the_extra():
    from sixdtg.errors import MissingDependencyError, require

    with pytest.raises(MissingDependencyError, match=r"pip install 'sixdtg\[baselines\]'"):
        require("a_module_that_is_not_installed", "baselines")
