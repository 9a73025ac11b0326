"""Shared test fixtures: the real AGD data (where it lives, loaded once per session), the small procedural
library and rendered dataset built once per session, that dataset opened with its test split's ground
truth, and a factory of small scene stores built from tiny configs.

The AGD data sits next to the repository, in ``<repo>/../shared/datasets/agd`` (never copied into the
project). ``pytest --agd-root=PATH`` points elsewhere; tests that need it skip when it is absent.

The markers (registered in pyproject.toml): ``slow`` long integration tests, ``agd`` the real AGD data,
``browser`` headless Chromium, ``train`` trains a learned baseline (torch), ``dask`` starts a Dask cluster.
``bash scripts/test.sh --fast`` runs the suite without them.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_AGD_ROOT = REPO_ROOT.parent / "shared" / "datasets" / "agd"


def pytest_addoption(parser):
    parser.addoption(
        "--agd-root",
        default=None,
        help="folder of the AGD data (grasps/, meshes/, splits/); default <repo>/../shared/datasets/agd",
    )


MARKED_HERE: dict[str, tuple[str, ...]] = {}
"""Markers of tests in a module that does not set them itself yet (node id -> marker names)."""


@pytest.hookimpl(tryfirst=True)  # before -m deselects by marker
def pytest_collection_modifyitems(config, items):
    """Adds the markers of :data:`MARKED_HERE`. A test that reads the real AGD data must carry the ``agd``
    marker, so that ``-m 'not agd'`` (the fast lane) never waits for the AGD folder: an unmarked one fails
    at collection, naming itself."""
    for item in items:
        for name in MARKED_HERE.get(item.nodeid, ()):
            if item.get_closest_marker(name) is None:
                item.add_marker(name)
    unmarked = [
        item.nodeid
        for item in items
        if "agd_root" in getattr(item, "fixturenames", ()) and item.get_closest_marker("agd") is None
    ]
    if unmarked:
        raise pytest.UsageError("tests that use the AGD data without the 'agd' marker:\n  " + "\n  ".join(unmarked))


# --- the real AGD data ------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def agd_root(request) -> Path:
    """The AGD data folder; skips the test when it is missing."""
    opt = request.config.getoption("--agd-root")
    root = Path(opt) if opt else DEFAULT_AGD_ROOT
    if not (root / "grasps").is_dir() or not (root / "meshes").is_dir():
        pytest.skip(
            f"AGD data not found at {root} (needs grasps/ and meshes/); it is expected next to the "
            "repository in shared/datasets/agd, or pass --agd-root=PATH"
        )
    return root


@pytest.fixture(scope="session")
def agd_library(agd_root):
    """``(objects, report, seconds)`` from loading the whole AGD folder once."""
    from sixdtg.assets.acronym import load_acronym_dir

    t0 = time.perf_counter()
    objects, report = load_acronym_dir(agd_root)
    return objects, report, time.perf_counter() - t0


@pytest.fixture(scope="session")
def agd_assets(agd_root, tmp_path_factory):
    """The whole AGD folder as an asset library (built once per session)."""
    from sixdtg.assets.library import AssetBuildConfig, build_library

    out = tmp_path_factory.mktemp("agdassets")
    build_library(out, AssetBuildConfig(source="acronym", path=str(agd_root)), workers=2)
    return out


# --- the small procedural library and dataset ---------------------------------------------------------


@pytest.fixture(scope="session")
def proc_library(tmp_path_factory):
    """A small procedural asset library: 2 objects per category (built once per session)."""
    from sixdtg.assets.library import AssetBuildConfig, build_library
    from sixdtg.baselines.shipped import PROBE_LIBRARY

    out = tmp_path_factory.mktemp("proclib")
    build_library(out, AssetBuildConfig(**PROBE_LIBRARY), workers=2)
    return out


@pytest.fixture(scope="session")
def small_dataset(proc_library, tmp_path_factory):
    """A rendered dataset of 6 scenes (12 views) from the procedural library (built once per session): the
    shipped checkpoints' probe dataset (sixdtg.baselines.shipped.build_probe_dataset)."""
    from sixdtg.baselines.shipped import build_probe_dataset

    return build_probe_dataset(tmp_path_factory.mktemp("small"), library=proc_library)


@pytest.fixture(scope="session")
def ds(small_dataset):
    """The small dataset opened with ``sixdtg.open_dataset`` (once per session; tests only read it)."""
    from sixdtg.dataset import open_dataset

    return open_dataset(small_dataset)


@pytest.fixture(scope="session")
def truth(ds):
    """``[(triplet id, ground-truth poses (at most 200), task points)]`` of every test triplet of the small
    dataset, in the split's order."""
    from sixdtg.benchmark.truth import GroundTruth, ground_truth

    ctx = GroundTruth(ds)
    out = []
    for i in ds.split_indices("test"):
        gt, pts = ground_truth(ctx, int(i))
        out.append((ds.ids[i], gt[:200], pts))
    assert len(out) > 3
    return out


# --- small scene stores from tiny configs ---------------------------------------------------------------


class StoreCache:
    """Scene stores of the procedural library, built once per session for each (scene config, render
    config, backend) and kept read-only: a rendered store starts from a copy of its scenes-only store."""

    def __init__(self, library: Path, root: Path):
        self.library, self.root, self.built = library, root, {}

    def _new(self) -> Path:
        """A folder name no store of this cache has used (a failed build keeps its name)."""
        path = self.root / f"store{len(list(self.root.iterdir()))}"
        assert not path.exists()
        return path

    def get(self, scenes, render=None, backend: str = "egl") -> Path:
        from sixdtg.render.config import RenderConfig
        from sixdtg.render.views import build_render
        from sixdtg.scenes import SceneConfig, build_scenes

        scfg = scenes if isinstance(scenes, SceneConfig) else SceneConfig.from_dict(scenes)
        rcfg = render if render is None or isinstance(render, RenderConfig) else RenderConfig.from_dict(render)
        key = json.dumps([scfg.to_dict(), None if rcfg is None else [rcfg.to_dict(), backend]], sort_keys=True)
        if key not in self.built:
            if rcfg is None:
                path = self._new()
                build_scenes(self.library, path, scfg)
            else:
                scenes_only = self.get(scfg)
                path = self._new()
                shutil.copytree(scenes_only, path)
                build_render(path, rcfg, backend=backend)
            self.built[key] = path
        return self.built[key]


@pytest.fixture(scope="session")
def store_cache(proc_library, tmp_path_factory) -> StoreCache:
    """The session's :class:`StoreCache`: ``store_cache.get(scenes, render=None, backend="egl")`` is a shared,
    read-only store (copy it before changing it, or use ``make_store``)."""
    return StoreCache(proc_library, tmp_path_factory.mktemp("stores"))


@pytest.fixture()
def make_store(store_cache, tmp_path):
    """Factory of the small scene store a test needs: ``make_store(scenes, render=None, *, backend="egl",
    name="store")`` puts under ``tmp_path/name`` the store of ``scenes`` (a SceneConfig or its dict) built
    from the procedural library, rendered with ``render`` (a RenderConfig or its dict) when given. The test
    owns the copy; each config is built once per session."""

    def make(scenes, render=None, *, backend: str = "egl", name: str = "store") -> Path:
        dst = tmp_path / name
        shutil.copytree(store_cache.get(scenes, render, backend), dst)
        return dst

    return make
