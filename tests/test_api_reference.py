"""docs/api.md is what scripts/api_reference.py makes of the package's docstrings."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _script():
    spec = importlib.util.spec_from_file_location("api_reference", ROOT / "scripts" / "api_reference.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_the_api_reference_is_current():
    """A module, function or docstring changed without `python scripts/api_reference.py`: the page is stale."""
    assert (ROOT / "docs" / "api.md").read_text() == _script().reference(), (
        "docs/api.md is out of date: run python scripts/api_reference.py"
    )


def test_the_api_reference_lists_every_module_and_public_function():
    """Each module of the package has a section, with its public functions."""
    text = _script().reference()
    for p in sorted((ROOT / "sixdtg").rglob("*.py")):
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        assert f"## `{name}`" in text, name
    assert "- `judge(meshes: SceneMeshes, T: np.ndarray, target: int" in text
