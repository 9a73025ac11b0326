"""Ground-truth exports of a finished dataset: ``sixdtg export DATASET --format graspnet|acronym``.

Two layouts, each in a folder of its own under the output folder (``docs/formats.md``, section
"Ground-truth exports"):

* :func:`export_graspnet`: ``OUT/graspnet/<view:06d>.npy``, one per view that has a triplet of the
  split: float32 (N, 17) GraspNet-1Billion rows (:func:`sixdtg.gripper.to_graspnet`) of every scene-level
  grasp of the view's target objects of that split, in the view's camera frame, with GraspNet's
  ``width`` = the grasp's pre-grasp opening, score 1.0 and object id = the object's index in the scene.
* :func:`export_acronym`: ``OUT/acronym/s<scene:06d>-o<k>.h5``, one ACRONYM-layout file
  (:func:`sixdtg.assets.acronym_writer.write_acronym_file`) per target (scene, object) of the split: its
  scene-level grasps as T_obj_gripper, with their openings, task masks and world poses as extra keys,
  and the object's mesh once per asset in ``OUT/acronym/meshes/<asset_id>.ply``.

Each folder gets an ``index.json`` (format name, version, the dataset's benchmark hash, one entry per
file). Everything is checked before anything is written: the dataset opens, the split is one of
:data:`sixdtg.format.SPLITS`, and the output folder is new, empty, or holds only earlier exports of
sixdtg (their ``index.json`` says so). A rerun over an earlier export of the same kind replaces the files
that export listed and removes those it no longer writes; nothing else in the folder is touched. Every
file is written through a temporary file and a rename; the index lists each file before it is written
(``complete`` false until the last file is in place), so an interrupted export is resumed by rerunning it.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sixdtg import detmath, fileio
from sixdtg import format as fmt
from sixdtg._version import __version__
from sixdtg.dataset import Dataset, open_dataset
from sixdtg.errors import InputError
from sixdtg.gripper import MAX_WIDTH, to_graspnet
from sixdtg.parallel import progress_bar
from sixdtg.store import StrPath

EXPORT_VERSION = 1
"""``format_version`` of both exports' ``index.json``."""
INDEX = "index.json"

EXTRA_OPENING = "grasps/opening"
"""ACRONYM export: (N,) float64 pre-grasp opening (m) between the finger pads' inner faces."""
EXTRA_TASK_MASK = fmt.GRASP_TASK_MASK
"""ACRONYM export: (N,) uint8 task bit mask of each grasp (bit = task id), as in an asset file."""
EXTRA_SCENE_POSE = "grasps/scene_pose"
"""ACRONYM export: (N, 4, 4) float64 T_world_gripper, the grasp as the scene stores it."""
EXTRA_CONTACT_WIDTH = "grasps/contact_width"
"""ACRONYM export: (N,) float64 contact widths with NaN for unknown ones, written instead of
``grasps/qualities/antipodal/width`` when some (not all) are unknown."""


@dataclass(frozen=True)
class Kind:
    """One export layout: its folder name under OUT, its index format name and its file names."""

    folder: str
    format: str
    pattern: re.Pattern

    def owns(self, rel: str) -> bool:
        """Whether ``rel`` (relative to the kind's folder) is a name this export writes."""
        return bool(self.pattern.fullmatch(rel))


GRASPNET = Kind("graspnet", "sixdtg-graspnet-export", re.compile(r"\d{6}\.npy"))
ACRONYM = Kind(
    "acronym", "sixdtg-acronym-export", re.compile(r"s\d{6}-o\d+\.h5|meshes/[A-Za-z0-9_-][A-Za-z0-9._-]*\.ply")
)
KINDS = (GRASPNET, ACRONYM)
_SAFE_ID = re.compile(r"[A-Za-z0-9_-][A-Za-z0-9._-]*")


# --- checks ------------------------------------------------------------------------------------------


def _open(dataset: Dataset | StrPath) -> Dataset:
    """The dataset, opened; an InputError naming the path when it does not open."""
    if isinstance(dataset, Dataset):
        return dataset
    path = Path(dataset)
    if not path.is_dir():
        raise InputError(f"{path}: not a dataset folder (it does not exist or is not a folder)")
    try:
        return open_dataset(path)
    except InputError:
        raise
    except (OSError, KeyError, ValueError, TypeError) as exc:
        raise InputError(f"{path}: cannot open the dataset ({type(exc).__name__}: {exc})") from None


def _check_split(ds: Dataset, split: str) -> np.ndarray:
    """The triplet indices of ``split``; an InputError naming it when it is not a split."""
    if split not in fmt.SPLITS:
        raise InputError(f"{ds.path}: unknown split {split!r}; the dataset's splits are {', '.join(fmt.SPLITS)}")
    return ds.split_indices(split)


def _read_index(path: Path, kind: Kind) -> dict | None:
    """The index of an earlier export of ``kind`` at ``path``, or None when it is not one."""
    try:
        d = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return None
    if not isinstance(d, dict) or d.get("format") != kind.format:
        return None
    return d


def _listed(index: dict, kind: Kind) -> set[str]:
    """The file names an earlier index lists (written or about to be) that are names this export writes."""
    names: list[Any] = list(index.get("pending") or [])
    for key in ("files", "meshes"):
        names += [e.get("file") for e in index.get(key) or [] if isinstance(e, dict)]
    return {n for n in names if isinstance(n, str) and kind.owns(n)}


def _entries(folder: Path) -> list[str]:
    """Every file and folder under ``folder``, relative, POSIX-style (folders end in ``/``)."""
    out = []
    for root, dirs, files in os.walk(folder):
        rel = Path(root).relative_to(folder)
        # a linked folder is listed without the slash: never one of ours, and never walked into
        out += [(rel / d).as_posix() + ("" if os.path.islink(os.path.join(root, d)) else "/") for d in dirs]
        out += [(rel / f).as_posix() for f in files]
    return sorted(out)


def _is_temp(rel: str) -> bool:
    """A temporary file of an interrupted atomic write (``.tmp-NAME-*`` or ``.NAME.*.tmp``)."""
    name = rel.rsplit("/", 1)[-1]
    return name.startswith(".tmp-") or (name.startswith(".") and name.endswith(".tmp"))


def _check_kind_folder(folder: Path, kind: Kind) -> set[str]:
    """Refuse ``folder`` unless it is absent, empty or an earlier export of ``kind``; returns the file
    names that export listed."""
    if not folder.exists() and not folder.is_symlink():
        return set()
    if folder.is_symlink() or not folder.is_dir():
        raise InputError(f"{folder}: exists and is not a folder; choose a new or empty --out")
    try:
        entries = _entries(folder)
    except OSError as exc:
        raise InputError(f"{folder}: cannot list the folder ({exc.strerror or exc})") from None
    if not entries:
        return set()
    index = _read_index(folder / INDEX, kind) if INDEX in entries else None
    if index is None:
        why = f"its {INDEX} is not that of" if INDEX in entries else "it holds files but no index of"
        raise InputError(
            f"{folder}: {why} a 'sixdtg export --format {kind.folder}'; refusing to write into it; "
            f"choose a new or empty --out"
        )
    listed = _listed(index, kind)
    dirs = {"meshes/"} if kind is ACRONYM else set()
    foreign = [e for e in entries if e != INDEX and e not in listed and e not in dirs and not _is_temp(e)]
    if foreign:
        shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
        raise InputError(
            f"{folder}: holds files that sixdtg export did not write ({shown}); refusing to touch them; "
            f"choose a new or empty --out"
        )
    return listed


def _check_out(out: Path, kind: Kind, inputs: dict) -> set[str]:
    """Refuse an output folder that is an input, or holds anything but earlier exports of sixdtg (the
    other kind's folder is left alone); returns the file names the earlier export of ``kind`` listed."""
    fileio.check_output(out, own=tuple(k.folder for k in KINDS), inputs=inputs, what="export")
    for other in KINDS:
        if other is not kind:
            _check_kind_folder(out / other.folder, other)
    return _check_kind_folder(out / kind.folder, kind)


# --- writing -----------------------------------------------------------------------------------------


NOTES = {
    GRASPNET.folder: {
        "frame": "camera: T_cam_gripper of the view",
        "columns": "score, width, height, depth, R (9, row-major), t (3), object_id",
        "width": "the pre-grasp opening between the finger pads, metres",
    },
    ACRONYM.folder: {
        "frame": "object: grasps/transforms are T_obj_gripper; grasps/scene_pose is T_world_gripper",
        "mesh_root": "this folder (object/file is relative to it)",
    },
}
"""What each index says of its layout, beside the format name and version."""


def _header(ds: Dataset, kind: Kind, split: str) -> dict[str, Any]:
    return {
        "format": kind.format,
        "format_version": EXPORT_VERSION,
        "toolkit_version": __version__,
        "benchmark_hash": ds.benchmark_hash,
        "split": split,
        **NOTES[kind.folder],
    }


def _write_index(folder: Path, header: dict, **fields) -> None:
    fileio.atomic_write_text(folder / INDEX, json.dumps({**header, **fields}, indent=1) + "\n")


def _run(
    folder: Path, header: dict, previous: set[str], planned: list[str], write: Callable[[], dict[str, Any]]
) -> dict[str, Any]:
    """Write one export into ``folder``: an index naming every file first (``complete`` false), then
    ``write()`` (which returns the index's entries), then the files of the earlier export this one no
    longer writes are removed and the final index is written."""
    folder.mkdir(parents=True, exist_ok=True)
    _write_index(folder, header, complete=False, pending=sorted(previous | set(planned)), files=[])
    fields = write()
    for rel in sorted(previous - set(planned)):
        (folder / rel).unlink(missing_ok=True)
    _write_index(folder, header, complete=True, **fields)
    return fields


def _save_npy(path: Path, rows: np.ndarray) -> None:
    with fileio.atomic_write(path, "wb") as fh:
        np.save(fh, rows, allow_pickle=False)


# --- GraspNet ----------------------------------------------------------------------------------------


def _views_of(ds: Dataset, idx: np.ndarray) -> dict[int, tuple[int, list[int]]]:
    """``{view: (scene, sorted target objects)}`` of the triplets ``idx``, in view order."""
    t = ds.table
    out: dict[int, tuple[int, set[int]]] = {}
    for i in idx:
        v = int(t["view_index"][i])
        out.setdefault(v, (int(t["scene_index"][i]), set()))[1].add(int(t["object"][i]))
    return {v: (s, sorted(objs)) for v, (s, objs) in sorted(out.items())}


def graspnet_rows(ds: Dataset, view: int, scene: int, objects: list[int]) -> np.ndarray:
    """(N, 17) float32 GraspNet rows of every scene-level grasp of ``objects`` in the camera frame of
    ``view``, in the store's grasp order: width = the grasp's opening, score 1, object id = its index."""
    g = ds.reader.grasps(scene, names=("pose", "object", "opening"))
    sel = np.isin(g["object"], np.asarray(objects, dtype=np.int64))
    T_cam_world = detmath.inverse_rigid(np.asarray(ds.camera(view), dtype=np.float64))
    T = detmath.matmul(T_cam_world[None], np.asarray(g["pose"][sel], dtype=np.float64))
    rows = to_graspnet(T, g["opening"][sel].astype(np.float64), 1.0, g["object"][sel].astype(np.float64))
    return rows.astype(np.float32)


def export_graspnet(
    dataset: Dataset | StrPath, out: StrPath, *, split: str = "test", progress: bool = False
) -> dict[str, Any]:
    """Write the ground truth of ``split`` as GraspNet-1Billion rows, one ``.npy`` per view, into
    ``out/graspnet`` (see the module docstring). Returns ``{"format", "folder", "files", "grasps"}``."""
    ds = _open(dataset)
    views = _views_of(ds, _check_split(ds, split))
    out = Path(out)
    previous = _check_out(out, GRASPNET, {"dataset": ds.path})
    folder = out / GRASPNET.folder
    planned = [f"{v:06d}.npy" for v in views]

    def write() -> dict[str, Any]:
        files = []
        with progress_bar(len(views), "GraspNet export", "view", progress) as bar:
            for (v, (scene, objects)), name in zip(views.items(), planned):
                rows = graspnet_rows(ds, v, scene, objects)
                _save_npy(folder / name, rows)
                files.append({"file": name, "view": v, "scene": scene, "objects": objects, "rows": len(rows)})
                bar.update(1)
        return {"files": files}

    fields = _run(folder, _header(ds, GRASPNET, split), previous, planned, write)
    return _summary(GRASPNET, folder, fields["files"], "rows")


def _summary(kind: Kind, folder: Path, files: list[dict], count: str) -> dict[str, Any]:
    return {
        "format": kind.folder,
        "folder": str(folder),
        "files": len(files),
        "grasps": int(sum(e[count] for e in files)),
    }


# --- ACRONYM -----------------------------------------------------------------------------------------


def _targets_of(ds: Dataset, idx: np.ndarray) -> list[tuple[int, int]]:
    """The sorted (scene, object) targets of the triplets ``idx``."""
    t = ds.table
    return sorted({(int(t["scene_index"][i]), int(t["object"][i])) for i in idx})


def _library(ds: Dataset) -> str:
    table = ds.reader.assets
    return str(table.library or ds.attrs.get("library", ""))


def _asset_ids(ds: Dataset, targets: list[tuple[int, int]]) -> dict[tuple[int, int], str]:
    """The asset id of each target; an InputError when one cannot name a mesh file."""
    table = ds.reader.assets
    out = {}
    for scene, k in targets:
        objs = ds.reader.scene(scene).objects
        if not 0 <= k < len(objs):
            raise InputError(f"{ds.path}: scene {scene} has no object {k}, which a triplet targets")
        aid = str(table.ids[objs[k].asset])
        if not _SAFE_ID.fullmatch(aid):
            raise InputError(f"{ds.path}: asset id {aid!r} cannot name a mesh file")
        out[(scene, k)] = aid
    return out


def acronym_arrays(ds: Dataset, scene: int, k: int) -> dict[str, Any]:
    """The keyword arguments of :func:`~sixdtg.assets.acronym_writer.write_acronym_file` for object ``k``
    of ``scene`` (without ``mesh_file``): its scene-level grasps as T_obj_gripper (float64), success 1,
    the contact widths when all are known, and the extra keys."""
    g = ds.reader.grasps(scene, object=k, names=("pose", "task_mask", "width", "opening"))
    T_world_obj = np.asarray(ds.reader.scene(scene).objects[k].pose, dtype=np.float64)
    pose = np.asarray(g["pose"], dtype=np.float64)
    w = np.asarray(g["width"], dtype=np.float64)
    known = np.isfinite(w) & (w >= 0) & (w <= MAX_WIDTH)
    extra = {
        EXTRA_OPENING: np.asarray(g["opening"], dtype=np.float64),
        EXTRA_TASK_MASK: np.asarray(g["task_mask"], dtype=np.uint8),
        EXTRA_SCENE_POSE: pose,
    }
    if known.any() and not known.all():
        extra[EXTRA_CONTACT_WIDTH] = np.where(known, w, np.nan)
    return {
        "scale": 1.0,
        "transforms": detmath.matmul(detmath.inverse_rigid(T_world_obj)[None], pose),
        "success": np.ones(len(pose), dtype=np.int64),
        "widths": w if known.all() else None,
        "extra": extra,
    }


def _write_mesh(path: Path, mesh) -> None:
    data = mesh.export(file_type="ply")
    with fileio.atomic_write(path, "wb") as fh:
        fh.write(data if isinstance(data, bytes) else data.encode())


def export_acronym(
    dataset: Dataset | StrPath, out: StrPath, *, split: str = "test", progress: bool = False
) -> dict[str, Any]:
    """Write the ground truth of ``split`` as ACRONYM-layout files, one per target (scene, object), and
    their meshes into ``out/acronym`` (see the module docstring). Returns ``{"format", "folder", "files",
    "grasps", "meshes"}``."""
    from sixdtg.assets.acronym_writer import write_acronym_file
    from sixdtg.assets.library import AssetLibrary

    ds = _open(dataset)
    targets = _targets_of(ds, _check_split(ds, split))
    out = Path(out)
    lib_path = _library(ds)
    previous = _check_out(out, ACRONYM, {"dataset": ds.path, "asset library": lib_path or None})
    ids = _asset_ids(ds, targets)
    lib = AssetLibrary(lib_path) if targets else None
    folder = out / ACRONYM.folder
    names = {t: f"s{t[0]:06d}-o{t[1]}.h5" for t in targets}
    mesh_names = {aid: f"meshes/{aid}.ply" for aid in sorted(set(ids.values()))}
    planned = [names[t] for t in targets] + list(mesh_names.values())
    if lib is not None:
        for aid in mesh_names:
            lib.entry(aid)  # every asset is in the library before anything is written

    def write() -> dict[str, Any]:
        files: list[dict[str, Any]] = []
        meshes: list[dict[str, Any]] = []
        with progress_bar(len(targets), "ACRONYM export", "object", progress) as bar:
            for scene, k in targets:
                aid = ids[(scene, k)]
                if lib is not None and not any(m["asset_id"] == aid for m in meshes):
                    (folder / "meshes").mkdir(exist_ok=True)
                    _write_mesh(folder / mesh_names[aid], lib[aid].mesh)
                    meshes.append({"file": mesh_names[aid], "asset_id": aid})
                a = acronym_arrays(ds, scene, k)
                write_acronym_file(folder / names[(scene, k)], mesh_file=mesh_names[aid], **a)
                n = len(a["success"])
                files.append({"file": names[(scene, k)], "scene": scene, "object": k, "asset_id": aid, "grasps": n})
                bar.update(1)
        return {"files": files, "meshes": meshes}

    fields = _run(folder, _header(ds, ACRONYM, split), previous, planned, write)
    return {**_summary(ACRONYM, folder, fields["files"], "grasps"), "meshes": len(fields["meshes"])}


EXPORTS = {GRASPNET.folder: export_graspnet, ACRONYM.folder: export_acronym}
"""``{format name: export function}``, what ``sixdtg export --format`` picks from."""
