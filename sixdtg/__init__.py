"""sixdtg: the 6DTG toolkit for task-oriented 6-DoF grasp detection in clutter."""

__version__ = "0.2.0"

from sixdtg.errors import SixdtgError  # noqa: E402


def open_dataset(path):
    """Open a finished dataset for reading (see :class:`sixdtg.dataset.Dataset`)."""
    from sixdtg.dataset import open_dataset as _open

    return _open(path)


def __getattr__(name):
    """``sixdtg.Evaluator`` (the in-memory one-stage evaluator), imported on first use."""
    if name == "Evaluator":
        from sixdtg.benchmark.evaluator import Evaluator

        return Evaluator
    raise AttributeError(f"module 'sixdtg' has no attribute {name!r}")


__all__ = ["__version__", "Evaluator", "SixdtgError", "open_dataset"]
