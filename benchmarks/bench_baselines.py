"""Benchmark of the learned baselines on this machine: training iterations per second and inference
seconds per triplet (the whole per-triplet prediction: network and selection; two-stage: scoring every
stable grasp of the target).

Usage:  python benchmarks/bench_baselines.py --dataset D [--methods ostg cgn two-stage] [--steps 10]
        [--triplets 30] [--device cpu|cuda]
Target (issue 6): OSTG inference <= 0.35 s per triplet on this CPU.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from sixdtg.baselines.common import TripletDataset, collate, torch
from sixdtg.baselines.train import TrainConfig, _to, load, method, train


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True, type=Path)
    ap.add_argument("--methods", nargs="+", default=["ostg", "cgn", "two-stage"])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--triplets", type=int, default=30)
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()
    data = TripletDataset(args.dataset, "test", n_points=2048)
    n = min(args.triplets, len(data))
    items = [collate([data[k]]) for k in range(n)]
    for name in args.methods:
        ck = Path(tempfile.mkdtemp()) / f"{name}.pt"
        st = train(args.dataset, ck, TrainConfig(method=name, steps=args.steps, device=args.device))
        model, _ = load(ck, args.device)
        m = method(name)
        m.predict_one(model, _to(items[0], args.device), 100)  # warm-up
        if args.device == "cuda":
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        for b in items:
            m.predict_one(model, _to(b, args.device), 100)
        if args.device == "cuda":
            torch.cuda.synchronize()
        dt = (time.perf_counter() - t0) / n
        print(json.dumps({"method": name, "device": args.device, "train_steps": args.steps, "batch_size": 4, "n_points": 2048,
                          "train_iterations_per_second": round(st["iterations_per_second"], 3),
                          "inference_seconds_per_triplet": round(dt, 4), "triplets_timed": n,
                          "torch_threads": torch.get_num_threads()}), flush=True)


if __name__ == "__main__":
    main()
