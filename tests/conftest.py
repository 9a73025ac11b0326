"""Shared test fixtures: where the real AGD data lives, and the whole folder loaded once per session.

The AGD data sits next to the repository, in ``<repo>/../shared/datasets/agd`` (never copied into the
project). ``pytest --agd-root=PATH`` points elsewhere; tests that need it skip when it is absent.
"""

from __future__ import annotations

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
def proc_library(tmp_path_factory):
    """A small procedural asset library: 2 objects per category (built once per session)."""
    from sixdtg.assets.library import AssetBuildConfig, build_library
    from sixdtg.baselines.shipped import PROBE_LIBRARY

    out = tmp_path_factory.mktemp("proclib")
    build_library(out, AssetBuildConfig(**PROBE_LIBRARY), workers=2)
    return out


@pytest.fixture(scope="session")
def agd_assets(agd_root, tmp_path_factory):
    """The whole AGD folder as an asset library (built once per session)."""
    from sixdtg.assets.library import AssetBuildConfig, build_library

    out = tmp_path_factory.mktemp("agdassets")
    build_library(out, AssetBuildConfig(source="acronym", path=str(agd_root)), workers=2)
    return out


@pytest.fixture(scope="session")
def small_dataset(proc_library, tmp_path_factory):
    """A rendered dataset of 6 scenes (12 views) from the procedural library (built once per session): the
    shipped checkpoints' probe dataset (sixdtg.baselines.shipped.build_probe_dataset)."""
    from sixdtg.baselines.shipped import build_probe_dataset

    return build_probe_dataset(tmp_path_factory.mktemp("small"), library=proc_library)
