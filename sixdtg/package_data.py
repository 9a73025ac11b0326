"""Where the curated data folders that travel with the package are: ``annotations/`` and
``benchmark/NAME`` at the top of a source checkout (an editable install reads them there), or their
copies inside an installed wheel (``sixdtg/_annotations``, ``sixdtg/_benchmark/NAME``)."""

from __future__ import annotations

from pathlib import Path

PACKAGE = Path(__file__).resolve().parent
"""The installed package folder."""
CHECKOUT = PACKAGE.parent
"""The folder above it: a source checkout's top when the package is not installed from a wheel."""


def data_dir(name: str, *, marker: str | None = None) -> Path | None:
    """The folder ``name`` (``"annotations"``, ``"benchmark/entries"``, ...) of the wheel's copy or of a
    source checkout, the wheel's first; with ``marker``, only a folder holding that file counts. None
    when neither exists."""
    first, _, rest = name.partition("/")
    wheel = PACKAGE / f"_{first}" / rest if rest else PACKAGE / f"_{first}"
    for cand in (wheel, CHECKOUT / name):
        if cand.is_dir() and (marker is None or (cand / marker).is_file()):
            return cand
    return None
