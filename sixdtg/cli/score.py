"""Scoring and the leaderboard: ``sixdtg validate``, ``score``, ``leaderboard``, ``brackets``."""

from __future__ import annotations

from pathlib import Path

import click

from sixdtg.cli.app import main
from sixdtg.errors import InputError


@main.command("validate")
@click.argument("predictions", type=click.Path(dir_okay=False))
@click.option("--dataset", required=True, type=click.Path(exists=True, file_okay=False))
def validate_cmd(predictions, dataset):
    """Check a submission of either track against a dataset and list every problem with its error code.

    A predictions file (one-stage track) or a two-stage file (a task label per candidate): the file's
    'format' attribute says which.

    \b
    Examples:
      sixdtg validate predictions.h5 --dataset data
      sixdtg validate random-test.h5 --dataset data      # a two-stage file
    """
    from sixdtg.benchmark.scorer import validate
    from sixdtg.dataset import open_dataset

    p = validate(predictions, open_dataset(dataset))
    n_rows = int(p.offsets[-1]) if len(p.offsets) else 0
    what = (
        f"{n_rows} candidate labels, {p.track} track" if p.track == "two-stage" else f"{n_rows} grasps, {p.track} track"
    )
    click.echo(f"{predictions}: valid ({len(p.triplet_ids)} triplets, {what}, method {p.method!r}, split {p.split!r})")


@main.command("score")
@click.argument("predictions", required=False, type=click.Path(dir_okay=False))
@click.option("--dataset", type=click.Path(exists=True, file_okay=False), help="The dataset the predictions are for.")
@click.option("--out", "out_json", type=click.Path(dir_okay=False), help="Write the JSON result here.")
@click.option("--per-triplet", "per_triplet", type=click.Path(dir_okay=False), help="Write a per-triplet CSV here.")
@click.option(
    "--per-grasp",
    "per_grasp",
    type=click.Path(dir_okay=False),
    help="One-stage track: write the physical verdict of every judged grasp (each triplet's top 50) to this "
    "CSV: triplet id, rank, score, verdict (ok or the failure reason), quality (the smallest friction "
    "coefficient that holds, blank when none), opening in metres, on_task. Checked before scoring; a file "
    "that sixdtg did not write is never overwritten.",
)
@click.option("--print-format", is_flag=True, help="Print the expected formats of both tracks and exit.")
def score_cmd(predictions, dataset, out_json, per_triplet, per_grasp, print_format):
    """Score a submission of either track, with 95% bootstrap intervals and breakdowns.

    One-stage track (a predictions file): the physical metrics first (physical SR@1 and SR@10 at friction
    0.8, Task-AP: each triplet's top 50 grasps judged in the scene by the gripper's physical verdict), then
    the paper's protocol: SR@1, SR@10, precision, at 3 cm / 30 deg and strict 1.5 cm / 15 deg, SR@all,
    coverage, GT coverage. Two-stage track (a task label per candidate): task precision (micro, macro, per
    class), accuracy, recall. The file's 'format' attribute picks the track.

    \b
    Examples:
      sixdtg score --print-format
      sixdtg score predictions.h5 --dataset data --out result.json --per-triplet result.csv
      sixdtg score predictions.h5 --dataset data --per-grasp grasps.csv
    """
    from sixdtg.benchmark.scorer import expected_input_format
    from sixdtg.errors import InputError

    if print_format:
        click.echo(expected_input_format())
        return
    if not predictions or not dataset:
        raise InputError("score needs PREDICTIONS and --dataset (or --print-format)")
    from sixdtg.benchmark.scorer import format_table, score, write_result

    if per_grasp and per_triplet and Path(per_grasp).resolve() == Path(per_triplet).resolve():
        raise InputError("--per-grasp and --per-triplet name the same file; give each its own")
    r = score(predictions, dataset, per_triplet_csv=per_triplet, per_grasp_csv=per_grasp)
    click.echo(format_table(r))
    if out_json:
        write_result(r, out_json)
        click.echo(f"result written to {out_json}")
    if per_grasp:
        click.echo(f"per-grasp verdicts written to {per_grasp}")
    from sixdtg.benchmark.leaderboard import load_entries
    from sixdtg.identity import leaderboard_notice

    note = leaderboard_notice(dataset, load_entries())
    if note:
        click.echo(f"note: {note}")


@main.group("leaderboard", invoke_without_command=True)
@click.option(
    "--entries", type=click.Path(exists=True, file_okay=False), help="Entries folder (default benchmark/entries)."
)
@click.option("--write", "write_path", type=click.Path(dir_okay=False), help="Also write the Markdown to this file.")
@click.option(
    "--result",
    "results",
    multiple=True,
    type=click.Path(exists=True, dir_okay=False),
    help="A local score result JSON to show beside the entries (repeatable).",
)
@click.pass_context
def leaderboard(ctx, entries, write_path, results):
    """Print the leaderboard (Markdown) from the entries: the two-stage and the one-stage track, each
    grouped by dataset hash, scorer version and split.

    \b
    Examples:
      sixdtg leaderboard --write benchmark/leaderboard.md
      sixdtg leaderboard add result.json --method mine --paper "..." --code https://... --command "..."
    """
    if ctx.invoked_subcommand is not None:
        return
    from sixdtg.benchmark.leaderboard import load_entries, local_rows, render_markdown

    md = render_markdown(load_entries(entries) + local_rows(results))
    click.echo(md)
    if write_path:
        from pathlib import Path

        from sixdtg.fileio import atomic_write_text

        atomic_write_text(Path(write_path), md + "\n")


@leaderboard.command("add")
@click.argument("result", type=click.Path(exists=True, dir_okay=False))
@click.option("--method", required=True)
@click.option("--paper", required=True)
@click.option("--code", required=True, help="Link to the code.")
@click.option("--command", "command", required=True, help="The exact command that reproduces the result.")
@click.option("--dataset-name", required=True, help="A readable name of the dataset (the hash comes from the result).")
@click.option("--kind", type=click.Choice(["submitted", "reproduced"]), default="submitted", show_default=True)
@click.option("--verified", is_flag=True, help="The maintainers reran the command and got this result.")
@click.option(
    "--entries", type=click.Path(exists=True, file_okay=False), help="Entries folder (default benchmark/entries)."
)
def leaderboard_add(result, method, paper, code, command, dataset_name, kind, verified, entries):
    """Check a score result and add it to the leaderboard entries."""
    import json

    from sixdtg.benchmark.leaderboard import add_entry, entry_from_result
    from sixdtg.errors import InputError

    try:
        r = json.loads(open(result).read())
    except json.JSONDecodeError as exc:
        raise InputError(f"{result}: not valid JSON ({exc})") from exc
    e = entry_from_result(
        r,
        method=method,
        paper=paper,
        code=code,
        command=command,
        dataset_name=dataset_name,
        kind=kind,
        verification="verified" if verified else "self-reported",
    )
    click.echo(f"entry written to {add_entry(e, entries)}")


@main.command("brackets")
@click.option("--dataset", required=True, type=click.Path(exists=True, file_okay=False))
@click.option("--split", type=click.Choice(["test", "test_novel", "train"]), default="test", show_default=True)
@click.option("--grasps", default=100, show_default=True, help="Grasps per triplet of each row.")
@click.option("--seed", default=0, show_default=True)
@click.option(
    "--out-dir",
    type=click.Path(file_okay=False),
    default="runs/brackets",
    show_default=True,
    help="Where the predictions files and results go (<kind>-<split>.h5 / .json).",
)
@click.option(
    "--entries",
    type=click.Path(exists=True, file_okay=False),
    help="Also add the rows as leaderboard entries (kind 'bracket') to this folder.",
)
@click.option("--dataset-name", help="With --entries: a readable name of the dataset.")
def brackets_cmd(dataset, split, grasps, seed, out_dir, entries, dataset_name):
    """The one-stage track's bracketing rows: ground truth (upper bound), ground truth jittered inside
    the paper's tolerance (what the pose rule lets through), random orientations at the target's task
    points (what location alone earns) and uniform random poses (the floor).

    \b
    Examples:
      sixdtg brackets --dataset data
      sixdtg brackets --dataset data --entries benchmark/entries --dataset-name "procedural, configs/small.json"
    """

    from sixdtg.benchmark.brackets import run_brackets
    from sixdtg.benchmark.leaderboard import add_entry, entry_from_result

    if entries and not dataset_name:
        raise InputError("--entries needs --dataset-name (a readable name of the dataset)")
    rows = run_brackets(dataset, out_dir, split=split, n=grasps, seed=seed)
    for _kind, path, r in rows:
        m = r["metrics"]
        click.echo(
            f"{r['method']:<48} SR@1 {100 * m['success_rate@1']['mean']:6.2f}  SR@10 {100 * m['success_rate@10']['mean']:6.2f}  "
            f"precision {100 * m['precision']['mean']:6.2f}  SR@all {100 * m['success_rate@all']['mean']:6.2f}  "
            f"coverage@all {100 * m['coverage@all']['mean']:6.2f}   ({path.with_suffix('.json')})"
        )
        if entries:
            cmd = f"sixdtg brackets --dataset DATASET --split {split} --grasps {grasps} --seed {seed}"
            e = entry_from_result(
                r,
                method=r["method"],
                paper="sixdtg bracketing row (docs/benchmark.md)",
                code="sixdtg brackets",
                command=cmd,
                dataset_name=dataset_name,
                kind="bracket",
                verification="verified",
            )
            click.echo(f"entry written to {add_entry(e, entries)}")
    print_leaderboard_rows(
        Path(out_dir) / f"{rows[0][0]}-{split}.json", [Path(out_dir) / f"{k}-{split}.json" for k, _, _ in rows]
    )


def print_leaderboard_rows(result_path, results=None) -> None:
    """The leaderboard group of the result's dataset, with this run as a local row."""
    from sixdtg.benchmark.leaderboard import load_entries, local_rows, render_markdown

    local = local_rows(results or [result_path])
    same = [e for e in load_entries() if e["dataset"]["hash"] == local[0]["dataset"]["hash"]]
    click.echo("\n" + render_markdown(same + local, header=False))
