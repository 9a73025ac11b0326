"""scripts/perf/reproduce.py, the maker of the reproduced entries and of docs/baselines.md's tables: runs
into RUNS/HASH12/NAME-seedS, a status listing, an entry from finished runs read back, a refusal to average
seeds trained with different options (tiny networks, a few steps), the docs' generated tables against the
committed records and entries, and the docs' reading of the results against the entries."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("torch", reason="install sixdtg[baselines] (torch) to run the reproduction script")

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "perf" / "reproduce.py"


def _script():
    """scripts/perf/reproduce.py as a module (it is a script, not part of the package)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("reproduce_script", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _doc_blocks(block):
    """(repository root, docs/baselines.md's text, its [(hash12, text)] blocks of this kind): one per small
    dataset, procedural first; the entries tables also have the identity-2 builds (the shipped
    checkpoints re-scored), between the two identity-1 datasets."""
    root = SCRIPT.parents[2]
    doc = (root / "docs" / "baselines.md").read_text()
    blocks = re.findall(rf"<!-- {block} ([0-9a-f]{{12}}) -->\n(.*?)<!-- /{block} -->", doc, flags=re.S)
    want = ["4f5c91f8d8be", "884b629744c4"]
    if block == "entries-table":
        want = ["4f5c91f8d8be", IDENTITY_2["small"], IDENTITY_2["agd-small"], "884b629744c4"]
    assert [h for h, _ in blocks] == want, f"docs/baselines.md: a {block} block is missing"
    return root, doc, blocks


IDENTITY_2 = {"small": "5d825281dad7", "agd-small": "d972bae466af"}
"""The identity-2 builds of the small configs, whose entries are the shipped checkpoints re-scored (one seed)."""


def _reproduce(dataset, runs, *args):
    return subprocess.run(
        [sys.executable, str(SCRIPT), "--dataset", str(dataset), "--dataset-name", "probe", "--runs", str(runs), *args],
        capture_output=True,
        text=True,
        timeout=600,
    )


@pytest.mark.slow
@pytest.mark.train
def test_reproduce_runs_reads_back_and_refuses_mixed_budgets(small_dataset, tmp_path):
    from sixdtg.dataset import open_dataset

    runs, entries = tmp_path / "runs", tmp_path / "entries"
    entries.mkdir()
    folder = runs / open_dataset(small_dataset).benchmark_hash[:12]
    tiny = "--tiny --val-every 0 --n-points 256"
    st = _reproduce(small_dataset, runs, "--methods", "ostg:0", "--status")
    assert st.returncode == 0 and "ostg seed 0: not started" in st.stdout, st.stdout + st.stderr
    r = _reproduce(small_dataset, runs, "--methods", "ostg:0", "--runs-only", "--extra", f"--steps 3 {tiny}")
    assert r.returncode == 0, r.stdout + r.stderr
    assert (folder / "ostg-seed0" / "result-test.json").is_file() and not list(entries.iterdir()), (
        "--runs-only: no entry"
    )
    st = _reproduce(small_dataset, runs, "--methods", "ostg:0", "--status")
    assert "ostg seed 0: done (3 steps" in st.stdout and "success_rate@1" in st.stdout, st.stdout
    # the finished run is read back, not run again: its result and wall time stay
    before = (folder / "ostg-seed0" / "wall.json").read_text()
    r = _reproduce(
        small_dataset,
        runs,
        "--methods",
        "ostg:0",
        "--reuse",
        "--entries",
        str(entries),
        "--extra",
        "--steps 3",
        "--hardware",
        "probe machines",
        "--note",
        "probe note.",
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert (folder / "ostg-seed0" / "wall.json").read_text() == before
    (e,) = [json.loads(p.read_text()) for p in entries.iterdir()]
    assert e["kind"] == "reproduced" and e["seeds"] == [0] and e["budget"].startswith("3 steps, batch 4, 256 points")
    assert "--seed SEED" in e["command"]
    threads = json.loads((folder / "ostg-seed0" / "run.json").read_text())["train"]["torch_threads"]
    assert e["hardware"].endswith(f"; torch threads per seed: {threads}"), e["hardware"]
    assert e["hardware"].startswith("probe machines, CPU only (torch "), e["hardware"]
    assert e["note"].startswith("Task-oriented point selection") and e["note"].endswith(" probe note."), e["note"]
    result = json.loads((folder / "ostg-seed0" / "result-test.json").read_text())
    assert e["metrics"]["success_rate@1"]["mean"] == pytest.approx(result["metrics"]["success_rate@1"]["mean"])
    # a second seed of another budget: the entry would average two budgets, so the script stops and says why
    r = _reproduce(small_dataset, runs, "--methods", "ostg:1", "--runs-only", "--extra", f"--steps 4 {tiny}")
    assert r.returncode == 0, r.stdout + r.stderr
    # the table: a row per finished seed with its test numbers, their mean, and the runs still to do
    t = _reproduce(small_dataset, runs, "--methods", "ostg:0,1,2", "--table")
    assert t.returncode == 0, t.stdout + t.stderr
    sr1 = [
        json.loads((folder / f"ostg-seed{s}" / "result-test.json").read_text())["metrics"]["success_rate@1"]["mean"]
        for s in (0, 1)
    ]
    rows = {
        line.split(" | ")[0].strip("| *"): line.split(" | ")[1]
        for line in t.stdout.splitlines()
        if line.startswith("| ostg") or line.startswith("| **ostg")
    }
    assert rows["ostg seed 0"] == f"{100 * sr1[0]:.2f}" and rows["ostg seed 1"] == f"{100 * sr1[1]:.2f}", t.stdout
    assert rows["ostg mean ± std (2 seeds)"].startswith(f"{100 * ((sr1[0] + sr1[1]) / 2):.2f} ± "), t.stdout
    assert "- ostg seed 2: not started" in t.stdout
    r = _reproduce(small_dataset, runs, "--methods", "ostg:0,1", "--reuse", "--entries", str(entries))
    assert (
        r.returncode != 0 and "different options" in r.stderr and '"steps": 3' in r.stderr and '"steps": 4' in r.stderr
    )
    bad = _reproduce(small_dataset, runs, "--methods", "nonsense:0", "--status")
    assert bad.returncode != 0 and "NAME:SEED" in bad.stderr


def test_the_docs_tables_of_reference_runs_are_the_committed_records():
    """docs/baselines.md's per-run tables (one per dataset: each seed's test numbers, training seconds, it/s
    and torch threads) are what --table --write-doc makes of the records in reproduction/HASH12, for the
    methods its regeneration command names (so a run's numbers or training time cannot be left out of,
    or misquoted in, the docs)."""
    root, doc, blocks = _doc_blocks("reproduce-table")
    mod = _script()
    cmd = re.search(r"--methods ((?:[a-z-]+:[0-9,]+\s+)+)--table --write-doc docs/baselines.md", doc)
    assert cmd, "docs/baselines.md: the --table --write-doc command that regenerates the run tables is missing"
    specs = [
        (n, [int(s) for s in seeds.split(",")]) for n, _, seeds in (x.partition(":") for x in cmd.group(1).split())
    ]
    assert {n for n, _ in specs} >= {"ostg", "cgn", "cgn-tps", "cgn-plain", "two-stage"}, specs
    for h, got in blocks:
        want = mod.table(root / "reproduction" / h, specs, pending=False, means=False)
        assert got == want, (
            f"docs/baselines.md's run table for {h} differs from the records; regenerate it with --table"
        )
        assert got.count("\n") == 2 + sum(len(seeds) for _, seeds in specs), f"a reference run of {h} is not finished"
        assert got.startswith("| run | SR@1 |") and "| training s | it/s | threads |" in got.splitlines()[0], got


def test_the_docs_tables_of_reference_entries_are_the_committed_entries():
    """docs/baselines.md's tables of the reproduced and bracket entries (one per dataset) are what
    --entries-table makes of benchmark/entries, so the numbers the docs quote are the entries' own."""
    root, _, blocks = _doc_blocks("entries-table")
    mod = _script()
    for h, got in blocks:
        want = mod.entries_table(root / "benchmark" / "entries", h)
        assert got == want, f"docs/baselines.md's entries table for {h} differs from benchmark/entries; regenerate it"
        seeds = "0" if h in IDENTITY_2.values() else "0, 1, 2"
        assert f"| OSTG | {seeds} |" in got and "| bracket: random orientation at the task points |" in got, got


def test_entries_table_orders_tracks_and_shows_spread(tmp_path):
    """Two-stage rows first, then one-stage methods, then brackets; mean ± std only where the entry has a std;
    other datasets' entries and other kinds are left out."""
    mod = _script()

    def put(name, kind, track, method, metrics, h="aaaaaaaaaaaa", seeds=None):
        e = {
            "format": "sixdtg-leaderboard-entry",
            "format_version": 2,
            "method": method,
            "paper": "probe",
            "code": "probe",
            "command": "probe",
            "dataset": {"name": "probe", "hash": h + "0" * 52},
            "scorer_version": "2.0",
            "split": "test",
            "track": track,
            "uses_gt_grasps": track == "two-stage",
            "metrics": metrics,
            "kind": kind,
            "verification": "verified",
            "seeds": seeds,
        }
        (tmp_path / f"{name}-{h}-test.json").write_text(json.dumps(e))

    put("bracket-floor", "bracket", "one-stage", "bracket: floor", {"success_rate@1": {"mean": 0.001}})
    put(
        "reproduced-ostg",
        "reproduced",
        "one-stage",
        mod.NAMES["ostg"],
        {"success_rate@1": {"mean": 0.1164, "std": 0.0259}, "coverage@all": {"mean": 0.25}},
        seeds=[0, 1, 2],
    )
    put(
        "reproduced-random",
        "reproduced",
        "two-stage",
        mod.NAMES["random"],
        {"task_precision": {"mean": 0.1427}},
        seeds=[0],
    )
    put(
        "reproduced-cgn",
        "reproduced",
        "one-stage",
        mod.NAMES["cgn"],
        {"success_rate@1": {"mean": 0.5}},
        h="bbbbbbbbbbbb",
    )
    put("submitted-x", "submitted", "one-stage", "mine", {"success_rate@1": {"mean": 0.9}})
    lines = mod.entries_table(tmp_path, "aaaaaaaaaaaa").splitlines()
    assert lines[0].startswith("| track | method | seeds | SR@1 |") and len(lines) == 5, lines
    assert lines[2] == "| two-stage | Random (two-stage) | 0 |  |  |  |  | 14.27 |"
    assert lines[3] == "| one-stage | OSTG | 0, 1, 2 | 11.64 ± 2.59 |  |  | 25.00 |  |"
    assert lines[4] == "| one-stage | bracket: floor | - | 0.10 |  |  |  |  |"


def test_write_doc_replaces_only_its_own_block_and_refuses_a_doc_without_one(tmp_path):
    """--table --write-doc puts the table between its dataset's markers and leaves every other byte; a doc
    with no such block (or two) is refused and left as it was."""
    mod = _script()
    doc = tmp_path / "doc.md"
    before = (
        "intro\n<!-- reproduce-table aaaaaaaaaaaa -->\nold a\n<!-- /reproduce-table -->\nmiddle\n"
        "<!-- reproduce-table bbbbbbbbbbbb -->\nold b\n<!-- /reproduce-table -->\nend\n"
    )
    doc.write_text(before)
    doc.chmod(0o644)
    mod.write_doc_table(doc, "bbbbbbbbbbbb", "| new |\n")
    assert doc.read_text() == before.replace("old b\n", "| new |\n")
    assert doc.stat().st_mode & 0o777 == 0o644, "the doc lost its permissions"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["doc.md"], "a temporary file was left behind"
    for bad in ("cccccccccccc", "aaaaaaaaaaaa"):
        if bad == "aaaaaaaaaaaa":  # two blocks of one hash
            doc.write_text(before + "<!-- reproduce-table aaaaaaaaaaaa -->\nx\n<!-- /reproduce-table -->\n")
        held = doc.read_text()
        with pytest.raises(ValueError, match=f"reproduce-table {bad}"):
            mod.write_doc_table(doc, bad, "| new |\n")
        assert doc.read_text() == held
    with pytest.raises(ValueError, match="is not a file"):
        mod.write_doc_table(tmp_path / "missing.md", "aaaaaaaaaaaa", "x\n")
    assert not (tmp_path / "missing.md").exists()


def test_scrub_log_drops_this_machines_paths(tmp_path, monkeypatch):
    """A run's log is committed with its record: the tracebacks and warnings in it lose this machine's
    folders (working directory, Python's installation, home), and the rest of the text stays."""
    mod = _script()
    work = tmp_path / "checkout"
    work.mkdir()
    monkeypatch.chdir(work)
    log = work / "log.txt"
    base = sys.base_prefix.rstrip("/")
    log.write_text(
        f'train ostg: step 500/6000\n  File "{work}/.venv/bin/sixdtg", line 6\n'
        f"{base}/lib/python3.11/multiprocessing/resource_tracker.py:254: UserWarning\n"
        f"ImportError: cannot import name 'x' ({work}/sixdtg/fileio.py)\n"
    )
    mod.scrub_log(log)
    text = log.read_text()
    assert str(work) not in text and base + "/" not in text, text
    assert text == (
        'train ostg: step 500/6000\n  File ".venv/bin/sixdtg", line 6\n'
        "PYTHON/lib/python3.11/multiprocessing/resource_tracker.py:254: UserWarning\n"
        "ImportError: cannot import name 'x' (sixdtg/fileio.py)\n"
    )
    mod.scrub_log(work / "missing.txt")  # no log (a run that failed to start): nothing to do
    assert not (work / "missing.txt").exists()


def test_committed_run_logs_name_no_machine_folders():
    """The logs committed in reproduction/ carry no absolute path of the machine that made them."""
    root = SCRIPT.parents[2]
    bad = re.compile(r'(?:^|[\s"\'(])/(?:root|home|work|tmp|usr|opt|Users)/')
    found = [
        f"{p.relative_to(root)}:{i}"
        for p in sorted((root / "reproduction").rglob("log.txt"))
        for i, line in enumerate(p.read_text(encoding="utf-8", errors="replace").splitlines(), 1)
        if bad.search(line)
    ]
    assert not found, f"absolute paths in committed run logs (scrub them with reproduce.py's scrub_log): {found[:5]}"


def test_run_table_carries_each_runs_training_time_speed_and_threads(tmp_path):
    """--table's row of a run shows its test numbers and, from its run.json, its training seconds, it/s and
    torch threads ("-" where the record has none, as for Random); the mean ± std rows come only with
    ``means`` and runs not finished are left out (listed only with ``pending``)."""
    mod = _script()

    def put(name, seed, metrics, train=None):
        out = tmp_path / f"{name}-seed{seed}"
        out.mkdir()
        (out / "result-test.json").write_text(json.dumps({"metrics": {k: {"mean": v} for k, v in metrics.items()}}))
        (out / "wall.json").write_text(json.dumps({"wall_seconds": 1.0}))
        if train is not None:
            (out / "run.json").write_text(json.dumps({"train": train}))

    put(
        "ostg",
        0,
        {"success_rate@1": 0.14, "coverage@all": 0.25},
        {"seconds": 6026.07, "iterations_per_second": 0.99567, "torch_threads": 1},
    )
    put(
        "ostg",
        1,
        {"success_rate@1": 0.09, "coverage@all": 0.26},
        {"seconds": 1452.77, "iterations_per_second": 4.13, "torch_threads": 2},
    )
    put("random", 0, {"task_precision": 0.1427})
    specs = [("ostg", [0, 1, 2]), ("random", [0])]
    lines = mod.table(tmp_path, specs, pending=False, means=False).splitlines()
    assert lines[0] == (
        "| run | SR@1 | SR@10 | SR@all | Prec | Cov@all | Task prec. (two-stage) | training s | it/s | threads |"
    ), lines
    assert lines[2:] == [
        "| ostg seed 0 | 14.00 | - | - | - | 25.00 | - | 6026 | 1.00 | 1 |",
        "| ostg seed 1 | 9.00 | - | - | - | 26.00 | - | 1453 | 4.13 | 2 |",
        "| random seed 0 | - | - | - | - | - | 14.27 | - | - | - |",
    ], lines
    full = mod.table(tmp_path, specs, pending=False).splitlines()
    assert full[4] == "| **ostg mean ± std (2 seeds)** | 11.50 ± 3.54 | - | - | - | 25.50 ± 0.71 | - |  |  |  |", full


def test_hash_makes_the_docs_tables_without_the_dataset(tmp_path):
    """--hash HASH12 names the dataset by its benchmark hash, so --table and --entries-table --write-doc
    regenerate the docs' tables from the committed records and entries without building the dataset; a run
    needs --dataset, and a hash that is not 12 hex digits is refused."""
    mod = _script()
    root = SCRIPT.parents[2]
    h = "884b629744c4"
    doc = tmp_path / "doc.md"
    doc.write_text(
        f"a\n<!-- reproduce-table {h} -->\nold\n<!-- /reproduce-table -->\nb\n"
        f"<!-- entries-table {h} -->\nold\n<!-- /entries-table -->\n"
    )

    def script(*args):
        return subprocess.run(
            [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=300, cwd=root
        )

    specs = [("ostg", [0, 1, 2]), ("two-stage", [0, 1, 2])]
    r = script("--hash", h, "--methods", "ostg:0,1,2", "two-stage:0,1,2", "--table", "--write-doc", str(doc))
    assert r.returncode == 0, r.stdout + r.stderr
    r = script("--hash", h, "--entries-table", "--write-doc", str(doc))
    assert r.returncode == 0, r.stdout + r.stderr
    assert doc.read_text() == (
        f"a\n<!-- reproduce-table {h} -->\n"
        + mod.table(root / "reproduction" / h, specs, pending=False, means=False)
        + f"<!-- /reproduce-table -->\nb\n<!-- entries-table {h} -->\n"
        + mod.entries_table(root / "benchmark" / "entries", h)
        + "<!-- /entries-table -->\n"
    )
    r = script("--hash", h, "--methods", "ostg:0")
    assert r.returncode != 0 and "running needs --dataset" in r.stderr, r.stderr
    r = script("--hash", "884b", "--methods", "ostg:0", "--status")
    assert r.returncode != 0 and "12 hex digits" in r.stderr, r.stderr


def _entries(h):
    """{method slug: entry} of the reproduced entries, and {bracket method: entry}, of one dataset."""
    mod = _script()
    slug = {v: k for k, v in mod.NAMES.items()}
    got = mod.dataset_entries(SCRIPT.parents[2] / "benchmark" / "entries", h)
    return (
        {slug[e["method"]]: e for e in got if e["kind"] == "reproduced"},
        {e["method"]: e for e in got if e["kind"] == "bracket"},
    )


def test_the_docs_reading_of_the_targets_holds_of_the_entries():
    """Each bold statement of docs/baselines.md's reading against the paper's targets is still in the doc
    and still true of the entries of both small datasets (and of the paper's reference entries), so the
    reading cannot drift from the numbers when the entries are regenerated."""
    root = SCRIPT.parents[2]
    doc = (root / "docs" / "baselines.md").read_text()
    reading = doc[doc.index("### Reading against the paper's targets") :]

    def mean(e, k):
        return e["metrics"][k]["mean"]

    def ref(name):
        return json.loads((root / "benchmark" / "entries" / f"reference-{name}.json").read_text())

    learned = ("ostg", "cgn", "cgn-tps", "cgn-plain")
    data = {h: _entries(h) for h in ("4f5c91f8d8be", "884b629744c4")}
    (proc, proc_b), (agd, agd_b) = data["4f5c91f8d8be"], data["884b629744c4"]
    bracket = "bracket: random orientation at the task points"
    for phrase in (
        "**OSTG SR@1 at least 30% and precision at least 25%: not met** on either dataset",
        "**OSTG above `cgn` by 10 coverage points: not met**: above it on both datasets, by less than 10",
        "On\n  the procedural data `cgn` leads OSTG on SR@1 and precision",
        "on AGD the two are within OSTG's seed-to-seed spread on SR@1",
        "and precision: met on the procedural data**; on AGD all on SR@1, and all but `cgn-tps` on precision",
        "**The ablation's coverage rises row by row**",
        "TPS adding more than TGPD",
        "the TPS step and OSTG's lead\n  over Baseline 2 are many times larger",
        "**Two-stage track: the evaluator is above Random on both datasets.**",
        "the evaluator stays below it",
    ):
        assert phrase in reading, f"docs/baselines.md's reading no longer says: {phrase!r}"
    for e, b in data.values():
        o, c = e["ostg"], e["cgn"]
        assert mean(o, "success_rate@1") < 0.30 and mean(o, "precision") < 0.25
        assert 0 < mean(o, "coverage@all") - mean(c, "coverage@all") < 0.10
        cov = [mean(e[n], "coverage@all") for n in ("cgn-plain", "cgn-tps", "ostg")]
        assert cov[0] < cov[1] < cov[2] and cov[1] - cov[0] > cov[2] - cov[1], cov
        assert mean(e["two-stage"], "task_precision") > mean(e["random"], "task_precision")
        assert all(mean(e[n], "success_rate@1") > mean(b[bracket], "success_rate@1") for n in learned)
    assert all(mean(proc[n], "precision") > mean(proc_b[bracket], "precision") for n in learned)
    assert [n for n in learned if mean(agd[n], "precision") <= mean(agd_b[bracket], "precision")] == ["cgn-tps"]
    po, pc = proc["ostg"], proc["cgn"]
    assert mean(pc, "success_rate@1") > mean(po, "success_rate@1") and mean(pc, "precision") > mean(po, "precision")
    ao, ac = agd["ostg"], agd["cgn"]
    assert abs(mean(ao, "success_rate@1") - mean(ac, "success_rate@1")) < ao["metrics"]["success_rate@1"]["std"]
    tps = (
        ref("ablation-cgn-tps")["metrics"]["coverage@all"]["mean"]
        - ref("ablation-cgn")["metrics"]["coverage@all"]["mean"]
    )
    lead = (
        ref("ostg")["metrics"]["coverage@all"]["mean"] - ref("baseline2-cgn-onehot")["metrics"]["coverage@all"]["mean"]
    )
    for e, _ in data.values():
        assert tps > 5 * (mean(e["cgn-tps"], "coverage@all") - mean(e["cgn-plain"], "coverage@all"))
        assert lead > 5 * (mean(e["ostg"], "coverage@all") - mean(e["cgn"], "coverage@all"))
    # AGD: most candidates carry no task, and the evaluator stays below the share that do
    share = json.loads((root / "reproduction" / "884b629744c4" / "random-seed0" / "result-test.json").read_text())[
        "random_expectation"
    ]["labelled_share"]
    assert share < 0.5 and mean(agd["two-stage"], "task_precision") < share, share


def test_the_budgets_reading_holds_of_the_committed_histories():
    """docs/baselines.md says the budget was chosen on the val split because the first reference runs'
    validation curves (OSTG and cgn, seed 0, procedural) still improved at the last step: in their
    committed histories the last validation's precision and coverage are above, and its loss below, those
    at step 3000, and the validation set is the dataset's val split."""
    root = SCRIPT.parents[2]
    doc = (root / "docs" / "baselines.md").read_text()
    assert (
        "**How 6000 was chosen: on the val split.**" in doc and "**The first reference runs' curves still rose" in doc
    )
    for name in ("ostg", "cgn"):
        h = json.loads((root / "reproduction" / "4f5c91f8d8be" / f"{name}-seed0" / f"{name}.history.json").read_text())
        assert h["validation"]["how"] == "the dataset's val split" and h["train_config"]["steps"] == 6000
        val = {r["step"]: r for r in h["val"]}
        mid, last = val[3000], val[max(val)]
        assert max(val) == 6000
        assert last["precision"] > mid["precision"] and last["coverage@all"] > mid["coverage@all"], (name, mid, last)
        assert last["loss"] < mid["loss"], (name, mid, last)
