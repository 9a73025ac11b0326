"""Ground-truth exports: ``sixdtg export DATASET --format graspnet|acronym --out DIR``."""

from __future__ import annotations

import click

from sixdtg.cli.app import main
from sixdtg.format import SPLITS

FORMATS = ("graspnet", "acronym")
"""The layouts of :data:`sixdtg.export.EXPORTS` (spelled here so that ``--help`` does not import it)."""


@main.command("export")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@click.option(
    "--format",
    "layout",
    required=True,
    type=click.Choice(FORMATS),
    help="graspnet: one GraspNet-1Billion .npy of (N, 17) rows per view, in its camera frame; acronym: one "
    "ACRONYM-layout .h5 per target object of a scene, with the object's mesh.",
)
@click.option(
    "--out",
    required=True,
    type=click.Path(file_okay=False),
    help="Output folder (new, empty, or holding earlier exports); the files go into OUT/graspnet or OUT/acronym.",
)
@click.option("--split", default="test", show_default=True, type=click.Choice(SPLITS), help="The triplets to export.")
@click.option("--progress/--no-progress", default=True, show_default=True)
def export_cmd(dataset, layout, out, split, progress):
    """Export the ground-truth grasps of a split for other toolkits, with an index.json of the files.

    GraspNet rows carry the grasp's pre-grasp opening as their width (score 1, object id = the object's
    index in its scene); ACRONYM files carry T_obj_gripper with the openings, task masks and world poses
    as extra keys. A rerun into the same folder replaces that export; files sixdtg did not write are
    never touched.

    \b
    Examples:
      sixdtg export data --format graspnet --out exports
      sixdtg export data --format acronym --out exports --split test_novel
    """
    from sixdtg.export import EXPORTS

    s = EXPORTS[layout](dataset, out, split=split, progress=progress)
    extra = f" and {s['meshes']} meshes" if "meshes" in s else ""
    click.echo(f"exported {s['files']} {layout} files{extra} ({s['grasps']} grasps, split {split}) to {s['folder']}")
