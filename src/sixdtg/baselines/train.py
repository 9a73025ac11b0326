"""Training, checkpoints and prediction for the learned baselines ``ostg``, ``cgn`` and ``two-stage``.

Every method plugs in a model, its config (with a ``tiny()`` variant), one training step and a
per-triplet ``predict_one``; the loop, seeding, checkpoints and the predictions file are shared.

A checkpoint holds the state dict, the model config, the training config and the dataset's content
hash; ``predict`` refuses a checkpoint trained on another dataset unless told otherwise.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from sixdtg import format as fmt
from sixdtg.baselines import cgn, ostg, two_stage
from sixdtg.baselines.common import TripletDataset, collate, seed_everything, torch
from sixdtg.benchmark.predictions import write_predictions
from sixdtg.errors import InputError
from sixdtg.parallel import progress_bar


def _ostg_step(model, batch, step):
    out = model(batch["points"], batch["category_onehot"], batch["task_onehot"], guide=batch)
    return ostg.losses(model, batch, out, step)


def _cgn_step(model, batch, step):
    out = model(batch["points"], batch["category_onehot"], batch["task_onehot"])
    return cgn.losses(model, batch, out, step)


def _two_stage_step(model, batch, step):
    return two_stage.losses(model, batch, step)


@dataclass(frozen=True)
class Method:
    name: str
    model: type
    config: type
    step: Callable
    predict_one: Callable


METHODS = {
    "ostg": Method("ostg", ostg.OSTG, ostg.OSTGConfig, _ostg_step, ostg.predict_one),
    "cgn": Method("cgn", cgn.CGN, cgn.CGNConfig, _cgn_step, cgn.predict_one),
    "two-stage": Method("two-stage", two_stage.TaskEvaluator, two_stage.EvaluatorConfig, _two_stage_step,
                        two_stage.predict_one),
}


def method(name: str) -> Method:
    if name not in METHODS:
        raise InputError(f"unknown learned baseline {name!r}; valid: {', '.join(METHODS)}")
    return METHODS[name]


@dataclass(frozen=True)
class TrainConfig:
    method: str = "ostg"
    steps: int = 300
    """Default CPU budget: 300 steps of batch 4 at 2048 points (documented in docs/baselines.md)."""
    batch_size: int = 4
    n_points: int = 2048
    lr: float = 1e-3
    seed: int = 0
    device: str = "cpu"
    tiny: bool = False
    """Use the method's ``tiny()`` model config (tests and smoke runs)."""

    def to_dict(self) -> dict:
        return asdict(self)


def _device(name: str):
    if name == "cuda" and not torch.cuda.is_available():
        raise InputError("--device cuda: no CUDA device is available; use --device cpu")
    if name not in ("cpu", "cuda"):
        raise InputError(f"unknown device {name!r}; valid: cpu, cuda")
    return torch.device(name)


def _to(batch: dict, dev) -> dict:
    out = {}
    for k, v in batch.items():
        if isinstance(v, torch.Tensor):
            out[k] = v.to(dev)
        elif isinstance(v, list) and v and isinstance(v[0], torch.Tensor):
            out[k] = [x.to(dev) for x in v]
        else:
            out[k] = v
    return out


def train(dataset, checkpoint, cfg: TrainConfig = TrainConfig(), *, progress: bool = False) -> dict:
    """Train ``cfg.method`` on the train split; writes ``checkpoint`` and returns training statistics."""
    m = method(cfg.method)
    seed_everything(cfg.seed)
    dev = _device(cfg.device)
    data = TripletDataset(dataset, "train", n_points=cfg.n_points, seed=cfg.seed)
    if len(data) == 0:
        raise InputError(f"{dataset}: the train split has no triplets")
    mcfg = m.config.tiny() if cfg.tiny else m.config()
    model = m.model(mcfg).to(dev)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    rng = np.random.default_rng([cfg.seed, 1])
    t0 = time.perf_counter()
    hist = []
    with progress_bar(cfg.steps, f"train {m.name}", "step", progress) as bar:
        for step in range(cfg.steps):
            idx = rng.choice(len(data), min(cfg.batch_size, len(data)), replace=False)
            batch = _to(collate([data[int(i)] for i in idx]), dev)
            L = m.step(model, batch, step)
            opt.zero_grad()
            L["total"].backward()
            opt.step()
            hist.append(float(L["total"].detach()))
            bar.update(1)
    seconds = time.perf_counter() - t0
    Path(checkpoint).parent.mkdir(parents=True, exist_ok=True)
    torch.save({"format": fmt.CHECKPOINT_FORMAT, "format_version": fmt.CHECKPOINT_VERSION, "method": m.name, "state_dict": model.state_dict(),
                "model_config": mcfg.to_dict(), "train_config": cfg.to_dict(), "dataset_hash": data.ds.content_hash,
                "loss_history": hist, "train_seconds": seconds}, checkpoint)
    return {"method": m.name, "config": cfg.to_dict(), "steps": cfg.steps, "seconds": seconds, "iterations_per_second": cfg.steps / max(seconds, 1e-9),
            "first_loss": hist[0], "last_loss": hist[-1]}


def load(checkpoint, dev="cpu", expect: str | None = None) -> tuple:
    """(model in eval mode, checkpoint dict); ``expect`` checks the method name."""
    try:
        ck = torch.load(checkpoint, map_location=dev, weights_only=True)
    except Exception as exc:  # torch raises several kinds on a file that is not a checkpoint
        raise InputError(f"{checkpoint}: not a sixdtg checkpoint ({type(exc).__name__}: {exc})") from None
    if not isinstance(ck, dict) or ck.get("format") != fmt.CHECKPOINT_FORMAT:
        raise InputError(f"{checkpoint}: not a sixdtg checkpoint (field 'format' should be '{fmt.CHECKPOINT_FORMAT}')")
    if ck.get("format_version") != fmt.CHECKPOINT_VERSION:
        raise InputError(f"{checkpoint}: checkpoint format_version {ck.get('format_version')!r}, "
                         f"this sixdtg reads {fmt.CHECKPOINT_VERSION}")
    if expect is not None and ck.get("method") != expect:
        raise InputError(f"{checkpoint}: a checkpoint of {ck.get('method')!r}, expected {expect!r}")
    m = method(ck.get("method"))
    model = m.model(_freeze(m.config, ck["model_config"])).to(dev)
    model.load_state_dict(ck["state_dict"])
    model.eval()
    return model, ck


def _freeze(config: type, d: dict):
    """A model config from a checkpoint's dict (nested lists back to tuples)."""
    def t(x):
        return tuple(t(y) for y in x) if isinstance(x, (list, tuple)) else x

    return config(**{k: t(v) for k, v in d.items()})


@torch.no_grad()
def predict(dataset, checkpoint, out, *, split: str = "test", top_k: int = 100, device: str = "cpu",
            n_points: int = 2048, seed: int = 0, allow_other_dataset: bool = False, expect: str | None = None,
            progress: bool = False, **options) -> tuple[Path, dict]:
    """Predict the top-k task grasps of every triplet of a split with a checkpoint; writes a predictions
    file. ``options`` go to the method's ``predict_one`` (two-stage: ``threshold``, ``max_candidates``)."""
    dev = _device(device)
    model, ck = load(checkpoint, dev, expect)
    m = method(ck["method"])
    data = TripletDataset(dataset, split, n_points=n_points, seed=seed)
    if ck["dataset_hash"] != data.ds.content_hash and not allow_other_dataset:
        raise InputError(f"{checkpoint}: trained on dataset {ck['dataset_hash'][:12]}, not on {data.ds.content_hash[:12]}; "
                         "pass --allow-other-dataset to predict anyway (e.g. AGD -> procedural)")
    top_k = min(top_k, fmt.MAX_GRASPS_PER_TRIPLET)
    T, S, ids = [], [], []
    t0 = time.perf_counter()
    with progress_bar(len(data), f"predict {m.name}", "triplet", progress) as bar:
        for k in range(len(data)):
            b = _to(collate([data[k]]), dev)
            g, sc = m.predict_one(model, b, top_k, seed=seed, **options)
            T.append(g.double().cpu().numpy())
            S.append(sc.double().cpu().numpy())
            ids.append(b["id"][0])
            bar.update(1)
    seconds = time.perf_counter() - t0
    path = write_predictions(out, triplet_ids=ids, transforms=T, scores=S, dataset_hash=data.ds.content_hash,
                             split=split, method=m.name)
    return path, {"triplets": len(ids), "seconds": seconds, "seconds_per_triplet": seconds / max(1, len(ids))}
