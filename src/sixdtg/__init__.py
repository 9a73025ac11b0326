"""sixdtg: the 6DTG toolkit for task-oriented 6-DoF grasp detection in clutter."""

__version__ = "0.1.0"

from sixdtg.errors import SixdtgError  # noqa: E402

__all__ = ["__version__", "SixdtgError"]
