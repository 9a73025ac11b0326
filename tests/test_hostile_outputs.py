"""Hostile output folders: a stage never destroys what it did not write, never writes into its own input,
holds its lock from the first byte, turns OS errors into one error line, does not let a failed run block
the next, and never mixes two render backends."""

from __future__ import annotations

import multiprocessing as mp
import os
import shutil

import pytest
from click.testing import CliRunner
from helpers.tree import snapshot

from sixdtg import format as fmt
from sixdtg import store
from sixdtg.assets.library import AssetBuildConfig, build_library
from sixdtg.cli import main
from sixdtg.errors import ConfigError, InputError
from sixdtg.fileio import build_lock
from sixdtg.render.config import RenderConfig
from sixdtg.render.views import build_render
from sixdtg.scenes import SceneConfig, build_scenes

CFG = SceneConfig(n_scenes=2, scenes_per_shard=1, novel_scene_fraction=0.0, seed=3)
SMALL_CFG = SceneConfig(n_scenes=6, scenes_per_shard=3, novel_object_fraction=0.5, novel_scene_fraction=0.2, seed=11)
"""The config of the conftest's small_dataset."""


def _cli(*args):
    return CliRunner().invoke(main, [*args])


# --- never destroy what the toolkit did not write -----------------------------------------------------


@pytest.mark.parametrize("entry", ["notes.txt", "sub/data.bin", ".hidden", "zarr.json"])
def test_foreign_entry_in_out_is_refused_and_left_untouched(tmp_path, proc_library, entry):
    """An output folder holding anything the toolkit did not write is refused with one error line, and left byte for
    byte as it was."""
    out = tmp_path / "V"
    (out / entry).parent.mkdir(parents=True, exist_ok=True)
    (out / entry).write_text(
        '{"zarr_format": 3, "node_type": "group", "attributes": {}}' if entry == "zarr.json" else "x"
    )
    before = snapshot(out)
    r = _cli("build-scenes", "--assets", str(proc_library), "--out", str(out), "--n-scenes", "2", "--no-progress")
    assert r.exit_code == 2 and r.output.startswith("Error: ") and "Traceback" not in r.output, r.output
    assert ("did not write" in r.output) or ("not a sixdtg dataset" in r.output) or ("not written by" in r.output)
    assert snapshot(out) == before


def test_atomic_writes_never_touch_a_file_of_the_same_temporary_name(tmp_path):
    """The shared atomic writer creates a fresh temporary file, so a user's ``NAME.tmp`` (the name an
    earlier writer used) survives byte for byte, and a failed write leaves no temporary file behind."""
    from sixdtg.fileio import atomic_write, atomic_write_text

    mine = tmp_path / "table.md.tmp"
    mine.write_bytes(b"someone else's notes")
    atomic_write_text(tmp_path / "table.md", "| a |\n")
    assert mine.read_bytes() == b"someone else's notes"
    assert (tmp_path / "table.md").read_text(encoding="utf-8") == "| a |\n"
    with pytest.raises(RuntimeError):
        with atomic_write(tmp_path / "table.md", "w") as fh:
            fh.write("half")
            raise RuntimeError("disk gone")
    assert (tmp_path / "table.md").read_text(encoding="utf-8") == "| a |\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.md", "table.md.tmp"]


def test_predictions_and_two_stage_writers_never_touch_a_file_of_the_temporary_name(tmp_path):
    """The HDF5 writers of predictions and two-stage submissions go through a fresh temporary file too:
    a user's ``FILE.tmp`` beside the output survives, and no temporary file is left."""
    import numpy as np

    from sixdtg.benchmark.predictions import write_predictions
    from sixdtg.benchmark.two_stage_file import write_two_stage

    ids, h = ["s000000-v0-o0-grasp"], "ab" * 32
    for name, write in (
        (
            "p.h5",
            lambda p: write_predictions(
                p,
                triplet_ids=ids,
                transforms=[np.eye(4)[None]],
                scores=[np.ones(1)],
                dataset_hash=h,
                split="test",
                method="m",
            ),
        ),
        (
            "t.h5",
            lambda p: write_two_stage(
                p, triplet_ids=ids, labels=[np.zeros(2)], dataset_hash=h, split="test", method="m"
            ),
        ),
    ):
        mine = tmp_path / (name + ".tmp")
        mine.write_bytes(b"keep me")
        write(tmp_path / name)
        assert mine.read_bytes() == b"keep me" and (tmp_path / name).is_file()
        assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp-")]


def test_atomic_writes_keep_the_target_permissions(tmp_path):
    """Replacing a file keeps its mode; a new file gets the mode the umask gives (not the 0600 of a
    temporary file)."""
    from sixdtg.fileio import atomic_write, atomic_write_text

    doc = tmp_path / "doc.md"
    doc.write_text("old")
    os.chmod(doc, 0o640)
    atomic_write_text(doc, "new")
    assert doc.stat().st_mode & 0o777 == 0o640 and doc.read_text() == "new"
    old = os.umask(0o027)
    try:
        with atomic_write(tmp_path / "ckpt.pt", None) as tmp:
            tmp.write_bytes(b"weights")
    finally:
        os.umask(old)
    assert (tmp_path / "ckpt.pt").stat().st_mode & 0o777 == 0o640
    assert (tmp_path / "ckpt.pt").read_bytes() == b"weights"


def test_out_equal_to_the_library_is_refused_and_the_library_survives(proc_library):
    """`build-scenes` into its own asset library is refused and the library is unchanged."""
    before = snapshot(proc_library)
    r = _cli(
        "build-scenes", "--assets", str(proc_library), "--out", str(proc_library), "--n-scenes", "2", "--no-progress"
    )
    assert r.exit_code == 2 and "own input" in r.output, r.output
    assert snapshot(proc_library) == before


def test_out_inside_the_library_is_refused(proc_library):
    """A scene store inside the asset library it reads is refused and the library is unchanged."""
    before = snapshot(proc_library)
    with pytest.raises(InputError, match="own input"):
        build_scenes(proc_library, proc_library / "objects" / "data", CFG)
    assert snapshot(proc_library) == before


def test_library_inside_out_is_refused(tmp_path, proc_library):
    """A scene store whose folder holds the asset library it reads is refused."""
    lib = tmp_path / "out" / "lib"
    shutil.copytree(proc_library, lib)
    with pytest.raises(InputError, match="holds the asset library"):
        build_scenes(lib, tmp_path / "out", CFG)


def test_asset_build_into_a_foreign_folder_or_its_source_is_refused(tmp_path):
    """An asset build into a folder of someone else's files, or into its own source folder, is refused and leaves the
    folder as it was."""
    out = tmp_path / "lib"
    out.mkdir()
    (out / "thesis.tex").write_text("keep me")
    with pytest.raises(InputError, match="did not write"):
        build_library(out, AssetBuildConfig(per_category=1, categories=("mug",)))
    assert (out / "thesis.tex").read_text() == "keep me" and sorted(os.listdir(out)) == ["thesis.tex"]
    src = tmp_path / "acr"
    (src / "grasps").mkdir(parents=True)
    (src / "meshes").mkdir()
    with pytest.raises(InputError, match="own input"):
        build_library(src / "meshes", AssetBuildConfig(source="acronym", path=str(src)))


def test_existing_store_of_ours_is_resumed_not_refused(tmp_path, proc_library):
    """Rebuilding a complete store of the same config changes nothing, and a foreign file added to it is refused by
    name."""
    out = tmp_path / "d"
    build_scenes(proc_library, out, CFG)
    before = snapshot(out / fmt.SCENES_GROUP)
    build_scenes(proc_library, out, CFG)
    assert snapshot(out / fmt.SCENES_GROUP) == before
    (out / "extra.txt").write_text("x")
    with pytest.raises(InputError, match="extra.txt"):
        build_scenes(proc_library, out, CFG)


# --- the lock works from the first byte -----------------------------------------------------------------


def _race(args):
    lib, out, barrier = args
    barrier.wait()
    try:
        build_scenes(lib, out, CFG)
        return "ok"
    except InputError as exc:
        return f"refused: {exc}"


def test_two_concurrent_builds_into_a_new_folder_exactly_one_succeeds(tmp_path, proc_library):
    """Two builds racing into one new folder: exactly one succeeds, the other is refused as another build, and no
    lock is left."""
    out = tmp_path / "new"
    ctx = mp.get_context("fork")
    barrier = ctx.Manager().Barrier(2)
    with ctx.Pool(2) as pool:
        res = pool.map(_race, [(proc_library, out, barrier)] * 2)
    assert sorted(r.split(":")[0] for r in res) == ["ok", "refused"], res
    assert any("another build" in r for r in res)
    assert not (out / fmt.LOCK).exists()
    assert store.root_attrs(out)["scenes_complete"]


def _hold(path, ready, release):
    with build_lock(path):
        ready.set()
        release.wait(60)


def test_a_held_lock_refuses_and_survives(tmp_path, proc_library):
    """A build lock held by a live process refuses another build, naming the pid, and stays until its holder releases
    it."""
    out = tmp_path / "held"
    out.mkdir()
    ctx = mp.get_context("fork")
    ready, release = ctx.Event(), ctx.Event()
    p = ctx.Process(target=_hold, args=(out / fmt.LOCK, ready, release))
    p.start()
    try:
        assert ready.wait(30)
        with pytest.raises(InputError, match=f"another build \\(pid {p.pid}\\)"):
            build_scenes(proc_library, out, CFG)
        assert (out / fmt.LOCK).exists() and sorted(os.listdir(out)) == [fmt.LOCK]
    finally:
        release.set()
        p.join(30)
    assert not (out / fmt.LOCK).exists()


def test_a_lock_left_by_a_killed_process_is_taken_over(tmp_path, proc_library):
    """A lock left by a killed process does not block the next build."""
    out = tmp_path / "stale"
    ctx = mp.get_context("fork")
    ready, release = ctx.Event(), ctx.Event()
    out.mkdir()
    p = ctx.Process(target=_hold, args=(out / fmt.LOCK, ready, release))
    p.start()
    assert ready.wait(30)
    p.kill()
    p.join(30)
    assert (out / fmt.LOCK).exists()
    build_scenes(proc_library, out, CFG)


# --- OS errors, rejected and failed runs ----------------------------------------------------------------


def test_out_under_a_regular_file_is_one_error_line(tmp_path, proc_library):
    """An output path under a regular file is one error line and leaves the file as it was."""
    f = tmp_path / "file"
    f.write_text("x")
    r = _cli("build-scenes", "--assets", str(proc_library), "--out", str(f / "data"), "--no-progress")
    assert r.exit_code == 2 and r.output.startswith("Error: ") and "Traceback" not in r.output, r.output
    assert f.read_text() == "x"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_read_only_out_is_one_error_line(tmp_path, proc_library):
    """An output path in a read-only folder is one error line, no traceback."""
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        r = _cli("build-scenes", "--assets", str(proc_library), "--out", str(ro / "data"), "--no-progress")
        assert r.exit_code == 2 and r.output.startswith("Error: ") and "Traceback" not in r.output, r.output
    finally:
        ro.chmod(0o755)


def test_an_impossible_config_leaves_nothing_and_does_not_block_the_rerun(tmp_path, proc_library):
    """An impossible scene config leaves no folder (or an existing one empty), and a valid rerun into it succeeds."""
    out = tmp_path / "imp"
    with pytest.raises(ConfigError, match="max_objects"):
        build_scenes(
            proc_library, out, SceneConfig(n_scenes=2, min_objects=1, max_objects=60, novel_scene_fraction=0.0)
        )
    assert not out.exists()
    out.mkdir()  # the same into an existing empty folder: the folder stays, empty
    with pytest.raises(ConfigError, match="max_objects"):
        build_scenes(
            proc_library, out, SceneConfig(n_scenes=2, min_objects=1, max_objects=60, novel_scene_fraction=0.0)
        )
    assert os.listdir(out) == []
    build_scenes(proc_library, out, CFG)
    assert store.root_attrs(out)["scenes_complete"]


def test_a_store_stopped_before_its_first_shard_accepts_another_config(tmp_path, proc_library):
    """A store stopped before its first shard accepts another config; once it holds scenes, another config is
    refused."""
    out = tmp_path / "early"
    other = SceneConfig(n_scenes=2, scenes_per_shard=1, novel_scene_fraction=0.0, seed=4)
    build_scenes(proc_library, out, other)
    for s in store.complete_groups(out / fmt.SCENES_GROUP):  # as if stopped before its first shard
        shutil.rmtree(out / fmt.SCENES_GROUP / s)
    store.update_root_attrs(out, scenes_complete=False)
    build_scenes(proc_library, out, CFG)
    assert store.root_attrs(out)["config"]["scenes"] == CFG.to_dict()
    with pytest.raises(InputError, match="another config"):  # now it holds scenes: refused
        build_scenes(proc_library, out, other)


@pytest.fixture()
def partial_render(small_dataset, tmp_path):
    """A copy of the small dataset (rendered with egl) with one view shard gone, as if the render stopped."""
    d = tmp_path / "copy"
    shutil.copytree(small_dataset, d)
    shard = sorted((d / fmt.VIEWS_GROUP).iterdir())[-1]
    shutil.rmtree(shard)
    return d


def test_resuming_a_render_with_another_backend_is_refused(partial_render):
    """Resuming a partial render with another backend than the one it started with is refused, changing nothing."""
    before = snapshot(partial_render)
    attrs = store.root_attrs(partial_render)
    assert attrs["render_backend"] == "egl"
    cfg = RenderConfig.from_dict(attrs["render_config"])
    with pytest.raises(InputError, match="backend 'egl'.*raycast"):
        build_render(partial_render, cfg, backend="raycast")
    assert {k for k in snapshot(partial_render)} == {k for k in before}


def test_resuming_a_render_with_another_config_is_refused(partial_render):
    """Resuming a partial render with another render config is refused."""
    attrs = store.root_attrs(partial_render)
    cfg = RenderConfig.from_dict(dict(attrs["render_config"], n_points=3000))
    with pytest.raises(InputError, match="another render config"):
        build_render(partial_render, cfg, backend="egl")


def test_a_complete_render_rerun_keeps_its_backend(small_dataset, tmp_path):
    """Rerunning a complete render with another backend builds nothing and keeps the store's backend and benchmark
    hash."""
    d = tmp_path / "c2"
    shutil.copytree(small_dataset, d)
    attrs = store.root_attrs(d)
    s = build_render(d, RenderConfig.from_dict(attrs["render_config"]), backend="raycast")
    assert s["built_shards"] == 0 and store.root_attrs(d)["render_backend"] == "egl"
    assert store.root_attrs(d)["benchmark_hash"] == attrs["benchmark_hash"]


# --- Dask -----------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_unreachable_scheduler_is_an_error_within_the_timeout(tmp_path, proc_library):
    """A Dask scheduler that cannot be reached is an input error naming it, after the connection timeout."""
    pytest.importorskip("distributed")
    with pytest.raises(InputError, match="cannot reach the Dask scheduler"):
        build_scenes(proc_library, tmp_path / "dk", CFG, dask_scheduler="tcp://127.0.0.1:9")


def test_complete_store_needs_no_scheduler(small_dataset, tmp_path, proc_library):
    """Scene and render builds of a complete store do not contact the (unreachable) Dask scheduler."""
    d = tmp_path / "c3"
    shutil.copytree(small_dataset, d)
    s = build_scenes(proc_library, d, SMALL_CFG, dask_scheduler="tcp://127.0.0.1:9")
    assert s["built_shards"] == 0
    attrs = store.root_attrs(d)
    build_render(d, RenderConfig.from_dict(attrs["render_config"]), backend="egl", dask_scheduler="tcp://127.0.0.1:9")
