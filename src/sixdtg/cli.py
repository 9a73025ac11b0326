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
