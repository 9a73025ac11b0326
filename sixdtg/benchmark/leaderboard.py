"""Leaderboard entries (JSON files in ``benchmark/entries/``): schema check, migration, adding, and the
Markdown tables of the two tracks.

An entry (format ``sixdtg-leaderboard-entry`` version 2, :data:`ENTRY_VERSION`) gives the method, paper,
code link, dataset name and hash (the dataset's benchmark hash), scorer version, split, its **track**
(``two-stage``: a task class for each given ground-truth stable grasp; ``one-stage``: grasps predicted
from the cloud), whether the method is handed the ground-truth stable grasps (``uses_gt_grasps``; true
exactly for the two-stage track), metrics (mean, and std over seeds where available), its kind
(``reference``: numbers reported elsewhere; ``reproduced``: run with this toolkit by its maintainers;
``submitted``; ``bracket``: a bracketing row computed by the toolkit, one-stage track only), its
verification (``verified`` or ``self-reported``) and the exact command that reproduces it. One-stage
entries scored by this toolkit also carry ``grasps_per_triplet`` (``mean``, ``max``). Reference entries
of the paper's Table 3 carry ``dataset.hash = null`` and the note "reported on the original 6DTG data,
not comparable to this dataset".

Version 1 entries (no track) are migrated when read (:func:`migrate_entry`): an entry whose method is
two-stage (its name says so, or its command runs ``sixdtg baseline random`` / ``two-stage``) goes to the
two-stage track; the paper's two-stage Success Rate, filed as ``precision`` in version 1, becomes
``task_precision``; a version 1 entry reproduced with scorer 1.0 keeps its one-stage metrics and is
marked ``legacy`` (it was scored as kept grasps matched at 3 cm / 30 deg, not as task classification).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from sixdtg import format as fmt
from sixdtg._version import __version__
from sixdtg.errors import FormatVersionError, InputError
from sixdtg.fileio import atomic_write_text
from sixdtg.package_data import PACKAGE, data_dir

ENTRY_VERSION = fmt.ENTRY_VERSION
TRACKS = fmt.TRACKS
KINDS = ("reference", "reproduced", "submitted", "bracket")
VERIFICATION = ("verified", "self-reported")
REQUIRED = (
    "format",
    "format_version",
    "method",
    "paper",
    "code",
    "dataset",
    "scorer_version",
    "split",
    "track",
    "uses_gt_grasps",
    "metrics",
    "kind",
    "verification",
    "command",
)
NOT_COMPARABLE = "reported on the original 6DTG data, not comparable to this dataset"
MANY_GRASPS = fmt.MANY_GRASPS
"""One-stage entries with more grasps than this for some triplet are flagged beside success_rate@all."""
LEGACY_NOTE = (
    "scored by scorer 1.0 as one-stage predictions (the kept candidates matched at 3 cm / 30 deg), "
    "not by the two-stage task classification: rerun it to get the two-stage metrics"
)

ONE_STAGE_COLUMNS = (
    ("physical_success_rate@1", "Physical SR@1"),
    ("physical_success_rate@10", "Physical SR@10"),
    ("task_ap", "Task-AP"),
    ("success_rate@1", "SR@1"),
    ("success_rate@10", "SR@10"),
    ("precision", "Prec"),
    ("strict_success_rate@1", "SR@1 strict"),
    ("strict_success_rate@10", "SR@10 strict"),
    ("strict_precision", "Prec strict"),
    ("success_rate@all", "SR@all"),
    ("coverage@all", "Cov@all"),
    ("gt_coverage", "GT cov"),
)
TWO_STAGE_COLUMNS = (
    ("task_precision", "Task precision (SR)"),
    ("task_precision_macro", "Macro precision"),
    ("task_accuracy", "Accuracy"),
    ("task_recall", "Recall"),
)
TRACK_COLUMNS = {fmt.ONE_STAGE: ONE_STAGE_COLUMNS, fmt.TWO_STAGE: TWO_STAGE_COLUMNS}
COLUMNS = TWO_STAGE_COLUMNS + ONE_STAGE_COLUMNS
"""Every metric the tables know, with its column label."""
_LABEL_WORDS = (
    ("physical_success_rate", "Physical SR"),
    ("task_ap", "Task-AP"),
    ("task_precision_macro", "Macro precision"),
    ("task_precision", "Task precision (SR)"),
    ("task_accuracy", "Accuracy"),
    ("task_recall", "Recall"),
    ("success_rate", "SR"),
    ("gt_coverage", "GT cov"),
    ("coverage", "Cov"),
    ("precision", "Prec"),
)


def metric_label(metric: str) -> str:
    """The one human name of a metric, in every table, chart and page: ``success_rate@10`` -> "SR@10",
    ``strict_success_rate@1`` -> "SR@1 strict", ``coverage@all`` -> "Cov@all", ``task_precision`` -> "Task precision (SR)"; a name it does not know is
    returned as it is."""
    known = dict(COLUMNS)
    if metric in known:
        return known[metric]
    strict = metric.startswith("strict_")
    base = metric[len("strict_") :] if strict else metric
    name, at, k = base.partition("@")
    for word, label in _LABEL_WORDS:
        if name == word:
            return f"{label}{at}{k}" + (" strict" if strict else "")
    return metric


TRACK_TITLES = {
    fmt.TWO_STAGE: "Two-stage track: task classification of the given ground-truth stable grasps",
    fmt.ONE_STAGE: "One-stage track: task-oriented grasps predicted from the point cloud",
}
TRACK_LEGENDS = {
    fmt.TWO_STAGE: (
        "Each method is handed every stable grasp of the target (the candidates) and assigns each a task "
        "class or none; Task precision is the paper's two-stage Success Rate (right labels / labels given), "
        "pooled over all candidates."
    ),
    fmt.ONE_STAGE: (
        "No method here is handed ground-truth grasps. Headline: SR@1, SR@10 and precision at the paper's "
        "3 cm / 30 deg, then the strict 1.5 cm / 15 deg variant. SR@all rises with the number of grasps sent: "
        "it shows the most grasps sent for one triplet, and more than 100 is flagged. Bracketing rows "
        "(computed by the toolkit, not methods) follow the methods in italics: the ground truth (upper "
        "bound), random orientations at the target's task points (what location alone earns), uniform "
        "random poses (the floor)."
    ),
}


def benchmark_dir(name: str) -> Path | None:
    """``benchmark/NAME`` of a source checkout, or its copy in a wheel (``sixdtg/_benchmark/NAME``);
    None when neither exists."""
    return data_dir(f"benchmark/{name}")


def entries_dir() -> Path:
    """The curated entries: ``benchmark/entries`` of a source checkout, or the copy in a wheel."""
    found = benchmark_dir("entries")
    if found is None:
        raise InputError(f"benchmark/entries not found next to the sixdtg package ({PACKAGE})")
    return found


def _v1_two_stage(e: dict) -> bool:
    cmd = str(e.get("command", ""))
    return fmt.TWO_STAGE in str(e.get("method", "")).lower() or cmd.startswith(
        ("sixdtg baseline random", "sixdtg baseline two-stage")
    )


def migrate_entry(e: dict, where: str = "entry") -> dict:
    """An entry in the current version (a copy; version 2 entries are returned as they are)."""
    if not isinstance(e, dict):
        raise InputError(f"{where}: expected a JSON object")
    v = e.get("format_version")
    if v == ENTRY_VERSION:
        return e
    if v != 1:
        raise FormatVersionError(
            f"{where}: leaderboard entry format_version {v!r}; this sixdtg reads version "
            f"{ENTRY_VERSION} and migrates version 1"
        )
    e = dict(e)
    two = _v1_two_stage(e)
    e["track"] = fmt.TWO_STAGE if two else fmt.ONE_STAGE
    e["uses_gt_grasps"] = two
    if two and isinstance(e.get("metrics"), dict):
        if e.get("kind") == "reference" and set(e["metrics"]) == {"precision"}:
            e["metrics"] = {"task_precision": e["metrics"]["precision"]}
        else:
            e["legacy"] = LEGACY_NOTE
    e["format_version"] = ENTRY_VERSION
    e["migrated_from_version"] = 1
    return e


def check_entry(e: dict, where: str = "entry") -> None:
    """Raise InputError naming every field that is missing or wrong (the entry in the current version)."""
    problems = []
    if not isinstance(e, dict):
        raise InputError(f"{where}: expected a JSON object")
    for k in REQUIRED:
        if k not in e:
            problems.append(f"missing field {k!r}")
    if e.get("format") not in (None, fmt.ENTRY_FORMAT):
        problems.append(f"format is {e.get('format')!r}, expected {fmt.ENTRY_FORMAT!r}")
    if "format_version" in e and e["format_version"] != ENTRY_VERSION:
        problems.append(f"format_version is {e['format_version']!r}, expected {ENTRY_VERSION} (migrate_entry reads 1)")
    for k in ("method", "paper", "code", "command", "scorer_version"):
        if k in e and (not isinstance(e[k], str) or not e[k].strip()):
            problems.append(f"{k} must be a non-empty string")
    if e.get("kind") not in KINDS and "kind" in e:
        problems.append(f"kind is {e.get('kind')!r}, expected one of {', '.join(KINDS)}")
    if e.get("verification") not in VERIFICATION and "verification" in e:
        problems.append(f"verification is {e.get('verification')!r}, expected one of {', '.join(VERIFICATION)}")
    if "track" in e and e["track"] not in TRACKS:
        problems.append(f"track is {e['track']!r}, expected one of {', '.join(TRACKS)}")
    if "uses_gt_grasps" in e and not isinstance(e["uses_gt_grasps"], bool):
        problems.append("uses_gt_grasps must be true or false")
    elif e.get("track") == fmt.ONE_STAGE and e.get("uses_gt_grasps") is True:
        problems.append(
            "uses_gt_grasps is true on the one-stage track: a method handed the ground-truth stable grasps "
            "belongs to the two-stage track"
        )
    elif e.get("track") == fmt.TWO_STAGE and e.get("uses_gt_grasps") is False:
        problems.append(
            "uses_gt_grasps is false on the two-stage track, whose methods are all handed the ground-truth "
            "stable grasps"
        )
    if e.get("kind") == "bracket" and e.get("track") != fmt.ONE_STAGE:
        problems.append("kind 'bracket' (the toolkit's bracketing rows) exists on the one-stage track only")
    g = e.get("grasps_per_triplet")
    if g is not None and (
        not isinstance(g, dict)
        or not isinstance(g.get("max"), int)
        or isinstance(g.get("max"), bool)
        or not isinstance(g.get("mean"), (int, float))
    ):
        problems.append('grasps_per_triplet must be {"mean": number, "max": integer}')
    d = e.get("dataset")
    if "dataset" in e:
        if not isinstance(d, dict) or not isinstance(d.get("name"), str) or "hash" not in d:
            problems.append('dataset must be {"name": str, "hash": str or null}')
        elif d["hash"] is None and e.get("kind") != "reference":
            problems.append("dataset.hash may be null only for reference entries")
        elif d["hash"] is not None and not re.fullmatch(r"[0-9a-f]{64}", str(d["hash"])):
            problems.append("dataset.hash must be 64 hex digits (the dataset's benchmark hash)")
    m = e.get("metrics")
    if "metrics" in e:
        if not isinstance(m, dict) or not m:
            problems.append('metrics must be a non-empty object {name: {"mean": number, "std": number?}}')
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
    """Every entry of a folder (default ``benchmark/entries``), migrated to the current version and checked."""
    directory = Path(directory) if directory else entries_dir()
    out = []
    for p in sorted(directory.glob("*.json")):
        try:
            e = json.loads(p.read_text())
        except json.JSONDecodeError as exc:
            raise InputError(f"{p}: not valid JSON ({exc})") from exc
        e = migrate_entry(e, str(p))
        check_entry(e, str(p))
        e["_file"] = p.name
        out.append(e)
    return out


def entry_from_result(
    result: dict,
    *,
    method: str,
    paper: str,
    code: str,
    command: str,
    dataset_name: str,
    kind: str = "submitted",
    verification: str = "self-reported",
    **extra,
) -> dict:
    """A leaderboard entry from a ``sixdtg score`` JSON result of either track."""
    for k in ("scorer_version", "dataset_hash", "metrics", "split"):
        if k not in result:
            raise InputError(f"result: missing {k!r}; pass the JSON written by 'sixdtg score --out'")
    track = result.get("track")
    if track not in TRACKS:
        raise InputError(
            f"result: no track (scorer {result.get('scorer_version')!r}); score the file again with this "
            "sixdtg ('sixdtg score FILE --dataset D --out result.json')"
        )
    e = {
        "format": fmt.ENTRY_FORMAT,
        "format_version": ENTRY_VERSION,
        "method": method,
        "paper": paper,
        "code": code,
        "dataset": {"name": dataset_name, "hash": result["dataset_hash"]},
        "scorer_version": result["scorer_version"],
        "split": result["split"],
        "track": track,
        "uses_gt_grasps": track == fmt.TWO_STAGE,
        "metrics": {k: {"mean": v["mean"]} for k, v in result["metrics"].items() if v.get("mean") is not None},
        "kind": kind,
        "verification": verification,
        "command": command,
        "toolkit_version": __version__,
        "submission_sha256": result.get("submission_sha256"),
    }
    if track == fmt.ONE_STAGE and isinstance(result.get("grasps_per_triplet"), dict):
        e["grasps_per_triplet"] = result["grasps_per_triplet"]
    if isinstance(result.get("breakdowns"), dict) and "task" in result["breakdowns"]:
        e["breakdowns"] = {
            "task": {
                t: {m: v for m, v in row.items() if v is not None} for t, row in result["breakdowns"]["task"].items()
            }
        }
    if isinstance(result.get("per_class"), dict):
        e["per_class"] = {t: v["mean"] for t, v in result["per_class"].items() if v.get("mean") is not None}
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
    atomic_write_text(path, json.dumps(entry, indent=1) + "\n")
    return path


def local_rows(result_paths) -> list[dict]:
    """Score results (``sixdtg score --out`` JSON) shown beside the entries, marked as local runs."""
    rows = []
    for p in result_paths:
        try:
            r = json.loads(Path(p).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise InputError(f"{p}: cannot read a score result ({exc})") from exc
        kind = "bracket" if str(r.get("method", "")).startswith("bracket:") else "submitted"
        e = entry_from_result(
            r,
            method=str(r.get("method") or Path(p).parent.name),
            paper="local run",
            code="local",
            command="-",
            dataset_name="this dataset",
            kind=kind,
        )
        e["_local"] = str(p)
        rows.append(e)
    return rows


# --- tables ---------------------------------------------------------------------------------------


def group_entries(entries: list[dict]) -> list[tuple[tuple, list[dict]]]:
    """``[((track, hash, scorer_version, split), entries), ...]``: two-stage track first (as in the paper's
    Table 3), within a track hashed groups first and the paper's (null hash) last, the newest scorer
    first (so a benchmark identity's current groups come before the superseded ones)."""
    groups: dict = {}
    for e in entries:
        groups.setdefault((e["track"], e["dataset"]["hash"], str(e["scorer_version"]), e["split"]), []).append(e)

    def newest_first(version: str) -> tuple:
        return tuple(-int(p) if p.isdigit() else 0 for p in version.split("."))

    return sorted(
        groups.items(),
        key=lambda kv: (TRACKS.index(kv[0][0]), kv[0][1] is None, newest_first(kv[0][2]), str(kv[0][1]), kv[0][3]),
    )


def columns_of(track: str, es: list[dict]) -> tuple:
    """The columns of a group: its track's that some entry has (a group of migrated legacy entries,
    which have none of them, shows the one-stage columns it has)."""
    have = {m for e in es for m in e["metrics"]}
    cols = tuple(c for c in TRACK_COLUMNS[track] if c[0] in have)
    return cols or tuple(c for c in ONE_STAGE_COLUMNS if c[0] in have)


def rank_key(e: dict) -> tuple:
    """Sort key inside a group: methods before bracketing rows, then the headline metric, best first
    (two-stage: task precision; one-stage: physical SR@1 where scored, else SR@1, else SR@all for the
    paper's rows)."""
    m = e["metrics"]
    order: tuple[str, ...]
    if e["track"] == fmt.TWO_STAGE:
        order = ("task_precision", "precision")
    else:
        order = ("physical_success_rate@1", "success_rate@1", "success_rate@all", "precision")
    v = next((m[k]["mean"] for k in order if k in m), 0.0)
    return (e["kind"] == "bracket", -float(v))


def sr_all_note(e: dict) -> str:
    """Text beside success_rate@all: the most grasps sent for one triplet, flagged over MANY_GRASPS."""
    g = e.get("grasps_per_triplet")
    if not isinstance(g, dict):
        return ""
    n = int(g["max"])
    return f" ({n} grasps, over {MANY_GRASPS})" if n > MANY_GRASPS else f" ({n} grasps)"


def _cell(e: dict, key: str) -> str:
    v = e["metrics"].get(key)
    if v is None:
        return ""
    s = f"{100 * v['mean']:.2f}" + (f" +- {100 * v['std']:.2f}" if "std" in v else "")
    return s + (sr_all_note(e) if key == "success_rate@all" else "")


def render_markdown(entries: list[dict], header: bool = True) -> str:
    """The leaderboard as Markdown: one section per track (two-stage first), in each a table per dataset
    hash, scorer version and split; best headline first, bracketing rows last (``header``: the page
    title and legend before the sections)."""
    lines = (
        [
            "# sixdtg leaderboard",
            "",
            "Generated by `sixdtg leaderboard` from `benchmark/entries/`. Values in %,",
            "mean +- std over seeds where available. Numbers are comparable only inside one table.",
            "",
        ]
        if header
        else []
    )
    groups = group_entries(entries)
    for track in TRACKS:
        mine = [(k, es) for k, es in groups if k[0] == track]
        if not mine:
            continue
        lines += [f"## {TRACK_TITLES[track]}", "", TRACK_LEGENDS[track], ""]
        for (_, h, scorer, split), es in mine:
            names = [e["dataset"]["name"] for e in es if not e.get("_local")]
            name = names[0] if names else f"dataset {h[:12]}"
            lines += [
                f"### {name}, split {split}, scorer {scorer}",
                "",
                f"dataset hash: `{h}`" if h else f"*{NOT_COMPARABLE}*",
                "",
            ]
            cols = columns_of(track, es)
            lines.append("| method | " + " | ".join(c[1] for c in cols) + " | kind | command |")
            lines.append("|" + "---|" * (len(cols) + 3))
            for e in sorted(es, key=rank_key):
                cells = [_cell(e, k) for k, _ in cols]
                kind = (
                    f"local run ({e['_local']}), not an entry"
                    if e.get("_local")
                    else f"{e['kind']}, {e['verification']}"
                )
                if e.get("legacy"):
                    kind += " (legacy scorer 1.0 protocol)"
                who = f"[{e['method']}]({e['code']})" if str(e["code"]).startswith("http") else e["method"]
                if e["kind"] == "bracket":
                    who = f"*{who}*"
                command = "-" if e.get("_local") else f"`{e['command']}`"  # a local result has no command
                lines.append(f"| {who} | " + " | ".join(cells) + f" | {kind} | {command} |")
            lines.append("")
    return "\n".join(lines)
