"""The dataset stages: ``sixdtg build-scenes``, ``render``, ``build`` and ``info``."""

from __future__ import annotations

import os

import click

from sixdtg.cli.app import main
from sixdtg.errors import InputError


def _load_config_file(path) -> dict:
    import json

    try:
        d = json.loads(open(path).read())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: cannot read config JSON ({exc})") from None
    if not isinstance(d, dict):
        raise InputError(f"{path}: a config must be a JSON object (of fields, or of sections), got {type(d).__name__}")
    return d


@main.command("build-scenes")
@click.option(
    "--assets", "library", required=True, type=click.Path(exists=True, file_okay=False), help="Asset library folder."
)
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Dataset store folder (zarr v3).")
@click.option(
    "--config",
    "config_file",
    type=click.Path(exists=True, dir_okay=False),
    help="JSON file of SceneConfig fields (see docs/scenes.md); options below override it.",
)
@click.option("--n-scenes", type=int, help="Number of scenes [default: 4391, paper scale].")
@click.option("--seed", type=int, help="Seed of every scene's generator [default: 0].")
@click.option("--scenes-per-shard", type=int, help="Scenes per shard [default: 32].")
@click.option("--workers", default=1, show_default=True, help="Local worker processes (BLAS pinned to 1 thread).")
@click.option("--dask-scheduler", help="Address of an existing Dask scheduler (needs sixdtg[dask]).")
@click.option("--progress/--no-progress", default=True, show_default=True)
def build_scenes_cmd(library, out, config_file, n_scenes, seed, scenes_per_shard, workers, dask_scheduler, progress):
    """Place objects in cluttered scenes and keep every collision-free scene-level grasp.

    Resumable: rerun the same command after an interruption to finish the build.

    \b
    Examples:
      sixdtg build-scenes --assets lib --out data --n-scenes 200 --workers 2
      sixdtg build-scenes --assets lib --out data --dask-scheduler tcp://10.0.0.5:8786
    """
    from sixdtg.scenes import SceneConfig, build_scenes

    d = _load_config_file(config_file) if config_file else {}
    for k, v in (("n_scenes", n_scenes), ("seed", seed), ("scenes_per_shard", scenes_per_shard)):
        if v is not None:
            d[k] = v
    cfg = SceneConfig.from_dict(d)
    note = "" if "n_scenes" in d else " (the paper scale: the default; --n-scenes for fewer)"
    s = build_scenes(
        library,
        out,
        cfg,
        workers=workers,
        dask_scheduler=dask_scheduler,
        progress=progress,
        plan=lambda n: plan_notice(n, "scenes", SECONDS_PER_SCENE, workers, default_note=note),
    )
    click.echo(f"scenes written to {out}")
    _print_scene_summary(s)


SECONDS_PER_SCENE = 0.08
"""Measured cost of one procedural scene on one worker (a paper-scale build on the 2-core development
machine): only for the time estimate printed before a build."""
SECONDS_PER_VIEW = 0.07
"""Measured cost of one rendered view on one worker (EGL, same machine): for the estimate only."""


LONG_RUN_SECONDS = 30
"""A stage estimated to take longer than this (or started at the default paper scale) says so first."""


def plan_notice(n: int, what: str, seconds_each: float, workers: int, default_note: str = "") -> None:
    """Say on stderr what a long stage is about to do and about how long it takes, once its inputs are
    checked and before its first shard; short runs say nothing. ``n`` is what is still to build (a
    resumed build counts only the rest)."""
    from sixdtg.parallel import available_cores

    w = max(1, min(int(workers), available_cores()))
    est = n * seconds_each / w
    if est < LONG_RUN_SECONDS and not default_note:
        return
    when = f"{est / 60:.0f} min" if est >= 90 else f"{est:.0f} s"
    click.echo(
        f"building {n} {what}{default_note} with {w} worker{'s' * (w > 1)}: about {when} "
        f"on a machine like the development one",
        err=True,
    )


def _print_scene_summary(s: dict, echo=click.echo):
    echo(f"scenes: {s['scenes']} ({', '.join(f'{k} {v}' for k, v in s['scenes_per_split'].items())})")
    echo(f"objects: {s['objects']}  lift cubes: {s['cubes']}  skipped objects: {s['skipped_objects']}")
    echo(f"grasps checked: {s['grasps_checked']}  kept: {s['grasps_kept']}  task grasps: {s['task_grasps']}")
    echo("task grasps per task: " + ", ".join(f"{t} {n}" for t, n in s["task_grasps_per_task"].items()))
    if "grasps_pruned_closing" in s:
        per = s["grasps_pruned_closing_per_category"]
        echo(
            f"dropped because the gripper cannot open or a finger closes on another body first: "
            f"{s['grasps_pruned_closing']} ({', '.join(f'{c} {n}' for c, n in per.items())})"
        )
        echo(
            f"(object, task) pairs with no task grasp left in their scene, so no triplet: "
            f"{s['object_tasks_without_grasp']}"
        )


@main.command("info")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@click.option(
    "--reference",
    "reference_file",
    type=click.Path(exists=True, dir_okay=False),
    help="Compare with this reference build: a build config with a 'reference' section, or a "
    "NAME.reference.json file (default: the reference recorded by 'sixdtg build --config').",
)
@click.option(
    "--write-reference",
    "write_reference",
    type=click.Path(dir_okay=False),
    help="Write this dataset's reference-build record (benchmark hash, versions, per-scene digests) "
    "to a new file, or over an earlier reference-build file.",
)
def info_cmd(dataset, reference_file, write_reference):
    """Print what a dataset store holds: scenes, views, triplets per split, grasps per task and category,
    its benchmark hash and whether it matches its reference build.

    \b
    Examples:
      sixdtg info data
      sixdtg info data --reference configs/small.json
    """
    from sixdtg import identity
    from sixdtg.reader import StoreReader
    from sixdtg.scenes import summarize_scenes

    reader = StoreReader(dataset)
    attrs = reader.attrs
    click.echo(
        f"{dataset}: {attrs.get('format')} v{attrs.get('format_version')} (sixdtg {attrs.get('toolkit_version')}), "
        f"seed {reader.scene_config.get('seed') if 'config' in attrs else None}"
    )
    _print_scene_summary(summarize_scenes(dataset))
    if attrs.get("render_complete"):
        from sixdtg.dataset import dataset_summary, grasps_per_category_task

        d = dataset_summary(dataset)
        click.echo(
            f"views: {d['views']}  triplets: {d['triplets']} ({', '.join(f'{k} {v}' for k, v in d['triplets_per_split'].items())})"
        )
        click.echo("triplets per task: " + ", ".join(f"{t} {n}" for t, n in d["triplets_per_task"].items()))
        click.echo(
            "scene-level task grasps per category: "
            + "; ".join(
                f"{c}: " + ", ".join(f"{t} {n}" for t, n in tasks.items())
                for c, tasks in grasps_per_category_task(dataset).items()
            )
        )
        click.echo(f"benchmark hash: {d['benchmark_hash']}  (identity v{attrs.get('identity_version')})")
        click.echo(f"content hash: {d['content_hash']}  (rendered with {attrs.get('render_backend')})")
        deps = attrs.get("dependencies") or {}
        click.echo("built with: " + ", ".join(f"{k} {v}" for k, v in deps.items()))
        ref = _reference_for_info(reference_file, attrs)
        if ref is not None:
            click.echo(identity.describe(identity.compare_stored(dataset, ref)))
        if write_reference:
            bench, digests = identity.stored_digests(dataset)
            rec = identity.reference_record(bench, digests, attrs.get("toolkit_version"), deps)
            identity.write_reference(write_reference, rec)
            click.echo(f"reference build written to {write_reference}")
    else:
        click.echo("views: not rendered yet (sixdtg render DATASET)")
        if write_reference:
            raise click.UsageError("--write-reference needs a finished dataset (render it first)")


def _reference_for_info(reference_file, attrs):
    """The reference record to compare with: from --reference (a build config or a reference file), or
    the one recorded in the store by 'sixdtg build --config'."""
    from sixdtg import identity
    from sixdtg.pipeline import load_config_reference

    if reference_file is None:
        return attrs.get("reference")
    d = _load_config_file(reference_file)
    if isinstance(d, dict) and d.get("format") == identity.REFERENCE_FORMAT:
        rec = identity.load_reference(reference_file)
        rec["name"] = os.path.basename(reference_file)
        return rec
    rec = load_config_reference(d, reference_file)
    if rec is None:
        raise click.UsageError(
            f"{reference_file}: neither a reference-build file nor a build config with a 'reference' section"
        )
    return rec


def _render_cfg(config_file):
    from sixdtg.render.config import RenderConfig

    d = _load_config_file(config_file) if config_file else {}
    return RenderConfig.from_dict(d.get("render", d) if config_file else {})


@main.command("render")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@click.option(
    "--config",
    "config_file",
    type=click.Path(exists=True, dir_okay=False),
    help="JSON file of RenderConfig fields (or a full build config with a 'render' section).",
)
@click.option("--backend", type=click.Choice(["auto", "egl", "osmesa", "raycast"]), default="auto", show_default=True)
@click.option(
    "--workers",
    default=1,
    show_default=True,
    help="Local worker processes (one per core at most; more are capped with a notice).",
)
@click.option("--dask-scheduler", help="Address of an existing Dask scheduler (needs sixdtg[dask]).")
@click.option("--progress/--no-progress", default=True, show_default=True)
def render_cmd(dataset, config_file, backend, workers, dask_scheduler, progress):
    """Render two views per scene into labelled point clouds and write the triplets.

    Resumable: rerun the same command after an interruption.

    \b
    Example:
      sixdtg render data --workers 2
    """
    from sixdtg.render.views import build_render

    s = build_render(
        dataset,
        _render_cfg(config_file),
        backend=backend,
        workers=workers,
        dask_scheduler=dask_scheduler,
        progress=progress,
        plan=lambda n: plan_notice(n, "views", SECONDS_PER_VIEW, workers),
    )
    click.echo(
        f"rendered {s['views']} views with {s['backend']}: {s['triplets']} triplets "
        f"({', '.join(f'{k} {v}' for k, v in s['triplets_per_split'].items())})"
    )
    click.echo(f"benchmark hash: {s['benchmark_hash']}")
    click.echo(f"content hash: {s['content_hash']}")


@main.command("build")
@click.option(
    "--config",
    "config_file",
    type=click.Path(exists=True, dir_okay=False),
    help="JSON with optional sections 'assets', 'scenes' and 'render' (see docs/dataset.md).",
)
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Dataset folder.")
@click.option(
    "--workers",
    default=1,
    show_default=True,
    help="Local worker processes (one per core at most; more are capped with a notice).",
)
@click.option("--backend", type=click.Choice(["auto", "egl", "osmesa", "raycast"]), default="auto", show_default=True)
@click.option("--progress/--no-progress", default=True, show_default=True)
def build_cmd(config_file, out, workers, backend, progress):
    """Build a whole dataset in one go: assets -> scenes -> render, from one config.

    The asset library goes next to OUT (OUT.library) unless the config's assets section names one
    ("library"). Resumable like each stage.

    \b
    Example:
      sixdtg build --config configs/small.json --out out/dataset --workers 2
    """
    from sixdtg.identity import describe
    from sixdtg.pipeline import build_all

    cfg = _load_config_file(config_file) if config_file else {}
    s = build_all(cfg, out, workers=workers, backend=backend, progress=progress, config_path=config_file)
    click.echo(f"dataset written to {out}")
    _print_scene_summary(s["scenes"])
    r = s["render"]
    click.echo(
        f"views: {r['views']} ({r['backend']})  triplets: {r['triplets']} "
        f"({', '.join(f'{k} {v}' for k, v in r['triplets_per_split'].items())})"
    )
    click.echo(f"benchmark hash: {r['benchmark_hash']}")
    click.echo(f"content hash: {r['content_hash']}")
    if "reference" in s:
        click.echo(describe(s["reference"]))
