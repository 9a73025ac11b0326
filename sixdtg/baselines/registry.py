"""The learned baselines by name: each :class:`Method` plugs in a model, its config (with a ``tiny()``
variant), one training step, a per-triplet ``predict_one`` and, for the one-stage models, the PointNet++
neighbourhoods the data loader precomputes. :func:`load_model` turns a checkpoint of any of them back
into its model. Needs the optional extra ``sixdtg[baselines]`` (torch).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from sixdtg.baselines import cgn, ostg, two_stage
from sixdtg.baselines.runtime import read_checkpoint, restore_model
from sixdtg.errors import InputError


def ostg_step(model, batch, step):
    out = model(batch["points"], batch["category_onehot"], batch["task_onehot"], guide=batch, plan=batch.get("plan"))
    return ostg.losses(model, batch, out, step)


def cgn_step(model, batch, step):
    out = model(batch["points"], batch["category_onehot"], batch["task_onehot"], plan=batch.get("plan"))
    return cgn.losses(model, batch, out, step)


def two_stage_step(model, batch, step):
    return two_stage.losses(model, batch, step)


def backbone_plan(mcfg) -> tuple:
    """(levels, n_fp) of a one-stage model's PointNet++: what ``TripletDataset(plan=...)`` precomputes."""
    return tuple(lv[:3] for lv in mcfg.levels), len(mcfg.fp)


@dataclass(frozen=True)
class Method:
    name: str
    model: type
    config: type
    step: Callable
    predict_one: Callable
    plan: Callable | None = None
    """Model config -> the (levels, n_fp) whose neighbourhoods the data loader precomputes, or None."""


METHODS = {
    "ostg": Method("ostg", ostg.OSTG, ostg.OSTGConfig, ostg_step, ostg.predict_one, backbone_plan),
    "cgn": Method("cgn", cgn.CGN, cgn.CGNConfig, cgn_step, cgn.predict_one, backbone_plan),
    # the paper's ablation (Table 4): Contact-GraspNet, + TPS, and the full OSTG (TPS + TGPD) above
    "cgn-plain": Method("cgn-plain", cgn.CGN, cgn.CGNPlainConfig, cgn_step, cgn.predict_one, backbone_plan),
    "cgn-tps": Method("cgn-tps", ostg.OSTG, ostg.TPSConfig, ostg_step, ostg.predict_one, backbone_plan),
    "two-stage": Method(
        "two-stage", two_stage.TaskEvaluator, two_stage.EvaluatorConfig, two_stage_step, two_stage.predict_one
    ),
}


def method(name: str) -> Method:
    if name not in METHODS:
        raise InputError(f"unknown learned baseline {name!r}; valid: {', '.join(METHODS)}")
    return METHODS[name]


def load_model(checkpoint, dev="cpu", expect: str | None = None) -> tuple:
    """(model in eval mode, checkpoint dict) of a checkpoint of any method; ``expect`` checks the method name."""
    ck = read_checkpoint(checkpoint, dev, expect)
    m = method(ck.get("method"))
    return restore_model(m.model, m.config, ck, dev), ck
