"""Benchmark of the asset stage: the default procedural library and the AGD import.

Usage:  python scripts/perf/bench_assets.py [--agd PATH] [--workers 2] [--out DIR]

Prints wall time, objects per second, the smallest grasp counts per object and per (object, task),
and the AGD grasp counts per task, as one JSON document (also written to DIR/bench_assets.json).
Targets: >= 300 grasps per procedural object, >= 20 per task of its category, the
198-object build in <= 600 s on 2 cores, the AGD import in < 120 s.
"""

from __future__ import annotations

import argparse
import json
import shutil
import tempfile
import time
from pathlib import Path

from sixdtg.assets.library import AssetBuildConfig, AssetLibrary, build_library


def _bench(cfg, out, workers):
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    manifest = build_library(out, cfg, workers=workers, progress=True)
    dt = time.perf_counter() - t0
    objs = manifest["objects"]
    min_task = min((n, o["asset_id"], t) for o in objs for t, n in o["tasks"].items())
    return {
        "seconds": round(dt, 1),
        "objects": len(objs),
        "objects_per_second": round(len(objs) / dt, 2),
        "min_grasps_per_object": min(o["n_grasps"] for o in objs),
        "min_task_grasps": {"count": min_task[0], "asset": min_task[1], "task": min_task[2]},
        "summary": AssetLibrary(out).summary(),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--agd", type=Path, default=Path(__file__).resolve().parents[2].parent / "shared" / "datasets" / "agd"
    )
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--per-category", type=int, default=33)
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="sixdtg-bench-"))
    out.mkdir(parents=True, exist_ok=True)
    res = {"workers": args.workers}
    res["procedural"] = _bench(AssetBuildConfig(per_category=args.per_category), out / "procedural", args.workers)
    if (args.agd / "grasps").is_dir():
        res["agd"] = _bench(AssetBuildConfig(source="acronym", path=str(args.agd)), out / "agd", args.workers)
    text = json.dumps(res, indent=1)
    (out / "bench_assets.json").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
