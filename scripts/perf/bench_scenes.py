"""Benchmark of the scene stage at paper scale: 4391 scenes of 3-6 objects, all grasps pruned.

Usage:  python scripts/perf/bench_scenes.py --assets LIB [--n-scenes 4391] [--workers 2] [--out DIR]

Prints one JSON document: wall time, scenes per second, grasps checked per second (per core), kept
grasps and task grasps, and the peak resident memory of the largest worker process.
Targets: <= 600 s on 2 cores (about 7 scenes/s), < 2 GB per worker.
"""

from __future__ import annotations

import argparse
import json
import resource
import shutil
import tempfile
import time
from pathlib import Path

from sixdtg.scenes import SceneConfig, build_scenes


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--assets", required=True, type=Path)
    ap.add_argument("--n-scenes", type=int, default=4391)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="sixdtg-scenes-"))
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    s = build_scenes(args.assets, out, SceneConfig(n_scenes=args.n_scenes), workers=args.workers, progress=True)
    dt = time.perf_counter() - t0
    peak_child = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024  # MiB (Linux: KiB)
    peak_self = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    res = {
        "assets": str(args.assets),
        "workers": args.workers,
        "seconds": round(dt, 1),
        "scenes_per_second": round(s["scenes"] / dt, 2),
        "grasps_checked_per_second": round(s["grasps_checked"] / dt),
        "grasps_checked_per_second_per_core": round(s["grasps_checked"] / dt / max(1, args.workers)),
        "peak_rss_mib_worker": round(peak_child),
        "peak_rss_mib_parent": round(peak_self),
        "summary": s,
    }
    text = json.dumps(res, indent=1)
    (out / "bench_scenes.json").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
