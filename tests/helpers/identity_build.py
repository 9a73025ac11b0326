"""Build a tiny dataset in this process and print its hashes and the numeric environment as JSON.

Run by tests/test_identity.py in subprocesses under different numeric environments (BLAS kernel,
numpy SIMD level, worker count, render backend) to play "another machine" on this one:

    python tests/helpers/identity_build.py OUT --workers 1 --backend egl
"""

from __future__ import annotations

import argparse
import json
import sys

CONFIG = {
    "assets": {"source": "procedural", "per_category": 1, "seed": 0},
    "scenes": {"n_scenes": 4, "seed": 3, "novel_scene_fraction": 0, "novel_object_fraction": 0, "scenes_per_shard": 2},
    "render": {"n_points": 2000, "views_per_shard": 3, "min_target_points": 20},
}


def numeric_environment() -> dict:
    """What this process computes with: the BLAS kernel and numpy's enabled SIMD groups."""
    import numpy as np
    from numpy._core._multiarray_umath import __cpu_features__

    blas = None
    try:
        import threadpoolctl

        blas = [i.get("architecture") for i in threadpoolctl.threadpool_info() if i.get("user_api") == "blas"]
    except ImportError:
        pass
    return {
        "numpy": np.__version__,
        "blas_architecture": blas,
        "cpu_features": sorted(k for k, v in __cpu_features__.items() if v),
    }


def ground_truth_verdicts(path) -> dict:
    """The physical verdict of every scene-level ground-truth grasp, on its own object in its scene: a
    sha256 over the reasons, qualities, openings and contacts (compiled path, numba when installed) and
    the share that passes at mu 0.8."""
    import hashlib

    import numpy as np

    from sixdtg import verdict as V
    from sixdtg.benchmark.physical import scene_meshes
    from sixdtg.benchmark.truth import GroundTruth
    from sixdtg.dataset import open_dataset

    truth = GroundTruth(open_dataset(path))
    h = hashlib.sha256()
    n = n_pass = 0
    for i in range(CONFIG["scenes"]["n_scenes"]):
        g = truth.reader.grasps(i)
        T = np.asarray(g["pose"], np.float64)
        v = V.judge_many(scene_meshes(truth, i), T, g["object"].astype(np.int64))
        for a in (v.reason, v.quality, v.opening, v.contacts):
            h.update(np.ascontiguousarray(a).tobytes())
        n += len(T)
        n_pass += int(v.holds().sum())
    return {"verdict_digest": h.hexdigest(), "ground_truth_grasps": n, "ground_truth_pass": n_pass}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("out")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--backend", default="egl")
    ap.add_argument("--env-only", action="store_true")
    args = ap.parse_args(argv)
    env = numeric_environment()
    if args.env_only:
        print(json.dumps({"env": env}))
        return 0
    from sixdtg.pipeline import build_all

    s = build_all(CONFIG, args.out, workers=args.workers, backend=args.backend)
    r = s["render"]
    verdicts = ground_truth_verdicts(args.out)
    print(
        json.dumps(
            {
                "benchmark_hash": r["benchmark_hash"],
                "content_hash": r["content_hash"],
                "triplets": r["triplets"],
                "backend": r["backend"],
                "env": env,
                **verdicts,
            }
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
