"""OSTG, the paper's one-stage task-oriented grasp detector.

* A PointNet++ backbone (:mod:`sixdtg.baselines.pointnet2`) gives per-point features (B, C, N).
* Task-oriented point selection, three binary heads in sequence, each followed by resampling to a fixed
  size (the points of highest predicted probability): objectness on all points -> ``n_obj`` points;
  target-objectness given the object (category) one-hot -> ``n_target``; taskness given the task one-hot
  -> ``n_task``.
* The task-guided grasp head takes the selected features with the task one-hot and predicts, per point,
  the approach a and baseline b (orthonormalised by Gram-Schmidt), the width and a confidence; the grasp
  is ``T = [b, a x b, a | p + w/2 b - 0.1034 a]`` with p the point as the contact (Contact-GraspNet).
* An extra stable grasp head on all points is trained with all stable grasps.
* ``cgn-tps`` (:class:`TPSConfig`, the paper's ablation row "Contact-GraspNet + TPS"): the same point
  selection, with a grasp head that is not given the task one-hot.

Loss: L = L_o + L_to + L_task + L_g(task) + L_g(stable). The point losses are BCE; each grasp loss is the
5-control-point distance to the nearest ground-truth grasp, minimum over the 180-degree flip
(:func:`sixdtg.baselines.losses.grasp_loss`), weighted by the confidence label, plus a BCE on the
confidence (label: the point is a task point of the target, for the task head; on the target, for the
stable head, whose grasp loss takes up to ``stable_samples`` target points against the target's stable
grasps: a triplet carries the stable grasps of its target only).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from sixdtg.baselines.losses import grasp_loss, grasps_from_heads, sample_points
from sixdtg.baselines.pointnet2 import PointNet2, PointwiseConv1d, gather, gather_channels
from sixdtg.torch import torch
from sixdtg.vocab import vocabulary

nn = torch.nn
F = torch.nn.functional


@dataclass(frozen=True)
class OSTGConfig:
    levels: tuple = ((512, 0.04, 32, (32, 32, 64)), (128, 0.08, 32, (64, 64, 128)), (32, 0.16, 16, (128, 128, 256)))
    fp: tuple = ((256,), (128,), (128,))
    n_obj: int = 1024
    n_target: int = 512
    n_task: int = 256
    head: int = 128
    n_categories: int = field(default_factory=lambda: len(vocabulary().categories))
    n_tasks: int = field(default_factory=lambda: len(vocabulary().tasks))
    stable_samples: int = 256
    """Target points (random, seeded by the step) whose stable-head grasps enter the stable grasp loss."""
    task_guided: bool = True
    """The grasp head sees the task one-hot (TGPD, the full OSTG). False: the paper's ablation row
    "Contact-GraspNet + TPS", point selection without task-guided grasp detection (``cgn-tps``)."""

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def tiny(cls) -> OSTGConfig:
        """A configuration for tests: runs in about 0.1 s per step on CPU."""
        return cls(
            levels=((64, 0.1, 16, (16, 32)), (16, 0.3, 16, (32, 64))),
            fp=((64,), (32,)),
            n_obj=128,
            n_target=64,
            n_task=32,
            head=32,
            stable_samples=32,
        )


@dataclass(frozen=True)
class TPSConfig(OSTGConfig):
    """``cgn-tps``: task-oriented point selection in front of a grasp head that is not told the task."""

    task_guided: bool = False


def head_mlp(c_in: int, c_hidden: int, c_out: int) -> nn.Sequential:
    return nn.Sequential(
        PointwiseConv1d(c_in, c_hidden),
        nn.GroupNorm(min(8, c_hidden), c_hidden),
        nn.ReLU(inplace=True),
        PointwiseConv1d(c_hidden, c_out),
    )


def heads_to_grasps(xyz, out):
    """Head output (B, 8, P) at points xyz (B, P, 3) -> grasps (B, P, 4, 4) and confidence logits (B, P):
    channels approach 0:3, baseline 3:6, width 6 (sigmoid x 8 cm), confidence 7. In float32 under mixed
    precision too: grasp positions are about 1 m from the camera, where float16 resolves 0.5 mm."""
    out = out.float()
    a, b = out[:, 0:3].transpose(1, 2), out[:, 3:6].transpose(1, 2)
    w = torch.sigmoid(out[:, 6]) * 0.08
    return grasps_from_heads(xyz, a, b, w), out[:, 7]


def _select(prob: torch.Tensor, k: int) -> torch.Tensor:
    """(B, k) indices of the k largest probabilities (B, N) -> resampling to a fixed size."""
    return prob.topk(min(k, prob.shape[1]), dim=1).indices


class OSTG(nn.Module):
    def __init__(self, cfg: OSTGConfig = OSTGConfig()):
        super().__init__()
        self.cfg = cfg
        levels = [(n, r, k, list(m)) for n, r, k, m in cfg.levels]
        self.backbone = PointNet2(levels, [list(m) for m in cfg.fp])
        c = self.backbone.out_channels
        self.objectness = head_mlp(c, cfg.head, 1)
        self.target = head_mlp(c + cfg.n_categories, cfg.head, 1)
        self.taskness = head_mlp(c + cfg.n_tasks, cfg.head, 1)
        self.grasp = head_mlp(c + (cfg.n_tasks if cfg.task_guided else 0), cfg.head, 8)  # a 3, b 3, width 1, conf 1
        self.stable = head_mlp(c, cfg.head, 8)

    def forward(
        self, points, category_onehot, task_onehot, guide: dict | None = None, plan: dict | None = None
    ) -> dict:
        """points (B, N, 3) -> heads' logits, the selected indices and the grasps of both grasp heads.
        ``plan``: the batch's PointNet++ neighbourhoods (``TripletDataset(plan=...)``), or None to compute them.

        ``guide`` (training only): the point labels ``objectness``, ``target``, ``taskness`` (B, N). Each
        selection then ranks by label + probability, so that the labelled points are kept first and the
        later heads learn on the right points from the first step (teacher forcing); at inference the
        probabilities alone decide.
        """
        f = self.backbone(points, plan=plan)  # (B, C, N)
        g = guide or {}

        def key(logit, name, idx=None):
            p = torch.sigmoid(logit).detach()
            if name in g:
                lab = g[name] if idx is None else torch.gather(g[name], 1, idx)
                p = p + lab
            return p

        lo = self.objectness(f)[:, 0]
        i1 = _select(key(lo, "objectness"), self.cfg.n_obj)
        f1 = gather_channels(f, i1)
        lt = self.target(torch.cat([f1, category_onehot[:, :, None].expand(-1, -1, f1.shape[2])], 1))[:, 0]
        j2 = _select(key(lt, "target", i1), self.cfg.n_target)
        i2 = torch.gather(i1, 1, j2)
        f2 = gather_channels(f1, j2)
        task = task_onehot[:, :, None]
        lk = self.taskness(torch.cat([f2, task.expand(-1, -1, f2.shape[2])], 1))[:, 0]
        j3 = _select(key(lk, "taskness", i2), self.cfg.n_task)
        i3 = torch.gather(i2, 1, j3)
        f3 = gather_channels(f2, j3)
        head_in = torch.cat([f3, task.expand(-1, -1, f3.shape[2])], 1) if self.cfg.task_guided else f3
        g_task, c_task = heads_to_grasps(gather(points, i3), self.grasp(head_in))
        g_stable, c_stable = heads_to_grasps(points, self.stable(f))
        return {
            "objectness": lo,
            "target": lt,
            "taskness": lk,
            "i1": i1,
            "i2": i2,
            "i3": i3,
            "task_grasps": g_task,
            "task_conf": c_task,
            "stable_grasps": g_stable,
            "stable_conf": c_stable,
        }


def losses(model: OSTG, batch: dict, out: dict, step: int = 0) -> dict:
    """The paper's loss terms for one batch (see the module docstring)."""
    obj, tgt, tsk = batch["objectness"], batch["target"], batch["taskness"]
    L = {"objectness": F.binary_cross_entropy_with_logits(out["objectness"], obj)}
    L["target"] = F.binary_cross_entropy_with_logits(out["target"], torch.gather(tgt, 1, out["i1"]))
    L["taskness"] = F.binary_cross_entropy_with_logits(out["taskness"], torch.gather(tsk, 1, out["i2"]))
    conf_t = torch.gather(tsk, 1, out["i3"])
    L["task_conf"] = F.binary_cross_entropy_with_logits(out["task_conf"], conf_t)
    gl, sl = [], []
    gen = torch.Generator().manual_seed(step)
    for b in range(len(obj)):
        gl.append(grasp_loss(out["task_grasps"][b], batch["gt_grasps"][b], conf_t[b]))
        pick = sample_points(tgt[b], model.cfg.stable_samples, gen)
        sl.append(grasp_loss(out["stable_grasps"][b, pick], batch["stable_grasps"][b]))
    L["task_grasp"] = torch.stack(gl).mean()
    L["stable_grasp"] = torch.stack(sl).mean()
    L["stable_conf"] = F.binary_cross_entropy_with_logits(out["stable_conf"], tgt)
    L["total"] = sum(v for k, v in L.items())
    return L


@torch.no_grad()
def predict_one(model: OSTG, batch: dict, top_k: int, *, seed: int = 0):
    """(top_k, 4, 4) grasps and scores of one triplet: the selected points ranked by confidence x taskness."""
    o = model(batch["points"], batch["category_onehot"], batch["task_onehot"], plan=batch.get("plan"))
    pos = (o["i2"].unsqueeze(1) == o["i3"].unsqueeze(2)).float().argmax(-1)  # i3 within the taskness input
    conf = torch.sigmoid(o["task_conf"][0]) * torch.sigmoid(torch.gather(o["taskness"], 1, pos)[0])
    order = conf.argsort(descending=True)[:top_k]
    return o["task_grasps"][0, order], conf[order]
