"""How many task points a one-stage model has to work with, and its precision over its top k grasps.

A one-stage baseline predicts one grasp per cloud point and submits its 100 most confident. When the
target's task points in the subsampled cloud number fewer than 100, most of those grasps come from other
points, which bounds the precision over 100 grasps. This script measures on the validation triplets
(never the test split): the number of task points per cloud, the share of task points among the points
a model with point selection (OSTG) keeps, and the precision and SR@1 over the top k predictions of a
trained checkpoint, for several k.

Usage:
  python scripts/perf/precision_at_k.py --dataset out/dataset --checkpoint RUN/ostg.pt [--checkpoint RUN2/cgn.pt] \\
      [--triplets 120] [--k 1 10 30 100]
"""

from __future__ import annotations

import argparse
import json

import numpy as np


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--checkpoint", action="append", required=True, help="A one-stage checkpoint (repeatable).")
    ap.add_argument("--triplets", type=int, default=120, help="Validation triplets, evenly spaced over the split.")
    ap.add_argument("--k", type=int, nargs="+", default=[1, 10, 30, 100])
    args = ap.parse_args()

    from sixdtg.baselines.ostg import OSTG
    from sixdtg.baselines.registry import load_model, method
    from sixdtg.baselines.validation import validation_split
    from sixdtg.benchmark import metrics as M
    from sixdtg.benchmark.truth import GroundTruth, ground_truth_object_frame
    from sixdtg.dataset import open_dataset
    from sixdtg.torch import TripletDataset, collate, torch

    ds = open_dataset(args.dataset)
    _, val, how = validation_split(ds)
    idx = val[np.unique(np.linspace(0, len(val) - 1, min(args.triplets, len(val))).round().astype(int))]
    ctx = GroundTruth(ds)
    truth = [ground_truth_object_frame(ctx, int(i)) for i in idx]
    top = max(args.k)
    report = {"dataset_hash": ds.benchmark_hash, "validation": how, "triplets": len(idx), "models": {}}
    for path in args.checkpoint:
        model, ck = load_model(path)
        m = method(ck["method"])
        if m.plan is None:
            raise SystemExit(f"{path}: a {m.name} checkpoint; this script measures the one-stage models")
        cfg = ck["train_config"]
        data = TripletDataset(
            args.dataset, n_points=cfg["n_points"], seed=cfg["seed"], index=idx, plan=m.plan(model.cfg)
        )
        n_task, prec, sr1, kept = [], {k: [] for k in args.k}, {k: [] for k in args.k}, []
        with torch.no_grad():
            for j in range(len(data)):
                b = collate([data[j]])
                g, s = m.predict_one(model, b, top, seed=cfg["seed"])
                gt, pts, T_oc = truth[j]
                is_task = b["taskness"][0] > 0.5
                n_task.append(int(is_task.sum()))
                if isinstance(model, OSTG):  # task-oriented point selection: the share of task points it keeps
                    o = model(b["points"], b["category_onehot"], b["task_onehot"], plan=b.get("plan"))
                    kept.append(float(is_task[o["i3"][0]].float().mean()))
                g, s = T_oc @ g.double().numpy(), s.double().numpy()
                for k in args.k:
                    r = M.triplet_metrics(g[:k], s[:k], gt, pts)
                    sr1[k].append(r["success_rate@1"])
                    if r["precision"] is not None:
                        prec[k].append(r["precision"])
        n_task = np.array(n_task)
        row = {
            "method": m.name,
            "n_points": cfg["n_points"],
            "task_points": {
                "median": float(np.median(n_task)),
                "mean": float(n_task.mean()),
                f"share_below_{top}": float(np.mean(n_task < top)),
            },
            "task_point_share": {
                "cloud": float(np.mean(n_task) / cfg["n_points"]),
                "selected": float(np.mean(kept)) if kept else None,
            },
            "precision_at_k": {str(k): float(np.mean(v)) if v else None for k, v in prec.items()},
            "success_rate@1": float(np.mean(sr1[args.k[0]])),
        }
        report["models"][path] = row
        print(
            f"{m.name} ({path}): task points per {cfg['n_points']}-point cloud median {row['task_points']['median']:.0f}, "
            f"mean {row['task_points']['mean']:.1f}, {100 * row['task_points'][f'share_below_{top}']:.0f}% of clouds "
            f"below {top}; "
            + (
                f"{100 * row['task_point_share']['selected']:.1f}% of the selected points are task points "
                f"({100 * row['task_point_share']['cloud']:.1f}% of the cloud); "
                if kept
                else ""
            )
            + f"SR@1 {100 * row['success_rate@1']:.1f}%; precision over the top k: "
            + ", ".join(f"k={k} {100 * v:.1f}%" for k, v in row["precision_at_k"].items() if v is not None),
            flush=True,
        )
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
