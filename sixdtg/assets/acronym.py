"""ACRONYM/AGD folders and grasp files as SourceObjects: file-name rules, directory scan, splits, loading.

This module owns the ACRONYM/AGD data layout: file names ``<Category>_<id>_<scale>.h5``, the folder
layout (``grasps/``, ``meshes/``, ``splits/``), which grasps are kept (simulation successes), how AGD
``grasps/good_<name>`` sets become 6DTG task sets (via :func:`sixdtg.vocab.agd_task_map`) and the AGD
train/test split files. The HDF5 keys and the checked reading of a grasp file are in
:mod:`sixdtg.assets.acronym_h5`, the mesh loader in :mod:`sixdtg.assets.meshes`, our writer in
:mod:`sixdtg.assets.acronym_writer`. See ``docs/acronym.md``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import h5py
import numpy as np
import trimesh

from sixdtg.assets.acronym_h5 import (
    K_ADJUST,
    K_FACE_PARTS,
    K_SCALE,
    K_TRANSFORMS,
    OBJECT_FLOATS,
    REQUIRED_KEYS,
    GraspFile,
    GraspRows,
    open_grasp_file,
    read_grasp_rows,
    read_part_labels,
)
from sixdtg.assets.meshes import ScaleError, check_mesh_file, load_scaled_mesh
from sixdtg.assets.source import SourceObject
from sixdtg.errors import InputError
from sixdtg.vocab import agd_task_map, vocabulary

MAX_SPLIT_FILE_BYTES = 16 * 2**20
MATCH_ATOL = 1e-9
"""Tolerance for matching a ``good_*`` row to a grasp row when the bytes differ (AGD rows are exact)."""


class UnknownCategoryError(InputError):
    """The file's ACRONYM category has no 6DTG category (e.g. ``Table``)."""


# --------------------------------------------------------------------------------------------- names


def parse_grasp_filename(name) -> tuple[str, str, float]:
    """``"<Category>_<id>_<scale>.h5"`` (name or path) -> ``(acronym_category, shapenet_id, scale)``.

    The scale is parsed at the full precision written in the name (``object/scale`` is rounded).
    Raises InputError when the name does not follow the pattern or the scale is not a positive number.
    """
    p = Path(str(name))
    stem = p.name[:-3] if p.name.endswith(".h5") else p.name
    parts = stem.rsplit("_", 2)
    if len(parts) != 3 or not all(parts):
        raise InputError(f"{name}: file name does not follow <Category>_<id>_<scale>.h5")
    cat, sid, s = parts
    try:
        scale = float(s)
    except ValueError:
        raise ScaleError(f"{name}: file name scale {s!r} is not a number; expected a positive finite number") from None
    if not np.isfinite(scale) or scale <= 0:
        raise ScaleError(f"{name}: file name scale {s!r} is not a positive finite number")
    return cat, sid, scale


def _category_of(acronym_category: str, label) -> str:
    names = agd_task_map()["acronym_category_names"]
    if acronym_category in names:
        return names[acronym_category]
    if acronym_category in vocabulary().categories:
        return acronym_category
    raise UnknownCategoryError(
        f"{label}: ACRONYM category {acronym_category!r} has no 6DTG category (known: {', '.join(sorted(names))})"
    )


# ---------------------------------------------------------------------------------------- directories


def folder_layout(root) -> tuple[Path, Path]:
    """``(grasp folder, data root)``: ``root`` holds ``grasps/``, or ``root`` is the grasp folder itself.

    The data root is the mesh root (``object/file`` is relative to it) and holds ``splits/``.
    """
    root = Path(root)
    if (root / "grasps").is_dir():
        return root / "grasps", root
    return root, root.parent


def scan_acronym_dir(root) -> list[tuple[Path, str | None]]:
    """Sorted ``(h5_path, acronym_category)`` for every ``*.h5`` in ``root/grasps`` (or ``root``).

    The category is None where the file name does not follow ``<Category>_<id>_<scale>.h5``.
    """
    root = Path(root)
    gdir, _ = folder_layout(root)
    if not gdir.is_dir():
        raise InputError(f"{root}: not a folder of ACRONYM grasp files")
    out = []
    for p in sorted(gdir.glob("*.h5")):
        try:
            cat = parse_grasp_filename(p.name)[0]
        except ScaleError:  # the name has its three parts: the category is known, the scale is refused later
            cat = p.name[:-3].rsplit("_", 2)[0]
        except InputError:
            cat = None
        out.append((p, cat))
    return out


def preflight_file(h5_path, mesh_root) -> None:
    """The cheap checks of one grasp file, run on every file before a build writes anything.

    The name's scale, that it is a readable HDF5 file of this layout with the required keys, and that
    ``object/file`` names a regular file inside ``mesh_root``. The mesh itself is parsed by the build.
    """
    h5_path = Path(h5_path)
    label = str(h5_path)
    parse_grasp_filename(h5_path.name)
    with open_grasp_file(h5_path, label) as g:
        g.require(REQUIRED_KEYS)
        rel, mesh_file = g.mesh_path(mesh_root)
    check_mesh_file(mesh_file, Path(mesh_root), rel, label)


def read_agd_splits(root) -> tuple[dict[str, str], list[dict]]:
    """AGD's split lists: ``(split_of, conflicts)``.

    Reads every ``root/splits/*.json`` (``{"train": [names], "test": [names]}``; the per-category files
    such as ``Knife.json`` or ``mug.json`` and the cross-category ``test.json``). ``split_of`` maps a
    file stem to ``"train"`` or ``"test"``. A file listed as test anywhere is test: ``conflicts`` lists
    the files that some list calls train and another test. Missing folder -> ``({}, [])``.
    """
    sdir = Path(root) / "splits"
    if not sdir.is_dir():
        return {}, []
    seen: dict[str, dict[str, list[str]]] = {}
    for p in sorted(sdir.glob("*.json"), key=lambda q: q.name.lower()):
        if p.stat().st_size > MAX_SPLIT_FILE_BYTES:
            raise InputError(f"{p}: split file is larger than {MAX_SPLIT_FILE_BYTES} bytes")
        try:
            data = json.loads(p.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise InputError(f"{p}: cannot read split file: {exc}") from None
        if not isinstance(data, dict):
            raise InputError(f'{p}: expected an object {{"train": [...], "test": [...]}}')
        for split, names in data.items():
            if split not in ("train", "test"):
                raise InputError(f"{p}: key {split!r} is not 'train' or 'test'")
            if not isinstance(names, list) or not all(isinstance(x, str) for x in names):
                raise InputError(f"{p}: {split!r} must be a list of grasp file names")
            for x in names:
                if "/" in x or "\\" in x:
                    raise InputError(f"{p}: {split!r} entry {x!r} is not a plain file name")
                stem = x[:-3] if x.endswith(".h5") else x
                seen.setdefault(stem, {}).setdefault(split, []).append(p.name)
    split_of, conflicts = {}, []
    for stem, by in sorted(seen.items()):
        split_of[stem] = "test" if "test" in by else "train"
        if len(by) > 1:
            conflicts.append({"asset_id": stem, **{k: sorted(v) for k, v in by.items()}})
    return split_of, conflicts


# ------------------------------------------------------------------------------------------ matching


def _row_keys(A: np.ndarray) -> np.ndarray:
    """One hashable/sortable void value per (4,4) float64 row; -0.0 and 0.0 map to the same key."""
    flat = np.ascontiguousarray(A.reshape(len(A), 16) + 0.0, dtype=np.float64)
    return flat.view(np.dtype((np.void, 16 * 8))).ravel()


def _match_rows(good: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """(K,) int64: row of ``ref`` (N,4,4) equal to each ``good`` row (first such row), -1 where none.

    Exact byte matching (vectorised through np.unique); rows left over are compared with a
    ``MATCH_ATOL`` max-abs tolerance.
    """
    n, k = len(ref), len(good)
    out = np.full(k, -1, np.int64)
    if n == 0 or k == 0:
        return out
    keys, inv = np.unique(np.concatenate([_row_keys(ref), _row_keys(good)]), return_inverse=True)
    inv = inv.ravel()
    first = np.full(len(keys), -1, np.int64)
    first[inv[:n][::-1]] = np.arange(n)[::-1]
    out[:] = first[inv[n:]]
    miss = np.flatnonzero(out < 0)
    if miss.size:
        R = ref.reshape(n, 16)
        G = good.reshape(k, 16)
        step = max(1, 4_000_000 // (16 * n))
        for s in range(0, miss.size, step):
            idx = miss[s : s + step]
            d = np.abs(G[idx][:, None, :] - R[None]).max(-1)
            j = d.argmin(1)
            ok = d[np.arange(len(idx)), j] <= MATCH_ATOL
            out[idx[ok]] = j[ok]
    return out


def _match_set(G: np.ndarray, rows: GraspRows, pos_of_row: np.ndarray) -> tuple[np.ndarray, dict | None, int]:
    """``(positions among the kept grasps of the matched rows, unmatched detail or None, duplicates)``.

    AGD good_* rows are rows of transforms_adjust; row i there is the adjusted version of transforms[i],
    so the row index carries the label whichever array the grasps come from.
    """
    ref_row = _match_rows(G, rows.reference)
    pos = np.where(ref_row >= 0, pos_of_row[np.maximum(ref_row, 0)], -1)
    ok = pos >= 0
    detail = None
    if int((~ok).sum()):
        detail = {"failed_row": int(((ref_row >= 0) & ~ok).sum()), "no_row": int((ref_row < 0).sum())}
    n_dup = int(ok.sum()) - len(np.unique(pos[ok]))
    return pos[ok], detail, n_dup


def _read_task_sets(g: GraspFile, cat: str, rows: GraspRows, kept: np.ndarray) -> tuple[dict, dict]:
    """``(task_sets, metadata)`` from the ``grasps/good_*`` sets that the AGD task map maps for ``cat``.

    ``kept`` are the rows kept as grasps. The metadata: ``task_set_sources``, ``task_set_rows``,
    ``unmatched_task_grasps``, ``ignored_sets``, ``missing_sets``, ``other_grasp_sets`` and, when not
    empty, ``unmatched_detail`` and ``duplicate_task_grasps``.
    """
    pos_of_row = np.full(rows.n, -1, np.int64)
    pos_of_row[kept] = np.arange(len(kept))
    tmap = agd_task_map()
    set_map = tmap["sets"].get(cat, {})
    ignored_names = set(tmap.get("ignored_sets", {}).get(cat, []))
    task_idx: dict[str, list[np.ndarray]] = {}
    sources: dict[str, list[str]] = {}
    n_rows: dict[str, int] = {}
    unmatched: dict[str, int] = {}
    ignored: dict[str, int] = {}
    other: dict[str, list] = {}
    detail: dict[str, dict] = {}
    duplicates: dict[str, int] = {}
    group = g.node("grasps")
    set_names = sorted(group.keys()) if isinstance(group, h5py.Group) else []
    for sname in set_names:
        key = f"grasps/{sname}"
        if key in (K_TRANSFORMS, K_ADJUST):
            continue
        if not sname.startswith("good_"):
            obj = g.node(key)
            if isinstance(obj, h5py.Dataset):
                other[sname] = list(obj.shape)
            continue
        ds = g.grasp_set(key)
        if sname in ignored_names or sname not in set_map:
            ignored[sname] = int(ds.shape[0]) if ds.size else 0
            continue
        G = g.grasp_set_rows(key, ds)
        task = set_map[sname]
        pos, miss, n_dup = _match_set(G, rows, pos_of_row)
        task_idx.setdefault(task, []).append(pos)
        n_rows[task] = n_rows.get(task, 0) + len(G)
        sources.setdefault(task, []).append(sname)
        unmatched[task] = unmatched.get(task, 0) + (len(G) - len(pos))
        if miss is not None:
            detail[sname] = miss
        if n_dup:
            duplicates[task] = duplicates.get(task, 0) + n_dup
    task_sets = {t: np.unique(np.concatenate(v)).astype(np.int64) for t, v in task_idx.items()}
    meta = {
        "task_set_sources": sources,
        "task_set_rows": n_rows,
        "unmatched_task_grasps": unmatched,
        "ignored_sets": ignored,
        "missing_sets": sorted(s for s in set_map if s not in set_names),
        "other_grasp_sets": other,
    }
    if detail:
        meta["unmatched_detail"] = detail
    if duplicates:
        meta["duplicate_task_grasps"] = duplicates
    return task_sets, meta


# ------------------------------------------------------------------------------------------- loading


def load_acronym_file(
    h5_path, mesh_root=None, *, use_adjusted: bool = True, split: str | None = None, category: str | None = None
) -> SourceObject:
    """Read one ACRONYM/AGD grasp file and its mesh as a :class:`SourceObject`.

    h5_path : ``<Category>_<id>_<scale>.h5``; mesh_root : folder that ``object/file`` is relative to
    (default: the parent of the file's ``grasps/`` folder). ``use_adjusted`` takes the grasps from
    ``grasps/transforms_adjust`` when present (AGD), else ``grasps/transforms``. ``split`` is stored in
    the metadata when given. ``category`` (ACRONYM or 6DTG name) is needed only when the file name does
    not follow the ACRONYM pattern.

    Keeps the rows with ``object_in_gripper == 1``; AGD ``good_<name>`` sets become task sets through
    :func:`sixdtg.vocab.agd_task_map`. Raises InputError (UnknownCategoryError for e.g. ``Table``).
    """
    return _load_file(Path(h5_path), mesh_root, use_adjusted=use_adjusted, split=split, category=category)


def _name_parts(h5_path: Path, category: str | None) -> tuple[str, str, float | None]:
    """``(acronym category, shapenet id, scale or None)`` from the file name, or from ``category``."""
    try:
        return parse_grasp_filename(h5_path.name)
    except ScaleError:
        raise
    except InputError:
        if category is None:
            raise InputError(
                f"{h5_path}: file name does not follow <Category>_<id>_<scale>.h5; pass category= to read it"
            ) from None
        return category, h5_path.stem, None


def _load_file(
    h5_path: Path, mesh_root, *, use_adjusted=True, split=None, category=None, mesh_cache: dict | None = None
) -> SourceObject:
    label = str(h5_path)
    acr_cat, shapenet_id, name_scale = _name_parts(h5_path, category)
    cat = _category_of(acr_cat, label)
    mesh_root = Path(mesh_root) if mesh_root is not None else h5_path.resolve().parent.parent
    with open_grasp_file(h5_path, label) as g:
        g.require(REQUIRED_KEYS + ((K_SCALE,) if name_scale is None else ()))
        gtype = g.gripper_type()
        rel, mesh_file = g.mesh_path(mesh_root)
        file_scale = g.scalar(K_SCALE, required=name_scale is None, positive=True)
        rows = read_grasp_rows(g, use_adjusted)
        kept = np.flatnonzero(rows.success).astype(np.int64)
        task_sets, set_meta = _read_task_sets(g, cat, rows, kept)
        face_parts, part_names = read_part_labels(g)
        props = {k: g.scalar(f"object/{k}", required=False) for k in OBJECT_FLOATS}
        com = g.vector("object/com", (3,))
    scale = name_scale if name_scale is not None else file_scale
    mesh = load_scaled_mesh(mesh_file, rel, label, scale, mesh_root, mesh_cache)
    if face_parts is not None and len(face_parts) != len(mesh.faces):
        raise InputError(
            f"{label}: /{K_FACE_PARTS} has {len(face_parts)} entries but the mesh {rel!r} has {len(mesh.faces)} faces"
        )
    metadata = {
        "source": "acronym",
        "acronym_category": acr_cat,
        "shapenet_id": shapenet_id,
        "scale": float(scale),
        "file_scale": file_scale,
        "mass": props["mass"],
        "com": None if com is None else [float(c) for c in com],
        "friction": props["friction"],
        "density": props["density"],
        "volume": props["volume"],
        "mesh_file": rel,
        "grasp_file": h5_path.name,
        "n_rows": int(rows.n),
        "n_success": int(len(kept)),
        "gripper_type": gtype,
        "grasps_from": rows.used_key,
        "task_sets_matched_on": rows.reference_key,
        **set_meta,
    }
    if split is not None:
        metadata["split"] = split
    quality = rows.quality[kept] if rows.quality is not None else np.ones(len(kept))
    return SourceObject(
        asset_id=h5_path.stem,
        category=cat,
        mesh=mesh,
        grasps=np.ascontiguousarray(rows.used[kept]),
        grasp_index=kept,
        quality=np.ascontiguousarray(quality, dtype=np.float64),
        widths=None if rows.width is None else np.ascontiguousarray(rows.width[kept]),
        task_sets=task_sets,
        face_parts=face_parts,
        part_names=part_names,
        metadata=metadata,
    )


# ------------------------------------------------------------------------------------ whole folders


def _wanted_categories(categories) -> set[str] | None:
    """The 6DTG categories of ``categories`` (6DTG or ACRONYM names), None for all."""
    if categories is None:
        return None
    names = agd_task_map()["acronym_category_names"]
    wanted = set()
    for c in categories:
        if c in names:
            wanted.add(names[c])
        else:
            vocabulary().category_id(c)
            wanted.add(c)
    return wanted


def _add(counts: dict, key, k: int = 1) -> None:
    counts[key] = counts.get(key, 0) + k


def _folder_counts(objects: list[SourceObject]) -> dict:
    """The per-category counts of a folder report (see :func:`load_acronym_dir`)."""
    per_cat: dict[str, int] = {}
    task_grasps: dict[str, dict[str, int]] = {}
    unmatched: dict[str, dict[str, int]] = {}
    ignored: dict[str, dict[str, int]] = {}
    without: dict[str, int] = {}
    splits = {"train": 0, "test": 0, "unknown": 0}
    for o in objects:
        _add(per_cat, o.category)
        if not o.task_sets:
            _add(without, o.category)
        tg = task_grasps.setdefault(o.category, {})
        um = unmatched.setdefault(o.category, {})
        for t, idx in o.task_sets.items():
            _add(tg, t, len(idx))
        for t, k in o.metadata["unmatched_task_grasps"].items():
            _add(um, t, k)
        for s, k in o.metadata["ignored_sets"].items():
            _add(ignored.setdefault(o.category, {}), s, k)
        _add(splits, o.metadata["split"])
    return {
        "objects_per_category": per_cat,
        "task_grasps": task_grasps,
        "unmatched_task_grasps": unmatched,
        "without_task_sets": without,
        "ignored_sets": ignored,
        "splits": splits,
    }


def load_acronym_dir(
    root, *, categories=None, progress: bool = False, use_adjusted: bool = True, on_error: str = "raise"
) -> tuple[list[SourceObject], dict]:
    """Load every grasp file of an ACRONYM/AGD folder (``root/grasps``, ``root/meshes``, ``root/splits``).

    categories : iterable of 6DTG or ACRONYM category names to keep (default all 6DTG categories).
    on_error : ``"raise"`` (default) or ``"skip"``: a file failing validation is listed in the report.
    Returns ``(objects, report)``; objects are in file-name order, each with ``metadata["split"]`` in
    ``train``/``test``/``unknown``. The report holds ``n_files``, ``n_loaded``, ``skipped``
    (``[{"file", "reason"}]``: unknown categories such as the Table, bad names, failed files),
    ``filtered`` (files of unrequested categories), ``objects_per_category``,
    ``task_grasps``/``unmatched_task_grasps`` (category -> task -> count), ``without_task_sets``
    (category -> objects whose file has no mapped ``good_*`` set: plain ACRONYM files, stable grasps
    only), ``ignored_sets``
    (category -> set -> rows), ``splits`` (counts), ``split_conflicts`` and ``seconds``.
    """
    if on_error not in ("raise", "skip"):
        raise InputError(f"on_error must be 'raise' or 'skip', got {on_error!r}")
    t0 = time.perf_counter()
    root = Path(root)
    files = scan_acronym_dir(root)
    _, mesh_root = folder_layout(root)
    split_of, conflicts = read_agd_splits(mesh_root)
    wanted = _wanted_categories(categories)
    it = files
    if progress:
        from tqdm import tqdm

        it = tqdm(files, desc="ACRONYM files", unit="file")
    objects, skipped, filtered = [], [], 0
    cache: dict = {}
    for path, acr in it:
        if acr is None:
            skipped.append({"file": path.name, "reason": "file name does not follow <Category>_<id>_<scale>.h5"})
            continue
        try:
            cat = _category_of(acr, path.name)
        except UnknownCategoryError:
            skipped.append({"file": path.name, "reason": f"unknown category {acr!r} (no 6DTG category)"})
            continue
        if wanted is not None and cat not in wanted:
            filtered += 1
            continue
        try:
            obj = _load_file(
                path, mesh_root, use_adjusted=use_adjusted, split=split_of.get(path.stem, "unknown"), mesh_cache=cache
            )
        except InputError as exc:
            if on_error == "raise":
                raise
            skipped.append({"file": path.name, "reason": str(exc)})
            continue
        objects.append(obj)
    loaded = {o.asset_id for o in objects}
    return objects, {
        "root": str(root),
        "n_files": len(files),
        "n_loaded": len(objects),
        "skipped": skipped,
        "filtered": filtered,
        **_folder_counts(objects),
        "split_conflicts": [c for c in conflicts if c["asset_id"] in loaded],
        "split_entries_without_file": sorted(set(split_of) - {p.stem for p, _ in files}),
        "seconds": round(time.perf_counter() - t0, 3),
    }


def load_table_mesh(root) -> trimesh.Trimesh | None:
    """The scaled mesh of the folder's ``Table_*.h5`` grasp file (first in name order), or None."""
    root = Path(root)
    tables = [p for p, c in scan_acronym_dir(root) if c == "Table"]
    if not tables:
        return None
    path = tables[0]
    label = str(path)
    _, _, name_scale = parse_grasp_filename(path.name)
    _, mesh_root = folder_layout(root)
    with open_grasp_file(path, label) as g:
        rel, mesh_file = g.mesh_path(mesh_root)
    return load_scaled_mesh(mesh_file, rel, label, name_scale, mesh_root)
