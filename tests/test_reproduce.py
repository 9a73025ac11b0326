"""scripts/perf/reproduce.py, the maker of the reproduced entries: runs into RUNS/HASH12/NAME-seedS, a
status listing, an entry from finished runs read back, and a refusal to average seeds trained with
different options (tiny networks, a few steps)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("torch", reason="install sixdtg[baselines] (torch) to run the reproduction script")

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "perf" / "reproduce.py"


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
    r = _reproduce(small_dataset, runs, "--methods", "ostg:0", "--reuse", "--entries", str(entries), "--extra", "--steps 3")
    assert r.returncode == 0, r.stdout + r.stderr
    assert (folder / "ostg-seed0" / "wall.json").read_text() == before
    (e,) = [json.loads(p.read_text()) for p in entries.iterdir()]
    assert e["kind"] == "reproduced" and e["seeds"] == [0] and e["budget"].startswith("3 steps, batch 4, 256 points")
    assert "--seed SEED" in e["command"]
    result = json.loads((folder / "ostg-seed0" / "result-test.json").read_text())
    assert e["metrics"]["success_rate@1"]["mean"] == pytest.approx(result["metrics"]["success_rate@1"]["mean"])
    # a second seed of another budget: the entry would average two budgets, so the script stops and says why
    r = _reproduce(small_dataset, runs, "--methods", "ostg:1", "--runs-only", "--extra", f"--steps 4 {tiny}")
    assert r.returncode == 0, r.stdout + r.stderr
    r = _reproduce(small_dataset, runs, "--methods", "ostg:0,1", "--reuse", "--entries", str(entries))
    assert r.returncode != 0 and "different options" in r.stderr and '"steps": 3' in r.stderr and '"steps": 4' in r.stderr
    bad = _reproduce(small_dataset, runs, "--methods", "nonsense:0", "--status")
    assert bad.returncode != 0 and "NAME:SEED" in bad.stderr
