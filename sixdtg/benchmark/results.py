"""Result helpers both tracks share: the scorer version every result carries, the per-triplet rows'
labels and CSV, the one-stage per-grasp CSV, and writing a result file. The track names are
:data:`sixdtg.format.TRACKS`."""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path

from sixdtg import format as fmt
from sixdtg.dataset import Dataset
from sixdtg.errors import InputError
from sixdtg.fileio import atomic_write, atomic_write_text
from sixdtg.verdict import REASONS
from sixdtg.vocab import vocabulary

SCORER_VERSION = "2.1"
"""2.1: the one-stage track's physical metrics (physical SR@1 and SR@10, Task-AP: the top 50 grasps
judged by :mod:`sixdtg.verdict`) and the result's ``physical`` part; the pose metrics and the two-stage
track are scored as in 2.0. 2.0: two tracks; the strict tolerance; a triplet without predictions has no
precision (it was 0 in the per-triplet CSV); results and submissions key on the dataset's benchmark hash."""
PER_GRASP_FIELDS = ("id", "rank", "score", "verdict", "quality", "opening_m", "on_task")
"""The columns of the per-grasp CSV (``sixdtg score --per-grasp``); its header line marks a file as one."""


def label_rows(rows: list, ds: Dataset) -> None:
    """Replace each row's dataset index by its id, task, category and split; sort by id, so that results
    (bootstrap intervals included) do not depend on the order of the file."""
    ids = ds.ids
    voc = vocabulary()
    for r in rows:
        i = r.pop("index")
        r.update(
            id=ids[i],
            task=voc.tasks[int(ds.table["task"][i])],
            category=voc.categories[int(ds.table["category"][i])],
            split=fmt.SPLITS[int(ds.table["split"][i])],
        )
    rows.sort(key=lambda r: r["id"])


def write_csv(path, rows: list, fields: list) -> None:
    """One row per triplet; an undefined value (None: e.g. the precision of a triplet without
    predictions) is a blank cell, not 0."""
    with atomic_write(path, newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=fields)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r[k] is None else r[k]) for k in fields})


def write_result(result: dict, path) -> None:
    """Write a result dict as JSON (atomically; the folder is made when missing)."""
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(Path(path), json.dumps(result, indent=1))


def _cell(x: float) -> str:
    """A float cell: its shortest exact text (``repr``), blank when NaN."""
    return "" if math.isnan(x) else repr(float(x))


def write_per_grasp(path, grasps: list) -> None:
    """The per-grasp CSV (atomically): one row per judged grasp, :data:`PER_GRASP_FIELDS`: the triplet id,
    its rank (1 = the best score), score, verdict (``ok`` or the failure reason, :data:`sixdtg.verdict.REASONS`),
    quality (the smallest friction coefficient that holds; blank when none does), the widest free opening
    in metres (blank when none) and on_task (1 or 0; blank when no pair of contacts decides it).

    grasps : ``[(triplet id, record), ...]`` in the order to write, each record the arrays of
    :func:`sixdtg.benchmark.physical.grasp_records`."""
    with atomic_write(path, newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(PER_GRASP_FIELDS)
        for tid, g in grasps:
            for k in range(len(g["rank"])):
                on = int(g["on_task"][k])
                w.writerow(
                    [
                        tid,
                        int(g["rank"][k]),
                        repr(float(g["score"][k])),
                        REASONS[int(g["verdict"][k])],
                        _cell(g["quality"][k]),
                        _cell(g["opening"][k]),
                        "" if on < 0 else on,
                    ]
                )


def is_per_grasp_csv(path) -> bool:
    """Whether the regular file at ``path`` starts with the per-grasp CSV's header line (this toolkit wrote it)."""
    head = ",".join(PER_GRASP_FIELDS) + "\n"
    try:
        with open(path, "rb") as fh:
            return fh.read(len(head) + 1).replace(b"\r\n", b"\n").startswith(head.encode())
    except OSError:
        return False


def check_per_grasp_path(path, *, inputs: dict | None = None) -> Path:
    """Refuse a per-grasp CSV path before any scoring: a folder, a link, a FIFO or device, an existing file
    this toolkit did not write (it is never overwritten), one of the inputs or a path inside one, or a
    folder that is missing or not writable. Returns the path."""
    p = Path(path)
    if p.is_symlink():
        raise InputError(f"{p}: is a link; the per-grasp CSV is never written through one; choose another path")
    if p.exists():
        if not p.is_file():
            raise InputError(f"{p}: exists and is not a regular file; choose another path for --per-grasp")
        if not is_per_grasp_csv(p):
            raise InputError(
                f"{p}: exists and is not a per-grasp CSV written by 'sixdtg score --per-grasp'; refusing to "
                "overwrite it; choose a new file name"
            )
    for name, inp in (inputs or {}).items():
        ri, rp = Path(inp).resolve(), p.resolve()
        if rp == ri or ri in rp.parents:
            raise InputError(f"{p}: is the {name} {inp} or lies inside it; choose another path for --per-grasp")
    parent = p.parent
    if not parent.is_dir():
        raise InputError(f"{p}: the folder {parent} does not exist; create it first")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{p}: the folder {parent} is not writable")
    return p
