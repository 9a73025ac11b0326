"""Where and how the learned baselines run: seeding, the device, mixed precision, the data loader's
workers, and checkpoint files (saved atomically; read and checked, then turned back into a model).

Knows no method: a checkpoint's method is looked up by :func:`sixdtg.baselines.registry.load_model`.
Needs the optional extra ``sixdtg[baselines]`` (torch).
"""

from __future__ import annotations

import contextlib
import os
import random
from pathlib import Path

import numpy as np

from sixdtg import format as fmt
from sixdtg.errors import InputError
from sixdtg.fileio import atomic_write
from sixdtg.parallel import pinned_env
from sixdtg.torch import collate, torch


def seed_everything(seed: int) -> None:
    """Seed torch and numpy's legacy global state (our own code passes explicit generators)."""
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def resolve_device(name: str):
    if name not in ("cpu", "cuda"):
        raise InputError(f"unknown device {name!r}; valid: cpu, cuda")
    if name == "cuda" and not torch.cuda.is_available():
        raise InputError("--device cuda: no CUDA device is available; use --device cpu")
    return torch.device(name)


def amp_dtype(amp: bool | None, dev) -> torch.dtype | None:
    """The autocast dtype of a run (``amp``: on, off, or None for on cuda only), or None for full float32."""
    on = (dev.type == "cuda") if amp is None else amp
    if not on:
        return None
    return torch.float16 if dev.type == "cuda" else torch.bfloat16


def loader_workers(workers: int | None, dev) -> int:
    """Data loader worker processes: ``workers`` when given, else 1 on cpu, up to 8 on cuda."""
    if workers is not None:
        if workers < 0:
            raise InputError(f"workers {workers}: expected 0 or more")
        return workers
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


def batch_iterator(data, batches, workers: int, dev):
    """An iterator over the batches of ``data`` in the given order (a list of index lists), loaded by
    ``workers`` spawned processes ahead of the step (spawned, not forked: the dataset's zarr reader keeps
    threads). The workers start here, with BLAS/OpenMP kept at one thread (set before they import numpy)."""
    kw = {"num_workers": workers, "collate_fn": collate, "pin_memory": dev.type == "cuda"}
    if workers:
        kw.update(multiprocessing_context="spawn", prefetch_factor=4)
    with pinned_env() if workers else contextlib.nullcontext():
        return iter(torch.utils.data.DataLoader(data, batch_sampler=batches, **kw))


def save_atomic(path, state: dict) -> None:
    """``torch.save`` of ``state`` to ``path`` (a checkpoint or a resume state), making its folder; a
    reader never sees a half-written file."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(path, None) as tmp:
        torch.save(state, tmp)


def save_checkpoint(
    path,
    *,
    method: str,
    model,
    model_config: dict,
    train_config: dict,
    dataset_hash: str,
    loss_history: list,
    train_seconds: float,
) -> None:
    """Write a checkpoint (``format: sixdtg-checkpoint``): the method, state dict, model and training
    configs, the dataset's benchmark hash, the loss history and the training time."""
    save_atomic(
        path,
        {
            "format": fmt.CHECKPOINT_FORMAT,
            "format_version": fmt.CHECKPOINT_VERSION,
            "method": method,
            "state_dict": model.state_dict(),
            "model_config": model_config,
            "train_config": train_config,
            "dataset_hash": dataset_hash,
            "loss_history": loss_history,
            "train_seconds": train_seconds,
        },
    )


def read_checkpoint(checkpoint, dev="cpu", expect: str | None = None) -> dict:
    """A checkpoint's dict, its tensors on ``dev``; an error naming the file when it is not a sixdtg
    checkpoint of this format version (or, with ``expect``, not one of that method)."""
    try:
        ck = torch.load(checkpoint, map_location=dev, weights_only=True)
    except Exception as exc:  # torch raises several kinds on a file that is not a checkpoint
        raise InputError(f"{checkpoint}: not a sixdtg checkpoint ({type(exc).__name__}: {exc})") from None
    if not isinstance(ck, dict) or ck.get("format") != fmt.CHECKPOINT_FORMAT:
        raise InputError(f"{checkpoint}: not a sixdtg checkpoint (field 'format' should be '{fmt.CHECKPOINT_FORMAT}')")
    if ck.get("format_version") != fmt.CHECKPOINT_VERSION:
        raise InputError(
            f"{checkpoint}: checkpoint format_version {ck.get('format_version')!r}, "
            f"this sixdtg reads {fmt.CHECKPOINT_VERSION}"
        )
    if expect is not None and ck.get("method") != expect:
        raise InputError(f"{checkpoint}: a checkpoint of {ck.get('method')!r}, expected {expect!r}")
    return ck


def config_from_dict(config: type, d: dict):
    """A model config from a checkpoint's dict (nested lists back to tuples)."""

    def t(x):
        return tuple(t(y) for y in x) if isinstance(x, (list, tuple)) else x

    return config(**{k: t(v) for k, v in d.items()})


def restore_model(model: type, config: type, ck: dict, dev="cpu"):
    """The ``model`` (class, of config class ``config``) of a checkpoint dict, on ``dev``, in eval mode."""
    net = model(config_from_dict(config, ck["model_config"])).to(dev)
    net.load_state_dict(ck["state_dict"])
    net.eval()
    return net
