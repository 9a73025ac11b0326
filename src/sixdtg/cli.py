"""The ``sixdtg`` command line: thin click commands over the library."""

from __future__ import annotations

import sys

import click

from sixdtg import __version__
from sixdtg.errors import SixdtgError


class _Group(click.Group):
    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except SixdtgError as exc:
            click.echo(f"Error: {exc}", err=True)
            sys.exit(2)


@click.group(cls=_Group)
@click.version_option(__version__, prog_name="sixdtg")
def main():
    """sixdtg: build the 6DTG task-oriented grasp dataset and score methods on it."""


@main.group()
def assets():
    """Build and inspect asset libraries (meshes, stable grasps, task labels)."""


def _print_summary(summary: dict, echo=click.echo):
    from sixdtg.vocab import vocabulary

    voc = vocabulary()
    echo(f"objects: {summary['n_objects']}   stable grasps: {summary['n_grasps']}   task grasps: {summary['n_task_grasps']}")
    width = max(len(c) for c in voc.categories)
    echo(f"{'category':<{width}}  objects  grasps  task grasps")
    for c in voc.categories:
        if c not in summary["objects"]:
            continue
        parts = ", ".join(f"{t} {summary['task_grasps'].get(f'{c}/{t}', 0)}" for t in voc.tasks_of(c))
        echo(f"{c:<{width}}  {summary['objects'][c]:>7}  {summary['grasps'].get(c, 0):>6}  {parts}")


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
    _print_summary(summarize(manifest))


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
