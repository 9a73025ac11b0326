"""The click group class of the command line: a SixdtgError becomes one ``Error: ...`` line, exit 2; and
the one dataset grammar (the other spelling is accepted with a hint)."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from sixdtg.errors import SixdtgError

POSITIONAL_DATASET = {
    ("info",),
    ("render",),
    ("export",),
    ("show", "scene"),
    ("show", "cloud"),
    ("show", "grasps"),
    ("show", "prediction"),
    ("show", "scene-html"),
    ("show", "triplet-html"),
}
"""Commands that act on a dataset take it first, as DATASET; ``--dataset D`` is accepted with a hint."""
OPTION_DATASET = {
    ("score",),
    ("validate",),
    ("brackets",),
    ("baseline", "random"),
    ("baseline", "two-stage"),
    ("baseline", "cgn"),
    ("baseline", "ostg"),
    ("baseline", "cgn-plain"),
    ("baseline", "cgn-tps"),
    ("baseline", "train"),
    ("baseline", "predict"),
}
"""Commands that act on something else against a dataset take ``--dataset D``; a dataset folder given
as a plain argument is accepted with a hint."""


def _is_dataset(token: str) -> bool:
    p = Path(token)
    return p.is_dir() and (p / "zarr.json").is_file()


def dataset_grammar(args: list[str]) -> tuple[list[str], str | None]:
    """``args`` with the dataset moved to where its command takes it, and the hint to print (or None)."""
    args = list(args)
    for path in sorted(POSITIONAL_DATASET | OPTION_DATASET, key=len, reverse=True):
        if tuple(args[: len(path)]) != path:
            continue
        cmd, rest = args[: len(path)], args[len(path) :]
        name = "sixdtg " + " ".join(path)
        if path in POSITIONAL_DATASET and "--dataset" in rest:
            k = rest.index("--dataset")
            if k + 1 < len(rest):
                value = rest[k + 1]
                rest = [value] + rest[:k] + rest[k + 2 :]
                return cmd + rest, f"note: {name} takes the dataset first ({name} {value} ...); --dataset accepted"
        if path in OPTION_DATASET and "--dataset" not in rest and not any(a.startswith("--dataset=") for a in rest):
            for k, a in enumerate(rest):
                prev = rest[k - 1] if k else ""
                if not a.startswith("-") and not prev.startswith("-") and _is_dataset(a):
                    rest = rest[:k] + rest[k + 1 :] + ["--dataset", a]
                    return cmd + rest, f"note: {name} takes the dataset as --dataset {a}; the plain argument accepted"
        return args, None
    return args, None


class ErrorGroup(click.Group):
    def parse_args(self, ctx, args):
        if ctx.parent is None:  # the top-level group sees the whole command line
            args, hint = dataset_grammar(args)
            if hint:
                click.echo(hint, err=True)
        return super().parse_args(ctx, args)

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except SixdtgError as exc:
            click.echo(f"Error: {exc}", err=True)
            sys.exit(2)
        except OSError as exc:  # read-only or full disk, permission, a folder gone: one line, no traceback
            where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
            why = exc.strerror or str(exc) or type(exc).__name__
            click.echo(
                f"Error: {where}{why} ({type(exc).__name__}); the output is left as it was and a rerun "
                f"of the same command resumes",
                err=True,
            )
            sys.exit(2)
