"""The two-stage track (the paper's protocol for methods handed the ground-truth stable grasps): the
candidate sets, the two-stage submission file (format ``sixdtg-two-stage`` version 1), its validation
and its scoring.

**Candidates.** The candidates of triplet (P, o, t) are all the scene-level stable grasps of the target
object o in its scene (every collision-free grasp, with or without a task), in the view's camera frame,
ordered by their row in the asset's object-level grasps (``grasp_source``, ascending; this is also the
order of the scene store and of :attr:`sixdtg.dataset.Triplet.stable_grasps`). Each carries its true
task bit mask (bit = task id of ``annotations/vocabulary.json``; 0 = stable only). The candidates of a
triplet do not depend on its task: the triplets of one object in one view share them.

**Submission** (HDF5, like the predictions file v1; the one place that defines it is this module):
root attributes ``format`` = "sixdtg-two-stage", ``format_version`` = 1, ``dataset_hash`` (the
dataset's benchmark hash), ``split``, ``method``; datasets ``triplet_ids`` (T,) fixed-length ASCII,
``offsets`` (T+1,) integer, ``labels`` (M,) integer: for candidate j of triplet i (row
``offsets[i] + j``) the task id assigned to it, or -1 for none; optional ``scores`` (M,) float (the
confidence of the label; not used by the metrics). Triplet i must have exactly as many labels as it
has candidates. Files are untrusted: sizes, shapes and dtypes are checked before data is read, and
every problem is listed with its code.

Metrics are defined in :mod:`sixdtg.benchmark.metrics` (task-classification precision, micro and
macro, per class, accuracy and recall).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sixdtg import format as fmt
from sixdtg.benchmark import metrics as M
from sixdtg import untrusted
from sixdtg.benchmark.predictions import check_ids, check_offsets, file_sha256, read_checked
from sixdtg.problems import Problem, ValidationError
from sixdtg.errors import InputError
from sixdtg.vocab import vocabulary
from sixdtg.fileio import h5_writing, temp_beside

FORMAT = fmt.TWO_STAGE_FORMAT
VERSION = fmt.TWO_STAGE_VERSION
ATTRS = fmt.TWO_STAGE_ATTRS
ARRAYS = fmt.TWO_STAGE_ARRAYS
MAX_BYTES = 1024**3
"""Largest two-stage file read (a paper-scale file is a few MB)."""
NONE = M.NONE_LABEL

CODES = {
    "E001": "file cannot be read as HDF5",
    "E002": "missing or wrong root attribute (format, format_version, dataset_hash, split, method)",
    "E003": "file (or its data once decompressed) larger than the limit",
    "E010": "triplet ids of the split missing from the file",
    "E011": "triplet ids not in the split",
    "E012": "duplicate triplet ids",
    "E020": "missing dataset or wrong shape",
    "E021": "wrong dtype",
    "E030": "NaN or inf scores",
    "E032": "label not a task id of the vocabulary nor -1 (none)",
    "E040": "offsets not monotone, not starting at 0, or not ending at M",
    "E041": "number of labels of a triplet differs from its number of candidates",
    "E060": "dataset hash differs from the dataset's benchmark hash",
    "E061": "split is not one of the dataset's splits",
}
CODES.update(untrusted.CODES)
CODES.update({
    "E013": f"triplet ids longer than {untrusted.MAX_ID_BYTES} bytes",
    "E051": "more rows than the split allows (one per triplet; labels at most the split's candidates)",
})
CODES = dict(sorted(CODES.items()))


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
    return Candidates(T_cw @ sc["grasp_pose"][rows].astype(np.float64), sc["grasp_task_mask"][rows].astype(np.uint8),
                      sc["grasp_source"][rows].astype(np.int32))


def candidate_masks(ctx, indices, *, progress: bool = False) -> list[np.ndarray]:
    """The true task masks (S_i,) uint8 of the candidates of each triplet in ``indices`` (scene arrays
    only: no camera, no view). Read shard by shard whatever the order of ``indices``; ``progress``
    shows a bar over the triplets (a paper-scale split reads every scene of the split)."""
    from sixdtg.parallel import progress_bar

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
    from sixdtg.benchmark.truth import GroundTruth

    masks = candidate_masks(GroundTruth(ds), ds.split_indices(split))
    n = len(vocabulary().tasks)
    e = M.random_classifier_expectation(masks, n)
    e["n_classes"] = n
    return e


# --- the file ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TwoStageSubmission:
    """A read two-stage file. labels (M,) int64 (task id or -1), scores (M,) float64 or None."""

    path: str
    method: str
    split: str
    dataset_hash: str
    triplet_ids: list
    offsets: np.ndarray
    labels: np.ndarray
    scores: np.ndarray | None
    sha256: str

    def of(self, i: int) -> slice:
        return slice(int(self.offsets[i]), int(self.offsets[i + 1]))


def write_two_stage(path, *, triplet_ids, labels, dataset_hash: str, split: str, method: str, scores=None) -> Path:
    """Write a two-stage submission in one call. ``labels`` (and ``scores``) are lists, one (S_i,) array
    per triplet in the order of ``triplet_ids``, in candidate order; a label is a task id or -1 (none).
    Written to a temporary name and renamed."""
    path = Path(path)
    ids = [str(t) for t in triplet_ids]
    if len(labels) != len(ids) or (scores is not None and len(scores) != len(ids)):
        raise InputError("write_two_stage: triplet_ids, labels (and scores) need one entry per triplet")
    lab = [np.asarray(x).reshape(-1) for x in labels]
    offsets = np.zeros(len(ids) + 1, np.int64)
    offsets[1:] = np.cumsum([len(x) for x in lab])
    L = np.concatenate(lab).astype(np.int64) if lab else np.zeros(0, np.int64)
    if len(L) and (L.min() < NONE or L.max() > 127):
        raise InputError(f"write_two_stage: labels must be task ids or {NONE} (none), found {int(L.min())}..{int(L.max())}")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_beside(path)  # a fresh name: a file of the user's called NAME.tmp is never touched
    width = max([len(i) for i in ids] + [1])
    with h5_writing(tmp) as f:
        for k, v in (("format", FORMAT), ("format_version", VERSION), ("dataset_hash", dataset_hash), ("split", split),
                     ("method", method)):
            f.attrs[k] = v
        f.create_dataset("triplet_ids", data=np.array([i.encode("ascii") for i in ids], dtype=f"S{width}"))
        f.create_dataset("offsets", data=offsets)
        f.create_dataset("labels", data=L.astype(np.int8))
        if scores is not None:
            S = [np.asarray(s, np.float64).reshape(-1) for s in scores]
            if [len(s) for s in S] != [len(x) for x in lab]:
                raise InputError("write_two_stage: each triplet needs as many scores as labels")
            f.create_dataset("scores", data=np.concatenate(S) if S else np.zeros(0))
    os.replace(tmp, path)
    return path


def read_two_stage(path, *, expected: dict | None = None, dataset_hash: str | None = None, n_classes: int | None = None,
                   splits=fmt.SPLITS, known_ids=None, max_candidates: int | None = None) -> TwoStageSubmission:
    """Read and validate a two-stage file; raises :class:`ValidationError` listing every problem.

    expected : ``{triplet id: number of candidates}`` of the split (missing/extra ids and label counts),
        or None to skip those checks.
    dataset_hash : the dataset's benchmark hash, or None to skip that check.
    n_classes : labels must lie in [-1, n_classes) (default: the vocabulary's task count).
    known_ids : every triplet id of the dataset: when ``expected`` is None (the file names no valid split),
        ids are still checked against them, and the id rows are capped by their number.
    max_candidates : with ``known_ids``, the most candidate rows the dataset can have (caps the labels).
    The file goes through the same untrusted-file checks as a predictions file
    (:func:`sixdtg.benchmark.predictions.read_checked`).
    """
    path = Path(path)
    n_classes = len(vocabulary().tasks) if n_classes is None else n_classes
    problems: list[Problem] = []
    caps = None
    if expected is not None or known_ids is not None:  # one row per triplet; labels: at most the candidates
        n = max(len(expected if expected is not None else known_ids), 1)
        total = int(sum(expected.values())) if expected is not None else max_candidates
        caps = {"triplet_ids": n, "offsets": n + 1}
        if total is not None:
            caps.update(labels=max(total, 1), scores=max(total, 1))

    def checks_of(found):
        T_n = found["triplet_ids"].shape[0] if "triplet_ids" in found and found["triplet_ids"].ndim == 1 else None
        M_n = found["labels"].shape[0] if "labels" in found and found["labels"].ndim == 1 else None
        return {"triplet_ids": ((T_n,), "S", True), "offsets": (((T_n + 1) if T_n is not None else None,), "iu", True),
                "labels": ((M_n,), "iu", True), "scores": ((M_n,), "f", False)}

    attrs, data = read_checked(path, ("triplet_ids", "offsets", "labels", "scores"), checks_of, max_bytes=MAX_BYTES,
                               max_rows=caps, problems=problems, min_itemsize=8,
                               header=dict(fmt_name=FORMAT, version=VERSION, splits=splits, dataset_hash=dataset_hash))
    M_n = len(data["labels"]) if "labels" in data else None
    ids = check_ids(data, attrs, problems, list(expected) if expected is not None else None, known_ids)
    if "labels" in data:
        lab = data["labels"].astype(np.int64)
        bad = np.nonzero((lab < NONE) | (lab >= n_classes))[0]
        if len(bad):
            problems.append(Problem("E032", f"/labels must be task ids 0..{n_classes - 1} or {NONE} (none)",
                                    [f"row {int(b)}: {int(lab[b])}" for b in bad[:5]], len(bad)))
    if "scores" in data and not np.isfinite(data["scores"]).all():
        bad = np.nonzero(~np.isfinite(data["scores"]))[0]
        problems.append(Problem("E030", "/scores has NaN or inf values", bad[:5].tolist(), len(bad)))
    n = check_offsets(data, M_n, problems)
    if n is not None and ids is not None and expected is not None:
        wrong = [(t, int(k), expected[t]) for t, k in zip(ids, n) if t in expected and expected[t] != k]
        if wrong:
            problems.append(Problem("E041", "a triplet needs exactly one label per candidate",
                                    [f"{t}: {k} labels, {e} candidates" for t, k, e in wrong[:5]], len(wrong)))
    if problems:
        raise ValidationError(path, problems)
    return TwoStageSubmission(str(path), attrs["method"], attrs["split"], attrs["dataset_hash"], ids,
                              data["offsets"].astype(np.int64), data["labels"].astype(np.int64),
                              data["scores"].astype(np.float64) if "scores" in data else None, file_sha256(path))


def _expected(ds, path, progress: bool = False) -> tuple[dict | None, np.ndarray | None, list | None]:
    """(``{id: n candidates}``, dataset indices, candidate masks) of the split the file names (all None when
    it names no valid split: the reader reports it)."""
    from sixdtg.benchmark.truth import GroundTruth

    split = untrusted.peek_attr(path, "split", MAX_BYTES)
    if not isinstance(split, str) or split not in fmt.SPLITS:
        return None, None, None
    idx = ds.split_indices(split)
    masks = candidate_masks(GroundTruth(ds), idx, progress=progress)
    ids = ds.ids
    return {ids[i]: len(m) for i, m in zip(idx, masks)}, idx, masks


def _whole_dataset(ds) -> dict:
    """``known_ids`` and ``max_candidates`` of :func:`read_two_stage` for a file that names no valid split:
    every id, and a bound on the candidate rows from the scene summary (every kept grasp, in every view,
    once per task), so that nothing is read per triplet."""
    summ = ds.attrs.get("scenes_summary") or {}
    kept = summ.get("grasps_kept")
    bound = int(kept) * ds.render_cfg.views_per_scene * len(vocabulary().tasks) if isinstance(kept, int) else None
    return {"known_ids": ds.ids, "max_candidates": bound}


def validate(path, ds) -> TwoStageSubmission:
    """Read and validate a two-stage file against a dataset: ids of its split, one label per candidate,
    the benchmark hash."""
    from sixdtg.benchmark.truth import dataset_hash

    expected, _, _ = _expected(ds, path)
    return read_two_stage(path, expected=expected, dataset_hash=dataset_hash(ds),
                          **(_whole_dataset(ds) if expected is None else {}))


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


def score(path, ds, *, per_triplet_csv=None, bootstrap: int = 1000, progress: bool = False) -> dict:
    """Validate and score a two-stage file. Returns the result dict (``docs/benchmark.md``); ``progress``
    shows a bar while the split's candidates are read."""
    from sixdtg.benchmark.scorer import SCORER_VERSION, TWO_STAGE, label_rows, write_csv
    from sixdtg.benchmark.truth import dataset_hash

    expected, idx, masks = _expected(ds, path, progress)
    sub = read_two_stage(path, expected=expected, dataset_hash=dataset_hash(ds),
                         **(_whole_dataset(ds) if expected is None else {}))
    voc = vocabulary()
    n = len(voc.tasks)
    mask_of = {ds.ids[i]: m for i, m in zip(idx, masks)}
    rows = []
    for j, tid in enumerate(sub.triplet_ids):
        c = M.classification_counts(sub.labels[sub.of(j)], mask_of[tid], n)
        m = M.classification_metrics(c, n)
        rows.append({"index": ds.index_of(tid), "_counts": c, "n_candidates": int(c[2 * n]), "n_labelled": int(c[2 * n + 1]),
                     "n_assigned": int(c[:n].sum()), "n_right": int(c[n:2 * n].sum()),
                     **{name: (None if not np.isfinite(m[k]) else float(m[k])) for k, name in _NAMES.items()}})
    label_rows(rows, ds)
    C = np.array([r.pop("_counts") for r in rows]).reshape(len(rows), 2 * n + 4)
    metrics, per_class = _pooled(C, n, voc.tasks, bootstrap)
    exp = M.random_classifier_expectation([mask_of[r["id"]] for r in rows], n)
    result = {
        "track": TWO_STAGE, "scorer_version": SCORER_VERSION, "format": FORMAT, "format_version": VERSION,
        "dataset_hash": dataset_hash(ds), "submission_sha256": sub.sha256, "method": sub.method, "split": sub.split,
        "n_triplets": len(rows), "n_candidates": int(C[:, 2 * n].sum()), "n_labelled": int(C[:, 2 * n + 1].sum()),
        "metrics": metrics, "per_class": per_class,
        "random_expectation": {_NAMES[k]: exp[k] for k in ("precision", "precision_macro")} | {
            "labelled_share": exp["labelled_share"], "n_classes": n},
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
        write_csv(per_triplet_csv, rows, ["id", "split", "category", "task", "n_candidates", "n_labelled", "n_assigned",
                                          "n_right", *METRICS])
    return result


def format_table(result: dict) -> str:
    """A readable terminal table of a two-stage result."""
    def pct(v):
        return "   -   " if v is None else f"{100 * v:7.2f}"

    e = result.get("random_expectation", {})
    lines = [f"{result['method']} on {result['split']} ({result['n_triplets']} triplets, {result['n_candidates']} candidates, "
             f"{100 * result['n_labelled'] / max(1, result['n_candidates']):.1f}% with a task), two-stage track, scorer "
             f"{result['scorer_version']}, dataset {result['dataset_hash'][:12]}",
             f"{'metric':<22} {'value':>7}  95% CI"]
    for m, v in result["metrics"].items():
        ci = v.get("ci95")
        lines.append(f"{m:<22} {pct(v['mean'])}  " + (f"[{pct(ci[0]).strip()}, {pct(ci[1]).strip()}]" if ci else ""))
    if e:
        lines.append(f"{'Random expects':<22} {pct(e.get('task_precision'))}  (task_precision of a uniform draw from all "
                     f"{e.get('n_classes')} tasks: mean number of true tasks per candidate / {e.get('n_classes')})")
    lines += ["", f"{'per class':<22} {'precision':>9} {'assigned':>9}"]
    for t, v in result["per_class"].items():
        lines.append(f"{t:<22} {pct(v['mean']):>9} {v['assigned']:>9}")
    return "\n".join(lines)


def expected_input_format() -> str:
    """The two-stage submission format, as printed by ``sixdtg score --print-format``."""
    voc = vocabulary()
    lines = [f"{FORMAT} version {VERSION} (HDF5)", "", "root attributes:"] + [f"  {a}" for a in ATTRS]
    lines += ["", "datasets:"] + [f"  /{a.path:<12} {a.shape:<7} {a.dtype:<26} {a.doc}" for a in ARRAYS]
    lines += ["", "labels: " + ", ".join(f"{i} {t}" for i, t in enumerate(voc.tasks)) + f", {NONE} none",
              "candidates of a triplet: every scene-level stable grasp of the target, ordered by its row in the",
              "asset's object-level grasps. Get them (with their true task masks) from Python:",
              "  from sixdtg.benchmark.scorer import GroundTruth",
              "  from sixdtg.benchmark.two_stage_track import candidates, write_two_stage",
              "  c = candidates(GroundTruth(ds), i)     # c.transforms (S,4,4) T_cam_gripper, c.task_mask (S,)",
              "  write_two_stage(path, triplet_ids=..., labels=[...], dataset_hash=ds.benchmark_hash, split='test',",
              "                  method='mine')",
              "", "error codes:"] + [f"  {k} {v}" for k, v in CODES.items()]
    return "\n".join(lines)
