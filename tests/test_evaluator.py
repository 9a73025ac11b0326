"""The in-memory evaluator (``sixdtg.Evaluator``) against ``sixdtg score`` on the same predictions, its
input rules, and the public PyTorch dataset (``sixdtg.torch``) in a multi-worker DataLoader."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import sixdtg
from sixdtg import format as fmt
from sixdtg.benchmark import write_predictions
from sixdtg.benchmark.scorer import score
from sixdtg.benchmark.truth import GroundTruth, dataset_hash, ground_truth
from sixdtg.dataset import open_dataset
from sixdtg.errors import InputError
from sixdtg.problems import ValidationError


def _split(ds) -> str:
    """The split with the most triplets (the small dataset's counts are the build's, not fixed here)."""
    return max(("test", "train", "val", "test_novel"), key=lambda s: len(ds.split_indices(s)))


def _predictions(ds, split, n=20, seed=0) -> dict:
    """Ground-truth grasps moved by about 2 cm / 20 deg, random scores; the last triplet gets none."""
    ctx = GroundTruth(ds)
    rng = np.random.default_rng(seed)
    out = {}
    idx = ds.split_indices(split)
    for k, i in enumerate(idx):
        gt, _ = ground_truth(ctx, int(i))
        m = 0 if k == len(idx) - 1 or not len(gt) else n
        base = gt[rng.integers(0, len(gt), m)] if m else np.zeros((0, 4, 4))
        T = base.copy()
        if m:
            R = Rotation.from_rotvec(rng.normal(size=(m, 3)) * np.deg2rad(20)).as_matrix()
            T[:, :3, :3] = R @ base[:, :3, :3]
            T[:, :3, 3] += rng.normal(scale=0.02, size=(m, 3))
        out[ds.ids[i]] = {"transforms": T, "scores": rng.random(m)}
    return out


def test_evaluator_matches_sixdtg_score_metric_for_metric(ds, tmp_path):
    """The in-memory Evaluator gives the metrics, breakdowns and triplet count that `sixdtg score` gives for the same
    predictions written to a file."""
    split = _split(ds)
    preds = _predictions(ds, split)
    path = write_predictions(
        tmp_path / "p.h5",
        triplet_ids=list(preds),
        transforms=[p["transforms"] for p in preds.values()],
        scores=[p["scores"] for p in preds.values()],
        dataset_hash=dataset_hash(ds),
        split=split,
        method="m",
    )
    from_file = score(path, ds, bootstrap=200, workers=1)
    ev = sixdtg.Evaluator(ds, split, bootstrap=200)
    in_memory = ev.eval(preds, method="m")
    assert in_memory["n_triplets"] == from_file["n_triplets"] == len(ds.split_indices(split))
    assert in_memory["metrics"] == from_file["metrics"]
    assert in_memory["breakdowns"] == from_file["breakdowns"]
    assert in_memory["dataset_hash"] == ds.benchmark_hash and in_memory["track"] == "one-stage"
    assert 0.0 < from_file["metrics"]["success_rate@1"]["mean"] < 1.0, "the check must see both outcomes"
    # the physical metrics (the verdict of each triplet's top 50) and the top-1 verdict counts, too
    assert in_memory["physical"] == from_file["physical"] and from_file["physical"]["grasps_judged"] > 0
    for k in ("physical_success_rate@1", "physical_success_rate@10", "task_ap"):
        assert in_memory["metrics"][k] == from_file["metrics"][k] and "ci95" in from_file["metrics"][k], k
    assert 0.0 < from_file["metrics"]["physical_success_rate@10"]["mean"] < 1.0
    assert sum(from_file["physical"]["top1_reasons"].values()) == from_file["n_triplets"] - 1  # one empty


def test_evaluator_takes_tuples_and_scores_a_subset(ds):
    """Predictions as (transforms, scores) tuples score as the dict form does, and complete=False scores a subset
    without confidence intervals."""
    split = _split(ds)
    preds = _predictions(ds, split)
    ev = sixdtg.Evaluator(ds.path, split)
    full = ev.eval({k: (v["transforms"], v["scores"]) for k, v in preds.items()})
    assert full["metrics"] == ev.eval(preds)["metrics"]
    some = dict(list(preds.items())[:3])
    part = ev.eval(some, complete=False)
    assert part["n_triplets"] == 3 and "ci95" not in part["metrics"]["success_rate@1"]


@pytest.mark.parametrize(
    "case, code",
    [("missing", "E010"), ("unknown", "E011"), ("nan", "E030"), ("not_rigid", "E031"), ("too_many", "E050")],
)
def test_evaluator_applies_the_rules_of_a_predictions_file(ds, case, code):
    """The Evaluator refuses what a predictions file would be refused for, with the same error code."""
    split = _split(ds)
    preds = _predictions(ds, split, n=3)
    first = next(iter(preds))
    if case == "missing":
        preds.pop(first)
    elif case == "unknown":
        preds["s999999_v0_o0_grasp"] = {"transforms": np.zeros((0, 4, 4)), "scores": np.zeros(0)}
    elif case == "nan":
        preds[first]["transforms"] = np.full((3, 4, 4), np.nan)
    elif case == "not_rigid":
        preds[first]["transforms"] = np.tile(2 * np.eye(4), (3, 1, 1))
    else:
        n = fmt.MAX_GRASPS_PER_TRIPLET + 1
        preds[first] = {"transforms": np.tile(np.eye(4), (n, 1, 1)), "scores": np.zeros(n)}
    with pytest.raises(ValidationError) as e:
        sixdtg.Evaluator(ds, split).eval(preds)
    assert code in str(e.value)


@pytest.mark.parametrize(
    "bad, words",
    [
        ({"transforms": np.zeros((2, 3, 3)), "scores": np.zeros(2)}, "(n, 4, 4)"),
        ({"transforms": np.zeros((2, 4, 4))}, "expected keys"),
        ("grasps", "expected a dict or a (transforms, scores) tuple"),
    ],
)
def test_evaluator_refuses_malformed_entries_naming_the_triplet(ds, bad, words):
    """A malformed entry (wrong shape, missing key, wrong type) is an input error naming the triplet and what was
    expected."""
    split = _split(ds)
    tid = ds.ids[ds.split_indices(split)[0]]
    with pytest.raises(InputError) as e:
        sixdtg.Evaluator(ds, split).eval({tid: bad}, complete=False)
    assert tid in str(e.value) and words in str(e.value)


def test_evaluator_explains_its_input_and_refuses_a_bad_split(ds):
    """Evaluator.expected_input describes the entries it takes, and an unknown split is refused naming the valid
    ones."""
    text = sixdtg.Evaluator.expected_input()
    assert "'transforms'" in text and "'scores'" in text and "T_cam_gripper" in text
    with pytest.raises(InputError, match="valid splits"):
        sixdtg.Evaluator(ds, "testing")


def test_public_torch_dataset_in_a_two_worker_dataloader(small_dataset):
    """sixdtg.torch.TripletDataset batches through a two-worker DataLoader with ragged grasp lists, and its widths
    equal the reader's."""
    torch = pytest.importorskip("torch")
    from sixdtg.torch import RAGGED, TripletDataset, collate

    data = TripletDataset(small_dataset, "train", n_points=512)
    assert len(data) > 0
    loader = torch.utils.data.DataLoader(data, batch_size=2, collate_fn=collate, num_workers=2)
    batch = next(iter(loader))
    assert batch["points"].shape == (2, 512, 3)
    for k in RAGGED:
        assert isinstance(batch[k], list) and len(batch[k]) == 2
    for g, w in zip(batch["gt_grasps"], batch["gt_widths"]):
        assert g.shape[0] == w.shape[0] > 0
    item = data[0]
    t = open_dataset(small_dataset)[int(data.index[0])]
    np.testing.assert_allclose(item["gt_widths"].numpy(), t.gt_widths.astype(np.float32))
    np.testing.assert_allclose(item["stable_widths"].numpy(), t.stable_widths.astype(np.float32))
