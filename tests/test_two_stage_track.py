"""The two-stage track: candidate sets, the two-stage file and its validation corpus, the classification
metrics (hand-counted golden numbers, bootstrap against a naive loop) and the CLI."""

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from sixdtg.benchmark import metrics as M
from sixdtg.benchmark.predictions import ValidationError
from sixdtg.benchmark.scorer import score, validate
from sixdtg.benchmark.truth import GroundTruth
from sixdtg.benchmark.two_stage_file import NONE, read_two_stage, write_two_stage
from sixdtg.benchmark.two_stage_track import candidate_masks, candidates
from sixdtg.cli import main
from sixdtg.vocab import vocabulary


@pytest.fixture(scope="module")
def cands(ds):
    ctx = GroundTruth(ds)
    idx = ds.split_indices("test")
    return [(ds.ids[i], int(i), candidates(ctx, int(i))) for i in idx]


def _lowest_task(mask):
    """The ground truth as labels: each candidate's lowest true task, none when it has no task."""
    m = np.asarray(mask, np.int64)
    low = np.array([(int(x) & -int(x)).bit_length() - 1 if x else NONE for x in m], np.int64)
    return low


def _write(path, ds, cands, make, **kw):
    args = dict(dataset_hash=ds.benchmark_hash, split="test", method="t")
    args.update(kw)
    return write_two_stage(path, triplet_ids=[t for t, _, _ in cands], labels=[make(c) for _, _, c in cands], **args)


def test_candidates_are_the_targets_stable_grasps_in_source_order(ds, cands):
    """A triplet's candidates are its target's stable grasps in ascending source order, the queried task's bit picks
    out exactly its ground truth, and candidate_masks agrees in any order."""
    voc = vocabulary()
    for _tid, i, c in cands:
        t = ds[i]
        assert len(c.transforms) == len(t.stable_grasps) and len(c.task_mask) == len(c.source)
        np.testing.assert_allclose(c.transforms, t.stable_grasps, atol=1e-9)
        assert (np.diff(c.source) > 0).all()  # ascending row of the object-level grasp, no repeats
        # the ground-truth task grasps are exactly the candidates with the queried task's bit
        bit = 1 << voc.task_id(t.task)
        np.testing.assert_allclose(c.transforms[(c.task_mask & bit) != 0], t.gt_grasps, atol=1e-9)
    masks = candidate_masks(GroundTruth(ds), [i for _, i, _ in cands][::-1])
    for (_, _, c), m in zip(cands[::-1], masks):
        np.testing.assert_array_equal(c.task_mask, m)


def test_ground_truth_labels_score_exactly_one(tmp_path, ds, cands):
    """Ground-truth labels (lowest or highest true task) score 1 on every two-stage metric, and labels of a task the
    candidate lacks score 0."""
    p = _write(tmp_path / "gt.h5", ds, cands, lambda c: _lowest_task(c.task_mask))
    r = score(p, ds, bootstrap=100)
    for k in ("task_precision", "task_precision_macro", "task_accuracy", "task_recall"):
        assert r["metrics"][k]["mean"] == 1.0, k
    assert r["track"] == "two-stage" and r["n_candidates"] == sum(len(c.task_mask) for _, _, c in cands)
    # a candidate with several true tasks is right for any of them: its highest task scores 1 too
    high = lambda c: np.array([int(x).bit_length() - 1 if x else NONE for x in c.task_mask])  # noqa: E731
    assert (
        score(_write(tmp_path / "hi.h5", ds, cands, high), ds, bootstrap=0)["metrics"]["task_precision"]["mean"] == 1.0
    )
    # every label shifted to a task the candidate does not have scores 0
    n = len(vocabulary().tasks)

    def wrong(c):
        out = []
        for x in c.task_mask:
            out.append(next(k for k in range(n) if not (int(x) >> k) & 1))
        return np.array(out)

    r = score(_write(tmp_path / "w.h5", ds, cands, wrong), ds, bootstrap=0)
    assert r["metrics"]["task_precision"]["mean"] == 0.0 and r["metrics"]["task_recall"]["mean"] == 0.0


def test_classification_metrics_golden_counts():
    """Six candidates counted by hand. Tasks: 0, 1, 2. Masks: {0}, {0,1}, {}, {2}, {1}, {}.
    Labels: 0 (right), 1 (right: any true task), 0 (wrong), none (wrong: it has task 2), 1 (right),
    none (right: no task)."""
    mask = np.array([0b001, 0b011, 0, 0b100, 0b010, 0], np.uint8)
    lab = np.array([0, 1, 0, NONE, 1, NONE])
    c = M.classification_counts(lab, mask, 3)
    # assigned per class, right per class, pairs, labelled, right none, assigned none
    assert c.tolist() == [2, 2, 0, 1, 2, 0, 6, 4, 1, 2]
    m = M.classification_metrics(c, 3)
    assert m["precision"] == pytest.approx(3 / 4)  # 3 right of 4 labels given
    assert m["precision_macro"] == pytest.approx((1 / 2 + 2 / 2) / 2)  # class 2 never assigned: left out
    assert m["accuracy"] == pytest.approx(4 / 6)
    assert m["recall"] == pytest.approx(3 / 4)  # 3 of the 4 candidates with a task got one of theirs
    assert np.isnan(m["per_class"][2])
    e = M.random_classifier_expectation([mask], 3)
    assert e["precision"] == pytest.approx((1 + 2 + 0 + 1 + 1 + 0) / 6 / 3)
    assert e["labelled_share"] == pytest.approx(4 / 6)


def test_pooled_bootstrap_equals_a_naive_resampling_loop():
    """The bootstrap by resampling weights over pooled counts equals summing the resampled triplets' counts one by
    one."""
    rng = np.random.default_rng(0)
    counts = np.stack(
        [
            M.classification_counts(rng.integers(-1, 3, 30), rng.integers(0, 8, 30).astype(np.uint8), 3)
            for _ in range(25)
        ]
    )
    idx = M.resample_index(len(counts), 40)
    fast = M.classification_metrics(M.resample_weights(idx) @ counts, 3)["precision"]
    naive = [M.classification_metrics(counts[row].sum(0), 3)["precision"] for row in idx]
    np.testing.assert_allclose(fast, naive, rtol=1e-12)


def test_round_trip(tmp_path, ds, cands):
    """A two-stage file with labels and scores written and validated reads back the same method, ids, labels and a
    SHA-256."""
    labels = [np.arange(len(c.task_mask)) % 8 - 1 for _, _, c in cands]
    p = write_two_stage(
        tmp_path / "r.h5",
        triplet_ids=[t for t, _, _ in cands],
        labels=labels,
        scores=[np.linspace(0, 1, len(x)) for x in labels],
        dataset_hash=ds.benchmark_hash,
        split="test",
        method="rt",
    )
    r = validate(p, ds)
    assert r.method == "rt" and r.triplet_ids == [t for t, _, _ in cands]
    np.testing.assert_array_equal(r.labels, np.concatenate(labels))
    assert len(r.sha256) == 64 and r.scores is not None


def _set(f, name, data):
    del f[name]
    f[name] = data


CORPUS = {
    "E002": lambda f: f.attrs.__setitem__("format_version", 9),
    "E010": lambda f: (
        _set(f, "triplet_ids", f["triplet_ids"][1:]),
        _set(f, "offsets", f["offsets"][1:] - f["offsets"][1]),
        _set(f, "labels", f["labels"][f["offsets"][1] :]),
    ),
    "E011": lambda f: _set(f, "triplet_ids", np.array([b"s999999-v0-o0-cut"] + list(f["triplet_ids"][1:]))),
    "E012": lambda f: _set(f, "triplet_ids", np.array([f["triplet_ids"][1]] + list(f["triplet_ids"][1:]))),
    "E020": lambda f: _set(f, "labels", f["labels"][()].reshape(-1, 1)),
    "E021": lambda f: _set(f, "labels", f["labels"][()].astype(np.float32)),
    "E030": lambda f: f.create_dataset("scores", data=np.where(np.arange(len(f["labels"])) == 3, np.inf, 0.5)),
    "E032": lambda f: _set(f, "labels", np.where(np.arange(len(f["labels"])) == 2, 7, f["labels"][()])),
    "E040": lambda f: _set(f, "offsets", f["offsets"][()][::-1].copy()),
    "E041": lambda f: (_set(f, "labels", f["labels"][1:]), _set(f, "offsets", np.r_[0, f["offsets"][1:] - 1])),
    "E060": lambda f: f.attrs.__setitem__("dataset_hash", "0" * 64),
    "E061": lambda f: f.attrs.__setitem__("split", "validation"),
}


@pytest.mark.parametrize("code", sorted(CORPUS))
def test_broken_two_stage_files_get_their_error_code(tmp_path, ds, cands, code):
    """Each broken two-stage file of the corpus is refused by the scorer with its own error code and its path."""
    p = _write(tmp_path / f"{code}.h5", ds, cands, lambda c: np.zeros(len(c.task_mask), int))
    with h5py.File(p, "a") as f:
        CORPUS[code](f)
    with pytest.raises(ValidationError) as e:
        score(p, ds, bootstrap=0)
    assert code in {pr.code for pr in e.value.problems}, str(e.value)
    assert str(p) in str(e.value)


def test_not_hdf5_and_wrong_labels_at_writing(tmp_path, ds, cands):
    """Reading a file that is not HDF5 is E001, and the writer refuses labels that are not task ids."""
    bad = tmp_path / "x.h5"
    bad.write_bytes(b"no")
    with pytest.raises(ValidationError, match="E001"):
        read_two_stage(bad)
    from sixdtg.errors import InputError

    with pytest.raises(InputError, match="labels must be task ids"):
        _write(tmp_path / "y.h5", ds, cands, lambda c: np.full(len(c.task_mask), -5))


def test_cli_validate_and_score_two_stage(tmp_path, ds, cands, small_dataset):
    """`sixdtg validate` and `sixdtg score` on a two-stage file: the result JSON and per-triplet CSV, and blank
    precision for a file of all none."""
    import json

    p = _write(tmp_path / "c.h5", ds, cands, lambda c: _lowest_task(c.task_mask))
    r = CliRunner().invoke(main, ["validate", str(p), "--dataset", str(small_dataset)])
    assert r.exit_code == 0 and "two-stage track" in r.output, r.output
    r = CliRunner().invoke(
        main,
        [
            "score",
            str(p),
            "--dataset",
            str(small_dataset),
            "--out",
            str(tmp_path / "r.json"),
            "--per-triplet",
            str(tmp_path / "r.csv"),
        ],
    )
    assert r.exit_code == 0, r.output
    assert "task_precision" in r.output and "100.00" in r.output
    res = json.loads((tmp_path / "r.json").read_text())
    assert res["dataset_hash"] == ds.benchmark_hash and set(res["per_class"]) == set(vocabulary().tasks)
    assert (tmp_path / "r.csv").read_text().count("\n") == len(cands) + 1
    # a file of all "none": no label given, so precision is blank, accuracy counts the task-less candidates
    p0 = _write(tmp_path / "n.h5", ds, cands, lambda c: np.full(len(c.task_mask), NONE))
    res0 = score(p0, ds, bootstrap=0, per_triplet_csv=tmp_path / "n.csv")
    assert res0["metrics"]["task_precision"]["mean"] is None and res0["metrics"]["task_recall"]["mean"] == 0.0
    import csv

    rows = list(csv.DictReader(open(tmp_path / "n.csv")))
    assert len(rows) == len(cands) and all(r["task_precision"] == "" and r["n_assigned"] == "0" for r in rows)
    assert all(r["task_recall"] == "0.0" for r in rows if r["n_labelled"] != "0")
