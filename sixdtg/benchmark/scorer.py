"""Scoring a submission against a dataset: ``sixdtg score FILE --dataset D``.

Two tracks (``docs/benchmark.md``): a predictions file (``sixdtg-predictions``, one-stage track) is
scored here; a two-stage file (``sixdtg-two-stage``, task classification of the given candidates) by
:mod:`sixdtg.benchmark.two_stage_track`. :func:`score` and :func:`validate` read the file's ``format``
attribute and pick the track. Results carry :data:`SCORER_VERSION`; metric definitions are in
:mod:`sixdtg.benchmark.metrics`.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np

from sixdtg import detmath
from sixdtg import format as fmt
from sixdtg.benchmark import pair_tests
from sixdtg.benchmark import metrics as M
from sixdtg.benchmark.predictions import read_predictions
from sixdtg.benchmark.truth import GroundTruth, dataset_hash, ground_truth_object_frame
from sixdtg.errors import InputError
from sixdtg.dataset import Dataset, open_dataset
from sixdtg.parallel import run_tasks
from sixdtg.vocab import has_task, vocabulary
from sixdtg.fileio import atomic_write, atomic_write_text

SCORER_VERSION = "2.0"
"""2.0: two tracks; the strict tolerance; a triplet without predictions has no precision (it was 0 in
the per-triplet CSV); results and submissions key on the dataset's benchmark hash."""
METRICS = M.ONE_STAGE_METRICS
HEADLINE = ("success_rate@1", "success_rate@10", "precision")
"""The one-stage track's headline columns; success_rate@all is shown with the grasps behind it."""
MANY_GRASPS = 100
"""A one-stage submission with more grasps than this for some triplet is flagged on the leaderboard:
success_rate@all rises with the number of grasps sent (random poses: 72% with 100, 92% with 1000)."""
ONE_STAGE, TWO_STAGE = "one-stage", "two-stage"
TRACKS = (ONE_STAGE, TWO_STAGE)


_SHARED: dict = {}
"""The predictions being scored, set before the worker pool forks: forked workers read them from the
inherited memory instead of receiving hundreds of MB through pickling. A spawned worker (no fork on the
platform) finds it empty and reads the file itself."""


def _score_part(task) -> list:
    """Metrics of a run of triplets (module level: it runs in worker processes). ``rows`` are the
    triplets' positions in the predictions file, ``index`` their dataset indices."""
    path, pred_path, index, rows, compiled = task
    pred = _SHARED.get(pred_path)
    if pred is None:
        if pred_path.startswith(IN_MEMORY):
            raise InputError("in-memory predictions can only be scored in this process or forked workers")
        pred = read_predictions(pred_path)
        _SHARED[pred_path] = pred
    here = _CONTEXTS.get(path)
    # this process's own context (in-process scoring, the Evaluator's repeated evals) keeps its task-point
    # cache; a forked worker opens the dataset afresh (zarr's reader threads do not survive a fork)
    ctx = here[1] if here is not None and here[0] == os.getpid() else GroundTruth(open_dataset(path))
    out = []
    for i, j in zip(index, rows):
        sl = pred.of(int(j))
        out.append(score_triplet(ctx, int(i), pred.transforms[sl], pred.scores[sl], compiled=compiled))
    return out


_CONTEXTS: dict = {}
"""Dataset path -> (pid, GroundTruth) of the dataset being scored in this process."""

IN_MEMORY = "<in-memory>"
"""The ``path`` of predictions that come from memory (:class:`sixdtg.benchmark.evaluator.Evaluator`)."""


def score_triplet(ctx: GroundTruth, i: int, transforms, scores, *, compiled: bool = False) -> dict:
    """Every one-stage metric of triplet ``i`` for its predictions (n, 4, 4) T_cam_gripper and (n,) scores:
    one row of the per-triplet table (with ``index``). ``compiled``: run the pair tests in the numba
    kernels (the same decisions; :mod:`sixdtg.benchmark.pair_tests`)."""
    T, S = np.asarray(transforms).astype(np.float64), np.asarray(scores, np.float64)
    if len(T):
        gt, pts, T_oc = ground_truth_object_frame(ctx, i)
        key = ctx.asset_task(i)  # each path gets the search structure it uses
        r = M.triplet_metrics(detmath.matmul(T_oc, T), S, gt, pts, compiled=compiled,
                              chunks=ctx.task_chunks(*key) if compiled else None,
                              points_tree=None if compiled else ctx.task_tree(*key))
    else:  # nothing predicted: the ground truth need not be read
        r = M.triplet_metrics(T, S, np.zeros((0, 4, 4)), np.zeros((0, 3)))
        r["n_gt"] = int(ctx.ds.table["n_gt"][i])
    r["index"] = int(i)
    return r


def submission_format(path) -> str | None:
    """The ``format`` root attribute of a submission file (None when it is not readable HDF5, or the file
    or the attribute does not pass the untrusted-file checks: the reader then reports why)."""
    from sixdtg import untrusted

    v = untrusted.peek_attr(path, "format", fmt.MAX_PREDICTIONS_BYTES)
    return v if isinstance(v, str) else None


def _split_ids(path, ds: Dataset):
    """The ids of the split a file names (None when it names no valid split: the reader reports it)."""
    from sixdtg import untrusted

    split = untrusted.peek_attr(path, "split", fmt.MAX_PREDICTIONS_BYTES)
    if not isinstance(split, str) or split not in fmt.SPLITS:
        return None
    ids = ds.ids
    return [ids[i] for i in ds.split_indices(split)]


def validate(submission, ds: Dataset):
    """Read and validate a submission of either track against a dataset (ids of its split, benchmark
    hash; two-stage: the candidate count of every triplet). Returns the read file. A file that names
    no valid split still has its ids checked against the whole dataset."""
    from sixdtg.benchmark import two_stage_track

    if submission_format(submission) == two_stage_track.FORMAT:
        return two_stage_track.validate(submission, ds)
    return read_predictions(submission, expected_ids=_split_ids(submission, ds), dataset_hash=dataset_hash(ds),
                            known_ids=ds.ids)


def split_parts(order: np.ndarray, cost: np.ndarray, workers: int) -> list[np.ndarray]:
    """Contiguous runs of ``order`` of about equal total ``cost``: ``2 * workers`` of them (so that a
    run that costs more than estimated does not leave a core idle), fewer only when there are fewer
    triplets with predictions."""
    busy = int(np.count_nonzero(cost > 1))
    n_parts = max(1, min(2 * workers if workers > 1 else 1, busy))
    if n_parts == 1 or len(order) == 0:
        return [order] if len(order) else []
    c = np.cumsum(cost)
    cuts = np.unique(np.clip(np.searchsorted(c, c[-1] * np.arange(1, n_parts) / n_parts, side="right"), 1, len(order) - 1))
    return [p for p in np.split(order, cuts) if len(p)]


def score(submission, dataset, *, per_triplet_csv=None, bootstrap: int = 1000, workers: int = 2,
          progress: bool = False) -> dict:
    """Validate and score a submission of either track. Returns the result dict (``docs/benchmark.md``).
    ``progress``: a bar while a two-stage file's candidates are read (one-stage scoring takes seconds)."""
    ds = dataset if isinstance(dataset, Dataset) else open_dataset(dataset)
    from sixdtg.benchmark import two_stage_track

    if submission_format(submission) == two_stage_track.FORMAT:
        return two_stage_track.score(submission, ds, per_triplet_csv=per_triplet_csv, bootstrap=bootstrap,
                                     progress=progress)
    pred = validate(submission, ds)
    return score_predictions(pred, ds, per_triplet_csv=per_triplet_csv, bootstrap=bootstrap, workers=workers)


def score_predictions(pred, ds: Dataset, *, per_triplet_csv=None, bootstrap: int = 1000, workers: int = 2) -> dict:
    """Score validated one-stage predictions (:class:`sixdtg.benchmark.predictions.Predictions`, read from a
    file or built in memory) against a dataset: the result dict of :func:`score`."""
    index = np.array([ds.index_of(tid) for tid in pred.triplet_ids], dtype=np.int64)
    order = np.argsort(ds.table["scene_index"][index], kind="stable") if len(index) else index  # shard by shard
    # a triplet costs about its predictions times (1 + its ground truth / 256); an empty one almost nothing
    n_pred = np.diff(pred.offsets)
    cost = (n_pred * (1.0 + ds.table["n_gt"][index] / 256.0) + 1.0)[order] if len(order) else np.zeros(0)
    parts = split_parts(order, cost, workers)
    key = pred.path if pred.path.startswith(IN_MEMORY) else str(Path(pred.path).resolve())
    compiled = pair_tests.use_for(int(n_pred.sum()))  # the same scores either way; numba pays off on big files
    tasks = [(str(ds.path), key, index[p], p, compiled) for p in parts]
    rows = []
    here = _CONTEXTS.get(str(ds.path))
    if here is None or here[0] != os.getpid() or here[1].ds is not ds:
        _CONTEXTS.clear()  # only the dataset being scored is kept
        _CONTEXTS[str(ds.path)] = (os.getpid(), GroundTruth(ds))
    _SHARED[key] = pred
    if compiled:
        pair_tests.warm()  # compiled (or loaded) once here, not in every forked worker
    try:
        for _, part in run_tasks(_score_part, tasks, workers=min(workers, len(tasks)), start_method="fork"):
            rows.extend(part)
    finally:
        _SHARED.pop(key, None)
    label_rows(rows, ds)
    result = {
        "track": ONE_STAGE, "scorer_version": SCORER_VERSION, "format": fmt.PREDICTIONS_FORMAT,
        "format_version": fmt.PREDICTIONS_VERSION, "dataset_hash": dataset_hash(ds), "submission_sha256": pred.sha256,
        "method": pred.method, "split": pred.split, "n_triplets": len(rows),
        "grasps_per_triplet": {"mean": float(n_pred.mean()) if len(n_pred) else 0.0,
                               "max": int(n_pred.max()) if len(n_pred) else 0},
        "tolerances": {("loose" if p == "" else p.rstrip("_")): {"distance_m": d, "angle_deg": float(np.rad2deg(a))}
                       for p, (d, a) in M.TOLERANCES.items()},
        "metrics": _aggregate(rows, bootstrap), "breakdowns": {},
    }
    for k in ("task", "category", "split"):
        groups = sorted({r[k] for r in rows})
        result["breakdowns"][k] = {g: {m: v["mean"] for m, v in _aggregate([r for r in rows if r[k] == g], 0).items()}
                                   for g in groups}
    if per_triplet_csv:
        write_csv(per_triplet_csv, rows, ["id", "split", "category", "task", "n_pred", "n_gt", *METRICS])
    return result


def label_rows(rows: list, ds: Dataset) -> None:
    """Replace each row's dataset index by its id, task, category and split; sort by id, so that results
    (bootstrap intervals included) do not depend on the order of the file."""
    ids = ds.ids
    voc = vocabulary()
    for r in rows:
        i = r.pop("index")
        r.update(id=ids[i], task=voc.tasks[int(ds.table["task"][i])], category=voc.categories[int(ds.table["category"][i])],
                 split=fmt.SPLITS[int(ds.table["split"][i])])
    rows.sort(key=lambda r: r["id"])


def write_csv(path, rows: list, fields: list) -> None:
    """One row per triplet; an undefined value (None: e.g. the precision of a triplet without
    predictions) is a blank cell, not 0."""
    with atomic_write(path, newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r[k] is None else r[k]) for k in fields})


def _aggregate(rows: list, bootstrap: int) -> dict:
    """Mean of each metric over triplets (over the triplets where it is defined: precision skips those
    without predictions), with a 95% bootstrap interval over the same resamples for every metric."""
    out = {}
    shared = M.resample_index(len(rows), bootstrap) if bootstrap and rows else None
    for m in METRICS:
        v = np.array([r[m] for r in rows if r[m] is not None], np.float64)
        out[m] = {"mean": float(v.mean()) if len(v) else None}  # None: no triplet defines it (precision, no predictions)
        if bootstrap:
            same = shared is not None and len(v) == shared.shape[1]
            lo, hi = M.bootstrap_ci(v, bootstrap, index=shared if same else None)
            out[m]["ci95"] = [lo, hi]
    return out


def format_table(result: dict) -> str:
    """A readable terminal table of a result of either track."""
    if result.get("track") == TWO_STAGE:
        from sixdtg.benchmark.two_stage_track import format_table as two

        return two(result)
    g = result.get("grasps_per_triplet", {})
    lines = [f"{result['method']} on {result['split']} ({result['n_triplets']} triplets), one-stage track, scorer "
             f"{result['scorer_version']}, dataset {result['dataset_hash'][:12]}; grasps per triplet: mean "
             f"{g.get('mean', 0):.1f}, max {g.get('max', 0)}"
             + (f" (over {MANY_GRASPS}: success_rate@all is flagged on the leaderboard)" if g.get("max", 0) > MANY_GRASPS else "")]
    lines.append(f"{'metric':<24} {'value':>7}  95% CI")
    for m, v in result["metrics"].items():
        ci = v.get("ci95")
        if v["mean"] is None:
            lines.append(f"{m:<24} {'-':>7}  (no triplet with predictions)")
            continue
        lines.append(f"{m:<24} {100 * v['mean']:7.2f}  " + (f"[{100 * ci[0]:.2f}, {100 * ci[1]:.2f}]" if ci else ""))
    lines.append("")
    keys = ("success_rate@1", "success_rate@10", "precision", "coverage@all")
    lines.append(f"{'per task':<18} " + " ".join(f"{k:>16}" for k in keys))
    for t, vals in result["breakdowns"]["task"].items():
        lines.append(f"{t:<18} " + " ".join(f"{'-':>16}" if vals[k] is None else f"{100 * vals[k]:16.2f}" for k in keys))
    return "\n".join(lines)


def write_result(result: dict, path) -> None:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(Path(path), json.dumps(result, indent=1))


def expected_input_format() -> str:
    """Both tracks' submission formats, as printed by ``sixdtg score --print-format``."""
    from sixdtg.benchmark.predictions import expected_input_format as one
    from sixdtg.benchmark.two_stage_track import expected_input_format as two

    rule = "=" * 78
    return "\n".join([rule, "ONE-STAGE TRACK: grasp poses predicted from the cloud", rule, one(), "", rule,
                      "TWO-STAGE TRACK: a task class for each given candidate (the target's stable grasps)", rule,
                      two(), "", f"sixdtg score FILE --dataset D reads the file's 'format' attribute and scores its track "
                      f"(scorer {SCORER_VERSION}; definitions: docs/benchmark.md)."])
