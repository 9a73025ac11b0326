"""Throughput of the physical verdict (sixdtg.verdict) and the share of a dataset's ground truth it passes.

Usage:  python scripts/perf/bench_verdict.py --dataset D [--split test] [--scenes N] [--threads 2] [--numpy]
                                              [--out result.json] [--figure outcomes.png]

Every scene-level grasp of the split's scenes (each object's collision-free stable grasps, task grasps
among them) is judged against the scene's meshes (objects, lift cubes, table: the scorer's own,
:func:`sixdtg.benchmark.physical.scene_meshes`) with its own object as the target, in one process. It
reports verdicts per second (the compiled path unless ``--numpy``, in ``--threads`` threads), with and
without the scenes' set-up (their meshes and broad phase); the share that passes (a) to (c) at mu 0.8
overall, per category and per failure reason; among the grasps that close on their target (pass (a)
and (b)), the share that passes friction, per category; and the share of the passing task grasps whose
contacts lie on their task's region (d). One JSON line, also written to ``--out``.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from collections import Counter
from pathlib import Path

import numpy as np

from sixdtg import verdict as V
from sixdtg.benchmark.physical import scene_meshes
from sixdtg.benchmark.truth import GroundTruth
from sixdtg.dataset import open_dataset
from sixdtg.viz.charts import verdict_chart
from sixdtg.vocab import has_task, vocabulary


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--split", default="test")
    ap.add_argument("--scenes", type=int, default=None, help="only the first N scenes of the split")
    ap.add_argument("--threads", type=int, default=2, help="threads of the compiled path (default 2)")
    ap.add_argument("--numpy", action="store_true", help="the numpy reference instead of the compiled path")
    ap.add_argument("--out", help="also write the JSON here")
    ap.add_argument("--figure", help="also draw the outcomes per category as a PNG here")
    args = ap.parse_args(argv)
    ds = open_dataset(args.dataset)
    gt = GroundTruth(ds)
    idx = ds.split_indices(args.split)
    scenes = sorted({int(s) for s in np.asarray(ds.table["scene_index"])[idx]})[: args.scenes]
    if not args.numpy:  # compile outside the clock
        V.judge_many(scene_meshes(gt, scenes[0]), gt.scene(scenes[0])["grasp_pose"][:2].astype(np.float64), 0)
    counts: dict = {}
    setup = judging = 0.0
    task_total = task_on = 0
    for s in scenes:
        rows = gt.scene(s)
        t0 = time.perf_counter()
        meshes = scene_meshes(gt, s)
        meshes.broad_phase()
        t1 = time.perf_counter()
        T = rows["grasp_pose"].astype(np.float64)
        v = V.judge_many(
            meshes, T, rows["grasp_object"].astype(np.int64), compiled=not args.numpy, threads=args.threads
        )
        t2 = time.perf_counter()
        setup, judging = setup + t1 - t0, judging + t2 - t1
        total, on = count_scene(gt, rows, T, v, counts)
        task_total, task_on = task_total + total, task_on + on
    n = sum(sum(c.values()) for c in counts.values())
    line = json.dumps(report(args, len(scenes), n, setup, judging, counts, task_total, task_on))
    print(line)
    if args.out:
        Path(args.out).write_text(line + "\n")
    if args.figure:
        verdict_chart(json.loads(line), args.figure)
    return 0


def count_scene(gt: GroundTruth, rows: dict, T: np.ndarray, v: V.Verdicts, counts: dict) -> tuple[int, int]:
    """Add a scene's verdicts to ``counts`` ({category: Counter of reasons}); returns how many passing task
    grasps were checked against their task region and how many lie on it."""
    voc = vocabulary()
    ok = v.holds(V.MU_SUCCESS)
    total = on = 0
    for k, o in enumerate(rows["asset"]):
        cat = voc.categories[int(gt.reader.assets.arrays["category"][int(o)])]
        sel = rows["grasp_object"] == k
        counts.setdefault(cat, Counter()).update(V.REASONS[r] for r in v.reason[sel])
        mask = rows["grasp_task_mask"][sel]
        points, point_mask = gt.surface_sample(int(o))
        for t in voc.tasks_of(cat):
            g = np.nonzero(sel)[0][has_task(mask, voc.task_id(t)) & ok[sel]]  # the passing task grasps
            if len(g):
                hits = V.task_hits(T[g], v.contacts[g], rows["pose"][k], points, has_task(point_mask, voc.task_id(t)))
                total, on = total + len(g), on + int(hits.sum())
    return total, on


def report(args, n_scenes: int, n: int, setup: float, judging: float, counts: dict, task_total: int, task_on: int):
    """The JSON report (see the module)."""
    allc = sum(counts.values(), Counter())

    def closing_pass(c: Counter) -> float | None:
        closed = c["ok"] + c["friction"]
        return round(c["ok"] / closed, 4) if closed else None

    return {
        "dataset": str(args.dataset),
        "split": args.split,
        "scenes": n_scenes,
        "verdicts": n,
        "path": "numpy" if args.numpy else f"compiled, {args.threads} threads",
        "cpu": platform.processor() or platform.machine(),
        "seconds_setup": round(setup, 2),
        "seconds_judging": round(judging, 2),
        "verdicts_per_s": round(n / max(setup + judging, 1e-9)),
        "verdicts_per_s_judging": round(n / max(judging, 1e-9)),
        "valid_share_mu_0.8": round(allc["ok"] / n, 4) if n else None,
        "friction_pass_of_closing": closing_pass(allc),
        "by_category": {
            c: {"grasps": sum(x.values()), "reasons": dict(x), "friction_pass_of_closing": closing_pass(x)}
            for c, x in sorted(counts.items())
        },
        "reasons": dict(allc),
        "task_grasps_judged": task_total,
        "task_grasps_on_their_region": round(task_on / max(1, task_total), 4),
    }


if __name__ == "__main__":
    raise SystemExit(main())
