"""``sixdtg assets ...``: build and inspect asset libraries, sample grasps on a mesh."""

from __future__ import annotations

import click

from sixdtg.cli.app import main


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
    echo(
        f"objects: {summary['n_objects']}   stable grasps: {summary['n_grasps']}   task grasps: {summary['n_task_grasps']}"
    )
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
        echo(
            f"stable grasps without contacts or width: {n_none} of {summary['n_grasps']} "
            f"({100 * n_none / summary['n_grasps']:.1f}%; {per})"
        )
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
@click.option(
    "--affordance-dir",
    type=click.Path(exists=True, file_okay=False),
    help="Folder of <asset_id>.npz per-point affordance files (3D AffordanceNet names).",
)
@click.option(
    "--verification",
    type=click.Path(exists=True, dir_okay=False),
    help="Verification list (default: annotations/verification.csv).",
)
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
    cfg = AssetBuildConfig(
        source=source,
        path=path,
        per_category=per_category,
        categories=tuple(categories) or None,
        seed=seed,
        affordance_dir=affordance_dir,
        verification=verification,
    )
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


@assets.command("sample-grasps")
@click.argument("mesh", type=click.Path(exists=True, dir_okay=False))
@click.option("--category", required=True, help="6DTG category of the object (names the output file).")
@click.option(
    "--out",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False),
    help="ACRONYM-layout folder to add the object to (grasps/ and meshes/).",
)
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
