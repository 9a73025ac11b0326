"""The one-stage track: scoring grasp poses predicted from the cloud against the task ground truth.

:func:`score_predictions` scores a validated :class:`sixdtg.benchmark.predictions.Predictions` (read
from a file by :func:`sixdtg.benchmark.scorer.open_submission`, or built in memory by the
:class:`sixdtg.benchmark.evaluator.Evaluator`) triplet by triplet, shard by shard, in worker processes.
The metrics of one triplet are :func:`sixdtg.benchmark.metrics.triplet_metrics`; the pair tests run in
numpy or in the compiled kernels (:mod:`sixdtg.benchmark.pair_tests`), with the same decisions. The
physical metrics (the top 50 grasps judged by :mod:`sixdtg.verdict`) are
:func:`sixdtg.benchmark.physical.triplet_physical`, in the same workers.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from sixdtg import detmath
from sixdtg import format as fmt
from sixdtg.benchmark import metrics as M
from sixdtg.benchmark import pair_tests, physical
from sixdtg.benchmark.predictions import Predictions, read_predictions
from sixdtg.benchmark.results import SCORER_VERSION, check_per_grasp_path, label_rows, write_csv, write_per_grasp
from sixdtg.benchmark.truth import GroundTruth, dataset_hash, ground_truth_object_frame
from sixdtg.dataset import Dataset, open_dataset
from sixdtg.errors import InputError
from sixdtg.parallel import run_tasks

METRICS = M.PHYSICAL_METRICS + M.ONE_STAGE_METRICS
"""The per-triplet metrics of the track, in the order results and the CSV list them: the physical ones,
then the paper's protocol (the pose match)."""
CSV_FIELDS = ["id", "split", "category", "task", "n_pred", "n_gt", *METRICS, "verdict@1"]
"""The columns of the per-triplet CSV."""


_SHARED: dict = {}
"""The predictions being scored, set before the worker pool forks: forked workers read them from the
inherited memory instead of receiving hundreds of MB through pickling. A spawned worker (no fork on the
platform) finds it empty and reads the file itself."""


def _score_part(task) -> list:
    """Metrics of a run of triplets (module level: it runs in worker processes). ``rows`` are the
    triplets' positions in the predictions file, ``index`` their dataset indices."""
    path, pred_path, index, rows, compiled, per_grasp = task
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
        out.append(
            score_triplet(ctx, int(i), pred.transforms[sl], pred.scores[sl], compiled=compiled, per_grasp=per_grasp)
        )
    return out


_CONTEXTS: dict = {}
"""Dataset path -> (pid, GroundTruth) of the dataset being scored in this process."""

IN_MEMORY = "<in-memory>"
"""The ``path`` of predictions that come from memory (:class:`sixdtg.benchmark.evaluator.Evaluator`)."""


def score_triplet(
    ctx: GroundTruth, i: int, transforms, scores, *, compiled: bool = False, per_grasp: bool = False
) -> dict:
    """Every one-stage metric of triplet ``i`` for its predictions (n, 4, 4) T_cam_gripper and (n,) scores:
    one row of the per-triplet table (with ``index``), the physical metrics included
    (:func:`sixdtg.benchmark.physical.triplet_physical`; ``per_grasp``: with each judged grasp's verdict
    under ``grasps``). ``compiled``: run the pair tests in the numba kernels (the same decisions;
    :mod:`sixdtg.benchmark.pair_tests`); the verdict is compiled whenever numba is installed."""
    T, S = np.asarray(transforms).astype(np.float64), np.asarray(scores, np.float64)
    if len(T):
        gt, pts, T_oc = ground_truth_object_frame(ctx, i)
        key = ctx.asset_task(i)  # each path gets the search structure it uses
        r = M.triplet_metrics(
            detmath.matmul(T_oc, T),
            S,
            gt,
            pts,
            compiled=compiled,
            chunks=ctx.task_chunks(*key) if compiled else None,
            points_tree=None if compiled else ctx.task_tree(*key),
        )
    else:  # nothing predicted: the ground truth need not be read
        r = M.triplet_metrics(T, S, np.zeros((0, 4, 4)), np.zeros((0, 3)))
        r["n_gt"] = int(ctx.ds.table["n_gt"][i])
    r.update(physical.triplet_physical(ctx, i, T, S, per_grasp=per_grasp))
    r["index"] = int(i)
    return r


def split_parts(order: np.ndarray, cost: np.ndarray, workers: int) -> list[np.ndarray]:
    """Contiguous runs of ``order`` of about equal total ``cost``: ``2 * workers`` of them (so that a
    run that costs more than estimated does not leave a core idle), fewer only when there are fewer
    triplets with predictions."""
    busy = int(np.count_nonzero(cost > 1))
    n_parts = max(1, min(2 * workers if workers > 1 else 1, busy))
    if n_parts == 1 or len(order) == 0:
        return [order] if len(order) else []
    c = np.cumsum(cost)
    cuts = np.unique(
        np.clip(np.searchsorted(c, c[-1] * np.arange(1, n_parts) / n_parts, side="right"), 1, len(order) - 1)
    )
    return [p for p in np.split(order, cuts) if len(p)]


def score_predictions(
    pred: Predictions, ds: Dataset, *, per_triplet_csv=None, per_grasp_csv=None, bootstrap: int = 1000, workers: int = 2
) -> dict:
    """Score validated one-stage predictions (:class:`sixdtg.benchmark.predictions.Predictions`, read from a
    file or built in memory) against a dataset: the result dict of :func:`score`. ``per_grasp_csv``: also
    write the verdict of every judged grasp there (:func:`sixdtg.benchmark.results.write_per_grasp`; the
    path is checked before scoring starts)."""
    if per_grasp_csv:
        inputs = (
            {"dataset": ds.path}
            if pred.path.startswith(IN_MEMORY)
            else {"dataset": ds.path, "predictions file": pred.path}
        )
        check_per_grasp_path(per_grasp_csv, inputs=inputs)
    index = np.array([ds.index_of(tid) for tid in pred.triplet_ids], dtype=np.int64)
    order = np.argsort(ds.table["scene_index"][index], kind="stable") if len(index) else index  # shard by shard
    n_pred = np.diff(pred.offsets)
    parts = split_parts(order, triplet_cost(n_pred, ds.table["n_gt"][index])[order], workers)
    key = pred.path if pred.path.startswith(IN_MEMORY) else str(Path(pred.path).resolve())
    compiled = pair_tests.use_for(int(n_pred.sum()))  # the same scores either way; numba pays off on big files
    tasks = [(str(ds.path), key, index[p], p, compiled, bool(per_grasp_csv)) for p in parts]
    rows = []
    here = _CONTEXTS.get(str(ds.path))
    if here is None or here[0] != os.getpid() or here[1].ds is not ds:
        _CONTEXTS.clear()  # only the dataset being scored is kept
        _CONTEXTS[str(ds.path)] = (os.getpid(), GroundTruth(ds))
    _SHARED[key] = pred
    if compiled:
        pair_tests.warm()  # compiled (or loaded) once here, not in every forked worker
    physical.warm()  # the verdict's kernels too
    try:
        for _, part in run_tasks(_score_part, tasks, workers=min(workers, len(tasks)), start_method="fork"):
            rows.extend(part)
    finally:
        _SHARED.pop(key, None)
    label_rows(rows, ds)
    grasps = [(r["id"], r.pop("grasps")) for r in rows if "grasps" in r]
    result = _result(pred, ds, rows, n_pred, bootstrap)
    if per_triplet_csv:
        write_csv(per_triplet_csv, rows, CSV_FIELDS)
    if per_grasp_csv:
        write_per_grasp(per_grasp_csv, grasps)
    return result


def triplet_cost(n_pred: np.ndarray, n_gt: np.ndarray) -> np.ndarray:
    """The estimated cost of scoring each triplet, to cut the work into even parts: its predictions times
    (1 + its ground truth / 256) for the pose metrics, 15 units for each of its (at most 50) judged
    grasps (a verdict costs about 15 times a prediction's pose tests), 1 for an empty one."""
    n_pred = np.asarray(n_pred, np.float64)
    return n_pred * (1.0 + np.asarray(n_gt) / 256.0) + 15.0 * np.minimum(n_pred, M.PHYSICAL_TOP) + 1.0


def _result(pred: Predictions, ds: Dataset, rows: list, n_pred: np.ndarray, bootstrap: int) -> dict:
    """The result dict of labelled per-triplet rows."""
    result: dict = {
        "track": fmt.ONE_STAGE,
        "scorer_version": SCORER_VERSION,
        "format": fmt.PREDICTIONS_FORMAT,
        "format_version": fmt.PREDICTIONS_VERSION,
        "dataset_hash": dataset_hash(ds),
        "submission_sha256": pred.sha256,
        "method": pred.method,
        "split": pred.split,
        "n_triplets": len(rows),
        "grasps_per_triplet": {
            "mean": float(n_pred.mean()) if len(n_pred) else 0.0,
            "max": int(n_pred.max()) if len(n_pred) else 0,
        },
        "tolerances": {
            ("loose" if p == "" else p.rstrip("_")): {"distance_m": d, "angle_deg": float(np.rad2deg(a))}
            for p, (d, a) in M.TOLERANCES.items()
        },
        "physical": physical.summary(rows),
        "metrics": _aggregate(rows, bootstrap),
        "breakdowns": {},
    }
    for k in ("task", "category", "split"):
        groups = sorted({r[k] for r in rows})
        result["breakdowns"][k] = {
            g: {m: v["mean"] for m, v in _aggregate([r for r in rows if r[k] == g], 0).items()} for g in groups
        }
    return result


def _aggregate(rows: list, bootstrap: int) -> dict:
    """Mean of each metric over triplets (over the triplets where it is defined: precision skips those
    without predictions), with a 95% bootstrap interval over the same resamples for every metric."""
    out: dict[str, dict] = {}
    shared = M.resample_index(len(rows), bootstrap) if bootstrap and rows else None
    for m in METRICS:
        v = np.array([r[m] for r in rows if r[m] is not None], np.float64)
        out[m] = {
            "mean": float(v.mean()) if len(v) else None
        }  # None: no triplet defines it (precision, no predictions)
        if bootstrap:
            same = shared is not None and len(v) == shared.shape[1]
            lo, hi = M.bootstrap_ci(v, bootstrap, index=shared if same else None)
            out[m]["ci95"] = [lo, hi]
    return out


GROUPS = (
    (
        "physical",
        "would the top-ranked grasps work (sixdtg.verdict, the top 50 judged; SR at mu 0.8)",
        M.PHYSICAL_METRICS,
    ),
    ("paper protocol", "pose match to a ground-truth task grasp, 3 cm / 30 deg (strict: 1.5 cm / 15 deg)", None),
)
"""The metric groups of :func:`format_table`, in order: (name, what it measures, metrics; None: the rest)."""


def _metric_lines(metrics: dict) -> list[str]:
    """The table rows of the result's metrics, group by group (a group the result lacks is left out: results
    of scorer 2.0 have no physical metrics)."""
    lines = [f"{'metric':<24} {'value':>7}  95% CI"]
    named = {m for _, _, ms in GROUPS if ms for m in ms}
    for name, what, ms in GROUPS:
        keys = [m for m in (ms if ms is not None else [m for m in metrics if m not in named]) if m in metrics]
        if not keys:
            continue
        lines.append(f"-- {name}: {what}")
        for m in keys:
            v = metrics[m]
            ci = v.get("ci95")
            if v["mean"] is None:
                lines.append(f"{m:<24} {'-':>7}  (no triplet with predictions)")
                continue
            lines.append(
                f"{m:<24} {100 * v['mean']:7.2f}  " + (f"[{100 * ci[0]:.2f}, {100 * ci[1]:.2f}]" if ci else "")
            )
    return lines


def format_table(result: dict) -> str:
    """A readable terminal table of a one-stage result: the physical metrics (the headline), then the
    paper's protocol (the pose match), the top-1 verdicts and the per-task table."""
    g = result.get("grasps_per_triplet", {})
    lines = [
        f"{result['method']} on {result['split']} ({result['n_triplets']} triplets), one-stage track, scorer "
        f"{result['scorer_version']}, dataset {result['dataset_hash'][:12]}; grasps per triplet: mean "
        f"{g.get('mean', 0):.1f}, max {g.get('max', 0)}"
        + (
            f" (over {fmt.MANY_GRASPS}: success_rate@all is flagged on the leaderboard)"
            if g.get("max", 0) > fmt.MANY_GRASPS
            else ""
        )
    ]
    lines += _metric_lines(result["metrics"])
    reasons = (result.get("physical") or {}).get("top1_reasons")
    if reasons:
        lines.append("top-1 verdicts: " + (", ".join(f"{k} {n}" for k, n in reasons.items() if n) or "none"))
    lines.append("")
    keys = [
        k
        for k in (
            "physical_success_rate@1",
            "task_ap",
            "success_rate@1",
            "success_rate@10",
            "precision",
            "coverage@all",
        )
        if k in result["metrics"]
    ]
    w = [max(16, len(k)) for k in keys]
    lines.append(f"{'per task':<18} " + " ".join(f"{k:>{n}}" for k, n in zip(keys, w)))
    for t, vals in result["breakdowns"]["task"].items():
        cells = [f"{'-':>{n}}" if vals.get(k) is None else f"{100 * vals[k]:{n}.2f}" for k, n in zip(keys, w)]
        lines.append(f"{t:<18} " + " ".join(cells))
    return "\n".join(lines)
