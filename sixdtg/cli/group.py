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
        except OSError as exc:  # read-only or full disk, permission, a folder gone: one line, no traceback
            where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
            why = exc.strerror or str(exc) or type(exc).__name__
            click.echo(f"Error: {where}{why} ({type(exc).__name__}); the output is left as it was and a rerun "
                       f"of the same command resumes", err=True)
            sys.exit(2)
