"""Benchmark of the one-stage scorer on a maximum-size submission: every triplet of a split with
``--grasps`` (1000, the cap) predictions each.

Usage:  python scripts/perf/bench_score.py --dataset D [--split test] [--grasps 1000] [--triplets N] [--workers 2]

For each triplet the predictions are ground-truth grasps perturbed by about 2 cm / 20 deg (so matching
and coverage do real work), at the triplet's real ground-truth set size. It reports the scoring time
(validation included), the throughput in grasps per second, the time extrapolated to the paper-scale
test split (6841 triplets x 1000 grasps, linear in the number of grasps), the CPU time of the workers
against the wall time (both cores busy: utilisation near 1.0), and peak memory, as one JSON line.

Target: a maximum-size paper-scale submission scores in <= 60 s on 2 cores, both cores busy
whatever the triplet count.

``--predictions FILE`` keeps the submission and reuses it, so that a before/after pair scores the same
file (check out the old commit in a worktree and run this script with ``PYTHONPATH`` pointing at it).

The scorer runs its pair tests in the compiled kernels (numba, the ``fast`` extra) for a file this
size; ``SIXDTG_KERNELS=numpy`` measures the numpy path instead. Both give the same metrics.

Measured on the 2-core development machine with both cores free (training runs stopped with SIGSTOP
for the measurement), same files, identical metrics (docs/benchmark.md, "Performance"):

* procedural default (configs/small.json), 948 test triplets x 1000 grasps (65 MB): numpy path 5.19 s,
  kernels 3.37 s.
* paper-scale build (configs/paper.json, 4391 scenes), its whole test split, 17017 triplets x 1000
  grasps (1.17 GB): numpy path 75.1 s (134.7 worker CPU s), kernels 33.4 and 34.4 s (54.2 and 55.5
  worker CPU s; parent 5.8 to 6.0 CPU s; cores_busy 1.8). Target: 60 s.
* Before the forked workers' BLAS pool was limited to one thread, the numpy path took 200.5 s on the
  paper-scale file unless OPENBLAS_NUM_THREADS=1 was set by hand.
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
from sixdtg.benchmark.scorer import score
from sixdtg.benchmark.truth import GroundTruth, dataset_hash, ground_truth
from sixdtg.dataset import open_dataset

PAPER_TEST_TRIPLETS = 6841


def make_submission(ds, split: str, n_triplets: int | None, grasps: int, path: Path, seed: int = 0) -> dict:
    """Write the benchmark's submission; returns its statistics."""
    ctx = GroundTruth(ds)
    all_idx = ds.split_indices(split)
    idx = all_idx[:n_triplets] if n_triplets is not None else all_idx
    rng = np.random.default_rng(seed)
    T, S, n_gt = [], [], []
    for i in idx:
        gt, _ = ground_truth(ctx, int(i))
        n_gt.append(len(gt))
        base = gt[rng.integers(0, len(gt), grasps)] if len(gt) else np.tile(np.eye(4), (grasps, 1, 1))
        R = Rotation.from_rotvec(rng.normal(size=(grasps, 3)) * np.deg2rad(20)).as_matrix()
        P = base.copy()
        P[:, :3, :3] = R @ base[:, :3, :3]
        P[:, :3, 3] += rng.normal(scale=0.02, size=(grasps, 3))
        T.append(P)
        S.append(rng.random(grasps))
    rest = all_idx[len(idx) :]  # the rest of the split gets no grasps, so the file is a complete submission
    ids = [ds.ids[i] for i in idx] + [ds.ids[i] for i in rest]
    T += [np.zeros((0, 4, 4))] * len(rest)
    S += [np.zeros(0)] * len(rest)
    write_predictions(
        path, triplet_ids=ids, transforms=T, scores=S, dataset_hash=dataset_hash(ds), split=split, method="bench"
    )
    return {
        "triplets_with_grasps": len(idx),
        "split_triplets": len(ids),
        "grasps_per_triplet": grasps,
        "gt_per_triplet_mean": float(np.mean(n_gt)) if n_gt else 0.0,
        "gt_per_triplet_max": int(np.max(n_gt)) if n_gt else 0,
        "file_mib": round(path.stat().st_size / 2**20, 1),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True, type=Path)
    ap.add_argument("--split", default="test")
    ap.add_argument("--triplets", type=int, default=None, help="Triplets with grasps [default: all of the split].")
    ap.add_argument("--grasps", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--predictions",
        type=Path,
        default=None,
        help="Keep the submission here and reuse it when it exists (so that a before/after pair "
        "scores the same file) [default: a temporary file].",
    )
    args = ap.parse_args()
    ds = open_dataset(args.dataset)
    path = args.predictions or Path(tempfile.mkdtemp()) / "bench_predictions.h5"
    stats_path = path.with_name(path.name + ".json")
    if args.predictions is not None and path.exists() and stats_path.exists():
        stats = json.loads(stats_path.read_text())
    else:
        stats = make_submission(ds, args.split, args.triplets, args.grasps, path)
        if args.predictions is not None:
            stats_path.write_text(json.dumps(stats))
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    self0 = resource.getrusage(resource.RUSAGE_SELF)
    kids0 = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    r = score(path, ds, workers=args.workers)
    dt = time.perf_counter() - t0
    self1 = resource.getrusage(resource.RUSAGE_SELF)
    kids1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu_kids = (kids1.ru_utime + kids1.ru_stime) - (kids0.ru_utime + kids0.ru_stime)
    cpu_self = (self1.ru_utime + self1.ru_stime) - (self0.ru_utime + self0.ru_stime)
    n = stats["triplets_with_grasps"] * args.grasps
    with open("/proc/loadavg") as fh:
        load = fh.read().split()[:3]
    print(
        json.dumps(
            {
                **stats,
                "workers": args.workers,
                "score_seconds": round(dt, 2),
                "grasps_per_second": round(n / dt),
                "extrapolated_paper_scale_seconds": round(PAPER_TEST_TRIPLETS * args.grasps / (n / dt), 1),
                "worker_cpu_seconds": round(cpu_kids, 2),
                "parent_cpu_seconds": round(cpu_self, 2),
                "cores_busy": round((cpu_kids + cpu_self) / dt, 2),
                "load_average": load,
                "peak_rss_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
                "peak_rss_mib_before_scoring": round(rss0 / 1024),
                "peak_rss_mib_worker": round(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024),
                "success_rate@1": r["metrics"]["success_rate@1"]["mean"],
                "precision": r["metrics"]["precision"]["mean"],
            }
        )
    )


if __name__ == "__main__":
    main()
