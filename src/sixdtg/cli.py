"""The ``sixdtg`` command line: thin click commands over the library."""

from __future__ import annotations

import os

import click

from sixdtg import __version__
from sixdtg._click import ErrorGroup
from sixdtg.errors import InputError


@click.group(cls=ErrorGroup)
@click.version_option(__version__, prog_name="sixdtg")
def main():
    """sixdtg: build the 6DTG task-oriented grasp dataset and score methods on it."""


@main.group()
def assets():
    """Build and inspect asset libraries (meshes, stable grasps, task labels)."""


def _print_summary(summary: dict, echo=click.echo):
    """The summary of :func:`sixdtg.assets.library.summarize`: per-category counts, then the notes."""
    from sixdtg.assets.library import NO_CONTACTS_REASON
    from sixdtg.vocab import vocabulary

    voc = vocabulary()
    no_labels = "no task labels" + (" (no good_* sets)" if summary.get("source") == "acronym" else "")
    unlabelled = summary.get("unlabelled", {})
    echo(f"objects: {summary['n_objects']}   stable grasps: {summary['n_grasps']}   task grasps: {summary['n_task_grasps']}")
    width = max(len(c) for c in voc.categories)
    echo(f"{'category':<{width}}  objects  grasps  task grasps")
    for c in voc.categories:
        if c not in summary["objects"]:
            continue
        n_obj, n_un = summary["objects"][c], unlabelled.get(c, 0)
        if n_un == n_obj:
            parts = no_labels
        else:
            parts = ", ".join(f"{t} {summary['task_grasps'].get(f'{c}/{t}', 0)}" for t in voc.tasks_of(c))
            if n_un:
                parts += f"   ({n_un} of {n_obj} objects: {no_labels})"
        echo(f"{c:<{width}}  {n_obj:>7}  {summary['grasps'].get(c, 0):>6}  {parts}")
    n_un = sum(unlabelled.values())
    if n_un:
        echo(f"{n_un} object{' has' if n_un == 1 else 's have'} {no_labels}: stable grasps only.")
    n_none = summary.get("n_no_contacts")
    if n_none:
        per = ", ".join(f"{c} {n}" for c, n in summary["no_contacts"].items() if n)
        echo(f"stable grasps without contacts or width: {n_none} of {summary['n_grasps']} "
             f"({100 * n_none / summary['n_grasps']:.1f}%; {per})")
        echo(f"  why: {NO_CONTACTS_REASON}.")
        echo("  They stay stable grasps, with a NaN width, and add no task-oriented points.")
    skipped = summary.get("skipped") or []
    if skipped:
        echo(f"skipped {len(skipped)} file{'s' if len(skipped) != 1 else ''} (not in the library):")
        for s in skipped:
            echo(f"  {s['file']}: {s['reason']}")


@assets.command("build")
@click.option("--source", type=click.Choice(["procedural", "acronym"]), default="procedural", show_default=True)
@click.argument("path", required=False, type=click.Path(exists=True, file_okay=False))
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Output library folder.")
@click.option("--per-category", default=33, show_default=True, help="Procedural objects per category.")
@click.option("--category", "categories", multiple=True, help="Only these categories (repeatable).")
@click.option("--seed", default=0, show_default=True)
@click.option("--workers", default=1, show_default=True, help="Worker processes.")
@click.option("--affordance-dir", type=click.Path(exists=True, file_okay=False),
              help="Folder of <asset_id>.npz per-point affordance files (3D AffordanceNet names).")
@click.option("--verification", type=click.Path(exists=True, dir_okay=False),
              help="Verification list (default: annotations/verification.csv).")
@click.option("--progress/--no-progress", default=True, show_default=True)
def assets_build(source, path, out, per_category, categories, seed, workers, affordance_dir, verification, progress):
    """Build an asset library.

    \b
    Examples:
      sixdtg assets build --out lib                       # 198 procedural objects
      sixdtg assets build --source acronym data/agd --out agd_lib --workers 2
    """
    from sixdtg.assets.library import AssetBuildConfig, build_library, summarize
    from sixdtg.errors import ConfigError

    if source == "acronym" and not path:
        raise ConfigError("--source acronym needs PATH, the folder holding grasps/ and meshes/")
    if source == "procedural" and path:
        raise ConfigError("--source procedural takes no PATH")
    cfg = AssetBuildConfig(source=source, path=path, per_category=per_category, categories=tuple(categories) or None,
                           seed=seed, affordance_dir=affordance_dir, verification=verification)
    manifest = build_library(out, cfg, workers=workers, progress=progress)
    click.echo(f"asset library written to {out}")
    _print_summary(summarize(manifest, out))


@assets.command("info")
@click.argument("library", type=click.Path(exists=True, file_okay=False))
def assets_info(library):
    """Print objects per category and grasps per task of an asset library.

    \b
    Example:
      sixdtg assets info lib
    """
    from sixdtg.assets.library import AssetLibrary

    lib = AssetLibrary(library)
    m = lib.manifest
    click.echo(f"{library}: {m['format']} v{m['format_version']} (sixdtg {m['toolkit_version']}), source {m['source']}")
    _print_summary(lib.summary())


def _load_config_file(path) -> dict:
    import json

    from sixdtg.errors import InputError

    try:
        d = json.loads(open(path).read())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: cannot read config JSON ({exc})") from None
    if not isinstance(d, dict):
        raise InputError(f"{path}: a config must be a JSON object (of fields, or of sections), got {type(d).__name__}")
    return d


@main.command("build-scenes")
@click.option("--assets", "library", required=True, type=click.Path(exists=True, file_okay=False), help="Asset library folder.")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Dataset store folder (zarr v3).")
@click.option("--config", "config_file", type=click.Path(exists=True, dir_okay=False),
              help="JSON file of SceneConfig fields (see docs/scenes.md); options below override it.")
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
    s = build_scenes(library, out, cfg, workers=workers, dask_scheduler=dask_scheduler, progress=progress)
    click.echo(f"scenes written to {out}")
    _print_scene_summary(s)


def _print_scene_summary(s: dict, echo=click.echo):
    echo(f"scenes: {s['scenes']} ({', '.join(f'{k} {v}' for k, v in s['scenes_per_split'].items())})")
    echo(f"objects: {s['objects']}  lift cubes: {s['cubes']}  skipped objects: {s['skipped_objects']}")
    echo(f"grasps checked: {s['grasps_checked']}  kept: {s['grasps_kept']}  task grasps: {s['task_grasps']}")
    echo("task grasps per task: " + ", ".join(f"{t} {n}" for t, n in s["task_grasps_per_task"].items()))


@main.command("info")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@click.option("--reference", "reference_file", type=click.Path(exists=True, dir_okay=False),
              help="Compare with this reference build: a build config with a 'reference' section, or a "
                   "NAME.reference.json file (default: the reference recorded by 'sixdtg build --config').")
@click.option("--write-reference", "write_reference", type=click.Path(dir_okay=False),
              help="Write this dataset's reference-build record (benchmark hash, versions, per-scene digests) "
                   "to a new file, or over an earlier reference-build file.")
def info_cmd(dataset, reference_file, write_reference):
    """Print what a dataset store holds: scenes, views, triplets per split, grasps per task and category,
    its benchmark hash and whether it matches its reference build.

    \b
    Examples:
      sixdtg info data
      sixdtg info data --reference configs/small.json
    """
    from sixdtg import identity, store
    from sixdtg.scenes import summarize_scenes

    attrs = store.root_attrs(dataset)
    click.echo(f"{dataset}: {attrs.get('format')} v{attrs.get('format_version')} (sixdtg {attrs.get('toolkit_version')}), seed {attrs.get('seed')}")
    _print_scene_summary(summarize_scenes(dataset))
    if attrs.get("render_complete"):
        from sixdtg.dataset import dataset_summary, grasps_per_category_task

        d = dataset_summary(dataset)
        click.echo(f"views: {d['views']}  triplets: {d['triplets']} ({', '.join(f'{k} {v}' for k, v in d['triplets_per_split'].items())})")
        click.echo("triplets per task: " + ", ".join(f"{t} {n}" for t, n in d["triplets_per_task"].items()))
        click.echo("scene-level task grasps per category: " + "; ".join(
            f"{c}: " + ", ".join(f"{t} {n}" for t, n in tasks.items()) for c, tasks in grasps_per_category_task(dataset).items()))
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
        raise click.UsageError(f"{reference_file}: neither a reference-build file nor a build config with a 'reference' section")
    return rec


def _render_cfg(config_file):
    from sixdtg.dataset import RenderConfig

    d = _load_config_file(config_file) if config_file else {}
    return RenderConfig.from_dict(d.get("render", d) if config_file else {})


@main.command("render")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@click.option("--config", "config_file", type=click.Path(exists=True, dir_okay=False),
              help="JSON file of RenderConfig fields (or a full build config with a 'render' section).")
@click.option("--backend", type=click.Choice(["auto", "egl", "osmesa", "raycast"]), default="auto", show_default=True)
@click.option("--workers", default=1, show_default=True)
@click.option("--dask-scheduler", help="Address of an existing Dask scheduler (needs sixdtg[dask]).")
@click.option("--progress/--no-progress", default=True, show_default=True)
def render_cmd(dataset, config_file, backend, workers, dask_scheduler, progress):
    """Render two views per scene into labelled point clouds and write the triplets.

    Resumable: rerun the same command after an interruption.

    \b
    Example:
      sixdtg render data --workers 2
    """
    from sixdtg.dataset import build_render

    s = build_render(dataset, _render_cfg(config_file), backend=backend, workers=workers,
                     dask_scheduler=dask_scheduler, progress=progress)
    click.echo(f"rendered {s['views']} views with {s['backend']}: {s['triplets']} triplets "
               f"({', '.join(f'{k} {v}' for k, v in s['triplets_per_split'].items())})")
    click.echo(f"benchmark hash: {s['benchmark_hash']}")
    click.echo(f"content hash: {s['content_hash']}")


@main.command("build")
@click.option("--config", "config_file", type=click.Path(exists=True, dir_okay=False),
              help="JSON with optional sections 'assets', 'scenes' and 'render' (see docs/dataset.md).")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Dataset folder.")
@click.option("--workers", default=1, show_default=True)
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
    from sixdtg.pipeline import build_all

    from sixdtg.identity import describe

    cfg = _load_config_file(config_file) if config_file else {}
    s = build_all(cfg, out, workers=workers, backend=backend, progress=progress, config_path=config_file)
    click.echo(f"dataset written to {out}")
    _print_scene_summary(s["scenes"])
    r = s["render"]
    click.echo(f"views: {r['views']} ({r['backend']})  triplets: {r['triplets']} "
               f"({', '.join(f'{k} {v}' for k, v in r['triplets_per_split'].items())})")
    click.echo(f"benchmark hash: {r['benchmark_hash']}")
    click.echo(f"content hash: {r['content_hash']}")
    if "reference" in s:
        click.echo(describe(s["reference"]))


@assets.command("sample-grasps")
@click.argument("mesh", type=click.Path(exists=True, dir_okay=False))
@click.option("--category", required=True, help="6DTG category of the object (names the output file).")
@click.option("--out", "out_dir", required=True, type=click.Path(file_okay=False),
              help="ACRONYM-layout folder to add the object to (grasps/ and meshes/).")
@click.option("--scale", default=1.0, show_default=True, help="Scale applied to the mesh (to metres).")
@click.option("--seed", default=0, show_default=True)
@click.option("--max-grasps", default=2000, show_default=True)
def assets_sample_grasps(mesh, category, out_dir, scale, seed, max_grasps):
    """Sample antipodal grasps on a user mesh and write them as an ACRONYM file.

    The folder can then be built like any ACRONYM source; add task labels with --affordance-dir.

    \b
    Example:
      sixdtg assets sample-grasps my_mug.obj --category mug --scale 0.001 --out my_objects
      sixdtg assets build --source acronym my_objects --out my_lib --affordance-dir my_affordances
    """
    from sixdtg.assets.library import sample_user_mesh

    path, n = sample_user_mesh(mesh, category, out_dir, scale=scale, seed=seed, max_grasps=max_grasps)
    click.echo(f"{n} grasps written to {path}")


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
    what = f"{len(p.labels)} candidate labels, two-stage track" if hasattr(p, "labels") else f"{len(p.scores)} grasps, one-stage track"
    click.echo(f"{predictions}: valid ({len(p.triplet_ids)} triplets, {what}, method {p.method!r}, split {p.split!r})")


@main.command("score")
@click.argument("predictions", required=False, type=click.Path(dir_okay=False))
@click.option("--dataset", type=click.Path(exists=True, file_okay=False), help="The dataset the predictions are for.")
@click.option("--out", "out_json", type=click.Path(dir_okay=False), help="Write the JSON result here.")
@click.option("--per-triplet", "per_triplet", type=click.Path(dir_okay=False), help="Write a per-triplet CSV here.")
@click.option("--print-format", is_flag=True, help="Print the expected formats of both tracks and exit.")
def score_cmd(predictions, dataset, out_json, per_triplet, print_format):
    """Score a submission of either track, with 95% bootstrap intervals and breakdowns.

    One-stage track (a predictions file): SR@1, SR@10, precision, at 3 cm / 30 deg and strict 1.5 cm /
    15 deg, SR@all, coverage, GT coverage. Two-stage track (a task label per candidate): task precision
    (micro, macro, per class), accuracy, recall. The file's 'format' attribute picks the track.

    \b
    Examples:
      sixdtg score --print-format
      sixdtg score predictions.h5 --dataset data --out result.json --per-triplet result.csv
    """
    from sixdtg.benchmark.scorer import expected_input_format
    from sixdtg.errors import InputError

    if print_format:
        click.echo(expected_input_format())
        return
    if not predictions or not dataset:
        raise InputError("score needs PREDICTIONS and --dataset (or --print-format)")
    from sixdtg.benchmark.scorer import format_table, score, write_result

    r = score(predictions, dataset, per_triplet_csv=per_triplet)
    click.echo(format_table(r))
    if out_json:
        write_result(r, out_json)
        click.echo(f"result written to {out_json}")
    from sixdtg.benchmark.leaderboard import load_entries
    from sixdtg.identity import leaderboard_notice

    note = leaderboard_notice(dataset, load_entries())
    if note:
        click.echo(f"note: {note}")


@main.group("leaderboard", invoke_without_command=True)
@click.option("--entries", type=click.Path(exists=True, file_okay=False), help="Entries folder (default benchmark/entries).")
@click.option("--write", "write_path", type=click.Path(dir_okay=False), help="Also write the Markdown to this file.")
@click.option("--result", "results", multiple=True, type=click.Path(exists=True, dir_okay=False),
              help="A local score result JSON to show beside the entries (repeatable).")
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
        from sixdtg.util import atomic_write_text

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
@click.option("--entries", type=click.Path(exists=True, file_okay=False), help="Entries folder (default benchmark/entries).")
def leaderboard_add(result, method, paper, code, command, dataset_name, kind, verified, entries):
    """Check a score result and add it to the leaderboard entries."""
    import json

    from sixdtg.benchmark.leaderboard import add_entry, entry_from_result
    from sixdtg.errors import InputError

    try:
        r = json.loads(open(result).read())
    except json.JSONDecodeError as exc:
        raise InputError(f"{result}: not valid JSON ({exc})") from exc
    e = entry_from_result(r, method=method, paper=paper, code=code, command=command, dataset_name=dataset_name,
                          kind=kind, verification="verified" if verified else "self-reported")
    click.echo(f"entry written to {add_entry(e, entries)}")


@main.group("baseline")
def baseline():
    """Run the paper's baselines on a dataset: predict, score and print the leaderboard row."""


@baseline.command("random")
@click.option("--dataset", required=True, type=click.Path(exists=True, file_okay=False))
@click.option("--split", type=click.Choice(["test", "test_novel", "train"]), default="test", show_default=True)
@click.option("--seed", default=0, show_default=True)
@click.option("--out", "out", type=click.Path(dir_okay=False), help="Two-stage file [default: random-<split>.h5].")
@click.option("--result", type=click.Path(dir_okay=False), help="Score result JSON [default: next to the predictions, .json].")
def baseline_random(dataset, split, seed, out, result):
    """Random (paper, two-stage track): a task drawn uniformly from all tasks for every candidate.

    The candidates are the target's ground-truth stable grasps; the table prints the expected task
    precision (mean number of true tasks per candidate / number of tasks) beside the measured one.

    \b
    Example:
      sixdtg baseline random --dataset data --seed 0
    """
    from sixdtg.baselines.random_baseline import predict
    from sixdtg.benchmark.scorer import format_table, score, write_result

    path = predict(dataset, out or f"random-{split}.h5", split=split, seed=seed)
    r = score(path, dataset)
    click.echo(f"two-stage submission written to {path}")
    click.echo(format_table(r))
    result = result or path.with_suffix(".json")
    write_result(r, result)
    _print_leaderboard_rows(result)


_METHOD_HELP = {
    "ostg": "OSTG (the paper's one-stage model): PointNet++, task-oriented point selection, task-guided grasp head.",
    "cgn": "Baseline 2, Contact-GraspNet-style one-stage: per-point grasps with task and object one-hots, no selection.",
    "two-stage": "Baseline 1, two-stage TaskGrasp-style: a learned task evaluator labels the ground-truth stable grasps "
                 "(two-stage track).",
}


def _train_options(f):
    for opt in reversed([
        click.option("--dataset", required=True, type=click.Path(exists=True, file_okay=False)),
        click.option("--steps", type=int, help="Training steps [default: 300, the documented CPU budget]."),
        click.option("--batch-size", type=int, help="Clouds per step [default: 4 on cpu, 32 on cuda]."),
        click.option("--n-points", default=2048, show_default=True, help="Points per cloud (seeded subsample)."),
        click.option("--lr", default=1e-3, show_default=True),
        click.option("--seed", default=0, show_default=True),
        click.option("--device", type=click.Choice(["cpu", "cuda"]), default="cpu", show_default=True),
        click.option("--tiny", is_flag=True, help="A tiny network (smoke runs and tests)."),
        click.option("--amp/--no-amp", default=None,
                     help="Mixed precision (float16 autocast and gradient scaling on cuda) [default: on for cuda only]."),
        click.option("--workers", type=int, help="Data loader processes [default: 1 on cpu, up to 8 on cuda]."),
        click.option("--val-every", type=int, default=100, show_default=True,
                     help="Validate on held-out train scenes every this many steps (0: never); see the history file."),
        click.option("--progress/--no-progress", default=True, show_default=True),
    ]):
        f = opt(f)
    return f


def _predict_options(f):
    for opt in reversed([
        click.option("--split", type=click.Choice(["test", "test_novel"]), default="test", show_default=True),
        click.option("--top-k", default=100, show_default=True, help="Grasps kept per triplet."),
        click.option("--threshold", type=float, default=None,
                     help="two-stage: 'baseline two-stage' labels a candidate with its most probable task of the category "
                          "only when that probability is >= this, else none [default: always]; 'baseline predict two-stage' "
                          "keeps grasps whose probability for the queried task is >= this."),
        click.option("--max-candidates", default=512, show_default=True,
                     help="two-stage: classify at most this many candidates per triplet (a seeded random subset; the "
                          "others get none)."),
        click.option("--allow-other-dataset", is_flag=True, help="Predict with a checkpoint trained on another dataset."),
    ]):
        f = opt(f)
    return f


def _train(name, dataset, checkpoint, steps, batch_size, n_points, lr, seed, device, tiny, progress, amp=None, workers=None,
           val_every=100):
    from sixdtg.baselines.train import TrainConfig, train

    cfg = TrainConfig.for_device(device, method=name, steps=steps or TrainConfig.steps, batch_size=batch_size,
                                 n_points=n_points, lr=lr, seed=seed, tiny=tiny, amp=amp, workers=workers, val_every=val_every)
    st = train(dataset, checkpoint, cfg, progress=progress)
    click.echo(f"trained {name} {st['steps']} steps in {st['seconds']:.1f} s ({st['iterations_per_second']:.2f} it/s, "
               f"batch {cfg.batch_size}, {st['device']}{', ' + st['amp'] if st['amp'] else ''}), "
               f"loss {st['first_loss']:.3f} -> {st['last_loss']:.3f}; checkpoint {checkpoint}")
    v = st.get("validation")
    if v:
        click.echo(f"validation at step {v['step']}: loss {v['loss']:.3f}, "
                   + ", ".join(f"{k} {100 * v[k]:.1f}%" for k in v if k not in ("step", "loss") and v[k] is not None)
                   + f"; history {st['history']} (sixdtg show curve)")
    return st


def _predict(name, dataset, checkpoint, out, split, top_k, threshold, max_candidates, allow_other_dataset, n_points, seed, device,
             progress):
    from sixdtg.baselines.train import predict

    opts = {"threshold": threshold, "max_candidates": max_candidates} if name == "two-stage" else {}
    path, ps = predict(dataset, checkpoint, out, split=split, top_k=top_k, device=device, n_points=n_points, seed=seed,
                       allow_other_dataset=allow_other_dataset, expect=name, progress=progress, **opts)
    _echo_predicted(ps, path)
    return path, ps


def _echo_predicted(ps: dict, path) -> None:
    click.echo(f"predicted {ps['triplets']} triplets in {ps['seconds']:.1f} s ({ps['seconds_per_triplet']:.3f} s per triplet); "
               f"predictions written to {path}")


def _learned_command(name):
    @baseline.command(name, help=_METHOD_HELP[name] + f"""

    Trains on the train split, predicts the test split, scores and prints the result; writes
    {name}.pt, predictions-SPLIT.h5, result-SPLIT.json and run.json into --out-dir.

    \b
    Example:
      sixdtg baseline {name} --dataset data --seed 0
    """)
    @_train_options
    @_predict_options
    @click.option("--out-dir", type=click.Path(file_okay=False), help=f"Run folder [default: runs/{name}-seed<SEED>].")
    @click.option("--skip-train", is_flag=True, help="Predict with the checkpoint already in --out-dir.")
    def cmd(dataset, steps, batch_size, n_points, lr, seed, device, tiny, amp, workers, val_every, progress, split, top_k, threshold,
            max_candidates, allow_other_dataset, out_dir, skip_train):
        import json
        import platform
        from pathlib import Path

        from sixdtg.benchmark.scorer import format_table, score, write_result

        out = Path(out_dir or f"runs/{name}-seed{seed}")
        ck = out / f"{name}.pt"
        st = None
        if not skip_train:
            st = _train(name, dataset, ck, steps, batch_size, n_points, lr, seed, device, tiny, progress, amp, workers, val_every)
        elif not ck.is_file():
            raise InputError(f"--skip-train: no checkpoint {ck}; train first (drop --skip-train)")
        if name == "two-stage":  # the two-stage track: a task label for every candidate
            from sixdtg.baselines.two_stage import predict_track

            path, ps = predict_track(dataset, ck, out / f"two-stage-{split}.h5", split=split, threshold=threshold,
                                     max_candidates=max_candidates, device=device, n_points=n_points, seed=seed,
                                     allow_other_dataset=allow_other_dataset, progress=progress)
            _echo_predicted(ps, path)
        else:
            path, ps = _predict(name, dataset, ck, out / f"predictions-{split}.h5", split, top_k, threshold, max_candidates,
                                allow_other_dataset, n_points, seed, device, progress)
        r = score(path, dataset)
        write_result(r, out / f"result-{split}.json")
        run = {"method": name, "seed": seed, "device": device, "hardware": f"{platform.machine()}, {os.cpu_count()} cores"
               + (f", {_cuda_name()}" if device == "cuda" else ""), "train": st, "predict": ps}
        from sixdtg.util import atomic_write_text

        atomic_write_text(out / "run.json", json.dumps(run, indent=1) + "\n")
        click.echo(format_table(r))
        _print_leaderboard_rows(out / f"result-{split}.json")

    return cmd


@main.command("brackets")
@click.option("--dataset", required=True, type=click.Path(exists=True, file_okay=False))
@click.option("--split", type=click.Choice(["test", "test_novel", "train"]), default="test", show_default=True)
@click.option("--grasps", default=100, show_default=True, help="Grasps per triplet of each row.")
@click.option("--seed", default=0, show_default=True)
@click.option("--out-dir", type=click.Path(file_okay=False), default="runs/brackets", show_default=True,
              help="Where the predictions files and results go (<kind>-<split>.h5 / .json).")
@click.option("--entries", type=click.Path(exists=True, file_okay=False),
              help="Also add the rows as leaderboard entries (kind 'bracket') to this folder.")
@click.option("--dataset-name", help="With --entries: a readable name of the dataset.")
def brackets_cmd(dataset, split, grasps, seed, out_dir, entries, dataset_name):
    """The one-stage track's bracketing rows: ground truth (upper bound), random orientations at the
    target's task points (what location alone earns) and uniform random poses (the floor).

    \b
    Examples:
      sixdtg brackets --dataset data
      sixdtg brackets --dataset data --entries benchmark/entries --dataset-name "procedural, configs/small.json"
    """
    from pathlib import Path

    from sixdtg.benchmark.brackets import run_brackets
    from sixdtg.benchmark.leaderboard import add_entry, entry_from_result

    if entries and not dataset_name:
        raise InputError("--entries needs --dataset-name (a readable name of the dataset)")
    rows = run_brackets(dataset, out_dir, split=split, n=grasps, seed=seed)
    for kind, path, r in rows:
        m = r["metrics"]
        click.echo(f"{r['method']:<48} SR@1 {100 * m['success_rate@1']['mean']:6.2f}  SR@10 {100 * m['success_rate@10']['mean']:6.2f}  "
                   f"precision {100 * m['precision']['mean']:6.2f}  SR@all {100 * m['success_rate@all']['mean']:6.2f}  "
                   f"coverage@all {100 * m['coverage@all']['mean']:6.2f}   ({path.with_suffix('.json')})")
        if entries:
            cmd = f"sixdtg brackets --dataset DATASET --split {split} --grasps {grasps} --seed {seed}"
            e = entry_from_result(r, method=r["method"], paper="sixdtg bracketing row (docs/benchmark.md)", code="sixdtg brackets",
                                  command=cmd, dataset_name=dataset_name, kind="bracket", verification="verified")
            click.echo(f"entry written to {add_entry(e, entries)}")
    _print_leaderboard_rows(Path(out_dir) / f"{rows[0][0]}-{split}.json", [Path(out_dir) / f"{k}-{split}.json" for k, _, _ in rows])


def _print_leaderboard_rows(result_path, results=None) -> None:
    """The leaderboard group of the result's dataset, with this run as a local row."""
    from sixdtg.benchmark.leaderboard import load_entries, local_rows, render_markdown

    local = local_rows(results or [result_path])
    same = [e for e in load_entries() if e["dataset"]["hash"] == local[0]["dataset"]["hash"]]
    click.echo("\n" + render_markdown(same + local, header=False))


def _cuda_name() -> str:
    import torch

    return torch.cuda.get_device_name(0)


for _name in ("two-stage", "cgn", "ostg"):
    _learned_command(_name)


@baseline.command("train")
@click.argument("name", type=click.Choice(["ostg", "cgn", "two-stage"]))
@_train_options
@click.option("--checkpoint", required=True, type=click.Path(dir_okay=False), help="Where to write the checkpoint.")
def baseline_train(name, dataset, steps, batch_size, n_points, lr, seed, device, tiny, amp, workers, val_every, progress, checkpoint):
    """Train a learned baseline on the train split and write a checkpoint (state dict, configs, dataset hash).

    \b
    Example:
      sixdtg baseline train cgn --dataset data --steps 300 --checkpoint runs/cgn.pt
    """
    _train(name, dataset, checkpoint, steps, batch_size, n_points, lr, seed, device, tiny, progress, amp, workers, val_every)


@baseline.command("predict")
@click.argument("name", type=click.Choice(["ostg", "cgn", "two-stage"]))
@click.option("--dataset", required=True, type=click.Path(exists=True, file_okay=False))
@click.option("--checkpoint", required=True, type=click.Path(exists=True, dir_okay=False))
@click.option("--out", "out", required=True, type=click.Path(dir_okay=False), help="Predictions file to write.")
@_predict_options
@click.option("--n-points", default=2048, show_default=True)
@click.option("--seed", default=0, show_default=True)
@click.option("--device", type=click.Choice(["cpu", "cuda"]), default="cpu", show_default=True)
@click.option("--progress/--no-progress", default=True, show_default=True)
def baseline_predict(name, dataset, checkpoint, out, split, top_k, threshold, max_candidates, allow_other_dataset, n_points,
                     seed, device, progress):
    """Write a benchmark predictions file for a split with a trained checkpoint (score it with 'sixdtg score').

    \b
    Example:
      sixdtg baseline predict cgn --dataset data --checkpoint runs/cgn.pt --out cgn-test.h5
    """
    _predict(name, dataset, checkpoint, out, split, top_k, threshold, max_candidates, allow_other_dataset, n_points, seed,
             device, progress)


# --- figures and pages (sixdtg show ..., sixdtg leaderboard html) ---------------------------------

def _register_viz() -> None:
    from sixdtg.cli_show import show
    from sixdtg.viz import pages

    pages.register(show, leaderboard)
    main.add_command(show)


_register_viz()
