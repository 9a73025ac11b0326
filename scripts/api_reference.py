"""Write docs/api.md, the API reference, from the package's docstrings.

    python scripts/api_reference.py            # rewrite docs/api.md
    python scripts/api_reference.py --check    # exit 1 when docs/api.md is not what the code makes

Each module gets its docstring's first paragraph, then its public classes and functions (names without
a leading underscore, defined in the module) with their signatures and the first paragraph of their
docstrings. The package is read with ``ast``, not imported, so the optional extras (torch, numba) need
not be installed. tests/test_docs.py checks that the committed page is current.
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "sixdtg"
OUT = ROOT / "docs" / "api.md"

HEADER = """# API reference

Generated from the docstrings by `python scripts/api_reference.py` (do not edit by hand; a test checks
that this page is what the code makes). Each module opens with what it owns; the prose guides are the
other pages of `docs/`, and `docs/architecture.md` shows how the modules fit together.
"""


def _first_paragraph(doc: str | None) -> str:
    if not doc:
        return ""
    para = []
    for line in doc.strip().splitlines():
        if not line.strip():
            break
        para.append(line.strip())
    return " ".join(para)


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _signature(node: ast.FunctionDef | ast.AsyncFunctionDef) -> str:
    args = ast.unparse(node.args)
    ret = f" -> {ast.unparse(node.returns)}" if node.returns is not None else ""
    return f"{node.name}({args}){ret}"


def _public(name: str) -> bool:
    return not name.startswith("_")


def _class_lines(node: ast.ClassDef) -> list[str]:
    bases = ", ".join(ast.unparse(b) for b in node.bases)
    lines = [
        f"- **class `{node.name}`**"
        + (f"({bases})" if bases else "")
        + f": {_first_paragraph(ast.get_docstring(node))}"
    ]
    for item in node.body:
        if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)) and _public(item.name):
            doc = _first_paragraph(ast.get_docstring(item))
            lines.append(f"  - `{_signature(item)}`" + (f": {doc}" if doc else ""))
    return lines


def module_section(path: Path) -> list[str]:
    """The Markdown lines of one module: its name, what it owns, its public classes and functions."""
    tree = ast.parse(path.read_text(), str(path))
    out = [f"## `{_module_name(path)}`", "", _first_paragraph(ast.get_docstring(tree)) or "(no module docstring)", ""]
    items = []
    for node in tree.body:
        if isinstance(node, ast.ClassDef) and _public(node.name):
            items += _class_lines(node)
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and _public(node.name):
            doc = _first_paragraph(ast.get_docstring(node))
            items.append(f"- `{_signature(node)}`" + (f": {doc}" if doc else ""))
    return out + (items + [""] if items else [])


def reference() -> str:
    """The whole page."""
    lines = [HEADER]
    for path in sorted(PKG.rglob("*.py"), key=lambda p: _module_name(p)):
        lines += module_section(path)
    return "\n".join(lines).rstrip() + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only check that docs/api.md is current")
    args = ap.parse_args(argv)
    text = reference()
    if args.check:
        if not OUT.is_file() or OUT.read_text() != text:
            print(f"{OUT.relative_to(ROOT)} is out of date: run python scripts/api_reference.py", file=sys.stderr)
            return 1
        return 0
    OUT.write_text(text)
    print(f"wrote {OUT.relative_to(ROOT)} ({len(text.splitlines())} lines)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
