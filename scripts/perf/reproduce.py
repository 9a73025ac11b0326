"""Reproduce the paper's Table 3 methods on a sixdtg dataset and record ``reproduced`` leaderboard entries.

Runs ``sixdtg baseline NAME`` for each method and seed (train on the train split with the documented
default budget, predict the test split, score), then writes one entry per method into the entries folder
with the mean and standard deviation over the seeds, the per-task breakdown, the exact command, the
seeds, the hardware and the training and prediction times.

Usage:
  python scripts/perf/reproduce.py --dataset out/dataset --dataset-name "procedural small (configs/small.json)" \\
      --methods random:0,1,2 two-stage:0,1,2 cgn:0,1,2 ostg:0,1,2 --reuse [--runs reproduction] \\
      [--entries benchmark/entries] [--brackets] [--extra "--val-every 500"] [--jobs 2] [--runs-only]

Resumable: with ``--reuse`` a run whose folder already holds its result is not run again, and a run that
was interrupted continues from its last saved state (``sixdtg baseline ... --resume``), so an interrupted
reproduction continues where it stopped. The repository keeps the records of the reference runs (results,
run.json, training histories) in ``reproduction/HASH12/NAME-seedS/``; commit each as it finishes.

``--jobs N`` runs N runs side by side, each with ``OMP_NUM_THREADS`` = cores / N (on 2 cores, one run at two
threads makes a little more progress than two at one thread each). ``--runs-only`` does the runs and
writes no entry, for a reproduction done over several sessions whose entries are written once, when every
run is there; ``--status`` lists what is done, resumable or not started, and ``--table`` prints the
finished runs as a markdown table (test numbers, training seconds, it/s and torch threads of each run).

The docs' tables (docs/baselines.md) are written in place by ``--table --write-doc`` (the runs) and
``--entries-table --write-doc`` (the entries). ``--hash HASH12`` names the dataset by its benchmark hash
instead of ``--dataset`` for these (and ``--status``), so they are regenerated from the committed records
and entries without building the dataset:
  python scripts/perf/reproduce.py --hash 4f5c91f8d8be --methods ostg:0,1,2 cgn:0,1,2 --table --write-doc docs/baselines.md

Random and the two-stage evaluator are scored on the two-stage track (a task label per ground-truth stable
grasp), cgn and OSTG on the one-stage track; ``--brackets`` adds the one-stage bracketing rows.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shlex
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from sixdtg.benchmark.leaderboard import check_entry, entries_dir, entry_from_result, load_entries
from sixdtg.fileio import atomic_write_text

PAPER = "Task-Oriented 6-DoF Grasp Pose Detection in Clutters (Table 3); reproduced with sixdtg"
NAMES = {
    "random": "Random (two-stage)",
    "two-stage": "Baseline 1: two-stage TaskGrasp-style evaluator",
    "cgn": "Baseline 2: Contact-GraspNet-style + one-hots",
    "ostg": "OSTG",
    "cgn-plain": "Ablation: Contact-GraspNet (no conditioning)",
    "cgn-tps": "Ablation: Contact-GraspNet + TPS",
}

ABOUT = {
    "random": "The paper's Random: one of the tasks drawn uniformly for every candidate (the target's ground-truth "
    "stable grasps).",
    "two-stage": "Labels each candidate (the target's ground-truth stable grasps) with its most probable task "
    "of the category.",
    "cgn": "Per-point grasps with the task and object as one-hots; no point selection.",
    "ostg": "Task-oriented point selection (TPS) and the task-guided grasp head (TGPD).",
    "cgn-plain": "The Contact-GraspNet-style model told neither the object nor the task.",
    "cgn-tps": "OSTG's task-oriented point selection (TPS); the grasp head is not told the task.",
}
BRACKET = "bracket: random orientation at the task points"


def dataset_entries(entries: Path, hash12: str, split: str = "test") -> list[dict]:
    """The entries in ``entries`` (read, migrated and checked by the leaderboard's ``load_entries``) of the
    dataset whose benchmark hash starts with ``hash12``, on ``split``."""
    return [e for e in load_entries(entries) if (e["dataset"]["hash"] or "").startswith(hash12) and e["split"] == split]


def _about(name: str, results: list[dict], metrics: dict, bracket: dict | None) -> str:
    """The entry's note on its method, with numbers read from the runs and the bracketing entry (``bracket``,
    None when the dataset has none yet), none typed in."""
    s = ABOUT[name]
    if name == "random" and results[0].get("random_expectation"):
        s += (
            f" Expected task precision {100 * results[0]['random_expectation']['task_precision']:.2f}; measured "
            f"{100 * metrics['task_precision']['mean']:.2f} over {len(results)} seeds."
        )
    if results[0].get("track") == "one-stage" and bracket is not None:
        b = bracket["metrics"]
        s += (
            " Against the bracketing row 'random orientation at the task points' (what location alone earns): "
            + ", ".join(
                f"{label} {100 * metrics[k]['mean']:.2f} vs {100 * b[k]['mean']:.2f}"
                for k, label in (("success_rate@1", "SR@1"), ("success_rate@10", "SR@10"), ("precision", "precision"))
                if k in metrics and k in b
            )
            + "."
        )
    return s


def _cpu() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _budget(train: dict) -> str:
    c = train["config"]
    return f"{c['steps']} steps, batch {c['batch_size']}, {c['n_points']} points, Adam {c['lr']:g}" + (
        ", tiny" if c["tiny"] else ""
    )


def run(
    name: str, seed: int, dataset: str, runs: Path, extra: list[str], reuse: bool = False, threads: int | None = None
) -> tuple[dict, dict, list[str]]:
    """One method and seed in ``runs/NAME-seedS``: (result, run.json with wall_seconds, the command).
    With ``reuse``, a finished run is read back and an interrupted one resumed from its saved state; the
    wall time of a resumed run is the training time saved in its state plus this segment's."""
    out = runs / f"{name}-seed{seed}"
    out.mkdir(parents=True, exist_ok=True)
    if name == "random":  # a two-stage submission (the paper's two-stage track)
        cmd = [
            "sixdtg",
            "baseline",
            "random",
            "--dataset",
            dataset,
            "--seed",
            str(seed),
            "--out",
            str(out / "random-test.h5"),
            "--result",
            str(out / "result-test.json"),
        ]
    else:
        cmd = [
            "sixdtg",
            "baseline",
            name,
            "--dataset",
            dataset,
            "--seed",
            str(seed),
            "--out-dir",
            str(out),
            "--no-progress",
            *extra,
        ]
    done = out / "wall.json"
    if reuse and _finished(out):  # a finished run of this command
        wall = json.loads(done.read_text())["wall_seconds"]
    else:
        state = _saved_state(out, name) if reuse else None
        before, resume = (float(state["seconds"]), True) if state else (0.0, False)
        env = dict(os.environ) | ({"OMP_NUM_THREADS": str(threads)} if threads else {})
        t0 = time.perf_counter()
        exe = [str(Path(sys.executable).parent / "sixdtg")] + cmd[1:] + (["--resume"] if resume else [])
        try:
            with open(out / "log.txt", "a" if resume else "w") as log:
                subprocess.run(exe, check=True, stdout=log, stderr=subprocess.STDOUT, env=env)
        finally:
            scrub_log(out / "log.txt")
        wall = before + time.perf_counter() - t0
        done.write_text(json.dumps({"wall_seconds": wall}))
    result = json.loads((out / "result-test.json").read_text())
    info = json.loads((out / "run.json").read_text()) if (out / "run.json").exists() else {}
    info["wall_seconds"] = wall
    return result, info, cmd


def scrub_log(path: Path) -> None:
    """Rewrite this machine's absolute paths in a run's log (a traceback's files, a warning's source) so the
    committed record names no machine's folders: the working directory's prefix is dropped (``.venv/...``,
    ``sixdtg/...``), Python's installation becomes ``PYTHON/`` and the home folder ``~/``."""
    if not path.is_file():
        return
    text = path.read_text(encoding="utf-8", errors="replace")
    new = text
    for prefix, repl in (
        (str(Path.cwd()), ""),
        (sys.prefix, "VENV/"),
        (sys.base_prefix, "PYTHON/"),
        (str(Path.home()), "~/"),
    ):
        if prefix not in ("", os.sep):
            new = new.replace(prefix.rstrip(os.sep) + os.sep, repl)
    if new != text:
        atomic_write_text(path, new)


HEADLINE_METRICS = (
    "success_rate@1",
    "success_rate@10",
    "success_rate@all",
    "precision",
    "coverage@all",
    "task_precision",
)
"""What --status and --table show of a result: the one-stage headline numbers, or the two-stage track's."""


def _finished(out: Path) -> bool:
    return (out / "wall.json").exists() and (out / "result-test.json").exists()


def _saved_state(out: Path, name: str) -> dict | None:
    """The resume state an interrupted run left in its folder, or None."""
    path = out / f"{name}.resume.pt"
    if name == "random" or not path.is_file():
        return None
    import torch

    return torch.load(path, map_location="cpu", weights_only=False)


def _status(out: Path, name: str) -> str:
    if _finished(out):
        r = json.loads((out / "run.json").read_text()) if (out / "run.json").exists() else {}
        m = json.loads((out / "result-test.json").read_text())["metrics"]
        shown = [k for k in HEADLINE_METRICS if m.get(k, {}).get("mean") is not None]
        return (
            "done"
            + (
                f" ({r['train']['config']['steps']} steps, {r['train']['seconds'] / 60:.0f} min)"
                if r.get("train")
                else ""
            )
            + ": "
            + ", ".join(f"{k} {100 * m[k]['mean']:.2f}" for k in shown)
        )
    st = _saved_state(out, name)
    if st is not None:
        return f"resumable at step {st['step']} of {st['train_config']['steps']} (--reuse continues it)"
    return "not started" if not out.exists() else "started, nothing saved yet (--reuse restarts it)"


def table(runs: Path, specs: list[tuple[str, list[int]]], pending: bool = True, means: bool = True) -> str:
    """A markdown table of the finished runs, in %: one row per seed with its test numbers and, from its
    run.json, its training seconds, iterations per second and torch threads; then, with ``means``, a
    mean ± std row per method of two or more finished seeds. The two tracks keep their own columns (a
    one-stage run has no task_precision, a two-stage run none of the others). With ``pending``, the runs not
    finished are listed below it. docs/baselines.md keeps the table without the runs to do and without the
    means (its entries table carries those); tests/test_reproduce.py checks it against the committed
    records."""
    rows, todo = [], []
    for name, seeds in specs:
        got = []
        for s in seeds:
            out = runs / f"{name}-seed{s}"
            if not _finished(out):
                if pending:  # its status reads the resume state (torch), only when listed
                    todo.append(f"- {name} seed {s}: {_status(out, name)}")
                continue
            m = json.loads((out / "result-test.json").read_text())["metrics"]
            r = json.loads((out / "run.json").read_text()) if (out / "run.json").exists() else {}
            got.append({k: m[k]["mean"] for k in HEADLINE_METRICS if m.get(k, {}).get("mean") is not None})
            rows.append(
                [f"{name} seed {s}"] + [_pct(got[-1].get(k)) for k in HEADLINE_METRICS] + _speed(r.get("train"))
            )
        if means and len(got) > 1:
            ms = _mean_std(got)
            rows.append(
                [f"**{name} mean ± std ({len(got)} seeds)**"]
                + [
                    ("-" if k not in ms else f"{100 * ms[k]['mean']:.2f} ± {100 * ms[k]['std']:.2f}")
                    for k in HEADLINE_METRICS
                ]
                + ["", "", ""]
            )
    head = [
        "run",
        "SR@1",
        "SR@10",
        "SR@all",
        "Prec",
        "Cov@all",
        "Task prec. (two-stage)",
        "training s",
        "it/s",
        "threads",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)] + ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines + ([""] + todo if todo else [])) + "\n"


def _speed(train: dict | None) -> list[str]:
    """A run's training seconds, iterations per second and torch threads (of its last segment, for a resumed
    run) as table cells, from its run.json's ``train`` record; "-" for what it lacks (Random trains nothing)."""
    t = train or {}
    secs, its, threads = t.get("seconds"), t.get("iterations_per_second"), t.get("torch_threads")
    return [
        "-" if secs is None else f"{secs:.0f}",
        "-" if its is None else f"{its:.2f}",
        "-" if threads is None else str(threads),
    ]


ENTRY_COLUMNS = (
    ("success_rate@1", "SR@1"),
    ("success_rate@10", "SR@10"),
    ("precision", "Prec"),
    ("coverage@all", "Cov@all"),
    ("task_precision", "task precision"),
)


def entries_table(entries: Path, hash12: str, split: str = "test") -> str:
    """A markdown table of the ``reproduced`` and ``bracket`` entries of one dataset (by its hash) in
    ``entries``, in %: the two-stage track's methods, then the one-stage track's, then its bracketing rows;
    mean ± std over the entry's seeds where it has several. docs/baselines.md keeps it (checked by
    tests/test_reproduce.py against benchmark/entries)."""
    order = {v: i for i, v in enumerate(["random", "two-stage", "cgn-plain", "cgn-tps", "ostg", "cgn"])}
    slug = {v: k for k, v in NAMES.items()}
    got = []
    for e in dataset_entries(entries, hash12, split):
        if e["kind"] == "reproduced" and e["method"] in slug:
            got.append(((0 if e["track"] == "two-stage" else 1, order[slug[e["method"]]], ""), e))
        elif e["kind"] == "bracket":
            got.append(((2, 0, e["method"]), e))
    rows = []
    for _, e in sorted(got, key=lambda x: x[0]):
        m = e["metrics"]
        cells = [e["track"], e["method"], ", ".join(map(str, e.get("seeds") or [])) or "-"]
        for k, _ in ENTRY_COLUMNS:
            v = m.get(k) or {}
            cells.append(
                ""
                if v.get("mean") is None
                else f"{100 * v['mean']:.2f}" + (f" ± {100 * v['std']:.2f}" if v.get("std") is not None else "")
            )
        rows.append("| " + " | ".join(cells) + " |")
    head = ["track", "method", "seeds"] + [label for _, label in ENTRY_COLUMNS]
    return "\n".join(["| " + " | ".join(head) + " |", "|" + "---|" * len(head)] + rows) + "\n"


def write_doc_table(doc: Path, hash12: str, text: str, block: str = "reproduce-table") -> None:
    """Replace what lies between ``<!-- BLOCK HASH12 -->`` and the next ``<!-- /BLOCK -->`` (BLOCK is
    ``reproduce-table`` or ``entries-table``) in the markdown file ``doc`` by ``text``. The file is read whole
    and written only if it holds exactly one such block (ValueError otherwise: nothing is written)."""
    if not doc.is_file():
        raise ValueError(f"--write-doc: {doc} is not a file")
    src = doc.read_text(encoding="utf-8")
    pat = re.compile(rf"(<!-- {block} {re.escape(hash12)} -->\n).*?(<!-- /{block} -->)", re.S)
    found = pat.findall(src)
    if len(found) != 1:
        raise ValueError(
            f"--write-doc: {doc} should hold one '<!-- {block} {hash12} -->' ... "
            f"'<!-- /{block} -->' block, found {len(found)}"
        )
    new = pat.sub(lambda m: m.group(1) + text + m.group(2), src)
    if new != src:
        atomic_write_text(doc, new)  # a fresh temporary name beside the doc; the doc keeps its permissions


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.2f}"


def _mean_std(rows: list[dict]) -> dict:
    """``{name: {"mean", "std"?}}`` over the seeds' ``{name: value}`` rows (std with ddof 1 when 2 or more);
    names missing or None in some seed are averaged over the others."""
    out = {}
    for k in rows[0]:
        v = np.array([r[k] for r in rows if isinstance(r.get(k), (int, float))], dtype=np.float64)
        if len(v):
            out[k] = {"mean": float(v.mean())} | ({"std": float(v.std(ddof=1))} if len(v) > 1 else {})
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", help="The dataset folder (required to run; or --hash for the tables and --status).")
    ap.add_argument(
        "--hash",
        metavar="HASH12",
        help="With --table, --entries-table or --status instead of --dataset: the dataset's benchmark hash "
        "(its first 12 hex digits, the name of its folder under --runs), so the docs' tables are made "
        "from the committed records and entries without the dataset.",
    )
    ap.add_argument("--dataset-name", help="The dataset's name in the entries (required to write entries).")
    ap.add_argument(
        "--methods", nargs="+", default=["random:0,1,2", "two-stage:0", "cgn:0", "ostg:0"], help="NAME:SEED,SEED,..."
    )
    ap.add_argument(
        "--runs",
        type=Path,
        default=Path("reproduction"),
        help="Run folders go into RUNS/HASH12/NAME-seedS (the repository keeps the reference runs' records there).",
    )
    ap.add_argument("--entries", type=Path, default=None)
    ap.add_argument("--extra", default="", help="Extra options for the learned baselines (quoted).")
    ap.add_argument("--note", default="", help="Appended to the note of every trained method's entry (not Random's).")
    ap.add_argument(
        "--hardware",
        default=None,
        help="The machines the runs were made on, for the entries' hardware field (default: this machine's "
        "CPU and cores). Give it when --reuse takes runs made on other machines.",
    )
    ap.add_argument("--reuse", action="store_true", help="Reuse finished runs (same folder) instead of rerunning them.")
    ap.add_argument(
        "--brackets", action="store_true", help="Also add the bracketing rows (sixdtg brackets) as entries."
    )
    ap.add_argument("--jobs", type=int, default=1, help="Runs side by side, each with cores / JOBS threads.")
    ap.add_argument("--runs-only", action="store_true", help="Do the runs; write no entry.")
    ap.add_argument(
        "--status",
        action="store_true",
        help="List each run as done, resumable (at its step) or not started; run nothing.",
    )
    ap.add_argument(
        "--table",
        action="store_true",
        help="Print a markdown table of the finished runs (per seed, then mean ± std); run nothing.",
    )
    ap.add_argument(
        "--entries-table",
        action="store_true",
        help="Print a markdown table of this dataset's reproduced and bracket entries (in --entries); run nothing.",
    )
    ap.add_argument(
        "--write-doc",
        type=Path,
        default=None,
        metavar="MARKDOWN",
        help="With --table (or --entries-table): put the table (without the runs still to do and the "
        "means, which the entries table carries) into MARKDOWN between its "
        "'<!-- reproduce-table HASH12 -->' and '<!-- /reproduce-table -->' lines for this dataset "
        "('entries-table' for --entries-table), "
        "instead of printing it.",
    )
    args = ap.parse_args()
    if args.write_doc and not (args.table or args.entries_table):
        ap.error("--write-doc goes with --table or --entries-table")
    if args.table and args.entries_table:
        ap.error("--table and --entries-table: give one")
    if args.jobs < 1:
        ap.error("--jobs must be at least 1")
    listing = args.table or args.entries_table or args.status
    if (args.dataset is None) == (args.hash is None):
        ap.error("give --dataset or --hash (one of them)")
    if args.hash is not None and not listing:
        ap.error("--hash goes with --table, --entries-table or --status; running needs --dataset")
    if args.hash is not None and not re.fullmatch(r"[0-9a-f]{12}", args.hash):
        ap.error(f"--hash: {args.hash!r} should be the first 12 hex digits of a benchmark hash")
    if not listing and not args.runs_only and not args.dataset_name:
        ap.error("--dataset-name is required to write entries")
    os.environ.setdefault("PYTHONHASHSEED", "0")
    entries = args.entries or entries_dir()
    threads = max(1, (os.cpu_count() or 1) // args.jobs) if args.jobs > 1 else None  # OMP_NUM_THREADS of each run
    summary = []
    # runs of one dataset, keyed by its benchmark hash: two datasets in folders of the same name never share runs
    if args.hash is not None:
        runs = args.runs / args.hash
    else:
        from sixdtg.dataset import open_dataset

        runs = args.runs / open_dataset(args.dataset).benchmark_hash[:12]
    specs = []
    for spec in args.methods:
        name, _, seeds = spec.partition(":")
        if name not in NAMES or not seeds:
            ap.error(f"--methods: {spec!r} should be NAME:SEED,SEED,... with NAME one of {', '.join(NAMES)}")
        specs.append((name, [int(s) for s in seeds.split(",")]))
    if args.table or args.entries_table:  # the docs' tables, printed or put into --write-doc's block
        if args.entries_table:
            block, what, text = "entries-table", "entries", entries_table(Path(entries), runs.name)
        else:  # printed with the means and the runs still to do, written without them
            block, what, text = (
                "reproduce-table",
                "run",
                table(runs, specs, pending=not args.write_doc, means=not args.write_doc),
            )
        if args.write_doc:
            try:
                write_doc_table(args.write_doc, runs.name, text, block=block)
            except ValueError as e:
                ap.error(str(e))
            print(f"{args.write_doc}: {what} table for {runs.name} written")
        else:
            print(text, end="")
        return
    if args.status:
        for name, seeds in specs:
            for s in seeds:
                print(f"{name} seed {s}: {_status(runs / f'{name}-seed{s}', name)}")
        return
    hw = args.hardware or f"{_cpu()}, {os.cpu_count()} cores"
    hw += f", CPU only (torch {__import__('torch').__version__})"
    jobs = [(name, s) for name, seeds in specs for s in seeds]
    done = {}

    def one(job):
        r, info, cmd = run(job[0], job[1], args.dataset, runs, shlex.split(args.extra), args.reuse, threads)
        print(
            f"{job[0]} seed {job[1]}: "
            + ", ".join(f"{k} {100 * v['mean']:.2f}" for k, v in r["metrics"].items() if v.get("mean") is not None),
            flush=True,
        )
        return r, info, cmd

    with ThreadPoolExecutor(max_workers=args.jobs) as pool:  # each job is a subprocess
        for job, res in zip(jobs, pool.map(one, jobs)):
            done[job] = res
    if args.runs_only:
        print(f"{len(jobs)} runs in {runs}; no entry written (--runs-only)")
        return
    first = done[jobs[0]][0]  # every run is of one dataset and split: the bracket the notes quote, read once
    bracket = next(
        (
            e
            for e in dataset_entries(Path(entries), first["dataset_hash"][:12], first["split"])
            if e["kind"] == "bracket" and e["method"] == BRACKET
        ),
        None,
    )
    for name, seeds in specs:
        results, infos, cmds = (list(x) for x in zip(*(done[(name, s)] for s in seeds)))
        command = (
            shlex.join(cmds[0]).replace(f"--seed {seeds[0]}", "--seed SEED").replace(f"seed{seeds[0]}", "seedSEED")
        )
        budgets = {
            json.dumps({k: v for k, v in i["train"]["config"].items() if k != "seed"}, sort_keys=True)
            for i in infos
            if i.get("train")
        }
        if len(budgets) > 1:  # a reused run of other options: one entry must not average two budgets
            sys.exit(
                f"{name}: its runs in {runs} were trained with different options ({' / '.join(sorted(budgets))}); "
                "rerun the odd ones (delete their folders, which this script wrote) or pass the same --extra"
            )
        train_s = [i["train"]["seconds"] for i in infos if i.get("train")]
        pred_s = [i["predict"]["seconds"] for i in infos if i.get("predict")]
        # the entry of the first seed's result (track, grasps per triplet, ...), then means and stds over seeds
        e = entry_from_result(
            results[0],
            method=NAMES[name],
            paper=PAPER,
            code="sixdtg baseline " + name,
            command=command,
            dataset_name=args.dataset_name,
            kind="reproduced",
            verification="verified",
        )
        e["metrics"] = _mean_std(
            [{k: v["mean"] for k, v in r["metrics"].items() if v.get("mean") is not None} for r in results]
        )
        if "breakdowns" in e:
            e["breakdowns"] = {
                "task": {
                    t: {m: v["mean"] for m, v in _mean_std([r["breakdowns"]["task"][t] for r in results]).items()}
                    for t in e["breakdowns"]["task"]
                }
            }
        if "per_class" in e:
            e["per_class"] = {
                t: v["mean"]
                for t, v in _mean_std([{t: r["per_class"][t]["mean"] for t in e["per_class"]} for r in results]).items()
            }
        # each run's own torch threads, from its record (a resumed run: its last segment's)
        per = [str(i["train"].get("torch_threads", "?")) for i in infos if i.get("train")]
        e.update(
            {
                "seeds": seeds,
                "train_seconds": train_s,
                "predict_seconds": pred_s,
                "hardware": hw + (f"; torch threads per seed: {', '.join(per)}" if per else ""),
                "wall_seconds": [None if i["wall_seconds"] is None else round(i["wall_seconds"], 1) for i in infos],
                "budget": "no training" if name == "random" else _budget(infos[0]["train"]),
                "note": " ".join(
                    x
                    for x in (_about(name, results, e["metrics"], bracket), "" if name == "random" else args.note)
                    if x
                ),
            }
        )
        metrics = e["metrics"]
        check_entry(e)
        slug = f"reproduced-{name}-{results[0]['dataset_hash'][:12]}-{results[0]['split']}.json"  # replaces a rerun
        path = Path(entries) / slug
        path.write_text(json.dumps(e, indent=1) + "\n")
        summary.append((name, metrics))
        print(f"entry written to {path}", flush=True)
    if args.brackets:  # the one-stage track's bracketing rows on the same dataset
        cmd = [
            str(Path(sys.executable).parent / "sixdtg"),
            "brackets",
            "--dataset",
            args.dataset,
            "--out-dir",
            str(runs / "brackets"),
            "--entries",
            str(entries),
            "--dataset-name",
            args.dataset_name,
        ]
        subprocess.run(cmd, check=True)
    print(json.dumps({n: {k: round(100 * v["mean"], 2) for k, v in m.items()} for n, m in summary}, indent=1))


if __name__ == "__main__":
    main()
