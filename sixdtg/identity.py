"""The benchmark identity of a dataset: what must be the same on every machine, and its hash.

Two hashes describe a built dataset:

* the **content hash** covers every stored byte, the rendered point clouds included. Rendered points
  come from GL or embree and may differ between machines on a few silhouette pixels
  (``docs/dataset.md`` gives the measured bound), so two correct builds on two machines can have two
  content hashes;
* the **benchmark hash** covers what defines the benchmark and is the same on every machine for the
  same config and toolkit version: the asset table (asset ids, categories, held-out flags, stable
  poses), every asset's mesh, object-level grasps, task masks and task-oriented points, every scene
  (split, objects, object and lift-cube poses, skipped objects, scene-level grasps with their task
  masks, widths and sources), every view's camera pose and intrinsics, and every triplet (view, scene,
  object, category, task, split, asset, number of ground-truth grasps). Predictions files,
  results and leaderboard entries key on it.

The hash is built from one digest per asset and one per scene (:func:`scene_digests`), so a build that
differs from a reference can name the first scene that differs. Version ``IDENTITY_VERSION`` of the
recipe is part of the hash. The arithmetic that produces these values is machine-independent
(:mod:`sixdtg.detmath`, :mod:`sixdtg.visibility`).
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
from pathlib import Path

import numpy as np

from sixdtg import format as fmt
from sixdtg import store
from sixdtg._version import __version__
from sixdtg.errors import InputError
from sixdtg.fileio import atomic_write_text, read_json

IDENTITY_VERSION = 2

DATA_DEPENDENCIES = (
    "numpy",
    "scipy",
    "trimesh",
    "manifold3d",
    "python-fcl",
    "embreex",
    "rtree",
    "scikit-robot-pyrender",
    "PyOpenGL",
    "zarr",
    "h5py",
    "numcodecs",
)
"""Distributions whose code shapes the data; their versions are recorded in every store."""

SCENE_IDENTITY = (
    "scene_split",
    "obj_asset",
    "obj_category",
    "obj_pose",
    "obj_stable",
    "obj_support",
    "obj_cube",
    "obj_pruned",
    "obj_tasks_lost",
    "cube_pose",
    "cube_extents",
    "skip_asset",
    "grasp_pose",
    "grasp_object",
    "grasp_task_mask",
    "grasp_source",
    "grasp_width",
    "grasp_opening",
)
"""Per-scene arrays of a scene shard (``format.SCENE_ARRAYS``) that are part of the identity."""
VIEW_IDENTITY = ("T_world_cam", "intrinsics")
TRIPLET_IDENTITY = tuple(a.path for a in fmt.TRIPLET_ARRAYS if a.path != "n_points")
"""Triplet columns in the identity: all but ``n_points``, which counts rendered points."""


def dependency_versions() -> dict:
    """``{distribution: version}`` of :data:`DATA_DEPENDENCIES` (``None`` when not installed)."""
    out = {}
    for name in DATA_DEPENDENCIES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def _update(h, name: str, a) -> None:
    a = np.ascontiguousarray(a)
    if a.dtype.kind == "f":
        a = a + 0.0  # -0.0 and 0.0 hash alike
    h.update(f"{name}|{a.dtype.str}|{a.shape}|".encode())
    h.update(a.tobytes())


def asset_digest(asset) -> bytes:
    """sha256 of one library asset's identity: mesh, object-level grasps, task masks, widths, task points."""
    h = hashlib.sha256(asset.asset_id.encode())
    _update(h, "vertices", np.asarray(asset.mesh.vertices, np.float64))
    _update(h, "faces", np.asarray(asset.mesh.faces, np.int64))
    _update(h, "grasps", np.asarray(asset.grasps, np.float64))
    _update(h, "task_mask", np.asarray(asset.task_mask, np.uint8))
    _update(h, "width", np.asarray(asset.width, np.float32))
    _update(h, "point_xyz", np.asarray(asset.point_xyz, np.float32))
    _update(h, "point_mask", np.asarray(asset.point_mask, np.uint8))
    return h.digest()


def assets_digest(path) -> bytes:
    """sha256 of the asset table of a store and of every asset it names."""
    from sixdtg.assets.library import AssetLibrary

    path = Path(path)
    arrays, attrs = store.read_group(path / fmt.ASSETS_GROUP)
    lib = AssetLibrary(store.root_attrs(path)["library"])
    h = hashlib.sha256()
    h.update(json.dumps(attrs["asset_ids"]).encode())
    for k in (
        "category",
        "held_out",
        "stable_offsets",
        "stable_poses",
        "stable_probs",
        "closing_offsets",
        "closing_reason",
        "closing_opening",
    ):
        _update(h, k, arrays[k])
    for aid in attrs["asset_ids"]:
        h.update(asset_digest(lib[aid]))
    return h.digest()


def scene_digests(
    path, n_scenes: int, scenes_per_shard: int, views_per_scene: int, views_per_shard: int, triplets: dict
) -> np.ndarray:
    """(n_scenes, 32) uint8 sha256 of each scene's identity: its scene arrays, its views' cameras and its
    triplets (``TRIPLET_IDENTITY`` columns of the triplet table ``triplets``)."""
    path = Path(path)
    out = np.zeros((n_scenes, 32), np.uint8)
    tri_scene = np.asarray(triplets["scene_index"])
    order = np.argsort(tri_scene, kind="stable")
    bounds = np.searchsorted(tri_scene[order], np.arange(n_scenes + 1))
    cams: dict = {}
    for shard in range(-(-n_scenes * views_per_scene // views_per_shard)):
        a, _ = store.read_group(path / fmt.VIEWS_GROUP / store.shard_name(shard), ["view_index", *VIEW_IDENTITY])
        for r, v in enumerate(a["view_index"]):
            cams[int(v)] = {k: a[k][r] for k in VIEW_IDENTITY}
    for shard in range(-(-n_scenes // scenes_per_shard)):
        a, _ = store.read_group(path / fmt.SCENES_GROUP / store.shard_name(shard))
        for k, scene in enumerate(a["scene_index"]):
            scene = int(scene)
            h = hashlib.sha256(f"scene {scene}".encode())
            sl = {
                "obj": slice(a["obj_offsets"][k], a["obj_offsets"][k + 1]),
                "cube": slice(a["cube_offsets"][k], a["cube_offsets"][k + 1]),
                "skip": slice(a["skip_offsets"][k], a["skip_offsets"][k + 1]),
                "grasp": slice(a["grasp_offsets"][k], a["grasp_offsets"][k + 1]),
            }
            for name in SCENE_IDENTITY:
                _update(h, name, a[name][k] if name == "scene_split" else a[name][sl[name.split("_")[0]]])
            for j in range(views_per_scene):
                for name, v in cams[scene * views_per_scene + j].items():
                    _update(h, f"view{j}/{name}", v)
            rows = order[bounds[scene] : bounds[scene + 1]]
            for name in TRIPLET_IDENTITY:
                _update(h, f"triplet/{name}", np.asarray(triplets[name])[rows])
            out[scene] = np.frombuffer(h.digest(), np.uint8)
    return out


def benchmark_hash(assets: bytes, scenes: np.ndarray) -> str:
    """The benchmark hash (64 hex) from the assets digest and the per-scene digests."""
    h = hashlib.sha256(f"sixdtg-benchmark-identity v{IDENTITY_VERSION}".encode())
    h.update(assets)
    h.update(np.ascontiguousarray(scenes, np.uint8).tobytes())
    return h.hexdigest()


# --- reference builds --------------------------------------------------------------------------------

REFERENCE_FORMAT = "sixdtg-reference-build"
REFERENCE_VERSION = 1
DIGEST_HEX = 16
"""Scene digests in a reference file are kept to this many hex digits (64 bits: enough to find a
differing scene; the benchmark hash itself is full length)."""


def reference_record(benchmark: str, digests: np.ndarray, toolkit_version: str, dependencies: dict) -> dict:
    """The reference-build record of a finished build (what ``configs/NAME.reference.json`` holds)."""
    return {
        "format": REFERENCE_FORMAT,
        "format_version": REFERENCE_VERSION,
        "identity_version": IDENTITY_VERSION,
        "benchmark_hash": benchmark,
        "toolkit_version": toolkit_version,
        "dependencies": dependencies,
        "scene_digests": [bytes(d).hex()[:DIGEST_HEX] for d in np.asarray(digests, np.uint8)],
    }


def load_reference(path) -> dict:
    """Read and check a reference-build file."""
    path = Path(path)
    ref = read_json(path, "reference-build file")
    if not isinstance(ref, dict):
        raise InputError(f"{path}: a reference-build file is a JSON object")
    fmt.check_version(path, ref.get("format"), ref.get("format_version"), REFERENCE_FORMAT, REFERENCE_VERSION)
    for k, typ in (("benchmark_hash", str), ("toolkit_version", str), ("dependencies", dict), ("scene_digests", list)):
        if not isinstance(ref.get(k), typ):
            raise InputError(f"{path}: field {k!r} must be a {typ.__name__}")
    return ref


def compare_reference(
    ref: dict, benchmark: str, digests: np.ndarray, toolkit_version: str = __version__, dependencies: dict | None = None
) -> dict:
    """How a build compares with its reference: ``{"matches": bool, "differences": [str, ...],
    "first_scene": int | None}``. Differences name the toolkit version, each dependency whose version
    differs, a different scene count, and the first scene whose digest differs."""
    deps = dependency_versions() if dependencies is None else dependencies
    diffs = []
    if ref["toolkit_version"] != toolkit_version:
        diffs.append(f"toolkit version {toolkit_version} (reference {ref['toolkit_version']})")
    for name in sorted(set(ref["dependencies"]) | set(deps)):
        if ref["dependencies"].get(name) != deps.get(name):
            diffs.append(f"{name} {deps.get(name)} (reference {ref['dependencies'].get(name)})")
    mine = [bytes(d).hex()[:DIGEST_HEX] for d in np.asarray(digests, np.uint8)]
    first = next((i for i, (a, b) in enumerate(zip(mine, ref["scene_digests"])) if a != b), None)
    if len(mine) != len(ref["scene_digests"]):
        diffs.append(f"{len(mine)} scenes (reference {len(ref['scene_digests'])})")
    if first is not None:
        diffs.append(f"scene {first} differs (the first that does)")
    matches = benchmark == ref["benchmark_hash"]
    if not matches and first is None and len(mine) == len(ref["scene_digests"]):
        diffs.append("the assets differ (meshes, object-level grasps, task points or the asset table)")
    return {
        "matches": matches,
        "differences": diffs if not matches else [d for d in diffs if "scene" not in d],
        "first_scene": first,
    }


def stored_digests(path) -> tuple[str, np.ndarray]:
    """``(benchmark_hash, scene digests (K, 32) uint8)`` of a finished store."""
    path = Path(path)
    arrays, attrs = store.read_group(path / fmt.IDENTITY_GROUP)
    return attrs["benchmark_hash"], arrays["scene_digest"]


def compare_stored(path, ref: dict) -> dict:
    """:func:`compare_reference` for a finished store, with the versions it was built with."""
    attrs = store.root_attrs(path)
    bench, digests = stored_digests(path)
    out = compare_reference(ref, bench, digests, attrs.get("toolkit_version", "?"), attrs.get("dependencies", {}))
    out["name"] = ref.get("name", "reference")
    out["benchmark_hash"] = bench
    return out


def describe(cmp: dict) -> str:
    """One line for people: "matches the reference build (small.json)" or what differs."""
    name = cmp.get("name", "reference")
    if cmp["matches"]:
        return f"matches the reference build ({name})"
    return f"differs from the reference build ({name}): " + "; ".join(cmp["differences"] or ["unknown difference"])


def write_reference(path, record: dict) -> None:
    """Write a reference-build record as JSON. An existing file is replaced only when it is itself a
    reference-build file (the toolkit never overwrites what it did not write)."""
    path = Path(path)
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            old = None
        if not isinstance(old, dict) or old.get("format") != REFERENCE_FORMAT:
            raise InputError(f"{path}: exists and is not a sixdtg reference-build file; choose a new file name")
    atomic_write_text(path, json.dumps(record, indent=1) + "\n")


def leaderboard_notice(path, entries: list) -> str | None:
    """Why a result on the dataset at ``path`` cannot join a leaderboard group, or None when some entry
    has its benchmark hash. Names how the dataset compares with its reference build when the store
    records one (``sixdtg build --config``)."""
    attrs = store.root_attrs(path)
    bench = attrs.get("benchmark_hash")
    if bench is None or any((e.get("dataset") or {}).get("hash") == bench for e in entries):
        return None
    text = (
        f"no leaderboard entry has this dataset's benchmark hash {bench[:12]}, so this result cannot join a "
        "leaderboard group"
    )
    ref = attrs.get("reference")
    if ref is None:
        return text + (
            "; the reference entries are on the builds of configs/*.json: build with "
            "'sixdtg build --config configs/NAME.json' to compare with one"
        )
    return text + "; this dataset " + describe(compare_stored(path, ref))
