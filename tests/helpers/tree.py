"""A snapshot of a folder, to show that a command changed nothing outside its output."""

from __future__ import annotations

import os
from pathlib import Path


def snapshot(path: Path, contents: bool = True) -> dict:
    """Every entry under ``path`` (links not followed), keyed by its path relative to ``path``: size,
    mtime and, for a regular file, its bytes (``contents``; without them, size and mtime only)."""
    path = Path(path)
    out = {}
    for root, dirs, files in os.walk(path):
        for n in files + dirs:
            p = Path(root) / n
            st = p.lstat()
            regular = p.is_file() and not p.is_symlink()
            out[str(p.relative_to(path))] = (
                st.st_size,
                st.st_mtime_ns,
                p.read_bytes() if regular and contents else None,
            )
    return out
