"""Baseline 1, the TaskGrasp-style evaluator: crops in the gripper frame, overfitting a fixed item."""

import pytest

torch = pytest.importorskip("torch", reason="install sixdtg[baselines] (torch) to test the baselines")

from sixdtg import gripper  # noqa: E402
from sixdtg.baselines.runtime import seed_everything  # noqa: E402
from sixdtg.baselines.two_stage import EvaluatorConfig, TaskEvaluator, crops, labels_of, loss  # noqa: E402
from sixdtg.torch import TripletDataset  # noqa: E402


@pytest.fixture(scope="module")
def item(small_dataset):
    """The triplet of any split (this overfits, it does not evaluate) with the most task and other stable
    grasps: grasp counts are part of the benchmark identity, so the choice is the same on every machine."""
    best, score = None, 0
    for split in ("train", "val", "test", "test_novel"):
        ds = TripletDataset(small_dataset, split, n_points=1024)
        for k in range(len(ds)):
            it = ds[k]
            lab = labels_of(it["stable_grasps"], it["gt_grasps"])
            s = min(float(lab.sum()), float(len(lab) - lab.sum()))
            if s > score:
                best, score = it, s
    assert score >= 16, "the small dataset should have a triplet with 16 task and 16 other stable grasps"
    return best


def test_crops_are_in_the_gripper_frame(item):
    """The evaluator's crops hold the nearest cloud points in the gripper frame around the finger-pad centre, then
    the gripper's control points, flagged apart."""
    g = item["stable_grasps"][:5]
    c = crops(item["points"], g, 32)
    assert c.shape == (5, 37, 4)
    assert torch.allclose(c[:, 32:, :3], torch.tensor(gripper.CONTROL_POINTS, dtype=torch.float32).expand(5, -1, -1))
    assert (c[:, :32, 3] == 0).all() and (c[:, 32:, 3] == 1).all()
    # the nearest cloud points sit around the finger-pad centre (0, 0, 0.1034) of each grasp
    d = (c[:, :32, :3] - torch.tensor([0, 0, gripper.GRIPPER_DEPTH])).norm(dim=-1)
    assert d.min(1).values.max() < 0.05


def test_evaluator_overfits_a_fixed_item(item):
    """The TaskGrasp-style evaluator trained on one fixed item lowers its loss below 30% of the first."""
    seed_everything(0)
    model = TaskEvaluator(EvaluatorConfig.tiny())
    opt = torch.optim.Adam(model.parameters(), lr=1e-2)
    hist = []
    for _step in range(100):
        L = loss(model, item, 32, torch.Generator().manual_seed(0))  # the same grasps every step
        opt.zero_grad()
        L.backward()
        opt.step()
        hist.append(float(L.detach()))
    assert hist[-1] < 0.3 * hist[0], hist


def test_labels_find_every_ground_truth_grasp_among_the_stable_ones(small_dataset):
    """Ground-truth task grasps are a subset of the stable grasps; the labels must find each of them
    (float32 cdist's matrix shortcut misses about 1 in 10 at camera distances)."""
    ds = TripletDataset(small_dataset, "train")
    for k in range(len(ds)):
        it = ds[k]
        lab = labels_of(it["stable_grasps"], it["gt_grasps"])
        assert int(lab.sum()) == len(it["gt_grasps"]), it["id"]


def test_argmax_rule_assigns_every_stable_grasp_to_exactly_one_task(item):
    """Default prediction: each scored grasp goes to the category's task of highest probability, so the
    kept sets of the category's tasks partition the candidates (as the Random baseline's draw does)."""
    from sixdtg.baselines.two_stage import predict_one
    from sixdtg.torch import collate
    from sixdtg.vocab import vocabulary

    seed_everything(0)
    model = TaskEvaluator(EvaluatorConfig.tiny()).eval()
    voc = vocabulary()
    cat = voc.categories[int(item["category_onehot"].argmax())]
    kept = []
    for t in voc.tasks_of(cat):
        one = dict(item, task_onehot=torch.eye(len(voc.tasks))[voc.task_id(t)], id="x")
        g, s = predict_one(model, collate([one]), 10**6, max_candidates=10**6)
        kept.append({tuple(x) for x in g[:, :3, 3].tolist()})
    everything = {tuple(x) for x in item["stable_grasps"][:, :3, 3].tolist()}
    assert sum(len(k) for k in kept) == len(everything) == len(set().union(*kept))
