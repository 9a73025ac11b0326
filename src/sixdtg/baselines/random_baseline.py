"""The Random baseline (paper, Table 3, two-stage): ground-truth stable grasps with random task labels.

For each triplet it takes the target object's scene-level stable grasps (all its collision-free grasps in
the scene, in the view's camera frame) and keeps each one with probability ``1 / n``, n being the number
of tasks of the object's category: the grasp is assigned one of the category's tasks uniformly at random
and kept when that is the queried task. Scores are uniform random. The generator of triplet i is
``default_rng([seed, i])``, so a run is reproducible and independent of the order of the triplets.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sixdtg import format as fmt
from sixdtg.benchmark.predictions import write_predictions
from sixdtg.benchmark.scorer import ScoringContext
from sixdtg.dataset import open_dataset
from sixdtg.vocab import vocabulary

NAME = "random"


def stable_grasps(ctx: ScoringContext, i: int) -> np.ndarray:
    """(S, 4, 4) T_cam_gripper: every scene-level grasp of triplet i's target object."""
    t = ctx.ds.table
    sc = ctx.scene(int(t["scene_index"][i]))
    T_cw = np.linalg.inv(ctx.camera(int(t["view_index"][i])))
    return T_cw @ sc["grasp_pose"][sc["grasp_object"] == int(t["object"][i])].astype(np.float64)


def predict(dataset, out, *, split: str = "test", seed: int = 0) -> Path:
    """Write the Random baseline's predictions for a split; returns the file."""
    ds = open_dataset(dataset)
    voc = vocabulary()
    ctx = ScoringContext(ds)
    idx = ds.split_indices(split)
    order = idx[np.argsort(ds.table["scene_index"][idx], kind="stable")]  # read each scene shard once
    T, S = {}, {}
    for i in order:
        i = int(i)
        g = stable_grasps(ctx, i)
        n_tasks = len(voc.tasks_of(voc.categories[int(ds.table["category"][i])]))
        rng = np.random.default_rng([seed, i])
        keep = rng.integers(0, n_tasks, len(g)) == 0  # the queried task drawn among n equally likely
        kept = g[keep]
        if len(kept) > fmt.MAX_GRASPS_PER_TRIPLET:
            kept = kept[np.sort(rng.choice(len(kept), fmt.MAX_GRASPS_PER_TRIPLET, replace=False))]
        T[i], S[i] = kept, rng.random(len(kept))
    ids = ds.ids
    return write_predictions(out, triplet_ids=[ids[i] for i in idx], transforms=[T[int(i)] for i in idx],
                             scores=[S[int(i)] for i in idx], dataset_hash=ds.content_hash, split=split,
                             method=f"{NAME} (seed {seed})")
