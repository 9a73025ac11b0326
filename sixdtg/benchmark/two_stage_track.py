"""The two-stage track (the paper's protocol for methods handed the ground-truth stable grasps): the
candidate sets and the scoring of a two-stage submission.

**Candidates.** The candidates of triplet (P, o, t) are all the scene-level stable grasps of the target
object o in its scene (every collision-free grasp, with or without a task), in the view's camera frame,
ordered by their row in the asset's object-level grasps (``grasp_source``, ascending; this is also the
order of the scene store and of :attr:`sixdtg.dataset.Triplet.stable_grasps`). Each carries its true
task bit mask (bit = task id of ``annotations/vocabulary.json``; 0 = stable only). The candidates of a
triplet do not depend on its task: the triplets of one object in one view share them.

**Submission**: the two-stage file, defined, read and checked in :mod:`sixdtg.benchmark.two_stage_file`;
:func:`sixdtg.benchmark.scorer.open_submission` opens it once and hands the record to :func:`score_two_stage`.

Metrics are defined in :mod:`sixdtg.benchmark.metrics` (task-classification precision, micro and
macro, per class, accuracy and recall).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sixdtg import format as fmt
from sixdtg.benchmark import metrics as M
from sixdtg.benchmark.results import SCORER_VERSION, label_rows, write_csv
from sixdtg.benchmark.truth import GroundTruth, dataset_hash
from sixdtg.benchmark.two_stage_file import FORMAT, VERSION, TwoStageSubmission
from sixdtg.parallel import progress_bar
from sixdtg.vocab import vocabulary

# --- candidates -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class Candidates:
    """The candidates of one triplet: transforms (S, 4, 4) float64 T_cam_gripper, task_mask (S,) uint8
    true task bits, source (S,) int32 row of each in the asset's object-level grasps (ascending)."""

    transforms: np.ndarray
    task_mask: np.ndarray
    source: np.ndarray


def _rows(sc: dict, k: int) -> np.ndarray:
    """Rows of scene ``sc``'s grasps that belong to object k, in candidate order (by grasp_source)."""
    rows = np.nonzero(sc["grasp_object"] == k)[0]
    return rows[np.argsort(sc["grasp_source"][rows], kind="stable")]


def candidates(ctx, i: int) -> Candidates:
    """The candidates of triplet i (``ctx``: a :class:`sixdtg.benchmark.truth.GroundTruth`)."""
    t = ctx.ds.table
    sc = ctx.scene(int(t["scene_index"][i]))
    rows = _rows(sc, int(t["object"][i]))
    T_cw = np.linalg.inv(ctx.camera(int(t["view_index"][i])))
    return Candidates(
        T_cw @ sc["grasp_pose"][rows].astype(np.float64),
        sc["grasp_task_mask"][rows].astype(np.uint8),
        sc["grasp_source"][rows].astype(np.int32),
    )


def candidate_masks(ctx, indices, *, progress: bool = False) -> list[np.ndarray]:
    """The true task masks (S_i,) uint8 of the candidates of each triplet in ``indices`` (scene arrays
    only: no camera, no view). Read shard by shard whatever the order of ``indices``; ``progress``
    shows a bar over the triplets (a paper-scale split reads every scene of the split)."""
    t = ctx.ds.table
    indices = np.asarray(indices, np.int64)
    out: list = [None] * len(indices)
    bar = progress_bar(len(indices), "candidates", "triplet", progress)
    try:
        for p in np.argsort(t["scene_index"][indices], kind="stable"):
            i = int(indices[p])
            sc = ctx.scene(int(t["scene_index"][i]))
            out[p] = sc["grasp_task_mask"][_rows(sc, int(t["object"][i]))].astype(np.uint8)
            bar.update(1)
    finally:
        bar.close()
    return out


def random_expectation(ds, split: str = "test") -> dict:
    """What the paper's Random (a class drawn uniformly from all the tasks of the vocabulary for every
    candidate) is expected to score on a split (:func:`sixdtg.benchmark.metrics.random_classifier_expectation`)."""
    masks = candidate_masks(GroundTruth(ds), ds.split_indices(split))
    n = len(vocabulary().tasks)
    e = M.random_classifier_expectation(masks, n)
    e["n_classes"] = n
    return e


# --- what a split expects -------------------------------------------------------------------------


def expected_of(ds, split, *, progress: bool = False) -> tuple[dict | None, np.ndarray | None, list | None]:
    """(``{id: n candidates}``, dataset indices, candidate masks) of the split a file names (all None when
    it names no valid split: the reader reports it)."""
    if not isinstance(split, str) or split not in fmt.SPLITS:
        return None, None, None
    idx = ds.split_indices(split)
    masks = candidate_masks(GroundTruth(ds), idx, progress=progress)
    ids = ds.ids
    return {ids[i]: len(m) for i, m in zip(idx, masks)}, idx, masks


def whole_dataset(ds) -> dict:
    """``known_ids`` and ``max_candidates`` of :func:`sixdtg.benchmark.two_stage_file.read_two_stage` for a
    file that names no valid split: every id, and a bound on the candidate rows from the scene summary (every kept grasp, in every view,
    once per task), so that nothing is read per triplet."""
    summ = ds.attrs.get("scenes_summary") or {}
    kept = summ.get("grasps_kept")
    bound = int(kept) * ds.render_cfg.views_per_scene * len(vocabulary().tasks) if isinstance(kept, int) else None
    return {"known_ids": ds.ids, "max_candidates": bound}


# --- scoring ----------------------------------------------------------------------------------------

METRICS = ("task_precision", "task_precision_macro", "task_accuracy", "task_recall")
"""Result names of the pooled metrics (``metrics.classification_metrics``: precision, precision_macro,
accuracy, recall); per-class precision is under ``per_class``."""
_NAMES = dict(zip(("precision", "precision_macro", "accuracy", "recall"), METRICS))


def _ci(values: np.ndarray) -> list:
    v = values[np.isfinite(values)]
    return [float(np.percentile(v, 2.5)), float(np.percentile(v, 97.5))] if len(v) else [None, None]


def _pooled(counts: np.ndarray, n_classes: int, tasks, bootstrap: int) -> tuple[dict, dict]:
    """(metrics, per_class) of summed counts (T, K), with bootstrap intervals over the triplets."""
    tot = M.classification_metrics(counts.sum(0), n_classes)
    boot = None
    if bootstrap and len(counts):
        w = M.resample_weights(M.resample_index(len(counts), bootstrap))
        boot = M.classification_metrics(w @ counts, n_classes)

    def val(x):
        return None if not np.isfinite(x) else float(x)

    out = {}
    for k, name in _NAMES.items():
        out[name] = {"mean": val(tot[k])}
        if boot is not None:
            out[name]["ci95"] = _ci(boot[k])
    per = {}
    assigned = counts.sum(0)[:n_classes]
    for c, t in enumerate(tasks):
        per[t] = {"mean": val(tot["per_class"][c]), "assigned": int(assigned[c])}
        if boot is not None:
            per[t]["ci95"] = _ci(boot["per_class"][:, c])
    return out, per


def score_two_stage(
    sub: TwoStageSubmission, ds, idx: np.ndarray, masks: list, *, per_triplet_csv=None, bootstrap: int = 1000
) -> dict:
    """Score a validated two-stage submission: the result dict (``docs/benchmark.md``). ``idx`` and
    ``masks`` are the split's dataset indices and candidate masks (:func:`expected_of`)."""
    voc = vocabulary()
    n = len(voc.tasks)
    mask_of = {ds.ids[i]: m for i, m in zip(idx, masks)}
    rows = []
    for j, tid in enumerate(sub.triplet_ids):
        c = M.classification_counts(sub.labels[sub.of(j)], mask_of[tid], n)
        m = M.classification_metrics(c, n)
        rows.append(
            {
                "index": ds.index_of(tid),
                "_counts": c,
                "n_candidates": int(c[2 * n]),
                "n_labelled": int(c[2 * n + 1]),
                "n_assigned": int(c[:n].sum()),
                "n_right": int(c[n : 2 * n].sum()),
                **{name: (None if not np.isfinite(m[k]) else float(m[k])) for k, name in _NAMES.items()},
            }
        )
    label_rows(rows, ds)
    C = np.array([r.pop("_counts") for r in rows]).reshape(len(rows), 2 * n + 4)
    metrics, per_class = _pooled(C, n, voc.tasks, bootstrap)
    exp = M.random_classifier_expectation([mask_of[r["id"]] for r in rows], n)
    result: dict = {
        "track": fmt.TWO_STAGE,
        "scorer_version": SCORER_VERSION,
        "format": FORMAT,
        "format_version": VERSION,
        "dataset_hash": dataset_hash(ds),
        "submission_sha256": sub.sha256,
        "method": sub.method,
        "split": sub.split,
        "n_triplets": len(rows),
        "n_candidates": int(C[:, 2 * n].sum()),
        "n_labelled": int(C[:, 2 * n + 1].sum()),
        "metrics": metrics,
        "per_class": per_class,
        "random_expectation": {_NAMES[k]: exp[k] for k in ("precision", "precision_macro")}
        | {"labelled_share": exp["labelled_share"], "n_classes": n},
        "breakdowns": {},
    }
    for key in ("task", "category", "split"):
        groups = sorted({r[key] for r in rows})
        result["breakdowns"][key] = {}
        for g in groups:
            sel = np.array([r[key] == g for r in rows])
            mm, _ = _pooled(C[sel], n, voc.tasks, 0)
            result["breakdowns"][key][g] = {k: v["mean"] for k, v in mm.items()}
    if per_triplet_csv:
        write_csv(
            per_triplet_csv,
            rows,
            ["id", "split", "category", "task", "n_candidates", "n_labelled", "n_assigned", "n_right", *METRICS],
        )
    return result


def format_table(result: dict) -> str:
    """A readable terminal table of a two-stage result."""

    def pct(v):
        return "   -   " if v is None else f"{100 * v:7.2f}"

    e = result.get("random_expectation", {})
    lines = [
        f"{result['method']} on {result['split']} ({result['n_triplets']} triplets, {result['n_candidates']} candidates, "
        f"{100 * result['n_labelled'] / max(1, result['n_candidates']):.1f}% with a task), two-stage track, scorer "
        f"{result['scorer_version']}, dataset {result['dataset_hash'][:12]}",
        f"{'metric':<22} {'value':>7}  95% CI",
    ]
    for m, v in result["metrics"].items():
        ci = v.get("ci95")
        lines.append(f"{m:<22} {pct(v['mean'])}  " + (f"[{pct(ci[0]).strip()}, {pct(ci[1]).strip()}]" if ci else ""))
    if e:
        lines.append(
            f"{'Random expects':<22} {pct(e.get('task_precision'))}  (task_precision of a uniform draw from all "
            f"{e.get('n_classes')} tasks: mean number of true tasks per candidate / {e.get('n_classes')})"
        )
    lines += ["", f"{'per class':<22} {'precision':>9} {'assigned':>9}"]
    for t, v in result["per_class"].items():
        lines.append(f"{t:<22} {pct(v['mean']):>9} {v['assigned']:>9}")
    return "\n".join(lines)
