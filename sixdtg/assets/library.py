"""The asset library: building it from a source, writing it, and reading it back.

Layout (defined in :mod:`sixdtg.format`, explained in ``docs/assets.md``)::

    DIR/manifest.json          format, version, toolkit version, resolved config, objects, report
    DIR/objects/<asset_id>.h5  mesh, grasps with task masks, task-oriented points
    DIR/source/                generated sources only: the ACRONYM-layout folder read back

Every source goes through the same ACRONYM loader: procedural objects are first sampled with the
antipodal sampler and written as ACRONYM files under ``DIR/source``. Object files are written
atomically and the manifest last, so an interrupted build resumes where it stopped.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
from collections import Counter
from dataclasses import asdict, dataclass, field
from pathlib import Path

import h5py
import numpy as np
import trimesh

from sixdtg import format as fmt
from sixdtg import gripper
from sixdtg._version import __version__
from sixdtg.assets import labels, procedural
from sixdtg.assets.acronym import folder_layout, load_acronym_file, preflight_file, read_agd_splits, scan_acronym_dir
from sixdtg.assets.acronym_writer import write_acronym_file
from sixdtg.assets.meshes import check_scaled_extent, parse_mesh
from sixdtg.assets.sampler import SamplerConfig, sample_antipodal, select_grasps
from sixdtg.assets.source import SourceObject
from sixdtg.config_check import MAX_SEED, check_fields, check_keys
from sixdtg.errors import ConfigError, InputError
from sixdtg.fileio import atomic_write_text, build_lock, check_output, h5_writing, read_json
from sixdtg.parallel import check_workers, run_tasks
from sixdtg.vocab import agd_task_map, annotations_dir, count_task, has_task, load_verification, vocabulary

SOURCES = ("procedural", "acronym")


@dataclass(frozen=True)
class AssetBuildConfig:
    """Resolved configuration of an asset build (stored in the manifest)."""

    source: str = "procedural"
    path: str | None = None
    """ACRONYM/AGD folder (``grasps/`` + ``meshes/``) for ``source='acronym'``."""
    per_category: int = 33
    """Procedural objects per category (198 in all, as in the paper)."""
    categories: tuple[str, ...] | None = None
    seed: int = 0
    sampler: SamplerConfig = field(default_factory=SamplerConfig)
    labels: labels.LabelConfig = field(default_factory=labels.LabelConfig)
    min_task_grasps: int = 50
    """Procedural objects: sampling searches each part until it has this many candidates (or the
    sampler's max_rounds is spent)."""
    affordance_dir: str | None = None
    """Folder of ``<asset_id>.npz`` per-point affordance files (3D AffordanceNet names), optional."""
    verification: str | None = None
    """Verification list; None uses ``annotations/verification.csv``."""

    def __post_init__(self):
        check_fields(self, "assets", {"per_category": (1, 10**5), "seed": (0, MAX_SEED), "min_task_grasps": (0, 10**7)})
        if self.source not in SOURCES:
            raise ConfigError(f"unknown asset source {self.source!r}; valid sources: {', '.join(SOURCES)}")
        if self.source == "acronym" and not self.path:
            raise ConfigError("source 'acronym' needs the folder holding grasps/ and meshes/")
        if self.per_category < 1:
            raise ConfigError(f"per_category must be >= 1, got {self.per_category}")
        if self.categories is not None:
            for c in self.categories:
                vocabulary().category_id(c)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["categories"] = list(self.categories) if self.categories else None
        return d

    @staticmethod
    def from_dict(d: dict) -> AssetBuildConfig:
        """From a build config's ``assets`` section (without ``library``): unknown keys are refused."""
        d = check_keys(AssetBuildConfig, d, "assets")
        if "sampler" in d:
            d["sampler"] = SamplerConfig(**check_keys(SamplerConfig, d["sampler"], "assets.sampler"))
        if "labels" in d:
            d["labels"] = labels.LabelConfig(**check_keys(labels.LabelConfig, d["labels"], "assets.labels"))
        if isinstance(d.get("categories"), list):
            d["categories"] = tuple(d["categories"])
        return AssetBuildConfig(**d)

    def digest(self) -> str:
        """Hash of the config and of the verification list's content: an object file from an earlier
        run is reused only when both are unchanged."""
        vpath = Path(self.verification) if self.verification else annotations_dir() / "verification.csv"
        h = hashlib.sha256(json.dumps(self.to_dict(), sort_keys=True).encode())
        h.update(vpath.read_bytes() if vpath.is_file() else b"")
        h.update(__version__.encode())
        return h.hexdigest()[:16]


@dataclass(frozen=True)
class Asset:
    """One library object as read back. Arrays as in :data:`sixdtg.format.ASSET_ARRAYS`."""

    asset_id: str
    category: str
    source: str
    mesh: trimesh.Trimesh
    face_parts: np.ndarray | None
    part_names: tuple
    grasps: np.ndarray
    source_index: np.ndarray
    quality: np.ndarray
    width: np.ndarray
    contacts: np.ndarray
    task_mask: np.ndarray
    point_xyz: np.ndarray
    point_normals: np.ndarray
    point_mask: np.ndarray
    metadata: dict

    def task_grasps(self, task: str) -> np.ndarray:
        """(K,) int64 indices of the grasps labelled with ``task``."""
        return np.nonzero(has_task(self.task_mask, task))[0]


# --- labelling one object ------------------------------------------------------------------------


def label_object(obj: SourceObject, cfg: AssetBuildConfig, rng: np.random.Generator, verification) -> dict:
    """Task masks, widths, contacts and task points of one source object (arrays for the h5 file)."""
    mesh = obj.mesh
    T = obj.grasps
    # sampled grasps know their contact width: cast from the pads of the pre-grasp opening, the
    # opening the object-level collision check used; ACRONYM/AGD grasps use the full opening
    opening = gripper.MAX_WIDTH if obj.widths is None else gripper.pregrasp_opening(obj.widths)
    pts, valid, faces = gripper.contacts(T, mesh, return_faces=True, opening=opening)
    width = np.where(valid, np.linalg.norm(pts[:, 0] - pts[:, 1], axis=-1), np.nan)
    face_masks = None
    region_pts = region_masks = None
    origin = "none"
    if obj.task_sets:
        mask = labels.label_from_sets(len(T), obj.task_sets)
        origin = "task_sets"
    elif obj.face_parts is not None:
        face_masks = labels.part_face_masks(obj.category, obj.face_parts, obj.part_names)
        mask = labels.label_from_contact_faces(obj.category, face_masks, faces)
        origin = "parts"
    else:
        mask = np.zeros(len(T), dtype=np.uint8)
        npz = Path(cfg.affordance_dir) / f"{obj.asset_id}.npz" if cfg.affordance_dir else None
        if npz is not None and npz.is_file():
            region_pts, region_masks = labels.load_affordance_npz(npz, obj.category)
            gp, _, _ = gripper.to_grasp_point(T)
            mask = labels.label_from_points(gp, region_pts, region_masks)
            origin = "affordance"
    allowed = vocabulary().task_mask(vocabulary().tasks_of(obj.category))
    mask = (mask & allowed).astype(np.uint8)
    mask, n_verified = labels.apply_verification(obj.asset_id, mask, verification)
    xyz, nrm, pmask = labels.task_points(
        mesh,
        rng,
        cfg.labels,
        grasp_masks=mask,
        contacts=pts,
        face_masks=face_masks,
        region_points=region_pts,
        region_masks=region_masks,
    )
    return {
        "task_mask": mask,
        "width": width,
        "contacts": pts,
        "points": xyz,
        "normals": nrm,
        "point_mask": pmask,
        "label_origin": origin,
        "n_verified": n_verified,
    }


def write_asset(path: Path, obj: SourceObject, lab: dict, source: str, config_digest: str) -> None:
    """Write one object file atomically (temp file, then rename)."""
    tmp = path.with_suffix(".h5.tmp")
    meta = dict(
        obj.metadata,
        label_origin=lab["label_origin"],
        n_verified=lab["n_verified"],
        watertight=bool(obj.mesh.is_watertight),
        config_digest=config_digest,
    )
    with h5_writing(tmp) as f:
        f.attrs["format"] = fmt.ASSET_LIBRARY_FORMAT
        f.attrs["format_version"] = fmt.ASSET_LIBRARY_VERSION
        f.attrs["asset_id"] = obj.asset_id
        f.attrs["category"] = obj.category
        f.attrs["source"] = source
        f.attrs["part_names"] = json.dumps(list(obj.part_names))
        f.attrs["metadata_json"] = json.dumps(meta, sort_keys=True, default=_json_default)
        f[fmt.MESH_VERTICES] = np.asarray(obj.mesh.vertices, dtype=np.float64)
        f[fmt.MESH_FACES] = np.asarray(obj.mesh.faces, dtype=np.int32)
        if obj.face_parts is not None:
            f[fmt.MESH_FACE_PARTS] = np.asarray(obj.face_parts, dtype=np.int16)
        f[fmt.GRASP_TRANSFORMS] = obj.grasps.astype(np.float64)
        f[fmt.GRASP_SOURCE_INDEX] = obj.grasp_index.astype(np.int64)
        f[fmt.GRASP_QUALITY] = obj.quality.astype(np.float32)
        f[fmt.GRASP_WIDTH] = lab["width"].astype(np.float32)
        f[fmt.GRASP_CONTACTS] = lab["contacts"].astype(np.float32)
        f[fmt.GRASP_TASK_MASK] = lab["task_mask"].astype(np.uint8)
        f[fmt.TASK_POINTS] = lab["points"]
        f[fmt.TASK_POINT_NORMALS] = lab["normals"]
        f[fmt.TASK_POINT_MASK] = lab["point_mask"]
    os.replace(tmp, path)


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON-able: {type(o)}")


@contextlib.contextmanager
def open_asset_file(path: Path):
    """An asset file open for reading, after its format and version are checked."""
    with h5py.File(path, "r") as f:
        fmt.check_version(
            path,
            f.attrs.get("format"),
            f.attrs.get("format_version"),
            fmt.ASSET_LIBRARY_FORMAT,
            fmt.ASSET_LIBRARY_VERSION,
        )
        yield f


def read_asset(path) -> Asset:
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: asset file not found")
    with open_asset_file(path) as f:
        for spec in fmt.ASSET_ARRAYS:
            if spec.path not in f and spec.path != fmt.MESH_FACE_PARTS:
                raise InputError(f"{path}: missing /{spec.path} ({spec.shape} {spec.dtype})")
        mesh = trimesh.Trimesh(f[fmt.MESH_VERTICES][()], f[fmt.MESH_FACES][()], process=False)
        fp = f[fmt.MESH_FACE_PARTS][()] if fmt.MESH_FACE_PARTS in f else None
        return Asset(
            asset_id=str(f.attrs["asset_id"]),
            category=str(f.attrs["category"]),
            source=str(f.attrs["source"]),
            mesh=mesh,
            face_parts=fp,
            part_names=tuple(json.loads(f.attrs["part_names"])),
            grasps=f[fmt.GRASP_TRANSFORMS][()],
            source_index=f[fmt.GRASP_SOURCE_INDEX][()],
            quality=f[fmt.GRASP_QUALITY][()],
            width=f[fmt.GRASP_WIDTH][()],
            contacts=f[fmt.GRASP_CONTACTS][()],
            task_mask=f[fmt.GRASP_TASK_MASK][()],
            point_xyz=f[fmt.TASK_POINTS][()],
            point_normals=f[fmt.TASK_POINT_NORMALS][()],
            point_mask=f[fmt.TASK_POINT_MASK][()],
            metadata=json.loads(f.attrs["metadata_json"]),
        )


# --- per-object build tasks (module level: they run in worker processes) ------------------------


def _object_summary(asset_id, category, mask, n_grasps, meta) -> dict:
    voc = vocabulary()
    tasks = {t: count_task(mask, t) for t in voc.tasks_of(category)}
    return {
        "asset_id": asset_id,
        "category": category,
        "file": f"{fmt.OBJECTS_DIR}/{asset_id}.h5",
        "n_grasps": int(n_grasps),
        "tasks": tasks,
        "split": meta.get("split", "unknown"),
        "label_origin": meta.get("label_origin"),
        "watertight": meta.get("watertight"),
    }


def _existing(path: Path, digest: str):
    """Summary of an object file from an earlier run of the same config, else None."""
    if not path.is_file():
        return None
    try:
        with h5py.File(path, "r") as f:
            meta = json.loads(f.attrs["metadata_json"])
            if meta.get("config_digest") != digest:
                return None
            return _object_summary(
                str(f.attrs["asset_id"]),
                str(f.attrs["category"]),
                f[fmt.GRASP_TASK_MASK][()],
                len(f[fmt.GRASP_TASK_MASK]),
                meta,
            )
    except (OSError, KeyError, ValueError):
        return None  # damaged or partial: rebuild it


def _build_procedural_one(task) -> dict:
    out, category, index, cfg = task
    out = Path(out)
    digest = cfg.digest()
    po = procedural.make_object(category, index, cfg.seed)
    target = out / fmt.OBJECTS_DIR / f"{po.asset_id}.h5"
    done = _existing(target, digest)
    if done is not None:
        return done
    rng = np.random.default_rng([cfg.seed, vocabulary().category_id(category), index, 1])
    # search every task region (small ones such as a mug rim get rounds of their own), then balance
    # the kept grasps over the tasks of the parts under the contacts
    face_masks = labels.part_face_masks(category, po.face_parts, po.part_names)

    def part_of(faces):  # the part under both contacts, -1 when they differ
        p = po.face_parts[faces]
        return np.where(p[:, 0] == p[:, 1], p[:, 0], -1)

    cand = sample_antipodal(
        po.mesh, cfg.sampler, rng, face_strata=po.face_parts, grasp_strata=part_of, min_per_stratum=cfg.min_task_grasps
    )
    strata = labels.label_from_contact_faces(category, face_masks, cand.faces)
    sampled = cand.subset(select_grasps(len(cand.quality), cfg.sampler.max_grasps, rng, strata))
    src = out / fmt.SOURCE_DIR
    h5 = write_sampled_object(
        src,
        category,
        po.asset_id,
        po.asset_id.replace("_", "-"),
        po.mesh,
        sampled,
        face_parts=po.face_parts,
        part_names=list(po.part_names),
    )
    obj = load_acronym_file(h5, src)
    obj = dataclasses.replace(
        obj, asset_id=po.asset_id, metadata=dict(obj.metadata, family=po.family, params=po.params, split="unknown")
    )
    lab = label_object(obj, cfg, rng, _verification(cfg))
    write_asset(target, obj, lab, "procedural", digest)
    return _object_summary(
        po.asset_id,
        category,
        lab["task_mask"],
        len(obj.grasps),
        dict(obj.metadata, label_origin=lab["label_origin"], watertight=bool(po.mesh.is_watertight)),
    )


def _build_acronym_one(task) -> dict:
    out, h5, splits, cfg = task
    out = Path(out)
    digest = cfg.digest()
    stem = Path(h5).stem
    target = out / fmt.OBJECTS_DIR / f"{stem}.h5"
    done = _existing(target, digest)
    if done is not None:
        return done
    obj = load_acronym_file(h5, split=splits.get(stem, "unknown"))
    idx = int(hashlib.sha256(stem.encode()).hexdigest()[:8], 16)
    rng = np.random.default_rng([cfg.seed, idx])
    lab = label_object(obj, cfg, rng, _verification(cfg))
    write_asset(target, obj, lab, "acronym", digest)
    return _object_summary(
        obj.asset_id,
        obj.category,
        lab["task_mask"],
        len(obj.grasps),
        dict(obj.metadata, label_origin=lab["label_origin"], watertight=bool(obj.mesh.is_watertight)),
    )


_VERIFICATION_CACHE: dict = {}


def _verification(cfg: AssetBuildConfig):
    key = cfg.verification
    if key not in _VERIFICATION_CACHE:
        _VERIFICATION_CACHE[key] = load_verification(cfg.verification)
    return _VERIFICATION_CACHE[key]


def write_sampled_object(
    root: Path,
    category: str,
    mesh_stem: str,
    grasp_stem: str,
    mesh: trimesh.Trimesh,
    grasps,
    face_parts=None,
    part_names=None,
) -> Path:
    """Add a mesh (as PLY) and its sampled grasps (an ACRONYM file, scale 1) to an ACRONYM-layout folder.

    ``grasps`` is a :class:`sixdtg.assets.sampler.SampledGrasps`; returns the grasp file, named
    ``<Category>_<grasp_stem>_1.0.h5`` (the stem must not contain "_").
    """
    acr = _acronym_category_name(category)
    rel = f"meshes/{acr}/{mesh_stem}.ply"
    (root / rel).parent.mkdir(parents=True, exist_ok=True)
    (root / "grasps").mkdir(parents=True, exist_ok=True)
    tmp = root / (rel + ".tmp")
    mesh.export(tmp, file_type="ply")
    os.replace(tmp, root / rel)
    h5 = root / "grasps" / f"{acr}_{grasp_stem}_1.0.h5"
    write_acronym_file(
        h5,
        mesh_file=rel,
        scale=1.0,
        transforms=grasps.transforms,
        success=np.ones(len(grasps.quality), np.int64),
        quality=grasps.quality,
        widths=grasps.widths,
        mass=float(mesh.volume * 150.0),
        com=mesh.center_mass,
        face_parts=face_parts,
        part_names=part_names,
    )
    return h5


def _acronym_category_name(category: str) -> str:
    names = {v: k for k, v in agd_task_map()["acronym_category_names"].items()}
    return names[category]


def _scan_acronym(root: Path, categories) -> tuple[list[Path], dict]:
    """Grasp files of the wanted categories, and a report of the files left out and of the splits."""
    names = agd_task_map()["acronym_category_names"]
    keep, skipped = [], []
    for path, acr in scan_acronym_dir(root):
        if acr is None:
            skipped.append({"file": path.name, "reason": "file name does not follow <Category>_<id>_<scale>.h5"})
        elif acr not in names:
            skipped.append({"file": path.name, "reason": f"category {acr!r} is not a 6DTG category"})
        elif names[acr] in categories:
            keep.append(path)
    _, data_root = folder_layout(root)
    for path in keep:  # every file's name, keys and mesh path, before anything is written
        preflight_file(path, data_root)
    split_of, conflicts = read_agd_splits(data_root)
    return keep, {"skipped": skipped, "split_conflicts": conflicts, "_split_of": split_of}


# --- the build -------------------------------------------------------------------------------------

LIBRARY_ENTRIES = (fmt.MANIFEST, fmt.OBJECTS_DIR, fmt.SOURCE_DIR, fmt.LOCK)
"""The entries an asset library holds at its top; an output folder holding anything else is refused."""


def _is_manifest(path: Path) -> bool:
    try:
        m = json.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, ValueError):
        return False
    return isinstance(m, dict) and m.get("format") == fmt.ASSET_LIBRARY_FORMAT


def build_library(out, cfg: AssetBuildConfig, *, workers: int = 1, progress: bool = False) -> dict:
    """Build (or resume) the asset library in ``out``; returns the manifest dict."""
    out = Path(out)
    workers = check_workers(workers)
    _verification(cfg)  # fail early on a bad verification list
    check_output(
        out,
        own=LIBRARY_ENTRIES,
        inputs={"asset source folder": cfg.path, "affordance folder": cfg.affordance_dir},
        marker=(fmt.MANIFEST, _is_manifest),
        what="asset library",
    )
    cats = cfg.categories or vocabulary().categories
    if cfg.source != "procedural":
        files, report = _scan_acronym(Path(cfg.path), cats)
        if not files:
            raise InputError(f"{cfg.path}: no grasp files of the wanted categories ({', '.join(cats)})")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{out}: cannot create the asset library folder ({exc.strerror or exc})") from None
    with build_lock(out / fmt.LOCK):
        (out / fmt.OBJECTS_DIR).mkdir(exist_ok=True)
        old = out / fmt.MANIFEST
        if old.is_file():
            prev = read_json(old, "asset library manifest")
            if not isinstance(prev, dict) or prev.get("config") != cfg.to_dict():
                raise InputError(f"{out}: holds an asset library built with another config; choose a new --out")
        if cfg.source == "procedural":
            report: dict = {}
            tasks = [(str(out), c, i, cfg) for c in cats for i in range(cfg.per_category)]
            fn = _build_procedural_one
        else:
            split_of = report.pop("_split_of")
            tasks = [(str(out), str(p), split_of, cfg) for p in files]
            fn = _build_acronym_one
        if not tasks:
            raise InputError(f"{cfg.path or out}: no objects to build")
        results: list = [None] * len(tasks)
        for i, r in run_tasks(fn, tasks, workers=workers, progress=progress, desc="assets", unit="obj"):
            results[i] = r
        manifest = {
            "format": fmt.ASSET_LIBRARY_FORMAT,
            "format_version": fmt.ASSET_LIBRARY_VERSION,
            "toolkit_version": __version__,
            "source": cfg.source,
            "config": cfg.to_dict(),
            "objects": results,
            "report": report,
        }
        atomic_write_text(out / fmt.MANIFEST, json.dumps(manifest, indent=1, default=_json_default))
    return manifest


class AssetLibrary:
    """Read access to a built library: ``AssetLibrary(path)``, ``lib[asset_id]``, ``lib.ids(category)``."""

    def __init__(self, path):
        self.path = Path(path)
        mpath = self.path / fmt.MANIFEST
        if not mpath.is_file():
            raise InputError(
                f"{self.path}: not an asset library ({fmt.MANIFEST} missing); build one with 'sixdtg assets build'"
            )
        try:
            self.manifest = json.loads(mpath.read_text())
        except json.JSONDecodeError as exc:
            raise InputError(f"{mpath}: not valid JSON ({exc})") from exc
        fmt.check_version(
            mpath,
            self.manifest.get("format"),
            self.manifest.get("format_version"),
            fmt.ASSET_LIBRARY_FORMAT,
            fmt.ASSET_LIBRARY_VERSION,
        )
        self._by_id = {o["asset_id"]: o for o in self.manifest["objects"]}

    def __len__(self):
        return len(self._by_id)

    def ids(self, category: str | None = None) -> list[str]:
        return [o["asset_id"] for o in self.manifest["objects"] if category is None or o["category"] == category]

    def entry(self, asset_id: str) -> dict:
        try:
            return self._by_id[asset_id]
        except KeyError:
            raise InputError(f"{self.path}: no asset {asset_id!r}") from None

    def __getitem__(self, asset_id: str) -> Asset:
        return read_asset(self.path / self.entry(asset_id)["file"])

    def arrays(self, asset_id: str, names) -> dict[str, np.ndarray]:
        """Only the named arrays of an asset's file (names from :data:`sixdtg.format.ASSET_ARRAYS`, such as
        :data:`sixdtg.format.TASK_POINTS`), not its whole mesh and grasps; the file's format and version
        are checked first."""
        path = self.path / self.entry(asset_id)["file"]
        try:
            with open_asset_file(path) as f:
                missing = [n for n in names if n not in f]
                if missing:
                    raise InputError(f"{path}: missing /{missing[0]}; rebuild the library")
                return {n: f[n][()] for n in names}
        except OSError as exc:
            raise InputError(f"{path}: cannot read the asset file ({exc}); rebuild the library") from None

    def summary(self) -> dict:
        """:func:`summarize` of the manifest, with the grasps without contacts counted from the object files."""
        return summarize(self.manifest, self.path)


NO_CONTACTS_REASON = (
    "the line joining the two finger-pad centres (z = 0.1034 m) misses the object, which the grasp holds "
    "between the fingers but deeper (nearer the palm) or beside that line"
)
"""Why a stable grasp can have no contacts (and so a NaN width): see ``docs/assets.md``."""


def summarize(manifest: dict, root=None) -> dict:
    """Counts of a library from its manifest (and, with ``root``, from its object files).

    Returns ``objects``, ``grasps`` (category -> count), ``task_grasps`` ("category/task" -> count),
    ``n_objects``, ``n_grasps``, ``n_task_grasps``; ``source``; ``unlabelled`` (category -> objects
    whose ``label_origin`` is ``"none"``: no task sets, part labels or affordance file, so stable grasps
    only); ``skipped`` (the build report's ``[{"file", "reason"}]``, files left out of the library).
    With ``root``, the library folder, also ``no_contacts`` (category -> stable grasps whose finger-pad
    rays miss the object, so that they have no contacts and a NaN width; see
    :data:`NO_CONTACTS_REASON`) and ``n_no_contacts``; without it these are None.
    """
    objs = manifest["objects"]
    per_cat = Counter(o["category"] for o in objs)
    grasps = Counter()
    tasks = Counter()
    unlabelled = Counter()
    for o in objs:
        grasps[o["category"]] += o["n_grasps"]
        for t, n in o["tasks"].items():
            tasks[(o["category"], t)] += n
        if o.get("label_origin") == "none":
            unlabelled[o["category"]] += 1
    no_contacts = None
    if root is not None:
        no_contacts = Counter()
        for o in objs:
            path = Path(root) / o["file"]
            try:
                with h5py.File(path, "r") as f:
                    width = f[fmt.GRASP_WIDTH][()]
            except (OSError, KeyError) as exc:
                raise InputError(f"{path}: cannot read /grasps/width ({exc}); rebuild the library") from None
            no_contacts[o["category"]] += int(np.count_nonzero(~np.isfinite(width)))
    return {
        "objects": dict(per_cat),
        "grasps": dict(grasps),
        "task_grasps": {f"{c}/{t}": n for (c, t), n in sorted(tasks.items())},
        "n_objects": len(objs),
        "n_grasps": sum(grasps.values()),
        "n_task_grasps": sum(tasks.values()),
        "source": manifest.get("source"),
        "unlabelled": dict(unlabelled),
        "skipped": list(manifest.get("report", {}).get("skipped", [])),
        "no_contacts": None if no_contacts is None else dict(no_contacts),
        "n_no_contacts": None if no_contacts is None else sum(no_contacts.values()),
    }


def sample_user_mesh(
    mesh_path, category: str, out_dir, *, scale: float = 1.0, seed: int = 0, max_grasps: int = 2000
) -> tuple[Path, int]:
    """Sample grasps on a user mesh and add it to an ACRONYM-layout folder (mesh copied as PLY).

    Returns the grasp file and the number of grasps. The mesh must be a closed surface: the sampler
    casts rays through it.
    """
    mesh_path = Path(mesh_path)
    vocabulary().category_id(category)
    if not np.isfinite(scale) or scale <= 0:
        raise InputError(f"--scale must be a positive number, got {scale}")
    if not mesh_path.is_file():
        raise InputError(f"{mesh_path}: not a regular file; expected a mesh")
    mesh = parse_mesh(mesh_path, str(mesh_path))
    mesh.merge_vertices()  # files that repeat a vertex per face (STL) are closed surfaces once merged
    check_scaled_extent(mesh, scale, "--scale", mesh_path)
    mesh.apply_scale(scale)
    if not mesh.is_watertight:
        raise InputError(f"{mesh_path}: mesh is not watertight; antipodal sampling needs a closed surface")
    cfg = SamplerConfig(max_grasps=max_grasps)
    rng = np.random.default_rng([seed, int(hashlib.sha256(mesh_path.name.encode()).hexdigest()[:8], 16)])
    cand = sample_antipodal(mesh, cfg, rng)
    g = cand.subset(select_grasps(len(cand.quality), cfg.max_grasps, rng))
    stem = mesh_path.stem.replace("_", "-")
    return write_sampled_object(Path(out_dir), category, stem, stem, mesh, g), len(g.quality)
