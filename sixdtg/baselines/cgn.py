"""Baseline 2, a Contact-GraspNet-style one-stage model (Sundermeyer et al. 2021).

* The same pure-torch PointNet++ backbone as OSTG gives per-point features (B, C, N).
* The task grasp head sees every point: the features are concatenated with the task and object
  (category) one-hots, and a shared MLP predicts per point the approach a and baseline b (Gram-Schmidt),
  the width and a grasp confidence; the grasp is Contact-GraspNet's ``T = [b, a x b, a | p + w/2 b -
  0.1034 a]`` with the point p as the contact.
* A stable grasp head on the plain features, supervised with all the target's stable grasps.
* No task-oriented point selection: at inference the ``top_k`` points of highest confidence give the grasps.
* ``cgn-plain`` (:class:`CGNPlainConfig`, the paper's ablation row "Contact-GraspNet"): the same model
  without the one-hots, so it cannot tell which object or task is asked for.

Loss: BCE of the task confidence against the taskness label (the target's task-t points) on all points;
the 5-control-point grasp loss (minimum over ground truth and the 180-degree flips) on up to
``grasp_samples`` labelled points for the task head and on as many target points for the stable head;
BCE of the stable confidence against the target label.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from sixdtg.baselines.losses import grasp_loss, sample_points
from sixdtg.baselines.ostg import head_mlp, heads_to_grasps
from sixdtg.baselines.pointnet2 import PointNet2
from sixdtg.torch import torch
from sixdtg.vocab import vocabulary

nn = torch.nn
F = torch.nn.functional


@dataclass(frozen=True)
class CGNConfig:
    levels: tuple = ((512, 0.04, 32, (32, 32, 64)), (128, 0.08, 32, (64, 64, 128)), (32, 0.16, 16, (128, 128, 256)))
    fp: tuple = ((256,), (128,), (128,))
    head: int = 128
    n_categories: int = field(default_factory=lambda: len(vocabulary().categories))
    n_tasks: int = field(default_factory=lambda: len(vocabulary().tasks))
    grasp_samples: int = 256
    """Labelled points (seeded by the step) whose grasps enter each grasp loss."""
    conditioned: bool = True
    """The grasp head sees the task and object one-hots (Baseline 2). False: the paper's ablation row
    "Contact-GraspNet", which is told neither (``cgn-plain``)."""

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def tiny(cls) -> CGNConfig:
        return cls(
            levels=((64, 0.1, 16, (16, 32)), (16, 0.3, 16, (32, 64))), fp=((64,), (32,)), head=32, grasp_samples=32
        )


@dataclass(frozen=True)
class CGNPlainConfig(CGNConfig):
    """``cgn-plain``: the ablation's unconditioned Contact-GraspNet (no one-hots, no point selection)."""

    conditioned: bool = False


class CGN(nn.Module):
    def __init__(self, cfg: CGNConfig = CGNConfig()):
        super().__init__()
        self.cfg = cfg
        levels = [(n, r, k, list(m)) for n, r, k, m in cfg.levels]
        self.backbone = PointNet2(levels, [list(m) for m in cfg.fp])
        c = self.backbone.out_channels
        self.grasp = head_mlp(c + (cfg.n_categories + cfg.n_tasks if cfg.conditioned else 0), cfg.head, 8)
        self.stable = head_mlp(c, cfg.head, 8)

    def forward(
        self, points, category_onehot, task_onehot, guide: dict | None = None, plan: dict | None = None
    ) -> dict:
        """points (B, N, 3) -> per-point task grasps (B, N, 4, 4) and confidences (B, N), and the stable
        head's. ``guide`` is accepted for a common training interface and not used (no selection);
        ``plan``: the batch's PointNet++ neighbourhoods, or None to compute them."""
        f = self.backbone(points, plan=plan)
        n = f.shape[2]
        if self.cfg.conditioned:
            cond = torch.cat([category_onehot, task_onehot], 1)[:, :, None].expand(-1, -1, n)
            g_task, c_task = heads_to_grasps(points, self.grasp(torch.cat([f, cond], 1)))
        else:  # told neither the object nor the task: the same grasps for every query of a cloud
            g_task, c_task = heads_to_grasps(points, self.grasp(f))
        g_stable, c_stable = heads_to_grasps(points, self.stable(f))
        return {"task_grasps": g_task, "task_conf": c_task, "stable_grasps": g_stable, "stable_conf": c_stable}


def losses(model: CGN, batch: dict, out: dict, step: int = 0) -> dict:
    tsk, tgt = batch["taskness"], batch["target"]
    L = {
        "task_conf": F.binary_cross_entropy_with_logits(out["task_conf"], tsk),
        "stable_conf": F.binary_cross_entropy_with_logits(out["stable_conf"], tgt),
    }
    gen = torch.Generator().manual_seed(step)
    gl, sl = [], []
    k = model.cfg.grasp_samples
    for b in range(len(tsk)):
        p = sample_points(tsk[b], k, gen)
        gl.append(grasp_loss(out["task_grasps"][b, p], batch["gt_grasps"][b]))
        q = sample_points(tgt[b], k, gen)
        sl.append(grasp_loss(out["stable_grasps"][b, q], batch["stable_grasps"][b]))
    L["task_grasp"] = torch.stack(gl).mean()
    L["stable_grasp"] = torch.stack(sl).mean()
    L["total"] = sum(L.values())
    return L


@torch.no_grad()
def predict_one(model: CGN, batch: dict, top_k: int, *, seed: int = 0):
    """(top_k, 4, 4) grasps and scores of one triplet: the most confident points, no selection."""
    o = model(batch["points"], batch["category_onehot"], batch["task_onehot"], plan=batch.get("plan"))
    conf = torch.sigmoid(o["task_conf"][0])
    order = conf.argsort(descending=True)[:top_k]
    return o["task_grasps"][0, order], conf[order]
