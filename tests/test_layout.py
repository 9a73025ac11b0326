"""The layout: each stage is one place, reading goes through one door, no import cycle (counting the
imports inside functions), and no module reaches into another's private names. These tests fail when a
change brings a structural problem back."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PKG = next(p for p in (ROOT / "sixdtg", ROOT / "src" / "sixdtg") if (p / "__init__.py").is_file())
CODE = (
    sorted(PKG.rglob("*.py"))
    + sorted((ROOT / "tests").rglob("*.py"))
    + sorted(p for d in ("scripts",) if (ROOT / d).is_dir() for p in (ROOT / d).rglob("*.py"))
)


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
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "setattr"
            and len(node.args) >= 2
            and isinstance(node.args[0], ast.Name)
            and isinstance(node.args[1], ast.Constant)
            and isinstance(node.args[1].value, str)
            and _private(node.args[1].value)
        ):
            mod = aliases.get(node.args[0].id)
            if mod is not None and mod != me:
                out.append(f"{path.relative_to(ROOT)}:{node.lineno} patches {mod}.{node.args[1].value}")
    return out


def test_no_private_name_crosses_a_module_boundary():
    """No module of the package, the tests or the scripts imports, reads or patches another sixdtg module's private
    name."""
    bad = [x for p in CODE for x in private_crossings(p)]
    assert not bad, "private names used across modules (give them public names):\n" + "\n".join(bad)


def test_the_guard_sees_a_crossing(tmp_path):
    """The private-name guard itself finds an imported, a read and a patched private name of another module."""
    p = PKG / "_layout_probe_tmp.py"
    try:
        p.write_text(
            "from sixdtg.scenes.asset_table import _hidden\nimport sixdtg.store as st\nst._cache\n"
            "def t(monkeypatch):\n    monkeypatch.setattr(st, '_x', 1)\n"
        )
        assert len(private_crossings(p)) == 3
    finally:
        p.unlink(missing_ok=True)


def test_click_code_lives_in_the_cli_only():
    """Only sixdtg/cli imports click: the library code has no command-line code."""
    cli = PKG / "cli"
    bad = [
        str(p.relative_to(ROOT))
        for p in PKG.rglob("*.py")
        if not p.is_relative_to(cli) and ("import click" in p.read_text() or "from click" in p.read_text())
    ]
    assert cli.is_dir() and not bad, f"click code outside {cli.relative_to(ROOT)}: {bad}"


@pytest.mark.parametrize(
    "stage, where",
    [
        ("scenes", "scenes/build.py"),
        ("render", "render/views.py"),
        ("assets", "assets/library.py"),
        ("reader", "reader.py"),
        ("scoring", "benchmark/scorer.py"),
    ],
)
def test_each_stage_has_its_place(stage, where):
    """Each stage (scenes, render, assets, reader, scoring) lives in its one module."""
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
    """Task bits are computed only in sixdtg/vocab.py, never shifted by hand elsewhere in the package."""
    bad = [
        f"{p.relative_to(ROOT)}:{i + 1}"
        for p in PKG.rglob("*.py")
        if p.name != "vocab.py"
        for i, line in enumerate(p.read_text().splitlines())
        if "1 << voc" in line or "(1 << t" in line or "1 << task" in line or "1 << tid" in line
    ]
    assert not bad, f"task bits written by hand (use sixdtg.vocab.task_bit / has_task): {bad}"


# --- import cycles, counting the imports inside functions ----------------------------------------------


def _modules(pkg: Path) -> dict[str, Path]:
    """Dotted module name -> file of every module of the package at ``pkg``."""
    out = {}
    for p in sorted(pkg.rglob("*.py")):
        parts = list(p.relative_to(pkg.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _imported(mods: dict[str, Path], me: str, node: ast.Import | ast.ImportFrom) -> set[str]:
    """The package's modules that one import statement loads (``from a import b`` loads ``a.b`` when it
    is a module, else ``a``); relative imports are resolved against ``me``."""
    names = []
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    else:
        base = node.module or ""
        if node.level:
            pkg = me if mods[me].name == "__init__.py" else me.rpartition(".")[0]
            up = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
            base = ".".join(up + ([base] if base else []))
        names = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
    out = set()
    for n in names:
        while n and n not in mods:
            n = n.rpartition(".")[0]
        if n and n != me:
            out.add(n)
    return out


def import_graph(pkg: Path) -> dict[str, set[str]]:
    """Module -> the package's modules it imports anywhere: at module level, inside functions and
    methods, and under ``if TYPE_CHECKING`` alike."""
    mods = _modules(pkg)
    graph = {}
    for name, path in mods.items():
        tree = ast.parse(path.read_text(), str(path))
        graph[name] = set().union(
            *[_imported(mods, name, n) for n in ast.walk(tree) if isinstance(n, (ast.Import, ast.ImportFrom))]
        )
    return graph


def import_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle_counting_imports_inside_functions():
    """A cycle hidden by an import inside a function is still a cycle: the package has none."""
    cycles = import_cycles(import_graph(PKG))
    assert not cycles, "import cycles (move the shared part into a module of its own):\n" + "\n".join(
        " <-> ".join(c) for c in cycles
    )


def test_the_cycle_guard_sees_a_cycle_hidden_in_a_function(tmp_path):
    """The guard itself: two modules, one importing the other inside a function, form a cycle."""
    pkg = tmp_path / "probe"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from probe.sub import b\n")
    (pkg / "sub" / "b.py").write_text("def f():\n    from .. import a\n    return a\n")
    (pkg / "c.py").write_text("import probe.a\n")
    assert import_cycles(import_graph(pkg)) == [["probe.a", "probe.sub.b"]]


def test_the_package_never_imports_its_own_root():
    """``from sixdtg import __version__`` inside the package would import the root (and its lazy
    ``open_dataset``/``Evaluator``); the version has a module of its own."""
    graph = import_graph(PKG)
    bad = sorted(m for m, deps in graph.items() if "sixdtg" in deps)
    assert not bad, f"these modules import the package root: {bad}"


def test_asset_arrays_are_named_in_format_only():
    """The asset file's array paths are spelled once, in sixdtg/format.py; readers use the names. (The
    ACRONYM readers spell ACRONYM's own keys, one of which has the same text.)"""
    from sixdtg import format as fmt

    paths = {a.path for a in fmt.ASSET_ARRAYS}
    bad = []
    for p in PKG.rglob("*.py"):
        if (p.name == "format.py" and p.parent == PKG) or (p.parent.name == "assets" and p.name.startswith("acronym")):
            continue
        for node in ast.walk(ast.parse(p.read_text(), str(p))):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and node.value in paths:
                bad.append(f"{p.relative_to(ROOT)}:{node.lineno} {node.value!r}")
    assert not bad, "asset array paths written as literals (use the sixdtg.format names):\n" + "\n".join(bad)


def test_track_names_are_spelled_once():
    """The benchmark and its pages name the tracks through sixdtg.format (ONE_STAGE, TWO_STAGE, TRACKS)."""
    bad = []
    for p in sorted((PKG / "benchmark").rglob("*.py")) + [PKG / "viz" / "leaderboard_page.py"]:
        for node in ast.walk(ast.parse(p.read_text(), str(p))):
            if isinstance(node, ast.Constant) and node.value in ("one-stage", "two-stage"):
                bad.append(f"{p.relative_to(ROOT)}:{node.lineno} {node.value!r}")
    assert not bad, "track names written as literals (use sixdtg.format.ONE_STAGE / TWO_STAGE):\n" + "\n".join(bad)


# --- sizes ---------------------------------------------------------------------------------------------

MAX_FUNCTION_LINES = 80
MAX_MODULE_LINES = 800


def long_functions(path: Path, limit: int = MAX_FUNCTION_LINES) -> list[str]:
    """``file:line name (n lines)`` of every function or method of ``path`` longer than ``limit`` lines."""
    tree = ast.parse(path.read_text(), str(path))
    rel = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
    return [
        f"{rel}:{n.lineno} {n.name} ({n.end_lineno - n.lineno + 1} lines)"
        for n in ast.walk(tree)
        if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.end_lineno - n.lineno + 1 > limit
    ]


def test_no_function_is_longer_than_80_lines():
    """Long functions hide several jobs: every function of the package fits in 80 lines."""
    bad = [x for p in sorted(PKG.rglob("*.py")) for x in long_functions(p)]
    assert not bad, "functions over 80 lines (split them into named steps):\n" + "\n".join(bad)


def test_the_size_guard_sees_a_long_function(tmp_path):
    """The guard itself counts a function's lines from its def to its last line."""
    p = tmp_path / "probe.py"
    p.write_text("def f():\n" + "    x = 1\n" * 80 + "\n\ndef g():\n" + "    x = 1\n" * 79)
    assert [x.split()[1] for x in long_functions(p)] == ["f"]


def test_no_module_is_longer_than_800_lines_unless_the_architecture_names_it():
    """A module over 800 lines must be named, with its one job, on the architecture doc's
    "Long modules" line."""
    doc = (ROOT / "docs" / "architecture.md").read_text()
    line = next(x for x in doc.splitlines() if x.strip().startswith("Long modules:"))
    named = {w.strip("`,.") for w in line.split() if w.strip("`,.").endswith(".py")}
    bad = [
        f"{p.relative_to(ROOT)} ({n} lines)"
        for p in sorted(PKG.rglob("*.py"))
        if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES and str(p.relative_to(ROOT)) not in named
    ]
    assert not bad, "modules over 800 lines not named in docs/architecture.md:\n" + "\n".join(bad)
