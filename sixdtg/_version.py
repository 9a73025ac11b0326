"""The version of sixdtg, written here only (pyproject.toml reads it; ``sixdtg.__version__`` is it).

Modules inside the package import it from here, not from the package root, so that importing one of
them does not import the root package.
"""

__version__ = "0.2.0"
