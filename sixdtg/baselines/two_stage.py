"""Baseline 1 (two-stage, TaskGrasp-style): ground-truth stable grasps scored by a learned task evaluator.

For each candidate grasp the evaluator takes a crop of the cloud around the grasp point (``crop``
points nearest to it, in the gripper frame) plus the gripper's 5 control points, tagged by a point-type
channel, encodes them with a small PointNet++ and classifies "is this grasp a task-t grasp of the
object" from the code concatenated with the task and category one-hots. It is trained on the train
split: positives are the target's task grasps, negatives its other stable grasps.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

from sixdtg import gripper
from sixdtg.baselines.pointnet2 import PointNet2
from sixdtg.baselines.runtime import read_checkpoint, resolve_device, restore_model, to_device
from sixdtg.benchmark.metrics import NONE_LABEL
from sixdtg.benchmark.two_stage_file import write_two_stage
from sixdtg.errors import InputError
from sixdtg.parallel import progress_bar
from sixdtg.torch import TripletDataset, torch
from sixdtg.vocab import vocabulary

nn = torch.nn
F = torch.nn.functional
_CP = torch.tensor(gripper.CONTROL_POINTS, dtype=torch.float32)


@dataclass(frozen=True)
class EvaluatorConfig:
    crop: int = 256
    levels: tuple = ((64, 0.04, 16, (32, 64)), (16, 0.1, 16, (64, 128)))
    head: int = 128
    n_categories: int = field(default_factory=lambda: len(vocabulary().categories))
    n_tasks: int = field(default_factory=lambda: len(vocabulary().tasks))

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def tiny() -> EvaluatorConfig:
        return EvaluatorConfig(crop=64, levels=((16, 0.06, 8, (16, 32)),), head=32)


def crops(points: torch.Tensor, grasps: torch.Tensor, k: int) -> torch.Tensor:
    """(G, k + 5, 4): the k cloud points nearest each grasp point and the 5 control points, in the
    gripper frame, with a 4th channel 0 for cloud points and 1 for control points.

    points (N, 3) camera frame; grasps (G, 4, 4) T_cam_gripper.
    """
    R, t = grasps[:, :3, :3], grasps[:, :3, 3]
    centre = t + gripper.GRIPPER_DEPTH * R[:, :, 2]
    kk = min(k, len(points))
    idx = torch.cdist(centre, points, compute_mode="donot_use_mm_for_euclid_dist").topk(kk, largest=False).indices
    if kk < k:  # a small object: repeat its points up to k (max-pooling is unchanged by repeats)
        idx = idx[:, torch.arange(k, device=idx.device) % kk]
    local = torch.einsum("gki,gij->gkj", points[idx] - t[:, None], R)  # into each gripper frame
    cp = _CP.to(points).expand(len(grasps), -1, -1)
    pts = torch.cat([local, cp], dim=1)
    tag = torch.cat([torch.zeros(len(grasps), local.shape[1], 1), torch.ones(len(grasps), 5, 1)], dim=1).to(points)
    return torch.cat([pts, tag], dim=-1)


class TaskEvaluator(nn.Module):
    def __init__(self, cfg: EvaluatorConfig = EvaluatorConfig()):
        super().__init__()
        self.cfg = cfg
        levels = [(n, r, k, list(m)) for n, r, k, m in cfg.levels]
        self.encoder = PointNet2(levels, [], in_channels=1)
        c = levels[-1][3][-1]
        # PointNet++'s "group all" stage: the coarsest centres' gripper-frame positions with their features,
        # so the code knows where each local shape lies relative to the fingers
        self.group_all = nn.Sequential(
            nn.Conv1d(c + 3, cfg.head, 1), nn.GroupNorm(min(8, cfg.head), cfg.head), nn.ReLU(inplace=True)
        )
        self.mlp = nn.Sequential(
            nn.Linear(cfg.head + cfg.n_categories + cfg.n_tasks, cfg.head),
            nn.ReLU(inplace=True),
            nn.Linear(cfg.head, 1),
        )

    def encode(self, crop: torch.Tensor) -> torch.Tensor:
        """crop (G, K, 4) -> (G, head) codes (independent of the task, so shared by every task's query)."""
        xyz, f = crop[..., :3], crop[..., 3:].transpose(1, 2)
        for sa in self.encoder.sa:  # set abstraction levels, fine to coarse
            xyz, f = sa(xyz, f)
        return self.group_all(torch.cat([xyz.transpose(1, 2) / 0.1, f], 1)).max(dim=-1).values

    def classify(self, code: torch.Tensor, category_onehot: torch.Tensor, task_onehot: torch.Tensor) -> torch.Tensor:
        g = len(code)
        return self.mlp(torch.cat([code, category_onehot.expand(g, -1), task_onehot.expand(g, -1)], dim=1))[:, 0]

    def forward(self, crop: torch.Tensor, category_onehot: torch.Tensor, task_onehot: torch.Tensor) -> torch.Tensor:
        """crop (G, K, 4), one-hots (C,), (T,) -> (G,) logits of 'task grasp'."""
        return self.classify(self.encode(crop), category_onehot, task_onehot)


def labels_of(stable: torch.Tensor, gt: torch.Tensor) -> torch.Tensor:
    """(S,) 1.0 where a stable grasp is one of the ground-truth task grasps (same pose within 0.1 mm and
    1e-4 in each rotation entry). Compared in float64 without cdist's matrix-product shortcut, whose
    float32 rounding at camera distances (about 0.5 mm) would mislabel grasps."""
    if len(gt) == 0 or len(stable) == 0:
        return torch.zeros(len(stable), device=stable.device)
    a, b = stable.double().flatten(1)[:, :12], gt.double().flatten(1)[:, :12]
    d = torch.cdist(a, b, compute_mode="donot_use_mm_for_euclid_dist")
    return (d.min(1).values < 1e-4).float()


def loss(model: TaskEvaluator, item: dict, n_grasps: int, gen: torch.Generator) -> torch.Tensor:
    """BCE over up to n_grasps stable grasps of one triplet, half positives where possible."""
    st, lab = item["stable_grasps"], labels_of(item["stable_grasps"], item["gt_grasps"])
    pos, neg = torch.nonzero(lab > 0).flatten(), torch.nonzero(lab == 0).flatten()
    half = n_grasps // 2
    pick = torch.cat(
        [
            pos[torch.randperm(len(pos), generator=gen)[:half]],
            neg[torch.randperm(len(neg), generator=gen)[: n_grasps - min(half, len(pos))]],
        ]
    )
    if len(pick) == 0:
        return torch.zeros((), requires_grad=True)
    logits = model(crops(item["points"], st[pick], model.cfg.crop), item["category_onehot"], item["task_onehot"])
    return F.binary_cross_entropy_with_logits(logits, lab[pick])


def object_points(points: torch.Tensor, target: torch.Tensor, min_points: int = 8) -> torch.Tensor:
    """The target's points (the segmented object cloud TaskGrasp's evaluator sees); the whole cloud when
    the target has fewer than ``min_points``."""
    sel = points[target > 0]
    return sel if len(sel) >= min_points else points


def _item(batch: dict, b: int) -> dict:
    return {
        "points": object_points(batch["points"][b], batch["target"][b]),
        "stable_grasps": batch["stable_grasps"][b],
        "gt_grasps": batch["gt_grasps"][b],
        "category_onehot": batch["category_onehot"][b],
        "task_onehot": batch["task_onehot"][b],
    }


def losses(model: TaskEvaluator, batch: dict, step: int = 0, n_grasps: int = 32) -> dict:
    """Mean evaluator BCE over the triplets of a batch (``n_grasps`` stable grasps each, half positives
    where possible, drawn with a generator seeded by the step)."""
    gen = torch.Generator().manual_seed(step)
    per = [loss(model, _item(batch, b), n_grasps, gen) for b in range(len(batch["points"]))]
    return {"total": torch.stack(per).mean()}


@torch.no_grad()
def predict_one(
    model: TaskEvaluator,
    batch: dict,
    top_k: int,
    *,
    threshold: float | None = None,
    max_candidates: int = 512,
    chunk: int = 256,
    seed: int = 0,
):
    """Score the target's ground-truth stable grasps of one triplet and keep those assigned the queried task.

    The evaluator is asked about every task of the object's category (one shared crop code per grasp); a
    grasp is assigned the task of highest probability, as the Random baseline assigns a random one, and
    kept when that is the queried task. With ``threshold`` set, a grasp is kept instead when the queried
    task's probability is >= threshold. The ``top_k`` most probable are kept. Triplets with more than
    ``max_candidates`` stable grasps are scored on a seeded random subset of that size.
    """
    it = _item(batch, 0)
    st = it["stable_grasps"]
    if len(st) > max_candidates:
        g = torch.Generator().manual_seed(seed)
        st = st[torch.randperm(len(st), generator=g)[:max_candidates].sort().values.to(st.device)]
    if len(st) == 0:
        return st, torch.zeros(0, device=st.device)
    cat, task = it["category_onehot"], it["task_onehot"]
    code = torch.cat(
        [model.encode(crops(it["points"], st[i : i + chunk], model.cfg.crop)) for i in range(0, len(st), chunk)]
    )
    p = torch.sigmoid(model.classify(code, cat, task))
    if threshold is not None:
        keep = torch.nonzero(p >= threshold).flatten()
    else:
        voc = vocabulary()
        tasks = [voc.task_id(t) for t in voc.tasks_of(voc.categories[int(cat.argmax())])]
        eye = torch.eye(len(task), device=task.device)
        best = torch.stack([model.classify(code, cat, eye[t]) for t in tasks]).argmax(0)
        keep = torch.nonzero(torch.tensor(tasks, device=p.device)[best] == int(task.argmax())).flatten()
    keep = keep[p[keep].argsort(descending=True)[:top_k]]
    return st[keep], p[keep]


# --- the two-stage track: a task label for every candidate ----------------------------------------


@torch.no_grad()
def classify_one(
    model: TaskEvaluator,
    item: dict,
    *,
    threshold: float | None = None,
    max_candidates: int | None = None,
    chunk: int = 256,
    seed: int = 0,
):
    """Labels of the candidates of one triplet (``item``: a ``TripletDataset`` item; its
    ``stable_grasps`` are the candidates in candidate order).

    The evaluator is asked about every task of the object's category (one shared crop code per
    candidate); a candidate gets its most probable task, as the paper's Random gets a random one; with
    ``threshold`` set, only when that probability is >= threshold, else none (-1). With ``max_candidates`` set, only a seeded random subset of that size is classified and
    the others get none. Returns (labels (S,) int64 task ids or -1, confidence (S,) float64).
    """
    it = {k: item[k] for k in ("stable_grasps", "category_onehot", "task_onehot")}
    it["points"] = object_points(item["points"], item["target"])
    st = it["stable_grasps"]
    labels = torch.full((len(st),), NONE_LABEL, dtype=torch.int64)
    conf = torch.zeros(len(st), dtype=torch.float64)
    sel = torch.arange(len(st))
    if max_candidates is not None and len(st) > max_candidates:
        g = torch.Generator().manual_seed(seed)
        sel = torch.randperm(len(st), generator=g)[:max_candidates].sort().values
    if len(sel) == 0:
        return labels.numpy(), conf.numpy()
    cat, task = it["category_onehot"], it["task_onehot"]
    sub = st[sel.to(st.device)]
    code = torch.cat(
        [model.encode(crops(it["points"], sub[i : i + chunk], model.cfg.crop)) for i in range(0, len(sub), chunk)]
    )
    voc = vocabulary()
    tasks = [voc.task_id(t) for t in voc.tasks_of(voc.categories[int(cat.argmax())])]
    eye = torch.eye(len(task), device=task.device)
    p = torch.sigmoid(torch.stack([model.classify(code, cat, eye[t]) for t in tasks])).cpu().double()  # (n_tasks, S')
    best_p, best = p.max(0)
    lab = torch.tensor(tasks, dtype=torch.int64)[best]
    labels[sel] = lab if threshold is None else torch.where(best_p >= threshold, lab, torch.full_like(lab, NONE_LABEL))
    conf[sel] = best_p
    return labels.numpy(), conf.numpy()


def predict_track(
    dataset,
    checkpoint,
    out,
    *,
    split: str = "test",
    threshold: float | None = None,
    max_candidates: int | None = 512,
    device: str = "cpu",
    n_points: int = 2048,
    seed: int = 0,
    allow_other_dataset: bool = False,
    progress: bool = False,
):
    """Write the evaluator's two-stage submission for a split (format ``sixdtg-two-stage``): a label for
    every candidate of every triplet. The labels do not depend on the queried task, so the triplets of
    one object in one view share one classification. Returns (path, statistics)."""
    dev = resolve_device(device)
    ck = read_checkpoint(checkpoint, dev, "two-stage")
    model = restore_model(TaskEvaluator, EvaluatorConfig, ck, dev)
    data = TripletDataset(dataset, split, n_points=n_points, seed=seed)
    ds = data.ds
    if ck["dataset_hash"] != ds.benchmark_hash and not allow_other_dataset:
        raise InputError(
            f"{checkpoint}: trained on dataset {ck['dataset_hash'][:12]}, not on {ds.benchmark_hash[:12]}; "
            "pass --allow-other-dataset to predict anyway"
        )
    done: dict = {}
    ids, L, S = [], [], []
    t0 = time.perf_counter()
    with progress_bar(len(data), "predict two-stage", "triplet", progress) as bar:
        for k in range(len(data)):
            i = int(data.index[k])
            key = (int(ds.table["view_index"][i]), int(ds.table["object"][i]))
            if key not in done:
                item = to_device(data[k], dev)
                done = {key: classify_one(model, item, threshold=threshold, max_candidates=max_candidates, seed=seed)}
            lab, conf = done[key]
            ids.append(ds.ids[i])
            L.append(lab)
            S.append(conf)
            bar.update(1)
    seconds = time.perf_counter() - t0
    path = write_two_stage(
        out, triplet_ids=ids, labels=L, scores=S, dataset_hash=ds.benchmark_hash, split=split, method="two-stage"
    )
    return path, {"triplets": len(ids), "seconds": seconds, "seconds_per_triplet": seconds / max(1, len(ids))}
