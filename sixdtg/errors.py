"""Exception types of sixdtg: every user-facing failure is a SixdtgError."""


class SixdtgError(Exception):
    """Base class: the CLI turns it into one ``Error: ...`` line."""


class InputError(SixdtgError):
    """A file or value supplied by the user is wrong. The message names the file and field."""


class ConfigError(SixdtgError):
    """A configuration that cannot work (checked up front)."""


class FormatVersionError(SixdtgError):
    """A file written by another format version."""


class MissingDependencyError(SixdtgError):
    """An optional dependency is not installed; the message gives the pip command."""


def require(module: str, extra: str):
    """Import an optional module or raise MissingDependencyError naming the extra to install."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise MissingDependencyError(
            f"{module} is required for this feature; install it with: pip install 'sixdtg[{extra}]'"
        ) from exc
