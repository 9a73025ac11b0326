"""sixdtg: the 6DTG toolkit for task-oriented 6-DoF grasp detection in clutter."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

from sixdtg._version import __version__
from sixdtg.errors import SixdtgError

if TYPE_CHECKING:
    from sixdtg.dataset import Dataset


def open_dataset(path: str | os.PathLike[str]) -> Dataset:
    """Open a finished dataset for reading (see :class:`sixdtg.dataset.Dataset`)."""
    from sixdtg.dataset import open_dataset as _open

    return _open(path)


def __getattr__(name: str) -> Any:
    """``sixdtg.Evaluator`` (the in-memory one-stage evaluator), imported on first use."""
    if name == "Evaluator":
        from sixdtg.benchmark.evaluator import Evaluator

        return Evaluator
    raise AttributeError(f"module 'sixdtg' has no attribute {name!r}")


__all__ = ["__version__", "Evaluator", "SixdtgError", "open_dataset"]
