"""sixdtg: the 6DTG toolkit for task-oriented 6-DoF grasp detection in clutter."""

__version__ = "0.2.0"

from sixdtg.errors import SixdtgError  # noqa: E402


def open_dataset(path):
    """Open a finished dataset for reading (see :class:`sixdtg.dataset.Dataset`)."""
    from sixdtg.dataset import open_dataset as _open

    return _open(path)


__all__ = ["__version__", "SixdtgError", "open_dataset"]
