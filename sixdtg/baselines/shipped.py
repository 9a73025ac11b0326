"""Shipped reference checkpoints: one trained model per learned method and dataset, in
``benchmark/checkpoints/`` (``sixdtg baseline NAME --pretrained`` predicts with them; docs/baselines.md).

A shipped checkpoint is ``NAME-HASH12.pt`` (an ordinary ``sixdtg-checkpoint``, which records the benchmark
hash it was trained on) with a card ``NAME-HASH12.json`` (format :data:`CARD_FORMAT`): the checkpoint's
SHA-256, the run that made it (seed, budget, training time, hardware) and its **probe**: what it predicted
and scored on the probe dataset when it was shipped. The probe dataset is tiny and built from the code
alone (:func:`build_probe_dataset`: 2 procedural objects per category, 6 scenes, 12 views; the test suite
builds the same one), so that a test can predict with every shipped checkpoint again and check that it
still predicts and scores what it did, as BOP re-scores its reference submissions.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np

from sixdtg import format as fmt
from sixdtg.assets.library import AssetBuildConfig, build_library
from sixdtg.benchmark.leaderboard import benchmark_dir
from sixdtg.benchmark.predictions import read_predictions
from sixdtg.benchmark.scorer import score
from sixdtg.benchmark.submission import file_sha256
from sixdtg.benchmark.two_stage_file import read_two_stage
from sixdtg.dataset import open_dataset
from sixdtg.errors import InputError
from sixdtg.fileio import atomic_write_text
from sixdtg.package_data import CHECKOUT
from sixdtg.render.config import RenderConfig
from sixdtg.render.views import build_render
from sixdtg.scenes import SceneConfig, build_scenes

# The cards, the probe dataset and the shipped files need no torch (the test suite builds the probe
# dataset without it): the functions that predict or load a checkpoint import torch and the learned
# baselines when they run.

CARD_FORMAT = "sixdtg-shipped-checkpoint"
CARD_VERSION = 1
METHODS = ("ostg", "cgn", "two-stage", "cgn-plain", "cgn-tps")
PROBE_TRIPLETS = 4
"""Triplets of the probe's test split whose predictions the card keeps (the top :data:`PROBE_GRASPS`)."""
PROBE_GRASPS = 5


def checkpoints_dir() -> Path:
    """``benchmark/checkpoints`` of a source checkout, or the copy in a wheel (where :func:`ship` writes
    when there is neither yet)."""
    return benchmark_dir("checkpoints") or CHECKOUT / "benchmark" / "checkpoints"


def stem(name: str, dataset_hash: str) -> str:
    return f"{name}-{dataset_hash[:12]}"


def cards(directory=None) -> list[Path]:
    """The cards of every shipped checkpoint."""
    d = Path(directory) if directory is not None else checkpoints_dir()
    return sorted(d.glob("*.json")) if d.is_dir() else []


def shipped(name: str, dataset_hash: str, directory=None) -> tuple[Path, dict]:
    """(checkpoint path, card) of the shipped ``name`` model for a dataset; an error that lists what is
    shipped when there is none, or when the file is not the one its card describes."""
    if name not in METHODS:
        raise InputError(f"--pretrained: no shipped checkpoints for {name!r} (learned methods: {', '.join(METHODS)})")
    d = Path(directory) if directory is not None else checkpoints_dir()
    ck, card_path = d / f"{stem(name, dataset_hash)}.pt", d / f"{stem(name, dataset_hash)}.json"
    if card_path.is_file() and not ck.is_file():
        ck = d / _checkpoint_name(read_card(card_path), card_path)
    if not ck.is_file() or not card_path.is_file():
        have = sorted(p.stem for p in d.glob("*.pt")) if d.is_dir() else []
        raise InputError(
            f"--pretrained: no shipped {name} checkpoint for dataset {dataset_hash[:12]} "
            f"(shipped: {', '.join(have) or 'none'}); train one (drop --pretrained)"
        )
    card = read_card(card_path)
    if card["sha256"] != file_sha256(ck):
        raise InputError(f"{ck}: its SHA-256 is not the one in {card_path.name} (field 'sha256'); the file was changed")
    if card["dataset_hash"] != dataset_hash or card["method"] != name:
        raise InputError(
            f"{card_path}: describes {card['method']} on {card['dataset_hash'][:12]}, not {name} on {dataset_hash[:12]}"
        )
    return ck, card


def _checkpoint_name(card: dict, path) -> str:
    """The checkpoint file a card describes: its ``checkpoint`` field (a carried-over card, whose model
    was trained on another benchmark identity) or, by default, the card's own stem."""
    name = card.get("checkpoint", Path(path).with_suffix(".pt").name)
    if not isinstance(name, str) or Path(name).name != name or not name.endswith(".pt"):
        raise InputError(f"{path}: field 'checkpoint' should be a .pt file name in the same folder, got {name!r}")
    return name


def trained_on(card: dict) -> str:
    """The benchmark hash the card's model was trained on (``trained_on``; by default the card's own)."""
    return str(card.get("trained_on", card["dataset_hash"]))


def carry_over(name: str, old_hash: str, new_hash: str, *, probe_dataset, work, note: str, directory=None) -> Path:
    """Write the card ``NAME-NEW12.json`` of the shipped checkpoint of ``old_hash`` re-scored on the dataset
    of ``new_hash`` (a new benchmark identity): the same file (field ``checkpoint``), trained on the old
    ground truth (``trained_on``), with ``note`` saying so, its probe made again. The test metrics are
    left to :func:`set_test_metrics` (a run of ``sixdtg baseline NAME --pretrained`` on the new dataset)."""
    d = Path(directory) if directory is not None else checkpoints_dir()
    ck, old = shipped(name, old_hash, d)
    card = dict(old)
    card.update(
        dataset_hash=new_hash,
        trained_on=trained_on(old),
        checkpoint=ck.name,
        note=note,
        test_metrics={},
        probe=probe(name, ck, probe_dataset, work),
    )
    target = d / f"{stem(name, new_hash)}.json"
    atomic_write_text(target, json.dumps(card, indent=1) + "\n")
    return target


def reprobe(card_path, *, probe_dataset, work) -> dict:
    """Make a card's probe again on the probe dataset (after a change of the benchmark's identity moved
    the probe dataset); the card is rewritten with the new probe and returned."""
    card_path = Path(card_path)
    card = read_card(card_path)
    ck = card_path.parent / _checkpoint_name(card, card_path)
    card["probe"] = probe(card["method"], ck, probe_dataset, work)
    atomic_write_text(card_path, json.dumps(card, indent=1) + "\n")
    return card


def set_test_metrics(card_path, result_file) -> dict:
    """Put the means of a result file (``sixdtg score`` / ``sixdtg baseline`` output on the card's dataset)
    into the card's ``test_metrics``."""
    card_path = Path(card_path)
    card = read_card(card_path)
    result = json.loads(Path(result_file).read_text())
    card["test_metrics"] = {k: v["mean"] for k, v in result.get("metrics", {}).items()}
    atomic_write_text(card_path, json.dumps(card, indent=1) + "\n")
    return card


def read_card(path) -> dict:
    try:
        card = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: not a readable checkpoint card ({exc})") from None
    if not isinstance(card, dict) or card.get("format") != CARD_FORMAT:
        raise InputError(f"{path}: field 'format' should be '{CARD_FORMAT}'")
    if card.get("format_version") != CARD_VERSION:
        raise InputError(f"{path}: format_version {card.get('format_version')!r}, this sixdtg reads {CARD_VERSION}")
    for k in ("method", "dataset_hash", "sha256", "probe"):
        if k not in card:
            raise InputError(f"{path}: missing field {k!r}")
    return card


PROBE_LIBRARY = {"per_category": 2}
"""The probe's asset library: ``AssetBuildConfig(**PROBE_LIBRARY)``."""


def build_probe_dataset(out, *, library=None, workers: int = 2) -> Path:
    """The probe dataset, into ``out/data`` (its library into ``out/lib`` unless ``library``, built with
    :data:`PROBE_LIBRARY`, is given): 2 procedural objects per category, 6 scenes of seed 11 in shards of
    3, 12 views of 4000 points. Returns the dataset path."""
    out = Path(out)
    lib = library
    if lib is None:
        lib = out / "lib"
        build_library(lib, AssetBuildConfig(**PROBE_LIBRARY), workers=workers)
    data = out / "data"
    build_scenes(
        lib,
        data,
        SceneConfig(n_scenes=6, scenes_per_shard=3, novel_object_fraction=0.5, novel_scene_fraction=0.2, seed=11),
    )
    build_render(data, RenderConfig(views_per_shard=4, n_points=4000, min_target_points=40), backend="egl")
    return data


def probe(name: str, checkpoint, dataset, work) -> dict:
    """Predict the probe dataset's test split with a checkpoint (of another dataset: allowed here) and
    score it: ``{"dataset_hash", "metrics" (means), "sample"}``; the sample holds the first
    :data:`PROBE_TRIPLETS` triplets' top :data:`PROBE_GRASPS` predictions (one-stage) or labels
    (two-stage)."""
    work = Path(work)
    work.mkdir(parents=True, exist_ok=True)
    ds = open_dataset(dataset)
    if name == "two-stage":
        from sixdtg.baselines.two_stage import predict_track  # needs torch: see the imports above

        path, _ = predict_track(dataset, checkpoint, work / "probe.h5", allow_other_dataset=True)
        sub = read_two_stage(path)
        sample = {
            "ids": list(sub.triplet_ids[:PROBE_TRIPLETS]),
            "labels": [sub.labels[sub.of(k)].tolist() for k in range(min(PROBE_TRIPLETS, len(sub.triplet_ids)))],
        }
    else:
        from sixdtg.baselines.train import predict  # needs torch: see the imports above

        path, _ = predict(dataset, checkpoint, work / "probe.h5", allow_other_dataset=True, expect=name)
        pr = read_predictions(path)
        sample = {"ids": list(pr.triplet_ids[:PROBE_TRIPLETS]), "transforms": [], "scores": []}
        for k in range(min(PROBE_TRIPLETS, len(pr.triplet_ids))):
            sl = pr.of(k)
            sample["transforms"].append(np.asarray(pr.transforms[sl][:PROBE_GRASPS], np.float64).round(6).tolist())
            sample["scores"].append(np.asarray(pr.scores[sl][:PROBE_GRASPS], np.float64).round(6).tolist())
    r = score(path, dataset, bootstrap=0)
    return {
        "dataset_hash": ds.benchmark_hash,
        "metrics": {k: v["mean"] for k, v in r["metrics"].items()},
        "n_triplets": r["n_triplets"],
        "sample": sample,
    }


def ship(name: str, run_dir, dest=None, *, probe_dataset, work) -> Path:
    """Copy a finished run's checkpoint into ``dest`` (default :func:`checkpoints_dir`) as
    ``NAME-HASH12.pt`` and write its card. Refuses to replace a shipped file with other bytes."""
    from sixdtg.torch import torch  # needs torch: see the imports above

    run_dir = Path(run_dir)
    src = run_dir / f"{name}.pt"
    if not src.is_file():
        raise InputError(f"{src}: no checkpoint in the run folder")
    ck = torch.load(src, map_location="cpu", weights_only=True)
    if ck.get("format") != fmt.CHECKPOINT_FORMAT or ck.get("method") != name:
        raise InputError(f"{src}: not a {name} sixdtg checkpoint")
    dest = Path(dest) if dest is not None else checkpoints_dir()
    dest.mkdir(parents=True, exist_ok=True)
    target = dest / f"{stem(name, ck['dataset_hash'])}.pt"
    digest = file_sha256(src)
    if target.exists() and file_sha256(target) != digest:
        raise InputError(f"{target}: a different checkpoint is already shipped there; remove it first")
    run = json.loads((run_dir / "run.json").read_text()) if (run_dir / "run.json").is_file() else {}
    result = json.loads((run_dir / "result-test.json").read_text()) if (run_dir / "result-test.json").is_file() else {}
    card = {
        "format": CARD_FORMAT,
        "format_version": CARD_VERSION,
        "method": name,
        "dataset_hash": ck["dataset_hash"],
        "sha256": digest,
        "bytes": src.stat().st_size,
        "train_config": ck.get("train_config"),
        "train_seconds": ck.get("train_seconds"),
        "hardware": run.get("hardware"),
        "test_metrics": {k: v["mean"] for k, v in result.get("metrics", {}).items()},
        "probe": probe(name, src, probe_dataset, work),
    }
    shutil.copyfile(src, target)
    atomic_write_text(target.with_suffix(".json"), json.dumps(card, indent=1) + "\n")
    return target
