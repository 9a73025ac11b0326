"""Result helpers both tracks share: the scorer version every result carries, the per-triplet rows'
labels and CSV, and writing a result file. The track names are :data:`sixdtg.format.TRACKS`."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from sixdtg import format as fmt
from sixdtg.dataset import Dataset
from sixdtg.fileio import atomic_write, atomic_write_text
from sixdtg.vocab import vocabulary

SCORER_VERSION = "2.0"
"""2.0: two tracks; the strict tolerance; a triplet without predictions has no precision (it was 0 in
the per-triplet CSV); results and submissions key on the dataset's benchmark hash."""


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
