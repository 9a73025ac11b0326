"""The Random baseline (paper, Table 3, two-stage track): a random task class for every given candidate.

The paper's Random "randomly selects a task class from all task classes" for each ground-truth stable
grasp. For each triplet we take its candidates (:func:`sixdtg.benchmark.two_stage_track.candidates`:
the target's scene-level stable grasps) and draw one task uniformly from all the tasks of the
vocabulary (7) for each, never "none". A candidate whose true task set is S is right with probability
|S| / 7, so the expected task precision is the mean |S| over candidates / 7, about one seventh of the
share of candidates that have a task (:func:`sixdtg.benchmark.two_stage_track.random_expectation`).
The generator of triplet i is ``default_rng([seed, i])``, so a run is reproducible and independent of
the order of the triplets.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sixdtg.benchmark.truth import GroundTruth, dataset_hash
from sixdtg.benchmark.two_stage_file import write_two_stage
from sixdtg.benchmark.two_stage_track import candidate_masks, candidates
from sixdtg.dataset import open_dataset
from sixdtg.vocab import vocabulary

NAME = "random"


def stable_grasps(ctx: GroundTruth, i: int) -> np.ndarray:
    """(S, 4, 4) T_cam_gripper: the candidates of triplet i (every scene-level grasp of its target)."""
    return candidates(ctx, i).transforms


def labels(n_candidates: int, n_classes: int, seed: int, i: int) -> np.ndarray:
    """(n_candidates,) int8: a class drawn uniformly from ``n_classes`` for each candidate of triplet i."""
    return np.random.default_rng([seed, i]).integers(0, n_classes, n_candidates).astype(np.int8)


def predict(dataset, out, *, split: str = "test", seed: int = 0, progress: bool = False) -> Path:
    """Write the Random baseline's two-stage submission for a split; returns the file (``progress``: a bar
    over the triplets while their candidates are read)."""
    ds = open_dataset(dataset)
    idx = ds.split_indices(split)
    masks = candidate_masks(GroundTruth(ds), idx, progress=progress)
    n = len(vocabulary().tasks)
    ids = ds.ids
    return write_two_stage(
        out,
        triplet_ids=[ids[i] for i in idx],
        labels=[labels(len(m), n, seed, int(i)) for i, m in zip(idx, masks)],
        dataset_hash=dataset_hash(ds),
        split=split,
        method=f"{NAME} (seed {seed})",
    )
