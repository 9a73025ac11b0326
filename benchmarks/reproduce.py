"""Reproduce the paper's Table 3 methods on a sixdtg dataset and record ``reproduced`` leaderboard entries.

Runs ``sixdtg baseline NAME`` for each method and seed (train on the train split with the documented
default budget, predict the test split, score), then writes one entry per method into the entries folder
with the mean and standard deviation over the seeds, the per-task breakdown, the exact command, the
seeds, the hardware and the training and prediction times.

Usage:
  python benchmarks/reproduce.py --dataset out/dataset --dataset-name "procedural small (configs/small.json)" \\
      --methods random:0,1,2 two-stage:0 cgn:0 ostg:0 [--runs runs/repro] [--entries benchmark/entries]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from sixdtg import __version__
from sixdtg import format as fmt
from sixdtg.benchmark.leaderboard import check_entry, entries_dir

PAPER = "Task-Oriented 6-DoF Grasp Pose Detection in Clutters (Table 3); reproduced with sixdtg"
NAMES = {"random": "Random (two-stage)", "two-stage": "Baseline 1: two-stage TaskGrasp-style evaluator",
         "cgn": "Baseline 2: Contact-GraspNet-style + one-hots", "ostg": "OSTG"}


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
    return f"{c['steps']} steps, batch {c['batch_size']}, {c['n_points']} points, Adam {c['lr']:g}" + (", tiny" if c["tiny"] else "")


def run(name: str, seed: int, dataset: str, runs: Path, extra: list[str], reuse: bool = False) -> tuple[dict, dict, list[str]]:
    out = runs / f"{name}-seed{seed}"
    out.mkdir(parents=True, exist_ok=True)
    if name == "random":
        cmd = ["sixdtg", "baseline", "random", "--dataset", dataset, "--seed", str(seed), "--out",
               str(out / "predictions-test.h5"), "--result", str(out / "result-test.json")]
    else:
        cmd = ["sixdtg", "baseline", name, "--dataset", dataset, "--seed", str(seed), "--out-dir", str(out), "--no-progress",
               *extra]
    done = out / "wall.json"
    if reuse and done.exists() and (out / "result-test.json").exists():  # a finished run of this command
        wall = json.loads(done.read_text())["wall_seconds"]
    else:
        t0 = time.perf_counter()
        exe = [str(Path(sys.executable).parent / "sixdtg")] + cmd[1:]
        subprocess.run(exe, check=True, stdout=open(out / "log.txt", "w"), stderr=subprocess.STDOUT)
        wall = time.perf_counter() - t0
        done.write_text(json.dumps({"wall_seconds": wall}))
    result = json.loads((out / "result-test.json").read_text())
    info = json.loads((out / "run.json").read_text()) if (out / "run.json").exists() else {}
    info["wall_seconds"] = wall
    return result, info, cmd


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--dataset-name", required=True)
    ap.add_argument("--methods", nargs="+", default=["random:0,1,2", "two-stage:0", "cgn:0", "ostg:0"],
                    help="NAME:SEED,SEED,...")
    ap.add_argument("--runs", type=Path, default=Path("runs/repro"))
    ap.add_argument("--entries", type=Path, default=None)
    ap.add_argument("--extra", default="", help="Extra options for the learned baselines (quoted).")
    ap.add_argument("--note", default="", help="Appended to every entry's note.")
    ap.add_argument("--reuse", action="store_true", help="Reuse finished runs (same folder) instead of rerunning them.")
    args = ap.parse_args()
    os.environ.setdefault("PYTHONHASHSEED", "0")
    entries = args.entries or entries_dir()
    hw = f"{_cpu()}, {os.cpu_count()} cores, CPU only (torch {__import__('torch').__version__})"
    summary = []
    for spec in args.methods:
        name, seeds = spec.split(":")
        seeds = [int(s) for s in seeds.split(",")]
        results, infos, cmds = [], [], []
        for s in seeds:
            r, info, cmd = run(name, s, args.dataset, args.runs / Path(args.dataset).name, shlex.split(args.extra),
                               args.reuse)
            results.append(r)
            infos.append(info)
            cmds.append(cmd)
            print(f"{name} seed {s}: " + ", ".join(f"{k} {100 * v['mean']:.2f}" for k, v in r["metrics"].items()), flush=True)
        metrics = {}
        for k in results[0]["metrics"]:
            v = np.array([r["metrics"][k]["mean"] for r in results])
            metrics[k] = {"mean": float(v.mean())} | ({"std": float(v.std(ddof=1))} if len(v) > 1 else {})
        per_task = {}
        for task in results[0]["breakdowns"]["task"]:
            per_task[task] = {k: float(np.mean([r["breakdowns"]["task"][task][k] for r in results]))
                              for k in results[0]["breakdowns"]["task"][task]}
        command = shlex.join(cmds[0]).replace(f"--seed {seeds[0]}", "--seed SEED").replace(f"seed{seeds[0]}", "seedSEED")
        train_s = [i["train"]["seconds"] for i in infos if i.get("train")]
        pred_s = [i["predict"]["seconds"] for i in infos if i.get("predict")]
        e = {"format": fmt.ENTRY_FORMAT, "format_version": fmt.ENTRY_VERSION, "method": NAMES[name], "paper": PAPER,
             "code": "sixdtg " + ("baseline " + name), "dataset": {"name": args.dataset_name, "hash": results[0]["dataset_hash"]},
             "scorer_version": results[0]["scorer_version"], "split": results[0]["split"], "metrics": metrics,
             "breakdowns": {"task": per_task}, "kind": "reproduced", "verification": "verified",
             "command": command, "seeds": seeds, "hardware": hw, "toolkit_version": __version__,
             "train_seconds": train_s, "predict_seconds": pred_s,
             "wall_seconds": [None if i["wall_seconds"] is None else round(i["wall_seconds"], 1) for i in infos],
             "budget": "no training" if name == "random" else _budget(infos[0]["train"]),
             "note": args.note}
        check_entry(e)
        slug = f"reproduced-{name}-{results[0]['dataset_hash'][:12]}-{results[0]['split']}.json"
        path = Path(entries) / slug
        path.write_text(json.dumps(e, indent=1) + "\n")
        summary.append((name, metrics))
        print(f"entry written to {path}", flush=True)
    print(json.dumps({n: {k: round(100 * v["mean"], 2) for k, v in m.items()} for n, m in summary}, indent=1))


if __name__ == "__main__":
    main()
