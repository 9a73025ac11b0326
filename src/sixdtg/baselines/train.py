"""Training, checkpoints and prediction for the learned baselines (``sixdtg baseline ostg ...``).

A checkpoint holds the state dict, the model config, the training config and the dataset's content
hash; ``predict`` refuses a checkpoint trained on another dataset unless told otherwise.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from sixdtg import format as fmt
from sixdtg.baselines.common import TripletDataset, collate, seed_everything, torch
from sixdtg.baselines.ostg import OSTG, OSTGConfig, losses
from sixdtg.benchmark.predictions import write_predictions
from sixdtg.errors import InputError
from sixdtg.parallel import progress_bar


@dataclass(frozen=True)
class TrainConfig:
    steps: int = 300
    """Default CPU budget: 300 steps of batch 4 at 2048 points (documented in docs/baselines.md)."""
    batch_size: int = 4
    n_points: int = 2048
    lr: float = 1e-3
    seed: int = 0
    device: str = "cpu"
    tiny: bool = False
    """Use ``OSTGConfig.tiny()`` (tests and smoke runs)."""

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
    """Train OSTG on the train split; writes ``checkpoint`` and returns training statistics."""
    seed_everything(cfg.seed)
    dev = _device(cfg.device)
    data = TripletDataset(dataset, "train", n_points=cfg.n_points, seed=cfg.seed)
    if len(data) == 0:
        raise InputError(f"{dataset}: the train split has no triplets")
    mcfg = OSTGConfig.tiny() if cfg.tiny else OSTGConfig()
    model = OSTG(mcfg).to(dev)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    rng = np.random.default_rng([cfg.seed, 1])
    t0 = time.perf_counter()
    hist = []
    with progress_bar(cfg.steps, "train ostg", "step", progress) as bar:
        for step in range(cfg.steps):
            idx = rng.choice(len(data), min(cfg.batch_size, len(data)), replace=False)
            batch = _to(collate([data[int(i)] for i in idx]), dev)
            out = model(batch["points"], batch["category_onehot"], batch["task_onehot"], guide=batch)
            L = losses(model, batch, out, step)
            opt.zero_grad()
            L["total"].backward()
            opt.step()
            hist.append(float(L["total"].detach()))
            bar.update(1)
    seconds = time.perf_counter() - t0
    Path(checkpoint).parent.mkdir(parents=True, exist_ok=True)
    torch.save({"format": "sixdtg-checkpoint", "format_version": 1, "method": "ostg", "state_dict": model.state_dict(),
                "model_config": mcfg.to_dict(), "train_config": cfg.to_dict(), "dataset_hash": data.ds.content_hash,
                "loss_history": hist, "train_seconds": seconds}, checkpoint)
    return {"steps": cfg.steps, "seconds": seconds, "iterations_per_second": cfg.steps / max(seconds, 1e-9),
            "first_loss": hist[0], "last_loss": hist[-1]}


def load(checkpoint, dev="cpu") -> tuple["OSTG", dict]:
    ck = torch.load(checkpoint, map_location=dev, weights_only=True)
    if ck.get("format") != "sixdtg-checkpoint" or ck.get("method") != "ostg":
        raise InputError(f"{checkpoint}: not an OSTG checkpoint of sixdtg")
    model = OSTG(_freeze(OSTGConfig(**ck["model_config"]))).to(dev)
    model.load_state_dict(ck["state_dict"])
    model.eval()
    return model, ck


def _freeze(cfg: OSTGConfig) -> OSTGConfig:
    """Nested lists from a checkpoint back to the tuples of the config."""
    def t(x):
        return tuple(t(y) for y in x) if isinstance(x, (list, tuple)) else x

    return OSTGConfig(**{k: t(v) for k, v in cfg.to_dict().items()})


@torch.no_grad()
def predict(dataset, checkpoint, out, *, split: str = "test", top_k: int = 100, device: str = "cpu",
            n_points: int = 2048, seed: int = 0, allow_other_dataset: bool = False) -> tuple[Path, dict]:
    """Predict the top-k task grasps of every triplet of a split; writes a predictions file."""
    dev = _device(device)
    model, ck = load(checkpoint, dev)
    data = TripletDataset(dataset, split, n_points=n_points, seed=seed)
    if ck["dataset_hash"] != data.ds.content_hash and not allow_other_dataset:
        raise InputError(f"{checkpoint}: trained on dataset {ck['dataset_hash'][:12]}, not on {data.ds.content_hash[:12]}; "
                         "pass --allow-other-dataset to predict anyway (e.g. AGD -> procedural)")
    T, S, ids = [], [], []
    t0 = time.perf_counter()
    for k in range(len(data)):
        b = _to(collate([data[k]]), dev)
        o = model(b["points"], b["category_onehot"], b["task_onehot"])
        conf = torch.sigmoid(o["task_conf"][0]) * torch.sigmoid(torch.gather(o["taskness"], 1, _pos(o))[0])
        order = conf.argsort(descending=True)[: min(top_k, fmt.MAX_GRASPS_PER_TRIPLET)]
        T.append(o["task_grasps"][0, order].double().cpu().numpy())
        S.append(conf[order].double().cpu().numpy())
        ids.append(b["id"][0])
    seconds = time.perf_counter() - t0
    path = write_predictions(out, triplet_ids=ids, transforms=T, scores=S, dataset_hash=data.ds.content_hash,
                             split=split, method="ostg")
    return path, {"triplets": len(ids), "seconds": seconds, "seconds_per_triplet": seconds / max(1, len(ids))}


def _pos(o: dict) -> "torch.Tensor":
    """Positions of the finally selected points within the taskness head's input (for its probability)."""
    i2, i3 = o["i2"], o["i3"]
    return (i2.unsqueeze(1) == i3.unsqueeze(2)).float().argmax(-1)
