"""The HTML pages' commands: ``sixdtg show scene-html``, ``show triplet-html`` and ``leaderboard html``.

Thin click commands over :mod:`sixdtg.viz.scene_pages` (imported when a command runs, so that
``sixdtg --help`` stays quick) and :mod:`sixdtg.viz.leaderboard_page`.
"""

from __future__ import annotations

import click

from sixdtg.benchmark.leaderboard import load_entries, local_rows
from sixdtg.viz.leaderboard_page import leaderboard_page

# --- click commands ------------------------------------------------------------------------------


@click.command("scene-html")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@click.argument("scene", type=int)
@click.option("--out", "out", type=click.Path(dir_okay=False), help="HTML file [default: scene-<SCENE>.html].")
@click.option("--max-triangles", default=60000, show_default=True, help="Triangle budget of all meshes together.")
@click.option(
    "--max-markers",
    "--max-grasps",
    "max_grasps",
    default=200,
    show_default=True,
    help="Grasp markers drawn per task layer (--max-grasps: the old name).",
)
def html_scene(dataset, scene, out, max_triangles, max_grasps):
    """Write an interactive 3-D page of a scene: meshes, point clouds of its views, grasps by task.

    \b
    Example:
      sixdtg show scene-html data 12 --out scene12.html
    """
    from sixdtg.viz.scene_pages import scene_page

    path = scene_page(
        dataset, scene, out or f"scene-{scene:06d}.html", max_triangles=max_triangles, max_grasps=max_grasps
    )
    click.echo(f"page written to {path} ({path.stat().st_size / 1e6:.1f} MB)")


@click.command("triplet-html")
@click.argument("dataset", type=click.Path(exists=True, file_okay=False))
@click.argument("triplet_id")
@click.option("--predictions", type=click.Path(exists=True, dir_okay=False), help="A predictions file (HDF5) to draw.")
@click.option("--out", "out", type=click.Path(dir_okay=False), help="HTML file [default: <TRIPLET_ID>.html].")
@click.option(
    "--max-markers",
    "--max-predictions",
    "max_predictions",
    default=100,
    show_default=True,
    help="Top-scored prediction markers drawn (--max-predictions: the old name).",
)
@click.option("--max-triangles", default=60000, show_default=True, help="Triangle budget of all meshes together.")
def html_triplet(dataset, triplet_id, predictions, out, max_predictions, max_triangles):
    """Write an interactive 3-D page of a triplet (id or index): cloud, ground truth, predictions.

    \b
    Example:
      sixdtg show triplet-html data s000012-v1-o3-cut --predictions pred.h5 --out t.html
    """
    from sixdtg.viz.scene_pages import triplet_page

    path = triplet_page(
        dataset,
        triplet_id,
        out or f"{triplet_id}.html",
        predictions,
        max_predictions=max_predictions,
        max_triangles=max_triangles,
    )
    click.echo(f"page written to {path} ({path.stat().st_size / 1e6:.1f} MB)")


@click.command("html")
@click.option("--out", "out", default="leaderboard.html", show_default=True, type=click.Path(dir_okay=False))
@click.option(
    "--entries", type=click.Path(exists=True, file_okay=False), help="Entries folder (default benchmark/entries)."
)
@click.option(
    "--result",
    "results",
    multiple=True,
    type=click.Path(exists=True, dir_okay=False),
    help="A score result JSON to show beside the entries of its dataset, marked as a local run (repeatable).",
)
def leaderboard_html(out, entries, results):
    """Write the leaderboard as a self-contained web page (sortable tables, charts).

    \b
    Examples:
      sixdtg leaderboard html --out leaderboard.html
      sixdtg leaderboard html --result runs/ostg-seed0/result-test.json --out mine.html
    """
    if results:
        entries = load_entries(entries) + local_rows(results)
    path = leaderboard_page(entries, out)
    click.echo(f"leaderboard page written to {path}")


def register(show_group, leaderboard_group) -> None:
    """Attach the commands: ``show scene-html``, ``show triplet-html`` and ``leaderboard html``."""
    if show_group is not None:
        show_group.add_command(html_scene)
        show_group.add_command(html_triplet)
    if leaderboard_group is not None:
        leaderboard_group.add_command(leaderboard_html)
