"""Benchmark of the learned baselines on this machine: training iterations per second and inference
seconds per triplet (the whole per-triplet prediction: network and selection; two-stage: scoring every
stable grasp of the target).

Usage:  python scripts/perf/bench_baselines.py --dataset D [--methods ostg cgn two-stage] [--steps 20]
        [--triplets 30] [--device cpu|cuda] [--batch-size 4] [--workers N] [--threads N] [--amp/--no-amp]
Training it/s counts the steps only: the loader workers' start (``startup_seconds``, a few seconds for
spawned processes) is reported apart, and validation is off. Inference items carry their PointNet++
neighbourhoods, as ``predict`` loads them.
Targets: OSTG inference <= 0.35 s per triplet on this CPU; training 5x the 0.73 (OSTG) and 1.59
(cgn) it/s of the first version at batch 4 and 2048 points.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from sixdtg.baselines.registry import load_model, method
from sixdtg.baselines.runtime import to_device
from sixdtg.baselines.train import TrainConfig, train
from sixdtg.torch import TripletDataset, collate, torch


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True, type=Path)
    ap.add_argument("--methods", nargs="+", default=["ostg", "cgn", "two-stage"])
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--triplets", type=int, default=30)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--batch-size", type=int, default=None, help="default: 4 on cpu, 32 on cuda")
    ap.add_argument("--n-points", type=int, default=2048)
    ap.add_argument("--workers", type=int, default=None, help="data loader workers (default: the training default)")
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's, one per core)")
    ap.add_argument("--amp", action=argparse.BooleanOptionalAction, default=None, help="default: on for cuda")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    for name in args.methods:
        ck = Path(tempfile.mkdtemp()) / f"{name}.pt"
        cfg = TrainConfig.for_device(
            args.device,
            method=name,
            steps=args.steps,
            batch_size=args.batch_size,
            n_points=args.n_points,
            workers=args.workers,
            amp=args.amp,
            val_every=0,
        )
        st = train(args.dataset, ck, cfg)
        model, _ = load_model(ck, args.device)
        m = method(name)
        data = TripletDataset(args.dataset, "test", n_points=args.n_points, plan=m.plan(model.cfg) if m.plan else None)
        n = min(args.triplets, len(data))
        items = [collate([data[k]]) for k in range(n)]
        m.predict_one(model, to_device(items[0], args.device), 100)  # warm-up
        if args.device == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        for b in items:
            m.predict_one(model, to_device(b, args.device), 100)
        if args.device == "cuda":
            torch.cuda.synchronize()
        dt = (time.perf_counter() - t0) / n
        print(
            json.dumps(
                {
                    "method": name,
                    "device": args.device,
                    "train_steps": args.steps,
                    "batch_size": cfg.batch_size,
                    "n_points": args.n_points,
                    "train_iterations_per_second": round(st["iterations_per_second"], 3),
                    "startup_seconds": round(st["startup_seconds"], 2),
                    "workers": st["workers"],
                    "amp": st["amp"],
                    "inference_seconds_per_triplet": round(dt, 4),
                    "triplets_timed": n,
                    "torch_threads": torch.get_num_threads(),
                }
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()
