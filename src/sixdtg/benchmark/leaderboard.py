"""Leaderboard entries (JSON files in ``benchmark/entries/``): schema check, adding, and the Markdown table.

An entry (format ``sixdtg-leaderboard-entry`` version 1) gives the method, paper, code link, dataset
name and hash, scorer version, split, metrics (mean, and std over seeds where available), its kind
(``reference``: numbers reported elsewhere; ``reproduced``: run with this toolkit by its maintainers;
``submitted``), its verification (``verified`` or ``self-reported``) and the exact command that
reproduces it. Reference entries of the paper's Table 3 carry ``dataset.hash = null`` and the note
"reported on the original 6DTG data, not comparable to this dataset".
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from sixdtg import __version__
from sixdtg import format as fmt
from sixdtg.errors import InputError

KINDS = ("reference", "reproduced", "submitted")
VERIFICATION = ("verified", "self-reported")
REQUIRED = ("format", "format_version", "method", "paper", "code", "dataset", "scorer_version", "split", "metrics",
            "kind", "verification", "command")
NOT_COMPARABLE = "reported on the original 6DTG data, not comparable to this dataset"
_PKG = Path(__file__).resolve().parents[1]


def entries_dir() -> Path:
    """The curated entries: ``benchmark/entries`` of a source checkout, or the copy in a wheel."""
    for cand in (_PKG / "_benchmark" / "entries", _PKG.parents[1] / "benchmark" / "entries"):
        if cand.is_dir():
            return cand
    raise InputError(f"benchmark/entries not found next to the sixdtg package ({_PKG})")


def check_entry(e: dict, where: str = "entry") -> None:
    """Raise InputError naming every field that is missing or wrong."""
    problems = []
    if not isinstance(e, dict):
        raise InputError(f"{where}: expected a JSON object")
    for k in REQUIRED:
        if k not in e:
            problems.append(f"missing field {k!r}")
    if e.get("format") not in (None, fmt.ENTRY_FORMAT):
        problems.append(f"format is {e.get('format')!r}, expected {fmt.ENTRY_FORMAT!r}")
    if "format_version" in e and e["format_version"] != fmt.ENTRY_VERSION:
        problems.append(f"format_version is {e['format_version']!r}, expected {fmt.ENTRY_VERSION}")
    for k in ("method", "paper", "code", "command", "scorer_version"):
        if k in e and (not isinstance(e[k], str) or not e[k].strip()):
            problems.append(f"{k} must be a non-empty string")
    if e.get("kind") not in KINDS and "kind" in e:
        problems.append(f"kind is {e.get('kind')!r}, expected one of {', '.join(KINDS)}")
    if e.get("verification") not in VERIFICATION and "verification" in e:
        problems.append(f"verification is {e.get('verification')!r}, expected one of {', '.join(VERIFICATION)}")
    d = e.get("dataset")
    if "dataset" in e:
        if not isinstance(d, dict) or not isinstance(d.get("name"), str) or "hash" not in d:
            problems.append("dataset must be {\"name\": str, \"hash\": str or null}")
        elif d["hash"] is None and e.get("kind") != "reference":
            problems.append("dataset.hash may be null only for reference entries")
        elif d["hash"] is not None and not re.fullmatch(r"[0-9a-f]{64}", str(d["hash"])):
            problems.append("dataset.hash must be 64 hex digits (the dataset's content hash)")
    m = e.get("metrics")
    if "metrics" in e:
        if not isinstance(m, dict) or not m:
            problems.append("metrics must be a non-empty object {name: {\"mean\": number, \"std\": number?}}")
        else:
            for name, v in m.items():
                if not isinstance(v, dict) or not isinstance(v.get("mean"), (int, float)) or not 0 <= v["mean"] <= 1:
                    problems.append(f"metrics.{name}.mean must be a number in [0, 1]")
                elif "std" in v and not isinstance(v["std"], (int, float)):
                    problems.append(f"metrics.{name}.std must be a number")
    if e.get("split") not in fmt.SPLITS and "split" in e:
        problems.append(f"split is {e.get('split')!r}, expected one of {', '.join(fmt.SPLITS)}")
    if problems:
        raise InputError(f"{where}: " + "; ".join(problems))


def load_entries(directory=None) -> list[dict]:
    directory = Path(directory) if directory else entries_dir()
    out = []
    for p in sorted(directory.glob("*.json")):
        try:
            e = json.loads(p.read_text())
        except json.JSONDecodeError as exc:
            raise InputError(f"{p}: not valid JSON ({exc})") from exc
        check_entry(e, str(p))
        e["_file"] = p.name
        out.append(e)
    return out


def entry_from_result(result: dict, *, method: str, paper: str, code: str, command: str, dataset_name: str,
                      kind: str = "submitted", verification: str = "self-reported", **extra) -> dict:
    """A leaderboard entry from a ``sixdtg score`` JSON result."""
    for k in ("scorer_version", "dataset_hash", "metrics", "split"):
        if k not in result:
            raise InputError(f"result: missing {k!r}; pass the JSON written by 'sixdtg score --out'")
    e = {"format": fmt.ENTRY_FORMAT, "format_version": fmt.ENTRY_VERSION, "method": method, "paper": paper,
         "code": code, "dataset": {"name": dataset_name, "hash": result["dataset_hash"]},
         "scorer_version": result["scorer_version"], "split": result["split"],
         "metrics": {k: {"mean": v["mean"]} for k, v in result["metrics"].items()},
         "kind": kind, "verification": verification, "command": command, "toolkit_version": __version__,
         "submission_sha256": result.get("submission_sha256")}
    if isinstance(result.get("breakdowns"), dict) and "task" in result["breakdowns"]:
        e["breakdowns"] = {"task": result["breakdowns"]["task"]}
    e.update(extra)
    check_entry(e)
    return e


def add_entry(entry: dict, directory=None) -> Path:
    """Check an entry and write it as ``<method>-<dataset hash prefix>-<split>.json``; never overwrite."""
    check_entry(entry)
    directory = Path(directory) if directory else entries_dir()
    slug = re.sub(r"[^a-z0-9]+", "-", entry["method"].lower()).strip("-")
    h = (entry["dataset"]["hash"] or "original")[:12]
    path = directory / f"{slug}-{h}-{entry['split']}.json"
    if path.exists():
        raise InputError(f"{path}: an entry for this method, dataset and split exists; remove it first to replace it")
    path.write_text(json.dumps(entry, indent=1) + "\n")
    return path


COLUMNS = (("success_rate@1", "SR@1"), ("success_rate@all", "SR"), ("coverage@all", "Cov"),
           ("gt_coverage", "GT cov"), ("precision", "Prec"))


def local_rows(result_paths) -> list[dict]:
    """Score results (``sixdtg score --out`` JSON) shown beside the entries, marked as local runs."""
    rows = []
    for p in result_paths:
        try:
            r = json.loads(Path(p).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError(f"{p}: cannot read a score result ({exc})") from exc
        e = entry_from_result(r, method=str(r.get("method") or Path(p).parent.name), paper="local run", code="local",
                              command=f"result {Path(p).name}", dataset_name="this dataset", kind="submitted")
        e["_local"] = True
        rows.append(e)
    return rows


def render_markdown(entries: list[dict], header: bool = True) -> str:
    """The leaderboard as Markdown, grouped by dataset hash and scorer version; best SR first (``header``:
    the page title and legend before the groups)."""
    groups: dict = {}
    for e in entries:
        groups.setdefault((e["dataset"]["hash"], e["scorer_version"], e["split"]), []).append(e)
    lines = ["# sixdtg leaderboard", "", "Generated by `sixdtg leaderboard` from `benchmark/entries/`. Values in %,",
             "mean +- std over seeds where available.", ""] if header else []
    for (h, scorer, split), es in sorted(groups.items(), key=lambda kv: (kv[0][0] is None, str(kv[0]))):
        names = [e["dataset"]["name"] for e in es if not e.get("_local")]
        name = names[0] if names else f"dataset {h[:12]}"
        title = f"## {name}, split {split}, scorer {scorer}"
        lines += [title, "", f"dataset hash: `{h}`" if h else f"*{NOT_COMPARABLE}*", ""]
        lines.append("| method | " + " | ".join(c[1] for c in COLUMNS) + " | kind | command |")
        lines.append("|" + "---|" * (len(COLUMNS) + 3))
        es = sorted(es, key=lambda e: -e["metrics"].get("success_rate@all", e["metrics"].get("precision", {"mean": 0}))["mean"])
        for e in es:
            cells = []
            for key, _ in COLUMNS:
                v = e["metrics"].get(key)
                cells.append("" if v is None else f"{100 * v['mean']:.2f}" + (f" +- {100 * v['std']:.2f}" if "std" in v else ""))
            kind = "local run, not an entry" if e.get("_local") else f"{e['kind']}, {e['verification']}"
            who = f"[{e['method']}]({e['code']})" if str(e["code"]).startswith("http") else e["method"]
            lines.append(f"| {who} | " + " | ".join(cells) + f" | {kind} | `{e['command']}` |")
        lines.append("")
    return "\n".join(lines)
