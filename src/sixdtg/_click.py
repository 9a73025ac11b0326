"""The click group class of the command line: a SixdtgError becomes one ``Error: ...`` line, exit 2."""

from __future__ import annotations

import sys

import click

from sixdtg.errors import SixdtgError


class ErrorGroup(click.Group):
    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except SixdtgError as exc:
            click.echo(f"Error: {exc}", err=True)
            sys.exit(2)
