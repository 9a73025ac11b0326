"""``sixdtg show``: PNG figures of a dataset, its grasps and a scored submission (``docs/figures.md``).

Thin click commands over :mod:`sixdtg.viz.figures` (the 3-D figures) and :mod:`sixdtg.viz.charts` (the
charts), imported when a command runs so that ``sixdtg --help`` stays quick; registered in the main CLI
with ``main.add_command(show)``.
"""

from __future__ import annotations

from pathlib import Path

import click

from sixdtg.cli.group import ErrorGroup
from sixdtg.errors import InputError

_BACKENDS = click.Choice(["auto", "egl", "osmesa"])


def _out(f):
    return click.option(
        "--out",
        type=click.Path(dir_okay=False),
        help="Output PNG file (folders are created) [default: named after the figure, in this folder].",
    )(f)


def _size(f):
    return click.option("--size", default="960x720", show_default=True, help="Picture size WxH in pixels.")(f)


def _backend(f):
    return click.option(
        "--backend",
        type=_BACKENDS,
        default="auto",
        show_default=True,
        help="Offscreen GL platform (auto: EGL, then OSMesa).",
    )(f)


@click.group("show", cls=ErrorGroup)
def show():
    """Draw PNG figures: a scene, a view's point cloud, an object's task grasps, a submission's
    predictions against the ground truth, a per-task bar chart of a score result and a training run's
    curves."""


@show.command("scene")
@click.argument("dataset")
@click.argument("scene", type=int)
@_out
@_size
@_backend
def show_scene(dataset, scene, out, size, backend):
    """Scene SCENE of DATASET: objects by category, lift cubes, table and camera frusta.

    \b
    Example:
      sixdtg show scene data 0                     # writes scene-000000.png
    """
    from sixdtg.viz.figures import scene_figure

    click.echo(scene_figure(dataset, scene, out or f"scene-{scene:06d}.png", size=size, backend=backend))


@show.command("cloud")
@click.argument("dataset")
@click.argument("view_or_triplet_id")
@click.option("--color-by", type=click.Choice(["instance", "task"]), default="instance", show_default=True)
@click.option("--task", default=None, help="Colour only this task's points (--color-by task).")
@_out
@_size
@_backend
def show_cloud(dataset, view_or_triplet_id, color_by, task, out, size, backend):
    """The point cloud of a view (an index) or of a triplet (an id such as s000012-v1-o3-cut).

    \b
    Examples:
      sixdtg show cloud data 0                                  # view 0, by instance: cloud-0.png
      sixdtg show cloud data s000012-v1-o3-cut --color-by task   # the triplet's task points
    """
    from sixdtg.viz.figures import cloud_figure

    click.echo(
        cloud_figure(
            dataset,
            view_or_triplet_id,
            out or f"cloud-{view_or_triplet_id}.png",
            color_by,
            task=task,
            size=size,
            backend=backend,
        )
    )


@show.command("grasps")
@click.argument("dataset")
@click.argument("scene", type=int)
@click.argument("object", type=int)
@click.option("--task", "tasks", multiple=True, help="Only these tasks (repeatable; default: all of the category's).")
@click.option("--max-markers", default=30, show_default=True, help="At most about this many markers.")
@click.option("--seed", default=0, show_default=True, help="Seed of the marker subsample.")
@_out
@_size
@_backend
def show_grasps(dataset, scene, object, tasks, max_markers, seed, out, size, backend):
    """The scene-level task grasps of object OBJECT (0-based) of scene SCENE, coloured by task.

    \b
    Example:
      sixdtg show grasps data 0 2 --task cut       # writes grasps-000000-o2.png
    """
    from sixdtg.viz.figures import grasps_figure

    click.echo(
        grasps_figure(
            dataset,
            scene,
            object,
            out or f"grasps-{scene:06d}-o{object}.png",
            tasks=list(tasks) or None,
            max_markers=max_markers,
            seed=seed,
            size=size,
            backend=backend,
        )
    )


@show.command("prediction")
@click.argument("dataset")
@click.argument("predictions")
@click.argument("triplet_id")
@click.option("--max-markers", default=200, show_default=True, help="Draw the best-scored predictions only.")
@click.option(
    "--color-by",
    type=click.Choice(["match", "verdict"]),
    default="match",
    show_default=True,
    help="match: matched (green) or not (red); verdict: each drawn prediction's physical verdict (ok or why it fails).",
)
@_out
@_size
@_backend
def show_prediction(dataset, predictions, triplet_id, max_markers, color_by, out, size, backend):
    """One triplet of a predictions file: matched (green), unmatched (red), ground truth (grey); with
    --color-by verdict, each drawn prediction in the colour of its physical verdict.

    \b
    Examples:
      sixdtg show prediction data runs/ostg-seed0/predictions-test.h5 s000012-v1-o3-cut
      sixdtg show prediction data runs/ostg-seed0/predictions-test.h5 s000012-v1-o3-cut --color-by verdict
    """
    from sixdtg.viz.figures import prediction_figure

    click.echo(
        prediction_figure(
            dataset,
            predictions,
            triplet_id,
            out or f"prediction-{triplet_id}.png",
            color_by=color_by,
            max_markers=max_markers,
            size=size,
            backend=backend,
        )
    )


@show.command("chart")
@click.argument("result_json", nargs=-1, required=True)
@click.option(
    "--metric",
    "metrics",
    multiple=True,
    help="Metrics to draw (repeatable; default success_rate@1, success_rate@10, precision, success_rate@all, coverage@all).",
)
@_out
@_size
def show_chart(result_json, metrics, out, size):
    """Bar chart of score results (sixdtg score ... --out result.json).

    One RESULT_JSON: its scores per task. Several: the methods side by side, one bar each per metric,
    with 95% bootstrap intervals as whiskers.

    \b
    Examples:
      sixdtg show chart runs/ostg-seed0/result-test.json   # writes result-test.chart.png beside it
      sixdtg show chart runs/ostg-seed0/result-test.json runs/cgn-seed0/result-test.json --out methods.png
    """
    from sixdtg.viz.charts import methods_chart, task_bar_chart

    first = Path(result_json[0])
    if len(result_json) > 1:
        click.echo(
            methods_chart(
                list(result_json), out or first.with_name("methods.chart.png"), metrics=list(metrics) or None, size=size
            )
        )
        return
    default = first.with_name(first.stem + ".chart.png")
    result_json = result_json[0]
    click.echo(task_bar_chart(result_json, out or default, metrics=list(metrics) or None, size=size))


@show.command("curve")
@click.argument("run", type=click.Path(exists=True))
@click.option(
    "--out",
    type=click.Path(dir_okay=False),
    help="Output PNG [default: NAME.curve.png beside each NAME.history.json]; only for a single run.",
)
@_size
def show_curve(run, out, size):
    """Loss and validation metrics against step of a training run: RUN is a run folder (one PNG for each
    NAME.history.json in it) or a history file.

    \b
    Example:
      sixdtg show curve runs/ostg-seed0
    """
    from sixdtg.viz.charts import training_curve

    run = Path(run)
    histories = sorted(run.glob("*.history.json")) if run.is_dir() else [run]
    if not histories:
        raise InputError(f"{run}: no training history (NAME.history.json, written by 'sixdtg baseline train') in it")
    if out is not None and len(histories) > 1:
        raise InputError(
            f"{run}: --out names one PNG but the folder holds {len(histories)} training histories "
            f"({', '.join(h.name for h in histories)}); drop --out or pass one history file"
        )
    for h in histories:
        png = Path(out) if out else h.with_name(h.name.removesuffix(".history.json") + ".curve.png")
        click.echo(training_curve(h, png, size=size))
