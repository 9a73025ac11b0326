"""Benchmark of the render stage (and the whole dataset build) on this machine.

Usage:
  python scripts/perf/bench_dataset.py --assets LIB [--n-scenes 4391] [--workers 2] [--out DIR]
      builds scenes + views + triplets at paper scale and reports the total time, views per second,
      bytes per view on disk, the triplets per split and the random-access read time per triplet;
  python scripts/perf/bench_dataset.py --assets LIB --backends --n-scenes 32
      renders the same views with each backend (egl, osmesa, raycast) and compares point encodings
      (float32 / float16 / int16 mm) on real views: compression ratio and error.

Prints one JSON document (also written to OUT/bench_dataset.json).
Targets: the whole dataset at paper scale in <= 600 s on 2 cores (<= 1200 s before),
< 2 GB per worker.

Measured on the 2-core development machine, quiet, ``--assets`` the default procedural library,
``--workers 2``, 4391 scenes, 8782 views, 63398 triplets, benchmark hash 38c446bdd226... (the reference
of configs/paper.json) and content hash f9bda91986ab... in both runs:

* before the collision pre-checks (before the identity work): 697.8 s
  (scenes 348.1 s, render 349.7 s); before the identity work (commit 8bd13f2): 596.0 s (296.3 / 299.7).
* after (fcl asked only about pairs whose world boxes come within 1 um, corner-major broad phase):
  502.5 s (scenes 180.1 s, render 322.5 s, 27.2 views/s), 652 MB peak per worker.
* identity 2 (the verdict's opening and closing steps prune the ground truth; benchmark hash
  6c008af4d43c..., 63073 triplets), another session and machine, back to back: identity 1 377.4 s
  (scenes 113.9 s, render 263.5 s, 668 MB per worker), identity 2 463.6 s (scenes 179.5 s, render
  284.0 s, 855 MB per worker).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def _du(path: Path) -> int:
    return sum(f.stat().st_size for f in Path(path).rglob("*") if f.is_file())


def full_build(args, out: Path) -> dict:
    from sixdtg.dataset import open_dataset
    from sixdtg.render.config import RenderConfig
    from sixdtg.render.views import build_render
    from sixdtg.scenes import SceneConfig, build_scenes

    t0 = time.perf_counter()
    s = build_scenes(args.assets, out, SceneConfig(n_scenes=args.n_scenes), workers=args.workers, progress=True)
    t1 = time.perf_counter()
    r = build_render(out, RenderConfig(), workers=args.workers, progress=True)
    t2 = time.perf_counter()
    ds = open_dataset(out)
    rng = np.random.default_rng(0)
    idx = rng.choice(len(ds), min(200, len(ds)), replace=False)
    ta = time.perf_counter()
    for i in idx:
        ds[int(i)]
    tb = time.perf_counter()
    views_bytes = _du(out / "views")
    return {
        "n_scenes": args.n_scenes,
        "workers": args.workers,
        "scenes_seconds": round(t1 - t0, 1),
        "render_seconds": round(t2 - t1, 1),
        "total_seconds": round(t2 - t0, 1),
        "views": r["views"],
        "views_per_second": round(r["views"] / (t2 - t1), 2),
        "backend": r["backend"],
        "bytes_per_view": int(views_bytes / r["views"]),
        "store_bytes": _du(out),
        "triplets": r["triplets"],
        "triplets_per_split": r["triplets_per_split"],
        "triplets_per_task": r["triplets_per_task"],
        "random_access_ms_per_triplet": round(1000 * (tb - ta) / len(idx), 2),
        "peak_rss_mib_worker": round(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024),
        "peak_rss_mib_parent": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
        "scene_grasps_kept": s["grasps_kept"],
        "scene_task_grasps": s["task_grasps"],
    }


_BACKEND_SNIPPET = """
import json, shutil, sys, time
from sixdtg.render.config import RenderConfig
from sixdtg.render.views import build_render
src, dst, backend, encoding = sys.argv[1:5]
shutil.copytree(src, dst)
t = time.perf_counter()
r = build_render(dst, RenderConfig(views_per_shard=1000, point_encoding=encoding), backend=backend, workers=1)
print(json.dumps({"backend": r["backend"], "seconds": time.perf_counter() - t, "views": r["views"]}))
"""


def backends(args, out: Path) -> dict:
    """Views per second of each backend on one core (separate processes: one GL platform each)."""
    from sixdtg.scenes import SceneConfig, build_scenes

    scenes = out / "scenes"
    build_scenes(args.assets, scenes, SceneConfig(n_scenes=args.n_scenes), workers=args.workers)
    res = {}
    for b in ("egl", "osmesa", "raycast"):
        # egl keeps float32 points, so that the encodings below are compared on unrounded data
        enc = "float32" if b == "egl" else "int16_mm"
        r = subprocess.run(
            [sys.executable, "-c", _BACKEND_SNIPPET, str(scenes), str(out / b), b, enc],
            capture_output=True,
            text=True,
            env=dict(os.environ, OMP_NUM_THREADS="1"),
        )
        if r.returncode != 0:
            res[b] = {"error": r.stderr.strip().splitlines()[-1] if r.stderr else "failed"}
            continue
        d = json.loads(r.stdout.strip().splitlines()[-1])
        # includes start-up (asset loading, GL context): report both the raw and the per-view rate
        res[b] = {
            "views": d["views"],
            "seconds": round(d["seconds"], 2),
            "views_per_second": round(d["views"] / d["seconds"], 2),
        }
    res["encodings"] = encodings(out / "egl")
    return res


def encodings(path: Path) -> dict:
    """Compression of the points of real views under each encoding, with the same codec as the store."""
    import zarr
    from zarr.codecs import BloscCodec, BloscShuffle, ZstdCodec

    from sixdtg.dataset import open_dataset

    ds = open_dataset(path)
    pts = np.stack([ds.view(v)["points"] for v in range(min(ds.n_views, 32))])
    out = {}
    tmp = Path(tempfile.mkdtemp())
    for name, arr in (
        ("float32", pts.astype(np.float32)),
        ("float16", pts.astype(np.float16)),
        ("int16_mm", np.round(pts * 1000).astype(np.int16)),
    ):
        for cname, codec in (
            ("blosc_zstd_shuffle", BloscCodec(cname="zstd", clevel=3, shuffle=BloscShuffle.shuffle)),
            ("zstd3", ZstdCodec(level=3)),
        ):
            g = zarr.open_group(str(tmp / f"{name}_{cname}"), mode="w")
            a = g.create_array(
                "p",
                shape=arr.shape,
                dtype=arr.dtype,
                chunks=(1,) + arr.shape[1:],
                shards=arr.shape,
                compressors=[codec],
            )
            a[...] = arr
            size = _du(tmp / f"{name}_{cname}")
            back = arr.astype(np.float32) / (1000.0 if name == "int16_mm" else 1.0)
            out[f"{name}/{cname}"] = {
                "ratio_vs_raw_float32": round(pts.astype(np.float32).nbytes / size, 2),
                "max_error_mm": round(float(np.abs(back - pts).max() * 1000), 3),
            }
    shutil.rmtree(tmp, ignore_errors=True)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--assets", required=True, type=Path)
    ap.add_argument("--n-scenes", type=int, default=4391)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--backends", action="store_true", help="compare backends and encodings instead")
    args = ap.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix="sixdtg-dataset-"))
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    res = backends(args, out) if args.backends else full_build(args, out / "dataset")
    text = json.dumps(res, indent=1)
    (out / "bench_dataset.json").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
