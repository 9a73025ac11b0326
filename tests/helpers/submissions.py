"""Write a one-stage submission of the small dataset's test split, the starting point of the scorer's,
the validator's and the leaderboard's tests."""

from __future__ import annotations

from sixdtg.benchmark import write_predictions


def write_submission(path, ds, ids, transforms, scores, **kw):
    """A predictions file for ``ds``'s test split (method "t"): ``transforms[k]`` and ``scores[k]`` are the
    grasps of ``ids[k]``; ``kw`` overrides the file's attributes (dataset_hash, split, method)."""
    args = dict(dataset_hash=ds.benchmark_hash, split="test", method="t")
    args.update(kw)
    return write_predictions(path, triplet_ids=ids, transforms=transforms, scores=scores, **args)
