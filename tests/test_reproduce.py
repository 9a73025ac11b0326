"""scripts/perf/reproduce.py, the maker of the reproduced entries: runs into RUNS/HASH12/NAME-seedS, a
status listing, an entry from finished runs read back, and a refusal to average seeds trained with
different options (tiny networks, a few steps)."""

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
    dataset, procedural first."""
    root = SCRIPT.parents[2]
    doc = (root / "docs" / "baselines.md").read_text()
    blocks = re.findall(rf"<!-- {block} ([0-9a-f]{{12}}) -->\n(.*?)<!-- /{block} -->", doc, flags=re.S)
    assert [h for h, _ in blocks] == ["4f5c91f8d8be", "884b629744c4"], f"docs/baselines.md: a {block} block is missing"
    return root, doc, blocks


def _reproduce(dataset, runs, *args):
    return subprocess.run([sys.executable, str(SCRIPT), "--dataset", str(dataset), "--dataset-name", "probe",
                           "--runs", str(runs), *args], capture_output=True, text=True, timeout=600)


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
    assert (folder / "ostg-seed0" / "result-test.json").is_file() and not list(entries.iterdir()), "--runs-only: no entry"
    st = _reproduce(small_dataset, runs, "--methods", "ostg:0", "--status")
    assert "ostg seed 0: done (3 steps" in st.stdout and "success_rate@1" in st.stdout, st.stdout
    # the finished run is read back, not run again: its result and wall time stay
    before = (folder / "ostg-seed0" / "wall.json").read_text()
    r = _reproduce(small_dataset, runs, "--methods", "ostg:0", "--reuse", "--entries", str(entries), "--extra", "--steps 3",
                   "--hardware", "probe machines", "--note", "probe note.")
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
    sr1 = [json.loads((folder / f"ostg-seed{s}" / "result-test.json").read_text())["metrics"]["success_rate@1"]["mean"]
           for s in (0, 1)]
    rows = {line.split(" | ")[0].strip("| *"): line.split(" | ")[1] for line in t.stdout.splitlines()
            if line.startswith("| ostg") or line.startswith("| **ostg")}
    assert rows["ostg seed 0"] == f"{100 * sr1[0]:.2f}" and rows["ostg seed 1"] == f"{100 * sr1[1]:.2f}", t.stdout
    assert rows["ostg mean ± std (2 seeds)"].startswith(f"{100 * ((sr1[0] + sr1[1]) / 2):.2f} ± "), t.stdout
    assert "- ostg seed 2: not started" in t.stdout
    r = _reproduce(small_dataset, runs, "--methods", "ostg:0,1", "--reuse", "--entries", str(entries))
    assert r.returncode != 0 and "different options" in r.stderr and '"steps": 3' in r.stderr and '"steps": 4' in r.stderr
    bad = _reproduce(small_dataset, runs, "--methods", "nonsense:0", "--status")
    assert bad.returncode != 0 and "NAME:SEED" in bad.stderr


def test_the_docs_tables_of_reference_runs_are_the_committed_records():
    """docs/baselines.md's tables of the runs at the reference budget (one per dataset) are what --table makes
    of the records in reproduction/HASH12 (so a new run's numbers cannot be left out of, or misquoted in,
    the docs)."""
    root, doc, blocks = _doc_blocks("reproduce-table")
    mod = _script()
    cmd = re.search(r"--methods ((?:[a-z-]+:[0-9,]+\s+)+)--table", doc)
    assert cmd, "docs/baselines.md: the --table command above the tables is missing"
    specs = [(n, [int(s) for s in seeds.split(",")]) for n, _, seeds in (x.partition(":") for x in cmd.group(1).split())]
    for h, got in blocks:
        want = mod.table(root / "reproduction" / h, specs, pending=False)
        assert got == want, f"docs/baselines.md's run table for {h} differs from the records; regenerate it with --table"
    assert blocks[0][1].count("\n") > 4, "the records of the finished reference runs are missing"


def test_the_docs_tables_of_reference_entries_are_the_committed_entries():
    """docs/baselines.md's tables of the reproduced and bracket entries (one per dataset) are what
    --entries-table makes of benchmark/entries, so the numbers the docs quote are the entries' own."""
    root, _, blocks = _doc_blocks("entries-table")
    mod = _script()
    for h, got in blocks:
        want = mod.entries_table(root / "benchmark" / "entries", h)
        assert got == want, f"docs/baselines.md's entries table for {h} differs from benchmark/entries; regenerate it"
        assert "| OSTG | 0, 1, 2 |" in got and "| bracket: random orientation at the task points |" in got, got


def test_entries_table_orders_tracks_and_shows_spread(tmp_path):
    """Two-stage rows first, then one-stage methods, then brackets; mean ± std only where the entry has a std;
    other datasets' entries and other kinds are left out."""
    mod = _script()

    def put(name, kind, track, method, metrics, h="aaaaaaaaaaaa", seeds=None):
        e = {"format": "sixdtg-leaderboard-entry", "format_version": 2, "method": method, "paper": "probe",
             "code": "probe", "command": "probe", "dataset": {"name": "probe", "hash": h + "0" * 52},
             "scorer_version": "2.0", "split": "test", "track": track, "uses_gt_grasps": track == "two-stage",
             "metrics": metrics, "kind": kind, "verification": "verified", "seeds": seeds}
        (tmp_path / f"{name}-{h}-test.json").write_text(json.dumps(e))

    put("bracket-floor", "bracket", "one-stage", "bracket: floor", {"success_rate@1": {"mean": 0.001}})
    put("reproduced-ostg", "reproduced", "one-stage", mod.NAMES["ostg"],
        {"success_rate@1": {"mean": 0.1164, "std": 0.0259}, "coverage@all": {"mean": 0.25}}, seeds=[0, 1, 2])
    put("reproduced-random", "reproduced", "two-stage", mod.NAMES["random"], {"task_precision": {"mean": 0.1427}},
        seeds=[0])
    put("reproduced-cgn", "reproduced", "one-stage", mod.NAMES["cgn"], {"success_rate@1": {"mean": 0.5}},
        h="bbbbbbbbbbbb")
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
    before = ("intro\n<!-- reproduce-table aaaaaaaaaaaa -->\nold a\n<!-- /reproduce-table -->\nmiddle\n"
              "<!-- reproduce-table bbbbbbbbbbbb -->\nold b\n<!-- /reproduce-table -->\nend\n")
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
    log.write_text(f'train ostg: step 500/6000\n  File "{work}/.venv/bin/sixdtg", line 6\n'
                   f"{base}/lib/python3.11/multiprocessing/resource_tracker.py:254: UserWarning\n"
                   f"ImportError: cannot import name 'x' ({work}/sixdtg/fileio.py)\n")
    mod.scrub_log(log)
    text = log.read_text()
    assert str(work) not in text and base + "/" not in text, text
    assert text == ('train ostg: step 500/6000\n  File ".venv/bin/sixdtg", line 6\n'
                    "PYTHON/lib/python3.11/multiprocessing/resource_tracker.py:254: UserWarning\n"
                    "ImportError: cannot import name 'x' (sixdtg/fileio.py)\n")
    mod.scrub_log(work / "missing.txt")  # no log (a run that failed to start): nothing to do
    assert not (work / "missing.txt").exists()


def test_committed_run_logs_name_no_machine_folders():
    """The logs committed in reproduction/ carry no absolute path of the machine that made them."""
    root = SCRIPT.parents[2]
    bad = re.compile(r'(?:^|[\s"\'(])/(?:root|home|work|tmp|usr|opt|Users)/')
    found = [f"{p.relative_to(root)}:{i}" for p in sorted((root / "reproduction").rglob("log.txt"))
             for i, line in enumerate(p.read_text(encoding="utf-8", errors="replace").splitlines(), 1)
             if bad.search(line)]
    assert not found, f"absolute paths in committed run logs (scrub them with reproduce.py's scrub_log): {found[:5]}"


def test_the_docs_three_seed_summaries_are_the_entries_numbers():
    """The targets' three-seed table and the two-stage table's 3-seed row in docs/baselines.md quote the
    procedural entries (mean ± std over seeds): they are checked here, not trusted as typed."""
    root = SCRIPT.parents[2]
    doc = (root / "docs" / "baselines.md").read_text()
    entries = root / "benchmark" / "entries"

    def cell(e, k):
        m = e["metrics"][k]
        return f"{100 * m['mean']:.2f} ± {100 * m['std']:.2f}"

    def entry(slug):
        return json.loads((entries / f"reproduced-{slug}-4f5c91f8d8be-test.json").read_text())

    table = re.search(r"\| method \| SR@1 \| Prec \| Cov@all \|\n\|---\|---\|---\|---\|\n((?:\|.*\n)+)", doc)
    assert table, "docs/baselines.md: the targets' three-seed table is missing"
    seen = set()
    for row in table.group(1).splitlines():
        cells = [c.strip() for c in row.strip("|").split("|")]
        slug = "ostg" if cells[0].startswith("OSTG") else (re.search(r"\(`([a-z-]+)`\)", cells[0]) or [None, None])[1]
        if slug is None:
            continue
        e = entry(slug)
        assert cells[1:4] == [cell(e, "success_rate@1"), cell(e, "precision"), cell(e, "coverage@all")], row
        seen.add(slug)
    assert seen == {"ostg", "cgn", "cgn-tps", "cgn-plain"}, seen
    two = re.search(r"\| evaluator, 6000 steps, 3 seeds \(mean ± std\) \|(.*)\|\n", doc)
    assert two, "docs/baselines.md: the two-stage evaluator's 3-seed row is missing"
    e = entry("two-stage")
    assert [c.strip() for c in two.group(1).split("|")] == [
        cell(e, k) for k in ("task_precision", "task_precision_macro", "task_accuracy", "task_recall")]
