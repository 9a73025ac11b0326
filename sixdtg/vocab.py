"""The task and category vocabulary, loaded from the curated files in ``annotations/``.

Nothing else in the package spells a task or category name as a literal: code asks this module.
Ids are stable (the order of ``annotations/vocabulary.json``) and a task bit mask uses bit ``id``.
"""

from __future__ import annotations

import csv
import functools
import json
from dataclasses import dataclass
from pathlib import Path

from sixdtg.errors import InputError
from sixdtg.package_data import PACKAGE, data_dir


def annotations_dir() -> Path:
    """Folder holding the curated annotation files.

    Installed wheels carry a copy as ``sixdtg/_annotations``; a source checkout (editable install)
    reads the top-level ``annotations/`` folder directly.
    """
    found = data_dir("annotations", marker="vocabulary.json")
    if found is None:
        raise InputError(f"annotations folder not found next to the sixdtg package ({PACKAGE})")
    return found


def _load_json(name: str) -> dict:
    path = annotations_dir() / name
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise InputError(f"{path}: cannot read annotation file: {exc}") from exc


@dataclass(frozen=True)
class Vocabulary:
    """Tasks and categories with stable integer ids."""

    tasks: tuple[str, ...]
    categories: tuple[str, ...]
    category_tasks: dict[str, tuple[str, ...]]
    lifted: tuple[str, ...] = ()
    """Categories placed on a lift cube in scenes."""

    def task_id(self, name: str) -> int:
        try:
            return self.tasks.index(name)
        except ValueError:
            raise InputError(f"unknown task {name!r}; valid tasks: {', '.join(self.tasks)}") from None

    def category_id(self, name: str) -> int:
        try:
            return self.categories.index(name)
        except ValueError:
            raise InputError(f"unknown category {name!r}; valid categories: {', '.join(self.categories)}") from None

    def tasks_of(self, category: str) -> tuple[str, ...]:
        self.category_id(category)
        return self.category_tasks[category]

    def task_mask(self, names) -> int:
        """Bit mask with bit ``task_id(n)`` set for every name."""
        m = 0
        for n in names:
            m |= task_bit(self.task_id(n))
        return m


def task_bit(task) -> int:
    """The bit of a task in a task mask: ``1 << id``; ``task`` is a task id or name."""
    return 1 << (vocabulary().task_id(task) if isinstance(task, str) else int(task))


def has_task(masks, task):
    """Whether each task mask carries ``task`` (an id or a name): a bool array like ``masks`` (or a bool
    for a Python int). The one spelling of ``mask & (1 << t) != 0`` in the package."""
    bit = task_bit(task)
    if isinstance(masks, int):
        return bool(masks & bit)
    import numpy as np

    return (np.asarray(masks) & bit) != 0


def count_task(masks, task) -> int:
    """How many of the task masks carry ``task``."""
    import numpy as np

    return int(np.count_nonzero(has_task(masks, task)))


@functools.cache
def vocabulary() -> Vocabulary:
    data = _load_json("vocabulary.json")
    tasks = sorted(data["tasks"], key=lambda t: t["id"])
    if [t["id"] for t in tasks] != list(range(len(tasks))):
        raise InputError("annotations/vocabulary.json: task ids must be 0..n-1")
    cats = sorted(data["categories"], key=lambda c: c["id"])
    if [c["id"] for c in cats] != list(range(len(cats))):
        raise InputError("annotations/vocabulary.json: category ids must be 0..n-1")
    names = tuple(t["name"] for t in tasks)
    ctasks = {}
    for c in cats:
        for t in c["tasks"]:
            if t not in names:
                raise InputError(f"annotations/vocabulary.json: category {c['name']} names unknown task {t}")
        ctasks[c["name"]] = tuple(c["tasks"])
    return Vocabulary(
        tasks=names,
        categories=tuple(c["name"] for c in cats),
        category_tasks=ctasks,
        lifted=tuple(c["name"] for c in cats if c.get("lift")),
    )


@functools.cache
def agd_task_map() -> dict:
    """``{"category_names": {AcronymName: category}, "sets": {category: {good_x: task}}, "ignored_sets": ...}``."""
    data = _load_json("agd_task_map.json")
    voc = vocabulary()
    for cat, sets in data["sets"].items():
        voc.category_id(cat)
        for t in sets.values():
            voc.task_id(t)
    return data


@functools.cache
def affordancenet_map() -> dict:
    data = _load_json("affordancenet_map.json")
    voc = vocabulary()
    affs = data["affordances"]
    for cat, m in data["categories"].items():
        voc.category_id(cat)
        for a, t in m.items():
            if a not in affs:
                raise InputError(f"annotations/affordancenet_map.json: {cat}: unknown affordance {a}")
            voc.task_id(t)
    return data


@functools.cache
def procedural_parts() -> dict:
    """``{category: {"parts": {part: task}, "precedence": [task, ...]}}``."""
    data = _load_json("procedural_parts.json")["categories"]
    voc = vocabulary()
    for cat, spec in data.items():
        allowed = voc.tasks_of(cat)
        for part, t in spec["parts"].items():
            if t not in allowed:
                raise InputError(f"annotations/procedural_parts.json: {cat}.{part} -> {t} is not a {cat} task")
        if sorted(spec["precedence"]) != sorted(set(spec["parts"].values())):
            raise InputError(f"annotations/procedural_parts.json: {cat}: precedence must list each part task once")
    return data


@dataclass(frozen=True)
class Verification:
    asset_id: str
    grasp_index: int
    task: str
    accept: bool
    note: str = ""


def load_verification(path: Path | None = None) -> list[Verification]:
    """Read a verification list (``asset_id,grasp_index,task,decision,note``; ``#`` lines are comments)."""
    path = Path(path) if path is not None else annotations_dir() / "verification.csv"
    voc = vocabulary()
    rows = []
    try:
        lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    except OSError as exc:
        raise InputError(f"{path}: cannot read verification list: {exc}") from exc
    reader = csv.DictReader(lines)
    need = {"asset_id", "grasp_index", "task", "decision"}
    if reader.fieldnames is None or not need <= set(reader.fieldnames):
        raise InputError(f"{path}: header must contain {sorted(need)}, got {reader.fieldnames}")
    for i, r in enumerate(reader, start=2):
        dec = (r["decision"] or "").strip().lower()
        if dec not in ("accept", "reject"):
            raise InputError(f"{path}: row {i}: decision is {r['decision']!r}, expected accept or reject")
        try:
            gi = int(r["grasp_index"])
        except (TypeError, ValueError):
            raise InputError(f"{path}: row {i}: grasp_index {r['grasp_index']!r} is not an integer") from None
        task = (r["task"] or "").strip()
        voc.task_id(task)
        rows.append(Verification(r["asset_id"].strip(), gi, task, dec == "accept", (r.get("note") or "").strip()))
    return rows
