"""The layout (issue 14): each stage is one place, reading goes through one door, and no module reaches
into another's private names. These tests fail when a change brings a structural problem back."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = next(p for p in (ROOT / "sixdtg", ROOT / "src" / "sixdtg") if (p / "__init__.py").is_file())
CODE = sorted(PKG.rglob("*.py")) + sorted((ROOT / "tests").rglob("*.py")) + sorted(
    p for d in ("scripts",) if (ROOT / d).is_dir() for p in (ROOT / d).rglob("*.py"))


def _module_of(path: Path) -> str | None:
    try:
        rel = path.relative_to(PKG.parent)
    except ValueError:
        return None
    parts = list(rel.with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_crossings(path: Path) -> list[str]:
    """``file:line name`` for every private name of another sixdtg module that ``path`` imports or reads
    as an attribute of an imported sixdtg module."""
    me = _module_of(path)
    tree = ast.parse(path.read_text(), str(path))
    out, aliases = [], {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "sixdtg":
            for a in node.names:
                target = f"{node.module}.{a.name}"
                if node.module != me and _private(a.name):
                    out.append(f"{path.relative_to(ROOT)}:{node.lineno} imports {target}")
                aliases[a.asname or a.name] = target
        elif isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "sixdtg":
                    aliases[a.asname or a.name.split(".")[0]] = a.name if a.asname else "sixdtg"
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and _private(node.attr) and isinstance(node.value, ast.Name):
            mod = aliases.get(node.value.id)
            if mod is not None and mod != me:
                out.append(f"{path.relative_to(ROOT)}:{node.lineno} reads {mod}.{node.attr}")
        # monkeypatch.setattr(module, "_name", ...) patches a private name by its string
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "setattr"
                and len(node.args) >= 2 and isinstance(node.args[0], ast.Name) and isinstance(node.args[1], ast.Constant)
                and isinstance(node.args[1].value, str) and _private(node.args[1].value)):
            mod = aliases.get(node.args[0].id)
            if mod is not None and mod != me:
                out.append(f"{path.relative_to(ROOT)}:{node.lineno} patches {mod}.{node.args[1].value}")
    return out


def test_no_private_name_crosses_a_module_boundary():
    bad = [x for p in CODE for x in private_crossings(p)]
    assert not bad, "private names used across modules (give them public names):\n" + "\n".join(bad)


def test_the_guard_sees_a_crossing(tmp_path):
    p = PKG / "_layout_probe_tmp.py"
    try:
        p.write_text("from sixdtg.scenes.asset_table import _hidden\nimport sixdtg.store as st\nst._cache\n"
                     "def t(monkeypatch):\n    monkeypatch.setattr(st, '_x', 1)\n")
        assert len(private_crossings(p)) == 3
    finally:
        p.unlink(missing_ok=True)


def test_click_code_lives_in_the_cli_only():
    cli = PKG / "cli"
    bad = [str(p.relative_to(ROOT)) for p in PKG.rglob("*.py")
           if not p.is_relative_to(cli) and ("import click" in p.read_text() or "from click" in p.read_text())]
    assert cli.is_dir() and not bad, f"click code outside {cli.relative_to(ROOT)}: {bad}"


@pytest.mark.parametrize("stage, where", [("scenes", "scenes/build.py"), ("render", "render/views.py"),
                                          ("assets", "assets/library.py"), ("reader", "reader.py"),
                                          ("scoring", "benchmark/scorer.py")])
def test_each_stage_has_its_place(stage, where):
    assert (PKG / where).is_file(), f"the {stage} stage should live in {where}"


def test_stores_are_read_through_the_one_reader():
    """Only the reader, the stage that writes a part and the identity read scene or asset-table groups."""
    allowed = {"reader.py", "store.py", "identity.py", "scenes/build.py", "scenes/asset_table.py", "render/views.py"}
    bad = []
    for p in PKG.rglob("*.py"):
        rel = str(p.relative_to(PKG))
        text = p.read_text()
        if rel not in allowed and ("fmt.SCENES_GROUP" in text or "fmt.ASSETS_GROUP" in text):
            bad.append(rel)
    assert not bad, f"these modules read scene shards or the asset table themselves: {bad}"


def test_task_bits_are_spelled_once():
    bad = [f"{p.relative_to(ROOT)}:{i + 1}" for p in PKG.rglob("*.py") if p.name != "vocab.py"
           for i, line in enumerate(p.read_text().splitlines()) if "1 << voc" in line or "(1 << t" in line
           or "1 << task" in line or "1 << tid" in line]
    assert not bad, f"task bits written by hand (use sixdtg.vocab.task_bit / has_task): {bad}"
