"""Throughput of the physical verdict (sixdtg.verdict) and the share of a dataset's ground truth it passes.

Usage:  python scripts/perf/bench_verdict.py --dataset D [--split test] [--scenes N] [--numpy]

Every scene-level grasp of the split's scenes (each object's collision-free stable grasps, task grasps
among them) is judged against the scene's meshes (objects, lift cubes, table: the scorer's own,
:func:`sixdtg.benchmark.physical.scene_meshes`) with its own object as the target, in one process. It
reports verdicts per second (the compiled path unless ``--numpy``; the scene meshes' set-up included),
the share that passes (a) to (c) at mu 0.8 overall, per category and per failure reason, and the share
of the task grasps whose contacts lie on their task's region (d), as one JSON line. Nothing is written.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter

import numpy as np

from sixdtg import verdict as V
from sixdtg.benchmark.physical import scene_meshes
from sixdtg.benchmark.truth import GroundTruth
from sixdtg.dataset import open_dataset
from sixdtg.vocab import has_task, vocabulary


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--split", default="test")
    ap.add_argument("--scenes", type=int, default=None, help="only the first N scenes of the split")
    ap.add_argument("--numpy", action="store_true", help="the numpy reference instead of the compiled path")
    args = ap.parse_args(argv)
    ds = open_dataset(args.dataset)
    gt = GroundTruth(ds)
    voc = vocabulary()
    idx = ds.split_indices(args.split)
    scenes = sorted({int(s) for s in np.asarray(ds.table["scene_index"])[idx]})[: args.scenes]
    n = 0
    seconds = 0.0
    holds, reasons, per_cat = [], Counter(), Counter()
    task_total = task_on = 0
    for s in scenes:
        rows = gt.scene(s)
        t0 = time.perf_counter()
        meshes = scene_meshes(gt, s)
        v = V.judge_many(
            meshes,
            rows["grasp_pose"].astype(np.float64),
            rows["grasp_object"].astype(np.int64),
            compiled=not args.numpy,
        )
        seconds += time.perf_counter() - t0
        n += len(v.reason)
        ok = v.holds(V.MU_SUCCESS)
        holds.append(ok)
        reasons.update(V.REASONS[r] for r in v.reason)
        for k, o in enumerate(rows["asset"]):
            cat = voc.categories[int(gt.reader.assets.arrays["category"][int(o)])]
            sel = rows["grasp_object"] == k
            per_cat[(cat, "n")] += int(sel.sum())
            per_cat[(cat, "ok")] += int(ok[sel].sum())
            mask = rows["grasp_task_mask"][sel]
            points, point_mask = gt.surface_sample(int(o))
            for t in voc.tasks_of(cat):
                tid = voc.task_id(t)
                on_task = has_task(point_mask, tid)
                for g in np.nonzero(sel)[0][has_task(mask, tid) & ok[sel]]:  # the passing task grasps
                    task_total += 1
                    task_on += V.contacts_on_task(
                        rows["grasp_pose"][g].astype(np.float64), v.contacts[g], rows["pose"][k], points, on_task
                    )
    allok = np.concatenate(holds) if holds else np.zeros(0, bool)
    cats = sorted({c for c, _ in per_cat})
    print(
        json.dumps(
            {
                "dataset": str(args.dataset),
                "split": args.split,
                "scenes": len(scenes),
                "verdicts": n,
                "seconds": round(seconds, 2),
                "verdicts_per_s": round(n / max(seconds, 1e-9)),
                "path": "numpy" if args.numpy else "compiled",
                "valid_share_mu_0.8": round(float(allok.mean()), 4) if n else None,
                "valid_share_by_category": {
                    c: round(per_cat[(c, "ok")] / per_cat[(c, "n")], 4) for c in cats if per_cat[(c, "n")]
                },
                "reasons": dict(reasons),
                "task_grasps_judged": task_total,
                "task_grasps_on_their_region": round(task_on / max(1, task_total), 4),
            }
        )
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
