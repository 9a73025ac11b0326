"""The ``sixdtg`` command group: every command module of :mod:`sixdtg.cli` adds its commands to it."""

from __future__ import annotations

import click

from sixdtg._version import __version__
from sixdtg.cli.group import ErrorGroup


@click.group(cls=ErrorGroup)
@click.version_option(__version__, prog_name="sixdtg")
def main():
    """sixdtg: build the 6DTG task-oriented grasp dataset and score methods on it."""
