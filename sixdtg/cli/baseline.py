"""``sixdtg baseline ...``: the paper's baselines (random, two-stage, cgn, ostg): train, predict, score.

The commands import the baselines, the benchmark and datasets when they run, not with this module:
every ``sixdtg`` command loads this module, and the learned baselines need torch, an optional extra
(``sixdtg[baselines]``) that ``sixdtg --help`` and the other commands do without.
"""

from __future__ import annotations

import functools
import json
import os
import platform
from pathlib import Path

import click
from click.core import ParameterSource

from sixdtg.cli.app import main
from sixdtg.cli.score import print_leaderboard_rows
from sixdtg.errors import InputError
from sixdtg.fileio import atomic_write_text


@main.group("baseline")
def baseline():
    """Run the paper's baselines on a dataset: predict, score and print the leaderboard row."""


@baseline.command("random")
@click.option("--dataset", required=True, type=click.Path(exists=True, file_okay=False))
@click.option("--split", type=click.Choice(["test", "test_novel", "train"]), default="test", show_default=True)
@click.option("--seed", default=0, show_default=True)
@click.option(
    "--out-dir",
    type=click.Path(file_okay=False),
    help="Run folder, as for the learned baselines [default: runs/random-seed<SEED>].",
)
@click.option(
    "--out", "out", type=click.Path(dir_okay=False), help="Two-stage file [default: OUT_DIR/random-<split>.h5]."
)
@click.option(
    "--result", type=click.Path(dir_okay=False), help="Score result JSON [default: OUT_DIR/result-<split>.json]."
)
@click.option(
    "--progress/--no-progress",
    default=True,
    show_default=True,
    help="Progress bars while the candidates are read (for the submission, then for scoring).",
)
def baseline_random(dataset, split, seed, out_dir, out, result, progress):
    """Random (paper, two-stage track): a task drawn uniformly from all tasks for every candidate.

    The candidates are the target's ground-truth stable grasps; the table prints the expected task
    precision (mean number of true tasks per candidate / number of tasks) beside the measured one.
    Writes random-SPLIT.h5 and result-SPLIT.json into --out-dir, like the learned baselines.

    \b
    Example:
      sixdtg baseline random --dataset data --seed 0      # runs/random-seed0/
    """
    from sixdtg.baselines.random_baseline import predict
    from sixdtg.benchmark.scorer import format_table, score, write_result

    run = Path(out_dir or f"runs/random-seed{seed}")
    path = predict(dataset, out or run / f"random-{split}.h5", split=split, seed=seed, progress=progress)
    r = score(path, dataset, progress=progress)
    click.echo(f"two-stage submission written to {path}")
    click.echo(format_table(r))
    result = result or (run / f"result-{split}.json" if out is None else Path(path).with_suffix(".json"))
    write_result(r, result)
    print_leaderboard_rows(result)


_METHOD_HELP = {
    "ostg": "OSTG (the paper's one-stage model): PointNet++, task-oriented point selection, task-guided grasp head.",
    "cgn": "Baseline 2, Contact-GraspNet-style one-stage: per-point grasps with task and object one-hots, no selection.",
    "cgn-plain": "Ablation 'Contact-GraspNet': the Contact-GraspNet-style model told neither the object nor the task.",
    "cgn-tps": "Ablation 'Contact-GraspNet + TPS': OSTG's task-oriented point selection, grasp head without the task.",
    "two-stage": "Baseline 1, two-stage TaskGrasp-style: a learned task evaluator labels the ground-truth stable grasps "
    "(two-stage track).",
}


def _train_options(f):
    for opt in reversed(
        [
            click.option("--dataset", required=True, type=click.Path(exists=True, file_okay=False)),
            click.option(
                "--steps",
                type=int,
                help="Training steps [default: 6000, the CPU reference budget (docs/baselines.md)].",
            ),
            click.option("--batch-size", type=int, help="Clouds per step [default: 4 on cpu, 32 on cuda]."),
            click.option("--n-points", default=2048, show_default=True, help="Points per cloud (seeded subsample)."),
            click.option("--lr", default=1e-3, show_default=True),
            click.option("--seed", default=0, show_default=True),
            click.option("--device", type=click.Choice(["cpu", "cuda"]), default="cpu", show_default=True),
            click.option("--tiny", is_flag=True, help="A tiny network (smoke runs and tests)."),
            click.option(
                "--amp/--no-amp",
                default=None,
                help="Mixed precision (float16 autocast and gradient scaling on cuda) [default: on for cuda only].",
            ),
            click.option("--workers", type=int, help="Data loader processes [default: 1 on cpu, up to 8 on cuda]."),
            click.option(
                "--val-every",
                type=int,
                default=100,
                show_default=True,
                help="Validate on held-out train scenes every this many steps (0: never); see the history file.",
            ),
            click.option("--progress/--no-progress", default=True, show_default=True),
            click.option(
                "--resume",
                is_flag=True,
                help="Continue an interrupted run from the state it saves every 250 steps (NAME.resume.pt beside "
                "the checkpoint); give the same options.",
            ),
        ]
    ):
        f = opt(f)
    return f


def _predict_options(f, two_stage: bool = True):
    """The prediction options; ``two_stage=False`` leaves out the two-stage-only ones (cgn, ostg)."""
    opts = [
        click.option("--split", type=click.Choice(["test", "test_novel"]), default="test", show_default=True),
        click.option("--top-k", default=100, show_default=True, help="Grasps kept per triplet."),
    ]
    if two_stage:
        opts += [
            click.option(
                "--threshold",
                type=float,
                default=None,
                help="two-stage: 'baseline two-stage' labels a candidate with its most probable task of the "
                "category only when that probability is >= this, else none [default: always]; 'baseline "
                "predict two-stage' keeps grasps whose probability for the queried task is >= this.",
            ),
            click.option(
                "--max-candidates",
                default=512,
                show_default=True,
                help="two-stage: classify at most this many candidates per triplet (a seeded random subset; "
                "the others get none).",
            ),
        ]
    opts.append(
        click.option(
            "--allow-other-dataset", is_flag=True, help="Predict with a checkpoint trained on another dataset."
        )
    )
    for opt in reversed(opts):
        f = opt(f)
    return f


def _train(
    name,
    dataset,
    checkpoint,
    steps,
    batch_size,
    n_points,
    lr,
    seed,
    device,
    tiny,
    progress,
    amp=None,
    workers=None,
    val_every=100,
    resume=False,
):
    from sixdtg.baselines.train import TrainConfig, train

    cfg = TrainConfig.for_device(
        device,
        method=name,
        steps=steps or TrainConfig.steps,
        batch_size=batch_size,
        n_points=n_points,
        lr=lr,
        seed=seed,
        tiny=tiny,
        amp=amp,
        workers=workers,
        val_every=val_every,
    )
    st = train(dataset, checkpoint, cfg, progress=progress, resume=resume)
    click.echo(
        f"trained {name} {st['steps']} steps in {st['seconds']:.1f} s ({st['iterations_per_second']:.2f} it/s, "
        f"batch {cfg.batch_size}, {st['device']}{', ' + st['amp'] if st['amp'] else ''}), "
        f"loss {st['first_loss']:.3f} -> {st['last_loss']:.3f}; checkpoint {checkpoint}"
    )
    v = st.get("validation")
    if v:
        click.echo(
            f"validation at step {v['step']}: loss {v['loss']:.3f}, "
            + ", ".join(f"{k} {100 * v[k]:.1f}%" for k in v if k not in ("step", "loss") and v[k] is not None)
            + f"; history {st['history']} (sixdtg show curve)"
        )
    return st


def _predict(
    name,
    dataset,
    checkpoint,
    out,
    split,
    top_k,
    threshold,
    max_candidates,
    allow_other_dataset,
    n_points,
    seed,
    device,
    progress,
):
    from sixdtg.baselines.train import predict

    opts = {"threshold": threshold, "max_candidates": max_candidates} if name == "two-stage" else {}
    path, ps = predict(
        dataset,
        checkpoint,
        out,
        split=split,
        top_k=top_k,
        device=device,
        n_points=n_points,
        seed=seed,
        allow_other_dataset=allow_other_dataset,
        expect=name,
        progress=progress,
        **opts,
    )
    _echo_predicted(ps, path)
    return path, ps


def _echo_predicted(ps: dict, path) -> None:
    click.echo(
        f"predicted {ps['triplets']} triplets in {ps['seconds']:.1f} s ({ps['seconds_per_triplet']:.3f} s per triplet); "
        f"predictions written to {path}"
    )


def _learned_help(name: str) -> str:
    """The help text of ``sixdtg baseline NAME`` for a learned method."""
    return (
        _METHOD_HELP[name]
        + f"""

    Trains on the train split, predicts the test split, scores and prints the result; writes
    {name}.pt, predictions-SPLIT.h5, result-SPLIT.json and run.json into --out-dir.

    \b
    Example:
      sixdtg baseline {name} --dataset data --seed 0
    """
    )


def _learned_options(name: str, f):
    """The options of ``sixdtg baseline NAME``, applied to ``f`` as the decorators would be (bottom up)."""
    f = click.pass_context(f)
    f = click.option(
        "--pretrained",
        is_flag=True,
        help="Predict with the shipped reference checkpoint for this dataset (benchmark/checkpoints), "
        "without training.",
    )(f)
    f = click.option("--skip-train", is_flag=True, help="Predict with the checkpoint already in --out-dir.")(f)
    f = click.option(
        "--out-dir", type=click.Path(file_okay=False), help=f"Run folder [default: runs/{name}-seed<SEED>]."
    )(f)
    f = functools.partial(_predict_options, two_stage=name == "two-stage")(f)
    return _train_options(f)


def _learned_command(name):
    def cmd(ctx, **kwargs):
        _run_learned(ctx, name, **kwargs)

    return baseline.command(name, help=_learned_help(name))(_learned_options(name, cmd))


def _run_learned(
    ctx,
    name,
    dataset,
    steps,
    batch_size,
    n_points,
    lr,
    seed,
    device,
    tiny,
    amp,
    workers,
    val_every,
    progress,
    resume,
    split,
    top_k,
    allow_other_dataset,
    out_dir,
    skip_train,
    pretrained,
    threshold=None,
    max_candidates=512,
):
    """``sixdtg baseline NAME``: train (or take a checkpoint), predict the split, score, write run.json."""
    from sixdtg.benchmark.scorer import format_table, score, write_result

    out = Path(out_dir or f"runs/{name}-seed{seed}")
    ck = out / f"{name}.pt"
    st = None
    if pretrained:
        ck, st, allow_other_dataset = _pretrained(ctx, name, dataset)
    elif not skip_train:
        st = _train(
            name,
            dataset,
            ck,
            steps,
            batch_size,
            n_points,
            lr,
            seed,
            device,
            tiny,
            progress,
            amp,
            workers,
            val_every,
            resume,
        )
    elif not ck.is_file():
        raise InputError(f"--skip-train: no checkpoint {ck}; train first (drop --skip-train)")
    path, ps = _learned_predict(
        name,
        dataset,
        ck,
        out,
        split,
        top_k,
        threshold,
        max_candidates,
        allow_other_dataset,
        n_points,
        seed,
        device,
        progress,
    )
    r = score(path, dataset)
    write_result(r, out / f"result-{split}.json")
    _write_run(out, name, seed, device, st, ps)
    click.echo(format_table(r))
    print_leaderboard_rows(out / f"result-{split}.json")


def _learned_predict(
    name,
    dataset,
    ck,
    out,
    split,
    top_k,
    threshold,
    max_candidates,
    allow_other_dataset,
    n_points,
    seed,
    device,
    progress,
):
    """(predictions path, prediction stats) of ``sixdtg baseline NAME`` in the run folder ``out``."""
    if name == "two-stage":  # the two-stage track: a task label for every candidate
        from sixdtg.baselines.two_stage import predict_track

        path, ps = predict_track(
            dataset,
            ck,
            out / f"two-stage-{split}.h5",
            split=split,
            threshold=threshold,
            max_candidates=max_candidates,
            device=device,
            n_points=n_points,
            seed=seed,
            allow_other_dataset=allow_other_dataset,
            progress=progress,
        )
        _echo_predicted(ps, path)
        return path, ps
    return _predict(
        name,
        dataset,
        ck,
        out / f"predictions-{split}.h5",
        split,
        top_k,
        threshold,
        max_candidates,
        allow_other_dataset,
        n_points,
        seed,
        device,
        progress,
    )


def _write_run(out: Path, name, seed, device, st, ps) -> None:
    """Write the run record ``out/run.json``."""
    run = {
        "method": name,
        "seed": seed,
        "device": device,
        "hardware": f"{platform.machine()}, {os.cpu_count()} cores" + (f", {_cuda_name()}" if device == "cuda" else ""),
        "train": st,
        "predict": ps,
    }
    atomic_write_text(out / "run.json", json.dumps(run, indent=1) + "\n")


_TRAIN_ONLY = ("steps", "batch_size", "lr", "tiny", "amp", "val_every", "resume")


def _pretrained(ctx, name, dataset):
    """(shipped checkpoint, its training record, whether it was trained on another dataset: a card
    carried over to a new benchmark identity) for ``--pretrained``; the training options do not apply."""
    from sixdtg.baselines.shipped import shipped, trained_on
    from sixdtg.dataset import open_dataset

    given = [
        f"--{p.replace('_', '-')}"
        for p in _TRAIN_ONLY + ("skip_train", "allow_other_dataset")
        if ctx.get_parameter_source(p) is ParameterSource.COMMANDLINE
    ]
    if given:
        raise InputError(
            f"--pretrained predicts with the shipped checkpoint; {', '.join(given)} does not apply "
            "(drop it, or drop --pretrained to train)"
        )
    ds = open_dataset(dataset)
    try:
        ck, card = shipped(name, ds.benchmark_hash)
    except InputError as exc:
        ref = ds.attrs.get("reference") or {}
        if ref.get("benchmark_hash") and ref["benchmark_hash"] != ds.benchmark_hash:
            # the config has a reference build and this build differs from it: say so, it is the real cause
            raise InputError(
                f"{exc}. {dataset} was built from {ref.get('name', 'a config')} but its benchmark hash "
                f"{ds.benchmark_hash[:12]} is not that config's reference {ref['benchmark_hash'][:12]}; "
                f"`sixdtg info {dataset}` says where it differs (the same config, toolkit version and "
                "dependency versions should give the reference on every machine: please report it)"
            ) from None
        raise
    click.echo(
        f"shipped checkpoint {ck.name} ({card['bytes'] / 1e6:.1f} MB; trained {card['train_config']['steps']} "
        f"steps, seed {card['train_config']['seed']}, {card['train_seconds'] / 60:.1f} min on {card['hardware']})"
    )
    other = trained_on(card) != ds.benchmark_hash
    if other:
        click.echo(f"note: {card.get('note') or 'trained on dataset ' + trained_on(card)[:12]}")
    return (
        ck,
        {
            "trained_on": trained_on(card),
            "pretrained": ck.name,
            "sha256": card["sha256"],
            "config": card["train_config"],
            "seconds": card["train_seconds"],
        },
        other,
    )


def _cuda_name() -> str:
    from sixdtg.torch import torch

    return torch.cuda.get_device_name(0)


LEARNED = ("two-stage", "cgn", "ostg", "cgn-plain", "cgn-tps")
for _name in LEARNED:
    _learned_command(_name)


@baseline.command("train")
@click.argument("name", type=click.Choice(list(LEARNED)))
@_train_options
@click.option("--checkpoint", required=True, type=click.Path(dir_okay=False), help="Where to write the checkpoint.")
def baseline_train(
    name,
    dataset,
    steps,
    batch_size,
    n_points,
    lr,
    seed,
    device,
    tiny,
    amp,
    workers,
    val_every,
    progress,
    resume,
    checkpoint,
):
    """Train a learned baseline on the train split and write a checkpoint (state dict, configs, dataset hash).

    \b
    Example:
      sixdtg baseline train cgn --dataset data --steps 6000 --checkpoint runs/cgn.pt
    """
    _train(
        name,
        dataset,
        checkpoint,
        steps,
        batch_size,
        n_points,
        lr,
        seed,
        device,
        tiny,
        progress,
        amp,
        workers,
        val_every,
        resume,
    )


@baseline.command("predict")
@click.argument("name", type=click.Choice(list(LEARNED)))
@click.option("--dataset", required=True, type=click.Path(exists=True, file_okay=False))
@click.option("--checkpoint", required=True, type=click.Path(exists=True, dir_okay=False))
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False), help="Predictions file to write.")
@_predict_options
@click.option("--n-points", default=2048, show_default=True)
@click.option("--seed", default=0, show_default=True)
@click.option("--device", type=click.Choice(["cpu", "cuda"]), default="cpu", show_default=True)
@click.option("--progress/--no-progress", default=True, show_default=True)
def baseline_predict(
    name,
    dataset,
    checkpoint,
    out,
    split,
    top_k,
    threshold,
    max_candidates,
    allow_other_dataset,
    n_points,
    seed,
    device,
    progress,
):
    """Write a benchmark predictions file for a split with a trained checkpoint (score it with 'sixdtg score').

    \b
    Example:
      sixdtg baseline predict cgn --dataset data --checkpoint runs/cgn.pt --out cgn-test.h5
    """
    _predict(
        name,
        dataset,
        checkpoint,
        out,
        split,
        top_k,
        threshold,
        max_candidates,
        allow_other_dataset,
        n_points,
        seed,
        device,
        progress,
    )
