"""Validation of the learned baselines: the held-out triplets (:func:`validation_split`) and the
validation loss and one-stage metrics recorded against step while training (:class:`Validator`).
Needs the optional extra ``sixdtg[baselines]`` (torch).
"""

from __future__ import annotations

import numpy as np

from sixdtg.baselines.runtime import to_device
from sixdtg.benchmark import metrics as M
from sixdtg.benchmark.truth import GroundTruth, ground_truth_object_frame
from sixdtg.errors import InputError
from sixdtg.torch import TripletDataset, collate, torch

VAL_SCENE_FRACTION = 0.1
"""Share of the train split's scenes held out for validation while the dataset has no ``val`` split."""


def validation_split(ds) -> tuple[np.ndarray, np.ndarray, str]:
    """(train indices, validation indices, how the validation set was chosen) of a dataset.

    The dataset's ``val`` split when it has a non-empty one. Otherwise the train split's scenes of
    highest index, ``ceil(VAL_SCENE_FRACTION x`` the number of train scenes``)`` of them (none when the
    split has a single scene), are held out whole: the validation triplets never share a scene, and so
    an object placement, with a training triplet. Scenes are drawn independently, so the last ones are
    as random as any.
    """
    train = ds.split_indices("train")
    try:
        val = ds.split_indices("val")
    except InputError:  # a dataset format without a val split
        val = np.zeros(0, np.int64)
    if len(val):
        return train, val, "the dataset's val split"
    scene = np.asarray(ds.table["scene_index"])[train]
    scenes = np.unique(scene)
    n_val = int(np.ceil(VAL_SCENE_FRACTION * len(scenes))) if len(scenes) >= 2 else 0
    held = scenes[len(scenes) - n_val :]
    is_val = np.isin(scene, held)
    how = f"train-split scenes held out: {', '.join(str(int(s)) for s in held)}" if n_val else "none (one train scene)"
    return train[~is_val], train[is_val], how


VAL_METRICS = ("success_rate@1", "success_rate@10", "precision", "coverage@all")
"""Validation metrics recorded against step (the benchmark's one-stage definitions), besides the loss."""


class Validator:
    """Validation loss and one-stage metrics of a model on a fixed set of held-out triplets.

    ``m``: the method (:class:`sixdtg.baselines.registry.Method`) and ``mcfg`` its model config; ``cfg``
    the run's :class:`sixdtg.baselines.train.TrainConfig` (``val_triplets``, ``n_points``, ``seed``).
    """

    def __init__(self, dataset, index, m, mcfg, cfg, dev):
        n = min(cfg.val_triplets, len(index))
        pick = np.asarray(index)[np.unique(np.linspace(0, len(index) - 1, n).round().astype(int))] if n else index[:0]
        plan = m.plan(mcfg) if m.plan else None
        self.data = TripletDataset(dataset, n_points=cfg.n_points, seed=cfg.seed, index=pick, plan=plan, cache=True)
        ctx = GroundTruth(self.data.ds)
        self.truth = [ground_truth_object_frame(ctx, int(i)) for i in pick]
        self.m, self.dev, self.seed = m, dev, cfg.seed

    def __len__(self):
        return len(self.data)

    @torch.no_grad()
    def __call__(self, model, step: int) -> dict:
        was = model.training
        model.eval()
        losses, rows = [], []
        for k in range(len(self.data)):
            b = to_device(collate([self.data[k]]), self.dev)
            losses.append(float(self.m.step(model, b, 0)["total"]))  # step 0: the same sampled points every time
            g, sc = self.m.predict_one(model, b, 100, seed=self.seed)
            gt, pts, T_oc = self.truth[k]
            rows.append(M.triplet_metrics(T_oc @ g.double().cpu().numpy(), sc.double().cpu().numpy(), gt, pts))
        model.train(was)
        out = {"step": step, "loss": float(np.mean(losses))}
        for name in VAL_METRICS:
            v = [r[name] for r in rows if r.get(name) is not None]
            out[name] = float(np.mean(v)) if v else None
        return out
