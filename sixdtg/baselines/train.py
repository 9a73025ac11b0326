"""Training and prediction for the learned baselines ``ostg``, ``cgn`` and ``two-stage`` (and the
ablations), each a :class:`sixdtg.baselines.registry.Method`.

The loop, seeding, the data loader (workers that load items and compute the PointNet++ neighbourhoods
ahead of the step), validation, mixed precision on a GPU, checkpoints, the training history and the
predictions file are shared; where the run goes (device, precision, workers, checkpoint files) is
:mod:`sixdtg.baselines.runtime`, the held-out set and its metrics :mod:`sixdtg.baselines.validation`.

A checkpoint holds the state dict, the model config, the training config and the dataset's content
hash; ``predict`` refuses a checkpoint trained on another dataset unless told otherwise.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from sixdtg import format as fmt
from sixdtg.baselines.registry import Method, load_model, method
from sixdtg.baselines.runtime import (
    amp_dtype,
    batch_iterator,
    loader_workers,
    resolve_device,
    save_atomic,
    save_checkpoint,
    seed_everything,
    to_device,
)
from sixdtg.baselines.validation import VAL_METRICS, Validator, validation_split
from sixdtg.benchmark.predictions import write_predictions
from sixdtg.dataset import open_dataset
from sixdtg.errors import InputError
from sixdtg.fileio import atomic_write_text
from sixdtg.parallel import progress_bar
from sixdtg.torch import TripletDataset, torch

GPU_BATCH_SIZE = 32
"""The batch size of ``--device cuda`` unless one is given (CPU: 4)."""
HISTORY_FORMAT, HISTORY_VERSION = fmt.HISTORY_FORMAT, fmt.HISTORY_VERSION


@dataclass(frozen=True)
class TrainConfig:
    method: str = "ostg"
    steps: int = 6000
    """The CPU reference budget: 6000 steps of batch 4 at 2048 points, chosen from the learning curves on
    the val split (docs/baselines.md, "Budget"; each run's record gives its time)."""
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
    def for_device(device: str, **kw) -> TrainConfig:
        """A config with the device's default batch size (``GPU_BATCH_SIZE`` on cuda) unless given."""
        if kw.get("batch_size") is None:
            kw["batch_size"] = GPU_BATCH_SIZE if device == "cuda" else TrainConfig.batch_size
        return TrainConfig(device=device, **kw)


def _identity(ds) -> str:
    """The hash a checkpoint and a predictions file record: the dataset's machine-independent benchmark hash."""
    return ds.benchmark_hash


def history_path(checkpoint) -> Path:
    """Where :func:`train` writes the history of a checkpoint: ``ck.pt`` -> ``ck.history.json``."""
    ck = Path(checkpoint)
    return ck.with_name(ck.stem + ".history.json")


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
        raise InputError(
            f"{path}: not a readable resume state ({type(exc).__name__}: {exc}); delete it to start afresh"
        ) from None
    if not isinstance(st, dict) or st.get("format") != RESUME_FORMAT:
        raise InputError(f"{path}: not a sixdtg resume state (field 'format' should be '{RESUME_FORMAT}')")
    if st.get("format_version") != RESUME_VERSION:
        raise InputError(
            f"{path}: resume state format_version {st.get('format_version')!r}, this sixdtg reads "
            f"{RESUME_VERSION}; drop --resume to start afresh"
        )
    if st.get("train_config") != cfg.to_dict():
        diff = sorted(k for k, v in cfg.to_dict().items() if st.get("train_config", {}).get(k) != v)
        raise InputError(
            f"--resume: {path} was saved by a run with other settings ({', '.join(diff)} differ); "
            f"rerun with the same options, or drop --resume to start afresh"
        )
    if st.get("dataset_hash") != ds_hash:
        raise InputError(
            f"--resume: {path} was saved on dataset {str(st.get('dataset_hash'))[:12]}, not {ds_hash[:12]}"
        )
    return st


def _report(name: str, step: int, steps: int, recent: list, rate: float, v: dict | None) -> None:
    """One progress line on stderr, for runs without a bar (``--no-progress``, logs): the step, the mean
    loss since the last line, the speed of this segment and the validation metrics of this step."""
    line = f"train {name}: step {step}/{steps}, loss {np.mean(recent):.4f} (last {len(recent)} steps), {rate:.2f} it/s"
    if v is not None:
        line += ", val " + " ".join(f"{k} {'-' if v[k] is None else f'{100 * v[k]:.1f}%'}" for k in VAL_METRICS)
    print(line, file=sys.stderr, flush=True)


@dataclass
class _Run:
    """One training run: its parts, and its records so far (what a resume state keeps)."""

    cfg: TrainConfig
    m: Method
    dev: object
    amp: object
    """The autocast dtype, or None for full float32 (:func:`sixdtg.baselines.runtime.amp_dtype`)."""
    ds: object
    val_how: str
    mcfg: object
    data: TripletDataset
    model: object
    opt: object
    scaler: object
    batches: list
    """The index lists of every step's batch, drawn by ``default_rng([seed, 1])``."""
    validate: Validator | None
    workers: int
    hist: list = field(default_factory=list)
    terms: dict = field(default_factory=dict)
    val: list = field(default_factory=list)
    start: int = 0
    """The first step of this segment (0, or the step a resumed run continues from)."""
    before: float = 0.0
    """Training seconds of earlier segments."""
    val_seconds: float = 0.0
    val_before: float = 0.0
    """Validation seconds of earlier segments (already out of ``before``)."""
    t0: float = 0.0
    """When this segment's first step began."""

    def train_seconds(self) -> float:
        """Training time of every segment so far, validation excluded."""
        return self.before + time.perf_counter() - self.t0 - (self.val_seconds - self.val_before)


def _setup(dataset, cfg: TrainConfig) -> _Run:
    """Seed, then build the run's data, model, optimizer, batches and validator (in this order: it fixes
    what the seeded generators give each)."""
    m = method(cfg.method)
    seed_everything(cfg.seed)
    dev = resolve_device(cfg.device)
    amp = amp_dtype(cfg.amp, dev)
    ds = open_dataset(dataset)
    train_idx, val_idx, val_how = validation_split(ds)
    if len(train_idx) == 0:
        raise InputError(f"{dataset}: the train split has no triplets")
    mcfg = m.config.tiny() if cfg.tiny else m.config()
    data = TripletDataset(
        dataset, n_points=cfg.n_points, seed=cfg.seed, index=train_idx, plan=m.plan(mcfg) if m.plan else None
    )
    model = m.model(mcfg).to(dev)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    scaler = torch.amp.GradScaler("cuda", enabled=amp == torch.float16)
    rng = np.random.default_rng([cfg.seed, 1])
    batches = [
        [int(i) for i in rng.choice(len(data), min(cfg.batch_size, len(data)), replace=False)] for _ in range(cfg.steps)
    ]
    validate = Validator(dataset, val_idx, m, mcfg, cfg, dev) if cfg.val_every and len(val_idx) else None
    return _Run(
        cfg,
        m,
        dev,
        amp,
        ds,
        val_how,
        mcfg,
        data,
        model,
        opt,
        scaler,
        batches,
        validate,
        loader_workers(cfg.workers, dev),
    )


def _resume(run: _Run, state_path: Path) -> None:
    """Continue ``run`` from its saved state: weights, optimizer, records, times and torch's generator."""
    if not state_path.is_file():
        raise InputError(f"--resume: no saved state {state_path}; drop --resume to start the run")
    st = _resume_state(state_path, run.cfg, _identity(run.ds))
    run.model.load_state_dict(st["model"])
    run.opt.load_state_dict(st["optimizer"])
    run.scaler.load_state_dict(st["scaler"])
    run.hist, run.terms, run.val = st["loss"], st["terms"], st["val"]
    run.start, run.before, run.val_seconds = st["step"], st["seconds"], st["validation_seconds"]
    torch.set_rng_state(st["torch_rng"])


def _start(run: _Run) -> tuple:
    """(batch iterator, its first batch, the workers' start-up seconds): the loader workers start and
    deliver the first batch before the segment's clock starts."""
    t_start = time.perf_counter()
    it = batch_iterator(run.data, run.batches[run.start :], run.workers, run.dev)  # workers start here
    first = next(it, None)  # waits for the workers to start: timed apart from the steps
    run.t0 = time.perf_counter()
    run.val_before = run.val_seconds
    return it, first, run.t0 - t_start


def _step(run: _Run, batch: dict, step: int) -> None:
    """One optimizer step on a batch (under autocast when the run has mixed precision); records its losses."""
    with torch.autocast(run.dev.type, dtype=run.amp or torch.float32, enabled=run.amp is not None):
        L = run.m.step(run.model, batch, step)
    run.opt.zero_grad(set_to_none=True)
    run.scaler.scale(L["total"]).backward()
    run.scaler.step(run.opt)
    run.scaler.update()
    run.hist.append(float(L["total"].detach()))
    for k, v in L.items():
        if k != "total":
            run.terms.setdefault(k, []).append(float(v.detach()))


def _validate(run: _Run, done: int) -> None:
    """Validate after every ``val_every`` steps and after the last (``done``: steps done); its time is
    kept apart from the training time."""
    cfg = run.cfg
    if run.validate is not None and (done % cfg.val_every == 0 or done == cfg.steps):
        tv = time.perf_counter()
        run.val.append(run.validate(run.model, done))
        run.val_seconds += time.perf_counter() - tv


def _save_state(run: _Run, state_path: Path, done: int) -> None:
    """The resume state after ``done`` steps: what :func:`_resume` needs to continue to the same run."""
    save_atomic(
        state_path,
        {
            "format": RESUME_FORMAT,
            "format_version": RESUME_VERSION,
            "train_config": run.cfg.to_dict(),
            "dataset_hash": _identity(run.ds),
            "step": done,
            "model": run.model.state_dict(),
            "optimizer": run.opt.state_dict(),
            "scaler": run.scaler.state_dict(),
            "loss": run.hist,
            "terms": run.terms,
            "val": run.val,
            "seconds": run.train_seconds(),
            "validation_seconds": run.val_seconds,
            "torch_rng": torch.get_rng_state(),
        },
    )


def _steps(run: _Run, it, first, *, progress: bool, save_every: int, state_path: Path) -> None:
    """The steps of this segment, from ``run.start`` to the last, each followed by validation, a progress
    line (without a bar) and the resume state when they are due."""
    cfg = run.cfg
    report_every = cfg.val_every or save_every or cfg.steps  # without a bar: a line at every validation
    with progress_bar(cfg.steps, f"train {run.m.name}", "step", progress) as bar:
        bar.update(run.start)
        for step in range(run.start, cfg.steps):
            batch = to_device(first if step == run.start else next(it), run.dev)
            first = None
            _step(run, batch, step)
            done = step + 1
            _validate(run, done)
            if not progress and done % report_every == 0:
                _report(
                    run.m.name,
                    done,
                    cfg.steps,
                    run.hist[-report_every:],
                    (done - run.start) / max(run.train_seconds() - run.before, 1e-9),
                    run.val[-1] if run.val and run.val[-1]["step"] == done else None,
                )
            if save_every and done % save_every == 0 and done < cfg.steps:
                _save_state(run, state_path, done)
            bar.update(1)


def _finish(run: _Run, checkpoint, startup: float) -> dict:
    """Write the checkpoint and its history; the run's statistics."""
    cfg, m, hist = run.cfg, run.m, run.hist
    seconds = run.train_seconds()
    save_checkpoint(
        checkpoint,
        method=m.name,
        model=run.model,
        model_config=run.mcfg.to_dict(),
        train_config=cfg.to_dict(),
        dataset_hash=_identity(run.ds),
        loss_history=hist,
        train_seconds=seconds,
    )
    stats = {
        "method": m.name,
        "config": cfg.to_dict(),
        "steps": cfg.steps,
        "seconds": seconds,
        "iterations_per_second": cfg.steps / max(seconds, 1e-9),
        "startup_seconds": startup,
        "validation_seconds": run.val_seconds,
        "first_loss": hist[0] if hist else None,
        "last_loss": hist[-1] if hist else None,
        "device": str(next(run.model.parameters()).device),
        "amp": None if run.amp is None else str(run.amp).removeprefix("torch."),
        "workers": run.workers,
        "torch_threads": torch.get_num_threads(),
    }
    history = {
        "format": HISTORY_FORMAT,
        "format_version": HISTORY_VERSION,
        "method": m.name,
        "checkpoint": Path(checkpoint).name,
        "dataset_hash": _identity(run.ds),
        "train_config": cfg.to_dict(),
        "validation": {
            "how": run.val_how,
            "triplets": len(run.validate) if run.validate else 0,
            "metrics": ["loss", *VAL_METRICS],
        },
        "loss": {"step": list(range(1, len(hist) + 1)), "total": hist, **run.terms},
        "val": run.val,
        "stats": {k: v for k, v in stats.items() if k != "config"},
    }
    atomic_write_text(history_path(checkpoint), json.dumps(history) + "\n")
    return stats


def train(
    dataset,
    checkpoint,
    cfg: TrainConfig = TrainConfig(),
    *,
    progress: bool = False,
    resume: bool = False,
    save_every: int = SAVE_EVERY,
) -> dict:
    """Train ``cfg.method`` on the train split; writes ``checkpoint`` and its history
    (:func:`history_path`: loss terms per step, validation loss and metrics every ``val_every`` steps)
    and returns training statistics.

    Validation triplets (:func:`sixdtg.baselines.validation.validation_split`) are left out of training.
    Batches are drawn in this process by ``default_rng([seed, 1])`` and loaded in that order by the
    workers, so a run is the same for any number of workers.

    Every ``save_every`` steps the run saves its state (weights, optimizer, loss and validation history,
    time so far) to :func:`resume_path`; ``resume`` continues from it, to the same weights and history as
    a run that was never interrupted (tested). The state is removed when the run finishes.
    """
    run = _setup(dataset, cfg)
    state_path = resume_path(checkpoint)
    if resume:
        _resume(run, state_path)
    it, first, startup = _start(run)
    _steps(run, it, first, progress=progress, save_every=save_every, state_path=state_path)
    stats = _finish(run, checkpoint, startup)
    state_path.unlink(missing_ok=True)  # the run is complete: its resume state (ours) is not needed
    stats["history"] = str(history_path(checkpoint))
    stats["validation"] = run.val[-1] if run.val else None
    return stats


@torch.no_grad()
def predict(
    dataset,
    checkpoint,
    out,
    *,
    split: str = "test",
    top_k: int = 100,
    device: str = "cpu",
    n_points: int = 2048,
    seed: int = 0,
    allow_other_dataset: bool = False,
    expect: str | None = None,
    progress: bool = False,
    workers: int | None = None,
    **options,
) -> tuple[Path, dict]:
    """Predict the top-k task grasps of every triplet of a split with a checkpoint; writes a predictions
    file. ``options`` go to the method's ``predict_one`` (two-stage: ``threshold``, ``max_candidates``).
    ``workers``: data loader processes as in :class:`TrainConfig`."""
    dev = resolve_device(device)
    model, ck = load_model(checkpoint, dev, expect)
    m = method(ck["method"])
    data = TripletDataset(dataset, split, n_points=n_points, seed=seed, plan=m.plan(model.cfg) if m.plan else None)
    if ck["dataset_hash"] != _identity(data.ds) and not allow_other_dataset:
        raise InputError(
            f"{checkpoint}: trained on dataset {ck['dataset_hash'][:12]}, not on {_identity(data.ds)[:12]}; "
            "pass --allow-other-dataset to predict anyway (e.g. AGD -> procedural)"
        )
    top_k = min(top_k, fmt.MAX_GRASPS_PER_TRIPLET)
    T, S, ids = [], [], []
    t0 = time.perf_counter()
    n_workers = loader_workers(workers, dev) if len(data) > 1 else 0
    items = batch_iterator(data, [[k] for k in range(len(data))], n_workers, dev)
    with progress_bar(len(data), f"predict {m.name}", "triplet", progress) as bar:
        for b in items:
            b = to_device(b, dev)
            g, sc = m.predict_one(model, b, top_k, seed=seed, **options)
            T.append(g.double().cpu().numpy())
            S.append(sc.double().cpu().numpy())
            ids.append(b["id"][0])
            bar.update(1)
    seconds = time.perf_counter() - t0
    path = write_predictions(
        out, triplet_ids=ids, transforms=T, scores=S, dataset_hash=_identity(data.ds), split=split, method=m.name
    )
    return path, {"triplets": len(ids), "seconds": seconds, "seconds_per_triplet": seconds / max(1, len(ids))}
