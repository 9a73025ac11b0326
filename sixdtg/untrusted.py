"""Checked access to an untrusted HDF5 file: the one untrusted-HDF5 reader of the package. Submission
files (:mod:`sixdtg.benchmark.submission`) and ACRONYM grasp files (:mod:`sixdtg.assets.acronym_h5`) are
opened and read through it.

Every check happens before the data it guards is read, and each refusal has its own error code
(``docs/benchmark.md``):

* the path is checked with ``os.stat`` before it is opened: a FIFO, a device or a folder is refused
  (E004) and never opened, so it cannot hang the reader;
* root members that are external links (E005) or soft links (E006) are refused, never followed;
* datasets whose data lives in other files (external raw storage, E007), virtual datasets (E008) and
  datasets with a filter outside a short list of HDF5's built-in ones, or one not available (E009),
  are refused before any of their data is read;
* a dataset whose chunks cannot be decoded (a corrupt gzip chunk, a truncated file) is a clean E022;
* root attributes must be scalars (E002 otherwise, with what was found), valid UTF-8, and at most
  :data:`MAX_ATTR_BYTES` (E025); their values are never echoed when they are too long.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import h5py
import numpy as np

from sixdtg.problems import Problem, ValidationError

MAX_ATTR_BYTES = 4096
"""Largest root attribute read (``method`` names, hashes and split names are far shorter)."""
MAX_ROOT_MEMBERS = 64
"""Most members the root group may hold (the formats use at most five)."""
MAX_ID_BYTES = 128
"""Longest triplet id (``s000000-v0-o0-<task>`` is about 20 bytes)."""
ALLOWED_FILTERS = {
    h5py.h5z.FILTER_DEFLATE: "gzip",
    h5py.h5z.FILTER_SHUFFLE: "shuffle",
    h5py.h5z.FILTER_FLETCHER32: "fletcher32",
    h5py.h5z.FILTER_SCALEOFFSET: "scaleoffset",
    h5py.h5z.FILTER_NBIT: "nbit",
    32000: "lzf",
}
"""Filters a dataset may use: built into HDF5 or h5py, so none loads a plugin."""

CODES = {
    "E004": "not a regular file (FIFO, device or folder); refused before it is opened",
    "E005": "external link to another file; refused, never followed",
    "E006": "soft link; refused, never followed",
    "E007": "dataset stores its data in external files; refused",
    "E008": "virtual dataset; refused",
    "E009": "dataset uses a filter that is not one of HDF5's built-in ones (gzip, shuffle, fletcher32, scaleoffset, nbit, lzf)",
    "E022": "dataset data cannot be decoded (corrupt or truncated chunk)",
    "E025": "root attribute larger than the limit, or the file holds more attribute data than the limit allows",
}
"""Codes of the untrusted-file checks, shared by both readers."""


def check_path(path: Path, max_bytes: int) -> int:
    """The file's size, after refusing a missing path (E001), a non-regular file (E004) or a file over
    ``max_bytes`` (E003). Nothing is opened."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ValidationError(path, [Problem("E001", "file not found")]) from None
    except OSError as exc:
        raise ValidationError(path, [Problem("E001", f"cannot stat the file ({exc.strerror or exc})")]) from None
    if not stat.S_ISREG(st.st_mode):
        kind = (
            "a FIFO"
            if stat.S_ISFIFO(st.st_mode)
            else "a folder"
            if stat.S_ISDIR(st.st_mode)
            else "a device"
            if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(st.st_mode)
            else "a socket"
            if stat.S_ISSOCK(st.st_mode)
            else "not a regular file"
        )
        raise ValidationError(path, [Problem("E004", f"is {kind}, expected a regular file")])
    if st.st_size > max_bytes:
        raise ValidationError(path, [Problem("E003", f"file is {st.st_size} bytes, the limit is {max_bytes}")])
    return st.st_size


def open_file(path: Path, max_bytes: int) -> tuple[h5py.File, int]:
    """``(open file, size)`` after :func:`check_path`; a file that is not HDF5 is E001."""
    size = check_path(path, max_bytes)
    try:
        return h5py.File(path, "r"), size
    except Exception as exc:  # h5py raises OSError, and others for some damaged headers
        raise ValidationError(path, [Problem("E001", f"not an HDF5 file ({type(exc).__name__}: {exc})")]) from None


def root_members(f: h5py.File, problems: list) -> dict:
    """``{name: h5py object}`` of the root's hard-linked members; external and soft links are
    reported (E005, E006) and left out, unopened."""
    n = f.id.get_num_objs()
    if n > MAX_ROOT_MEMBERS:
        problems.append(Problem("E020", f"the root holds {n} members, the format has at most {MAX_ROOT_MEMBERS}"))
        return {}
    out = {}
    for name in f.keys():
        link = f.get(name, getlink=True)
        shown = name if len(name) <= 64 else name[:64] + "..."
        if isinstance(link, h5py.ExternalLink):
            problems.append(Problem("E005", f"/{shown} is an external link to another file; refused"))
        elif isinstance(link, h5py.SoftLink):
            problems.append(Problem("E006", f"/{shown} is a soft link; refused"))
        else:
            try:
                out[name] = f[name]
            except Exception as exc:  # noqa: BLE001 - a damaged object header
                problems.append(Problem("E020", f"/{shown} cannot be opened ({type(exc).__name__})"))
    return out


def storage_problem(name: str, d: h5py.Dataset) -> Problem | None:
    """Why a dataset's storage is refused (E007 external, E008 virtual, E009 filter), or None."""
    try:
        plist = d.id.get_create_plist()
        if plist.get_layout() == h5py.h5d.VIRTUAL or d.is_virtual:
            return Problem("E008", f"/{name} is a virtual dataset; refused")
        if plist.get_external_count() > 0:
            return Problem("E007", f"/{name} stores its data in external files; refused")
        for i in range(plist.get_nfilters()):
            code = plist.get_filter(i)[0]
            if code not in ALLOWED_FILTERS or not h5py.h5z.filter_avail(code):
                return Problem(
                    "E009",
                    f"/{name} uses filter {code}, which is not one of "
                    f"{', '.join(sorted(ALLOWED_FILTERS.values()))}; refused",
                )
    except Exception as exc:  # noqa: BLE001 - an unreadable creation property list
        return Problem("E022", f"/{name}: its storage layout cannot be read ({type(exc).__name__})")
    return None


def read_data(name: str, d: h5py.Dataset, problems: list):
    """The whole dataset, or None with an E022 problem when its chunks cannot be decoded."""
    try:
        return d[()]
    except Exception as exc:  # noqa: BLE001 - HDF5 reports corrupt chunks as OSError (and others)
        problems.append(Problem("E022", f"/{name} cannot be decoded ({type(exc).__name__}: {str(exc)[:200]})"))
        return None


def _slack_problem(size: int, datasets: dict, n_names: int) -> Problem | None:
    """E025 when the file's bytes that its datasets do not account for exceed what ``n_names``
    attributes may take (the bound on variable-length strings, read before their values), else None."""
    stored = 0
    for d in datasets.values():
        try:
            stored += int(d.id.get_storage_size())
        except Exception:  # noqa: BLE001
            pass
    slack = size - stored
    limit = MAX_ATTR_BYTES * n_names + (1 << 20)  # the attributes plus the file's own metadata
    if slack > limit:
        return Problem(
            "E025",
            f"the file holds {slack} bytes outside its datasets, more than its "
            f"attributes may take ({limit}); refused before reading them",
        )
    return None


def read_attrs(f: h5py.File, names, size: int, datasets: dict, problems: list) -> dict:
    """The root attributes ``names`` as Python scalars (str, int, float) or None when absent or refused.

    Sizes are checked before values are read: a fixed-size attribute by its storage size, and
    variable-length strings (whose storage size does not count their text) by the file's bytes that
    its datasets do not account for.
    """
    out = {k: None for k in names}
    present = [k for k in names if k in f.attrs]
    vlen = []
    for k in present:
        try:
            aid = f.attrs.get_id(k)
            shape, dt, nbytes = aid.shape, aid.dtype, aid.get_storage_size()
        except Exception as exc:  # noqa: BLE001
            problems.append(Problem("E002", f"attribute {k} cannot be read ({type(exc).__name__})"))
            continue
        if shape not in ((), None):
            problems.append(Problem("E002", f"attribute {k} is an array of shape {shape}, expected a single value"))
            continue
        if nbytes > MAX_ATTR_BYTES:
            problems.append(Problem("E025", f"attribute {k} is {nbytes} bytes, the limit is {MAX_ATTR_BYTES}"))
            continue
        if dt.kind == "O" or dt.kind not in "SUiuf":
            if h5py.check_string_dtype(dt) is None or h5py.check_string_dtype(dt).length is not None:
                problems.append(Problem("E002", f"attribute {k} has type {dt}, expected a string or a number"))
                continue
            vlen.append(k)
    if vlen:
        problem = _slack_problem(size, datasets, len(names))
        if problem is not None:
            problems.append(problem)
            return out
    for k in present:
        if any(p.message.startswith(f"attribute {k} ") for p in problems):
            continue
        try:
            v = f.attrs[k]
        except UnicodeDecodeError:
            problems.append(Problem("E002", f"attribute {k} is not valid UTF-8"))
            continue
        except Exception as exc:  # noqa: BLE001
            problems.append(Problem("E002", f"attribute {k} cannot be read ({type(exc).__name__})"))
            continue
        if isinstance(v, np.ndarray) and v.shape == ():
            v = v[()]
        if isinstance(v, (bytes, np.bytes_)):
            try:
                v = bytes(v).decode("utf-8")
            except UnicodeDecodeError:
                problems.append(Problem("E002", f"attribute {k} is not valid UTF-8"))
                continue
        if isinstance(v, np.generic):
            v = v.item()
        if isinstance(v, str):
            try:
                v.encode("utf-8")  # h5py decodes invalid UTF-8 to surrogates
            except UnicodeEncodeError:
                problems.append(Problem("E002", f"attribute {k} is not valid UTF-8"))
                continue
        if isinstance(v, str) and len(v.encode("utf-8", "surrogatepass")) > MAX_ATTR_BYTES:
            problems.append(
                Problem("E025", f"attribute {k} is {len(v)} characters, the limit is {MAX_ATTR_BYTES} bytes")
            )
            continue
        if not isinstance(v, (str, int, float)):
            problems.append(
                Problem("E002", f"attribute {k} has type {type(v).__name__}, expected a string or a number")
            )
            continue
        out[k] = v
    return out


def member(group: h5py.Group, name: str, where: str, problems: list):
    """The hard-linked member ``name`` of ``group``, or None: absent, or an external link (E005) or a soft
    link (E006), reported as ``/where`` in ``problems`` and never followed. The counterpart of
    :func:`root_members` for one member of any group (a grasp file's keys are nested)."""
    link = group.get(name, getlink=True)
    if link is None:
        return None
    if isinstance(link, h5py.ExternalLink):
        problems.append(Problem("E005", f"/{where} is an external link to another file; refused"))
        return None
    if isinstance(link, h5py.SoftLink):
        problems.append(Problem("E006", f"/{where} is a soft link; refused"))
        return None
    try:
        return group[name]
    except Exception as exc:  # noqa: BLE001 - a damaged object header
        problems.append(Problem("E020", f"/{where} cannot be opened ({type(exc).__name__})"))
        return None


def all_datasets(f: h5py.File) -> dict:
    """``{path: dataset}`` of every dataset reachable through hard links, each once (links are not
    followed): what :func:`read_attrs` needs to account for the bytes of a file with nested groups."""
    out: dict = {}

    def visit(name, obj):
        if isinstance(obj, h5py.Dataset):
            out[name] = obj

    try:
        f.visititems(visit)
    except Exception:  # noqa: BLE001 - a damaged group: what was found is counted, the rest is slack
        pass
    return out
