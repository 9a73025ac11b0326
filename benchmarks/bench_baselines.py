"""Benchmark of OSTG on this machine: training iterations per second and inference seconds per triplet.

Usage:  python benchmarks/bench_baselines.py --dataset D [--steps 10] [--triplets 50] [--device cpu]
Target (issue 6): OSTG inference <= 0.35 s per triplet on this CPU.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from sixdtg.baselines.common import TripletDataset, collate, torch
from sixdtg.baselines.train import TrainConfig, load, train


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", required=True, type=Path)
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--triplets", type=int, default=50)
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()
    ck = Path(tempfile.mkdtemp()) / "ostg.pt"
    st = train(args.dataset, ck, TrainConfig(steps=args.steps, device=args.device))
    model, _ = load(ck, args.device)
    data = TripletDataset(args.dataset, "test", n_points=2048)
    n = min(args.triplets, len(data))
    items = [collate([data[k]]) for k in range(n)]
    with torch.no_grad():
        model(items[0]["points"].to(args.device), items[0]["category_onehot"].to(args.device), items[0]["task_onehot"].to(args.device))
        t0 = time.perf_counter()
        for b in items:
            model(b["points"].to(args.device), b["category_onehot"].to(args.device), b["task_onehot"].to(args.device))
        dt = (time.perf_counter() - t0) / n
    print(json.dumps({"device": args.device, "train_steps": args.steps, "batch_size": 4, "n_points": 2048,
                      "train_iterations_per_second": round(st["iterations_per_second"], 3),
                      "inference_seconds_per_triplet": round(dt, 4), "triplets_timed": n,
                      "torch_threads": torch.get_num_threads()}))


if __name__ == "__main__":
    main()
