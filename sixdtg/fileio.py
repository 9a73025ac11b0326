"""Small file-system helpers shared by the stages: atomic writes, HDF5 writes that fail cleanly, a build lock."""

from __future__ import annotations

import contextlib
import errno as _errno
import os
import re
import stat
import tempfile
from pathlib import Path

from sixdtg.errors import InputError


def _umask() -> int:
    """The process's umask: from ``/proc/self/status`` where Linux gives it, else by setting it and
    putting it back."""
    with contextlib.suppress(OSError, ValueError):
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    mask = os.umask(0o077)
    os.umask(mask)
    return mask


def temp_beside(path: Path) -> Path:
    """A new, empty temporary file beside ``path`` (``.tmp-NAME-XXXXXXXX``, created exclusively, so no
    file of anyone else's is written over), with ``path``'s permissions when ``path`` exists, else those
    the umask gives a new file. The caller writes it and renames it onto ``path``, or removes it."""
    path = Path(path)
    fd, name = tempfile.mkstemp(prefix=f".tmp-{path.name}-", dir=path.parent)
    try:
        try:
            os.chmod(fd, stat.S_IMODE(os.stat(path).st_mode))
        except FileNotFoundError:
            os.chmod(fd, 0o666 & ~_umask())
    except BaseException:
        os.close(fd)
        with contextlib.suppress(OSError):
            os.unlink(name)
        raise
    os.close(fd)
    return Path(name)


@contextlib.contextmanager
def atomic_write(path: Path, mode: str = "w", **open_kw):
    """A file handle on a fresh temporary file beside ``path`` (:func:`temp_beside`), renamed onto
    ``path`` when the block ends without error.

    Readers never see half a file; a failed write (a full disk) removes the temporary file and leaves
    ``path`` as it was; no file of anyone else's is written over, and ``path`` keeps its permissions.
    ``mode="wb"`` for bytes; with mode ``None`` the block gets the temporary path itself (for writers
    that take a file name, such as ``torch.save``).
    """
    path = Path(path)
    tmp = temp_beside(path)
    try:
        if mode is None:
            yield tmp
        else:
            with open(tmp, mode, **open_kw) as fh:
                yield fh
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def atomic_write_text(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename, so readers never see half a file."""
    with atomic_write(path, encoding="utf-8") as fh:
        fh.write(text)


def _h5_os_error(exc: Exception, path: Path) -> OSError:
    """The OSError behind an HDF5 write failure (HDF5 reports a full disk as ``errno = 28, error message = ...``)."""
    text = str(exc)
    m = re.search(r"errno = (\d+)", text)
    code = int(m.group(1)) if m else (getattr(exc, "errno", None) or _errno.EIO)
    m = re.search(r"error message = '([^']*)'", text)
    return OSError(code, m.group(1) if m else os.strerror(code), str(path))


@contextlib.contextmanager
def h5_writing(tmp: Path):
    """An HDF5 file created at ``tmp`` for writing; yields the open file.

    A failed write (a full disk, a file size limit, a folder gone) ends as one OSError naming the file,
    not as h5py's RuntimeError from ``close``, and the half-written temp file is removed. The caller
    renames ``tmp`` into place afterwards, so the final path never holds half a file.
    """
    import h5py

    tmp = Path(tmp)
    try:
        f = h5py.File(tmp, "w")
    except (OSError, RuntimeError) as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise _h5_os_error(exc, tmp) from None
    try:
        yield f
    except BaseException as exc:
        with contextlib.suppress(Exception):
            f.close()
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(exc, OSError) or (isinstance(exc, RuntimeError) and "errno" in str(exc)):
            raise _h5_os_error(exc, tmp) from None
        raise
    try:
        f.close()
    except (OSError, RuntimeError) as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise _h5_os_error(exc, tmp) from None


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _read_pid(fd: int) -> int:
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        return int(os.read(fd, 32).decode("ascii", "replace").strip() or 0)
    except (OSError, ValueError):
        return 0


@contextlib.contextmanager
def build_lock(path: Path):
    """Hold an exclusive lock file for a build output; refuse if another live process holds it.

    The lock is an ``flock`` on ``path`` (taken from the first byte: the file is created and locked in
    one step, so two builds into a new folder cannot both get it), and the file holds the owner's pid
    for the message. The kernel drops the lock when its process dies, so ``kill -9`` then rerun works;
    a file that names a live process that holds no lock (written by an older sixdtg) is still refused.
    """
    import fcntl

    path = Path(path)
    while True:
        try:
            fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o644)
        except OSError as exc:
            raise InputError(
                f"{path.parent}: cannot create the lock file {path.name} ({exc.strerror or exc})"
            ) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            pid = _read_pid(fd)
            os.close(fd)
            who = f" (pid {pid})" if pid else ""
            raise InputError(
                f"{path.parent}: another build{who} is writing here; wait for it or remove {path.name} if it is gone"
            ) from None
        try:
            same = os.fstat(fd).st_ino == os.stat(path).st_ino
        except FileNotFoundError:
            same = False
        if not same:  # the holder removed the file as we locked it: lock the new one
            os.close(fd)
            continue
        pid = _read_pid(fd)
        if pid and pid != os.getpid() and _pid_alive(pid):
            os.close(fd)
            raise InputError(
                f"{path.parent}: another build (pid {pid}) is writing here; wait for it or remove {path.name} if it is gone"
            )
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, str(os.getpid()).encode())
        break
    try:
        yield
    finally:
        try:
            path.unlink(missing_ok=True)
        finally:
            os.close(fd)


def _inside(a: Path, b: Path) -> bool:
    """``a`` is ``b`` or lies inside it (both resolved)."""
    return a == b or b in a.parents


def check_output(out: Path, *, own: tuple, inputs: dict | None = None, marker=None, what: str = "output") -> None:
    """Refuse an output folder that is one of the stage's inputs, lies inside one or holds one, or that
    holds anything the stage did not write.

    own : names of the entries the stage writes at the top of ``out`` (its own store); temporary names
        ``.tmp-*`` and ``*.tmp`` of those are its own too.
    inputs : ``{description: path}`` of what the stage reads.
    marker : ``(file name, check)``: when the file exists, ``check(path)`` says whether it is this
        stage's own (else the folder is someone else's).
    """
    out = Path(out)
    ro = out.resolve()
    for name, inp in (inputs or {}).items():
        if inp is None:
            continue
        ri = Path(inp).resolve()
        if _inside(ro, ri):
            raise InputError(
                f"{out}: the {what} folder is the {name} {inp} or lies inside it; a stage never writes "
                f"into its own input; choose another --out"
            )
        if _inside(ri, ro):
            raise InputError(
                f"{out}: the {what} folder holds the {name} {inp}; a stage never writes over its own "
                f"input; choose another --out"
            )
    if not out.exists() and not out.is_symlink():
        return
    if not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder; choose another --out")
    try:
        entries = sorted(os.listdir(out))
    except OSError as exc:
        raise InputError(f"{out}: cannot list the {what} folder ({exc.strerror or exc})") from None
    if marker is not None and marker[0] in entries and not marker[1](out / marker[0]):
        raise InputError(
            f"{out}: {marker[0]} there was not written by this stage of sixdtg; refusing to write into "
            f"this folder; choose a new or empty --out"
        )
    own = set(own)
    foreign = [
        e for e in entries if e not in own and not e.startswith(".tmp-") and not (e.endswith(".tmp") and e[:-4] in own)
    ]
    if foreign:
        shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
        raise InputError(
            f"{out}: the {what} folder holds entries this stage did not write ({shown}); refusing to "
            f"touch them; choose a new or empty --out"
        )


def read_json(path: Path, what: str):
    """The JSON value in ``path``; an unreadable or malformed file raises InputError naming it and ``what``."""
    import json

    path = Path(path)
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: cannot read the {what} ({exc})") from None
