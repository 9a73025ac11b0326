"""Training, checkpoints and prediction for the learned baselines ``ostg``, ``cgn`` and ``two-stage``.

Every method plugs in a model, its config (with a ``tiny()`` variant), one training step and a
per-triplet ``predict_one``; the loop, seeding, the data loader (workers that load items and compute
the PointNet++ neighbourhoods ahead of the step), validation, mixed precision on a GPU, checkpoints,
the training history and the predictions file are shared.

A checkpoint holds the state dict, the model config, the training config and the dataset's content
hash; ``predict`` refuses a checkpoint trained on another dataset unless told otherwise.
"""

from __future__ import annotations

import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from sixdtg import format as fmt
from sixdtg.baselines import cgn, ostg, two_stage
from sixdtg.baselines.common import seed_everything, torch, validation_split
from sixdtg.torch import TripletDataset, collate
from sixdtg.benchmark.predictions import write_predictions
from sixdtg.dataset import open_dataset
from sixdtg.errors import InputError
from sixdtg.parallel import progress_bar
from sixdtg.fileio import atomic_write, atomic_write_text


def ostg_step(model, batch, step):
    out = model(batch["points"], batch["category_onehot"], batch["task_onehot"], guide=batch, plan=batch.get("plan"))
    return ostg.losses(model, batch, out, step)


def _cgn_step(model, batch, step):
    out = model(batch["points"], batch["category_onehot"], batch["task_onehot"], plan=batch.get("plan"))
    return cgn.losses(model, batch, out, step)


def _two_stage_step(model, batch, step):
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
    "cgn": Method("cgn", cgn.CGN, cgn.CGNConfig, _cgn_step, cgn.predict_one, backbone_plan),
    # the paper's ablation (Table 4): Contact-GraspNet, + TPS, and the full OSTG (TPS + TGPD) above
    "cgn-plain": Method("cgn-plain", cgn.CGN, cgn.CGNPlainConfig, _cgn_step, cgn.predict_one, backbone_plan),
    "cgn-tps": Method("cgn-tps", ostg.OSTG, ostg.TPSConfig, ostg_step, ostg.predict_one, backbone_plan),
    "two-stage": Method("two-stage", two_stage.TaskEvaluator, two_stage.EvaluatorConfig, _two_stage_step,
                        two_stage.predict_one),
}


def method(name: str) -> Method:
    if name not in METHODS:
        raise InputError(f"unknown learned baseline {name!r}; valid: {', '.join(METHODS)}")
    return METHODS[name]


GPU_BATCH_SIZE = 32
"""The batch size of ``--device cuda`` unless one is given (CPU: 4)."""
VAL_METRICS = ("success_rate@1", "success_rate@10", "precision", "coverage@all")
"""Validation metrics recorded against step (the benchmark's one-stage definitions), besides the loss."""
HISTORY_FORMAT, HISTORY_VERSION = fmt.HISTORY_FORMAT, fmt.HISTORY_VERSION


@dataclass(frozen=True)
class TrainConfig:
    method: str = "ostg"
    steps: int = 6000
    """The CPU reference budget: 6000 steps of batch 4 at 2048 points, chosen from learning curves; about
    41 minutes for OSTG on a free 2-core CPU (docs/baselines.md, "Budget")."""
    batch_size: int = 4
    n_points: int = 2048
    lr: float = 1e-3
    seed: int = 0
    device: str = "cpu"
    tiny: bool = False
    """Use the method's ``tiny()`` model config (tests and smoke runs)."""
    amp: bool | None = None
    """Mixed precision (torch.autocast): float16 with a GradScaler on cuda, bfloat16 on cpu. None: on for
    cuda, off for cpu."""
    workers: int | None = None
    """Data loader worker processes (loading, subsampling and the PointNet++ neighbourhoods); 0 loads
    in this process. None: 1 on cpu (two cores: one trains), up to 8 on cuda."""
    val_every: int = 100
    """Validate after every this many steps and after the last (0: never)."""
    val_triplets: int = 32
    """Validation triplets (evenly spaced over the validation set; the same ones every time)."""

    def to_dict(self) -> dict:
        return asdict(self)

    @staticmethod
    def for_device(device: str, **kw) -> "TrainConfig":
        """A config with the device's default batch size (``GPU_BATCH_SIZE`` on cuda) unless given."""
        if kw.get("batch_size") is None:
            kw["batch_size"] = GPU_BATCH_SIZE if device == "cuda" else TrainConfig.batch_size
        return TrainConfig(device=device, **kw)


def resolve_device(name: str):
    if name not in ("cpu", "cuda"):
        raise InputError(f"unknown device {name!r}; valid: cpu, cuda")
    if name == "cuda" and not torch.cuda.is_available():
        raise InputError("--device cuda: no CUDA device is available; use --device cpu")
    return torch.device(name)


def amp_dtype(cfg: TrainConfig, dev) -> "torch.dtype | None":
    """The autocast dtype of a run, or None for full float32."""
    on = (dev.type == "cuda") if cfg.amp is None else cfg.amp
    if not on:
        return None
    return torch.float16 if dev.type == "cuda" else torch.bfloat16


def loader_workers(cfg: TrainConfig, dev) -> int:
    if cfg.workers is not None:
        if cfg.workers < 0:
            raise InputError(f"workers {cfg.workers}: expected 0 or more")
        return cfg.workers
    return 1 if dev.type == "cpu" else max(1, min(8, (os.cpu_count() or 2) - 1))


def to_device(batch: dict, dev) -> dict:
    """A batch (or item) with every tensor, in lists and in the plan dict too, on ``dev``."""
    out = {}
    nb = dev.type == "cuda" if isinstance(dev, torch.device) else False
    for k, v in batch.items():
        if isinstance(v, torch.Tensor):
            out[k] = v.to(dev, non_blocking=nb)
        elif isinstance(v, dict):
            out[k] = to_device(v, dev)
        elif isinstance(v, list) and v and isinstance(v[0], torch.Tensor):
            out[k] = [x.to(dev, non_blocking=nb) for x in v]
        else:
            out[k] = v
    return out


def _pinned_workers(n: int):
    """Keep BLAS/OpenMP at one thread in spawned loader workers (set before they import numpy)."""
    import contextlib

    from sixdtg.parallel import pinned_env

    return pinned_env() if n else contextlib.nullcontext()


def _loader(data, batches, workers: int, dev):
    """Batches of ``data`` in the given order (a list of index lists), loaded by ``workers`` spawned
    processes ahead of the step (spawned, not forked: the dataset's zarr reader keeps threads)."""
    kw = {"num_workers": workers, "collate_fn": collate, "pin_memory": dev.type == "cuda"}
    if workers:
        kw.update(multiprocessing_context="spawn", prefetch_factor=4)
    return torch.utils.data.DataLoader(data, batch_sampler=batches, **kw)


def _identity(ds) -> str:
    """The hash a checkpoint and a predictions file record: the dataset's machine-independent benchmark hash."""
    return ds.benchmark_hash


def history_path(checkpoint) -> Path:
    """Where :func:`train` writes the history of a checkpoint: ``ck.pt`` -> ``ck.history.json``."""
    ck = Path(checkpoint)
    return ck.with_name(ck.stem + ".history.json")


class Validator:
    """Validation loss and one-stage metrics of a model on a fixed set of held-out triplets."""

    def __init__(self, dataset, index, m: Method, mcfg, cfg: TrainConfig, dev):
        from sixdtg.benchmark.truth import GroundTruth, ground_truth_object_frame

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
        from sixdtg.benchmark import metrics as M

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


SAVE_EVERY = 250
"""Steps between the resume states a run leaves beside its checkpoint (``NAME.resume.pt``)."""
RESUME_FORMAT, RESUME_VERSION = fmt.RESUME_FORMAT, fmt.RESUME_VERSION


def resume_path(checkpoint) -> Path:
    """The resume state of a run: ``NAME.resume.pt`` beside ``NAME.pt``."""
    p = Path(checkpoint)
    return p.with_name(p.stem + ".resume.pt")


def _resume_state(path, cfg, ds_hash: str) -> dict:
    """The saved state to continue from, checked against this run (its config and dataset)."""
    try:
        st = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # torch raises several kinds on a damaged file
        raise InputError(f"{path}: not a readable resume state ({type(exc).__name__}: {exc}); delete it to start afresh")
    if not isinstance(st, dict) or st.get("format") != RESUME_FORMAT:
        raise InputError(f"{path}: not a sixdtg resume state (field 'format' should be '{RESUME_FORMAT}')")
    if st.get("format_version") != RESUME_VERSION:
        raise InputError(f"{path}: resume state format_version {st.get('format_version')!r}, this sixdtg reads "
                         f"{RESUME_VERSION}; drop --resume to start afresh")
    if st.get("train_config") != cfg.to_dict():
        diff = sorted(k for k, v in cfg.to_dict().items() if st.get("train_config", {}).get(k) != v)
        raise InputError(f"--resume: {path} was saved by a run with other settings ({', '.join(diff)} differ); "
                         f"rerun with the same options, or drop --resume to start afresh")
    if st.get("dataset_hash") != ds_hash:
        raise InputError(f"--resume: {path} was saved on dataset {str(st.get('dataset_hash'))[:12]}, not {ds_hash[:12]}")
    return st


def _report(name: str, step: int, steps: int, recent: list, rate: float, v: dict | None) -> None:
    """One progress line on stderr, for runs without a bar (``--no-progress``, logs): the step, the mean
    loss since the last line, the speed of this segment and the validation metrics of this step."""
    line = f"train {name}: step {step}/{steps}, loss {np.mean(recent):.4f} (last {len(recent)} steps), {rate:.2f} it/s"
    if v is not None:
        line += ", val " + " ".join(f"{k} {'-' if v[k] is None else f'{100 * v[k]:.1f}%'}" for k in VAL_METRICS)
    print(line, file=sys.stderr, flush=True)


def train(dataset, checkpoint, cfg: TrainConfig = TrainConfig(), *, progress: bool = False, resume: bool = False,
          save_every: int = SAVE_EVERY) -> dict:
    """Train ``cfg.method`` on the train split; writes ``checkpoint`` and its history
    (:func:`history_path`: loss terms per step, validation loss and metrics every ``val_every`` steps)
    and returns training statistics.

    Validation triplets (:func:`sixdtg.baselines.common.validation_split`) are left out of training.
    Batches are drawn in this process by ``default_rng([seed, 1])`` and loaded in that order by the
    workers, so a run is the same for any number of workers.

    Every ``save_every`` steps the run saves its state (weights, optimizer, loss and validation history,
    time so far) to :func:`resume_path`; ``resume`` continues from it, to the same weights and history as
    a run that was never interrupted (tested). The state is removed when the run finishes.
    """
    m = method(cfg.method)
    seed_everything(cfg.seed)
    dev = resolve_device(cfg.device)
    amp = amp_dtype(cfg, dev)
    ds = open_dataset(dataset)
    train_idx, val_idx, val_how = validation_split(ds)
    if len(train_idx) == 0:
        raise InputError(f"{dataset}: the train split has no triplets")
    mcfg = m.config.tiny() if cfg.tiny else m.config()
    data = TripletDataset(dataset, n_points=cfg.n_points, seed=cfg.seed, index=train_idx,
                          plan=m.plan(mcfg) if m.plan else None)
    model = m.model(mcfg).to(dev)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    scaler = torch.amp.GradScaler("cuda", enabled=amp == torch.float16)
    rng = np.random.default_rng([cfg.seed, 1])
    batches = [[int(i) for i in rng.choice(len(data), min(cfg.batch_size, len(data)), replace=False)] for _ in range(cfg.steps)]
    validate = Validator(dataset, val_idx, m, mcfg, cfg, dev) if cfg.val_every and len(val_idx) else None
    workers = loader_workers(cfg, dev)
    hist, terms, val, val_seconds = [], {}, [], 0.0
    start, before = 0, 0.0  # the first step of this segment, and the training seconds of earlier ones
    state_path = resume_path(checkpoint)
    if resume and state_path.is_file():
        st = _resume_state(state_path, cfg, _identity(ds))
        model.load_state_dict(st["model"])
        opt.load_state_dict(st["optimizer"])
        scaler.load_state_dict(st["scaler"])
        hist, terms, val = st["loss"], st["terms"], st["val"]
        start, before, val_seconds = st["step"], st["seconds"], st["validation_seconds"]
        torch.set_rng_state(st["torch_rng"])
    elif resume:
        raise InputError(f"--resume: no saved state {state_path}; drop --resume to start the run")
    t_start = time.perf_counter()
    with _pinned_workers(workers):
        it = iter(_loader(data, batches[start:], workers, dev))  # workers start here
    first = next(it, None)  # waits for the workers to start: timed apart from the steps
    t0 = time.perf_counter()
    val_before = val_seconds  # validation time of earlier segments (already out of ``before``)

    def train_seconds() -> float:  # training time of every segment so far, validation excluded
        return before + time.perf_counter() - t0 - (val_seconds - val_before)

    report_every = cfg.val_every or save_every or cfg.steps  # without a bar: a line at every validation
    with progress_bar(cfg.steps, f"train {m.name}", "step", progress) as bar:
        bar.update(start)
        for step in range(start, cfg.steps):
            batch = to_device(first if step == start else next(it), dev)
            first = None
            with torch.autocast(dev.type, dtype=amp or torch.float32, enabled=amp is not None):
                L = m.step(model, batch, step)
            opt.zero_grad(set_to_none=True)
            scaler.scale(L["total"]).backward()
            scaler.step(opt)
            scaler.update()
            hist.append(float(L["total"].detach()))
            for k, v in L.items():
                if k != "total":
                    terms.setdefault(k, []).append(float(v.detach()))
            if validate is not None and ((step + 1) % cfg.val_every == 0 or step + 1 == cfg.steps):
                tv = time.perf_counter()
                val.append(validate(model, step + 1))
                val_seconds += time.perf_counter() - tv
            if not progress and (step + 1) % report_every == 0:
                _report(m.name, step + 1, cfg.steps, hist[-report_every:], (step + 1 - start) / max(train_seconds() - before, 1e-9),
                        val[-1] if val and val[-1]["step"] == step + 1 else None)
            if save_every and (step + 1) % save_every == 0 and step + 1 < cfg.steps:
                Path(checkpoint).parent.mkdir(parents=True, exist_ok=True)
                with atomic_write(state_path, None) as tmp:
                    torch.save({"format": RESUME_FORMAT, "format_version": RESUME_VERSION, "train_config": cfg.to_dict(),
                                "dataset_hash": _identity(ds), "step": step + 1, "model": model.state_dict(),
                                "optimizer": opt.state_dict(), "scaler": scaler.state_dict(), "loss": hist, "terms": terms,
                                "val": val, "seconds": train_seconds(), "validation_seconds": val_seconds,
                                "torch_rng": torch.get_rng_state()}, tmp)
            bar.update(1)
    seconds = train_seconds()
    Path(checkpoint).parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(checkpoint, None) as tmp:
        torch.save({"format": fmt.CHECKPOINT_FORMAT, "format_version": fmt.CHECKPOINT_VERSION, "method": m.name,
                    "state_dict": model.state_dict(), "model_config": mcfg.to_dict(), "train_config": cfg.to_dict(),
                    "dataset_hash": _identity(ds), "loss_history": hist, "train_seconds": seconds}, tmp)
    stats = {"method": m.name, "config": cfg.to_dict(), "steps": cfg.steps, "seconds": seconds,
             "iterations_per_second": cfg.steps / max(seconds, 1e-9), "startup_seconds": t0 - t_start,
             "validation_seconds": val_seconds, "first_loss": hist[0] if hist else None,
             "last_loss": hist[-1] if hist else None, "device": str(next(model.parameters()).device),
             "amp": None if amp is None else str(amp).removeprefix("torch."), "workers": workers,
             "torch_threads": torch.get_num_threads()}
    history = {"format": HISTORY_FORMAT, "format_version": HISTORY_VERSION, "method": m.name, "checkpoint": Path(checkpoint).name,
               "dataset_hash": _identity(ds), "train_config": cfg.to_dict(),
               "validation": {"how": val_how, "triplets": len(validate) if validate else 0, "metrics": ["loss", *VAL_METRICS]},
               "loss": {"step": list(range(1, len(hist) + 1)), "total": hist, **terms}, "val": val,
               "stats": {k: v for k, v in stats.items() if k != "config"}}
    atomic_write_text(history_path(checkpoint), json.dumps(history) + "\n")
    state_path.unlink(missing_ok=True)  # the run is complete: its resume state (ours) is not needed
    stats["history"] = str(history_path(checkpoint))
    stats["validation"] = val[-1] if val else None
    return stats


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
            progress: bool = False, workers: int | None = None, **options) -> tuple[Path, dict]:
    """Predict the top-k task grasps of every triplet of a split with a checkpoint; writes a predictions
    file. ``options`` go to the method's ``predict_one`` (two-stage: ``threshold``, ``max_candidates``).
    ``workers``: data loader processes as in :class:`TrainConfig`."""
    dev = resolve_device(device)
    model, ck = load(checkpoint, dev, expect)
    m = method(ck["method"])
    data = TripletDataset(dataset, split, n_points=n_points, seed=seed, plan=m.plan(model.cfg) if m.plan else None)
    if ck["dataset_hash"] != _identity(data.ds) and not allow_other_dataset:
        raise InputError(f"{checkpoint}: trained on dataset {ck['dataset_hash'][:12]}, not on {_identity(data.ds)[:12]}; "
                         "pass --allow-other-dataset to predict anyway (e.g. AGD -> procedural)")
    top_k = min(top_k, fmt.MAX_GRASPS_PER_TRIPLET)
    T, S, ids = [], [], []
    t0 = time.perf_counter()
    n_workers = loader_workers(TrainConfig(workers=workers), dev) if len(data) > 1 else 0
    with _pinned_workers(n_workers):
        items = iter(_loader(data, [[k] for k in range(len(data))], n_workers, dev))
    with progress_bar(len(data), f"predict {m.name}", "triplet", progress) as bar:
        for b in items:
            b = to_device(b, dev)
            g, sc = m.predict_one(model, b, top_k, seed=seed, **options)
            T.append(g.double().cpu().numpy())
            S.append(sc.double().cpu().numpy())
            ids.append(b["id"][0])
            bar.update(1)
    seconds = time.perf_counter() - t0
    path = write_predictions(out, triplet_ids=ids, transforms=T, scores=S, dataset_hash=_identity(data.ds),
                             split=split, method=m.name)
    return path, {"triplets": len(ids), "seconds": seconds, "seconds_per_triplet": seconds / max(1, len(ids))}
