"""Benchmark of the scorer at paper scale: 6841 triplets with 100 predicted grasps each.

Usage:  python benchmarks/bench_score.py --dataset D [--triplets 6841] [--grasps 100]

The submission takes the first ``--triplets`` test triplets of the dataset (their real ground-truth set
sizes) and, for each, ``--grasps`` predictions: ground-truth grasps perturbed by up to 4 cm / 40 deg,
padded with random poses near the target. It reports the scoring time and peak memory (one JSON line).
Target (issue 5): <= 10 s and < 1 GB on this 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import resource
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from sixdtg.benchmark import write_predictions
from sixdtg.benchmark.scorer import ScoringContext, ground_truth, score
from sixdtg.dataset import open_dataset


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True, type=Path)
    ap.add_argument("--triplets", type=int, default=6841)
    ap.add_argument("--grasps", type=int, default=100)
    args = ap.parse_args()
    ds = open_dataset(args.dataset)
    ctx = ScoringContext(ds)
    idx = ds.split_indices("test")[: args.triplets]
    rng = np.random.default_rng(0)
    T, S, n_gt = [], [], []
    for i in idx:
        gt, _ = ground_truth(ctx, int(i))
        n_gt.append(len(gt))
        base = gt[rng.integers(0, len(gt), args.grasps)] if len(gt) else np.tile(np.eye(4), (args.grasps, 1, 1))
        R = Rotation.from_rotvec(rng.normal(size=(args.grasps, 3)) * np.deg2rad(20)).as_matrix()
        P = base.copy()
        P[:, :3, :3] = R @ base[:, :3, :3]
        P[:, :3, 3] += rng.normal(scale=0.02, size=(args.grasps, 3))
        T.append(P)
        S.append(rng.random(args.grasps))
    # the rest of the split gets no grasps, so the file is a complete submission
    rest = ds.split_indices("test")[args.triplets:]
    ids = [ds.ids[i] for i in idx] + [ds.ids[i] for i in rest]
    T += [np.zeros((0, 4, 4))] * len(rest)
    S += [np.zeros(0)] * len(rest)
    path = Path(tempfile.mkdtemp()) / "bench_predictions.h5"
    write_predictions(path, triplet_ids=ids, transforms=T, scores=S, dataset_hash=ds.content_hash, split="test", method="bench")
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    r = score(path, ds)
    dt = time.perf_counter() - t0
    print(json.dumps({
        "triplets_with_grasps": len(idx), "grasps_per_triplet": args.grasps, "split_triplets": len(ids),
        "gt_per_triplet_mean": float(np.mean(n_gt)), "gt_per_triplet_max": int(np.max(n_gt)),
        "score_seconds": round(dt, 2), "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
        "peak_rss_mib_before_scoring": round(rss0 / 1024),
        "peak_rss_mib_worker": round(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024),
        "success_rate@all": r["metrics"]["success_rate@all"]["mean"], "file_mib": round(path.stat().st_size / 2**20, 1),
    }))


if __name__ == "__main__":
    main()
