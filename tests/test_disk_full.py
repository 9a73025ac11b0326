"""A full disk, played for real: each stage command runs in a subprocess whose file size limit
(``RLIMIT_FSIZE``, with ``SIGXFSZ`` ignored) makes the kernel refuse a write, as a full disk does. The
command must end in one ``Error:`` line, no traceback, and a rerun with room to write must resume and
give the same bytes as a build that never failed.

Two limits per stage: 0 bytes (the first write fails) and half of the largest file that stage writes in
a clean run (a write fails part-way through). The second is measured from the clean run itself, so the
test does not depend on one machine's file sizes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sixdtg import store

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="plays a full disk with RLIMIT_FSIZE (Linux)")

_RUN = """
import resource, signal, sys
limit = int(sys.argv[1])
if limit >= 0:
    signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
from sixdtg.cli import main
sys.argv = ["sixdtg", *sys.argv[2:]]
main()
"""


def _sixdtg(args, limit=-1):
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    return subprocess.run(
        [sys.executable, "-c", _RUN, str(limit), *map(str, args)], capture_output=True, text=True, env=env, timeout=600
    )


def _largest_file(path: Path) -> int:
    return max(f.stat().st_size for f in Path(path).rglob("*") if f.is_file())


def _files(path: Path) -> dict:
    return {
        str(f.relative_to(path)): f.read_bytes()
        for f in sorted(Path(path).rglob("*"))
        if f.is_file() and f.name != ".lock"
    }


def _check_refused(r):
    err = [
        x
        for x in r.stderr.splitlines()
        if x.strip() and not x.lstrip().startswith(("assets", "scene", "views", "candidates"))
    ]
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    assert "Traceback" not in r.stderr + r.stdout, r.stderr
    assert len(err) == 1 and err[0].startswith("Error: "), r.stderr
    assert "File too large" in err[0] or "No space" in err[0] or "cannot" in err[0], err[0]


LIB = ["assets", "build", "--per-category", "1", "--category", "mug", "--category", "knife", "--no-progress"]
SCENE_CFG = {"n_scenes": 2, "scenes_per_shard": 1, "novel_scene_fraction": 0.0, "seed": 5}


def _scenes(root, lib, out):
    cfg = root / "scenes.json"
    cfg.write_text(json.dumps(SCENE_CFG))
    return ["build-scenes", "--assets", lib, "--out", out, "--config", cfg, "--no-progress"]


@pytest.fixture(scope="module")
def clean(tmp_path_factory, proc_library):
    """Each stage once, with room to write: the bytes a failed-then-resumed run must reproduce."""
    root = tmp_path_factory.mktemp("clean")
    r = _sixdtg([*LIB, "--out", root / "lib"])
    assert r.returncode == 0, r.stderr
    r = _sixdtg(_scenes(root, proc_library, root / "data"))
    assert r.returncode == 0, r.stderr
    scenes_only = _largest_file(root / "data")
    r = _sixdtg(["render", root / "data", "--backend", "raycast", "--no-progress"])
    assert r.returncode == 0, r.stderr
    return root, {
        "assets": _largest_file(root / "lib"),
        "scenes": scenes_only,
        "render": _largest_file(root / "data" / "views"),
    }


@pytest.mark.slow
@pytest.mark.parametrize("when", ["first_write", "part_way"])
def test_asset_build_on_a_full_disk_is_one_line_and_resumes_to_the_same_library(tmp_path, clean, when):
    """An asset build that hits a full disk ends in one error line, and the rerun gives the clean build's object
    files and manifest."""
    root, largest = clean
    limit = 0 if when == "first_write" else largest["assets"] // 2
    out = tmp_path / "lib"
    _check_refused(_sixdtg([*LIB, "--out", out], limit))
    r = _sixdtg([*LIB, "--out", out])
    assert r.returncode == 0, r.stderr
    a, b = _files(out), _files(root / "lib")
    assert sorted(a) == sorted(b)
    for k in a:
        if k.endswith(".h5"):
            assert a[k] == b[k], f"{k} differs from the clean build"
    assert json.loads(a["manifest.json"])["objects"] == json.loads(b["manifest.json"])["objects"]


@pytest.mark.slow
@pytest.mark.parametrize("when", ["first_write", "part_way"])
def test_scene_build_on_a_full_disk_is_one_line_and_resumes_to_the_same_store(tmp_path, clean, proc_library, when):
    """A scene build that hits a full disk ends in one error line, and the rerun completes the store with the clean
    build's config and shards."""
    root, largest = clean
    limit = 0 if when == "first_write" else largest["scenes"] // 2
    out = tmp_path / "data"
    _check_refused(_sixdtg(_scenes(tmp_path, proc_library, out), limit))
    r = _sixdtg(_scenes(tmp_path, proc_library, out))
    assert r.returncode == 0, r.stderr
    ref = store.root_attrs(root / "data")
    got = store.root_attrs(out)
    assert got["scenes_complete"]
    for k in ("config", "assets_digest"):
        if k in ref:
            assert got[k] == ref[k]
    assert sorted(os.listdir(out / "scenes")) == sorted(os.listdir(root / "data" / "scenes"))


@pytest.mark.slow
@pytest.mark.parametrize("when", ["first_write", "part_way"])
def test_render_on_a_full_disk_is_one_line_and_resumes_to_the_same_benchmark(tmp_path, clean, proc_library, when):
    """A render that hits a full disk ends in one error line, and the rerun gives the clean build's benchmark and
    content hashes."""
    root, largest = clean
    limit = 0 if when == "first_write" else largest["render"] // 2
    out = tmp_path / "data"
    assert _sixdtg(_scenes(tmp_path, proc_library, out)).returncode == 0
    _check_refused(_sixdtg(["render", out, "--backend", "raycast", "--no-progress"], limit))
    r = _sixdtg(["render", out, "--backend", "raycast", "--no-progress"])
    assert r.returncode == 0, r.stderr
    got, ref = store.root_attrs(out), store.root_attrs(root / "data")
    assert got["benchmark_hash"] == ref["benchmark_hash"]
    assert got["content_hash"] == ref["content_hash"]


@pytest.mark.slow
def test_whole_build_on_a_full_disk_is_one_line_and_resumes_to_the_same_benchmark(tmp_path, clean, proc_library):
    """`sixdtg build` that hits a full disk while rendering ends in one error line, and the rerun gives the clean
    build's benchmark hash."""
    root, largest = clean
    cfg = tmp_path / "c.json"
    cfg.write_text(json.dumps({"assets": {"library": str(proc_library)}, "scenes": SCENE_CFG}))
    out = tmp_path / "run"
    _check_refused(
        _sixdtg(
            ["build", "--config", cfg, "--out", out, "--backend", "raycast", "--no-progress"], largest["render"] // 2
        )
    )
    r = _sixdtg(["build", "--config", cfg, "--out", out, "--backend", "raycast", "--no-progress"])
    assert r.returncode == 0, r.stderr
    assert store.root_attrs(out)["benchmark_hash"] == store.root_attrs(root / "data")["benchmark_hash"]


def _temporaries(folder):
    """Temporary files of the toolkit's writers left in ``folder`` (``NAME.tmp`` or ``.tmp-NAME-*``)."""
    return [p.name for p in folder.iterdir() if p.name.endswith(".tmp") or p.name.startswith(".tmp-")]


def test_baseline_and_score_on_a_full_disk_are_one_line_and_leave_no_half_file(tmp_path, small_dataset):
    """`baseline random` and `score` on a full disk end in one error line and leave no half-written or temporary
    file, and succeed with room to write."""
    data = small_dataset
    pred = tmp_path / "random.h5"
    args = ["baseline", "random", "--dataset", data, "--split", "train", "--out", pred, "--result", tmp_path / "r.json"]
    _check_refused(_sixdtg(args, 0))
    assert not pred.exists() and not _temporaries(tmp_path), "a half-written file was left behind"
    r = _sixdtg(args)
    assert r.returncode == 0, r.stderr
    res = tmp_path / "score.json"
    _check_refused(_sixdtg(["score", pred, "--dataset", data, "--out", res], 0))
    assert not res.exists() and not _temporaries(tmp_path)
    r = _sixdtg(["score", pred, "--dataset", data, "--out", res])
    assert r.returncode == 0 and json.loads(res.read_text()), r.stderr
