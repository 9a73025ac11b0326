"""On-disk formats of sixdtg: versions, file names, array names, shapes, dtypes, units and frames.

This module is the one place that defines them; ``docs/formats.md`` explains them in prose. Every
file sixdtg writes records its format name and version. Units are metres and radians; a transform
``T_a_b`` (4, 4) maps points in frame b into frame a.
"""

from __future__ import annotations

from dataclasses import dataclass

from sixdtg.errors import FormatVersionError, InputError

# --- asset library -------------------------------------------------------------------------------
ASSET_LIBRARY_FORMAT = "sixdtg-assets"
ASSET_LIBRARY_VERSION = 1
MANIFEST = "manifest.json"
"""Library root file: format, format_version, toolkit_version, source, config, objects, report."""
OBJECTS_DIR = "objects"
"""One HDF5 file per object: ``objects/<asset_id>.h5``."""
SOURCE_DIR = "source"
"""For generated sources (procedural): the ACRONYM-layout folder the library was read from."""
LOCK = ".lock"


@dataclass(frozen=True)
class ArraySpec:
    path: str
    dtype: str
    shape: str
    doc: str


# the arrays of an asset file, by name (ASSET_ARRAYS documents each)
MESH_VERTICES = "mesh/vertices"
MESH_FACES = "mesh/faces"
MESH_FACE_PARTS = "mesh/face_parts"
GRASP_TRANSFORMS = "grasps/transforms"
GRASP_SOURCE_INDEX = "grasps/source_index"
GRASP_QUALITY = "grasps/quality"
GRASP_WIDTH = "grasps/width"
GRASP_CONTACTS = "grasps/contacts"
GRASP_TASK_MASK = "grasps/task_mask"
TASK_POINTS = "task_points/points"
TASK_POINT_NORMALS = "task_points/normals"
TASK_POINT_MASK = "task_points/mask"

ASSET_ARRAYS = (
    ArraySpec(
        MESH_VERTICES, "float64", "(V, 3)", "object mesh vertices, metres, object frame (ACRONYM: scaled, un-centred)"
    ),
    ArraySpec(MESH_FACES, "int32", "(F, 3)", "triangle vertex indices"),
    ArraySpec(
        MESH_FACE_PARTS, "int16", "(F,)", "part index per face (procedural sources only); names in attr part_names"
    ),
    ArraySpec(GRASP_TRANSFORMS, "float64", "(G, 4, 4)", "T_obj_gripper, ACRONYM Panda convention"),
    ArraySpec(GRASP_SOURCE_INDEX, "int64", "(G,)", "row of the grasp in the source ACRONYM file"),
    ArraySpec(GRASP_QUALITY, "float32", "(G,)", "grasp quality in [0, 1]"),
    ArraySpec(GRASP_WIDTH, "float32", "(G,)", "distance between the finger-pad contacts, metres (NaN if a pad misses)"),
    ArraySpec(GRASP_CONTACTS, "float32", "(G, 2, 3)", "finger-pad contact points, object frame, metres"),
    ArraySpec(
        GRASP_TASK_MASK,
        "uint8",
        "(G,)",
        "bit t set when the grasp is a task-t grasp (task ids from annotations); 0 = stable only",
    ),
    ArraySpec(TASK_POINTS, "float32", "(P, 3)", "surface sample, object frame, metres"),
    ArraySpec(TASK_POINT_NORMALS, "float32", "(P, 3)", "outward unit normals of the sample"),
    ArraySpec(TASK_POINT_MASK, "uint8", "(P,)", "bit t set when the point is a task-t point"),
)


def check_version(
    path: object, found_format: object, found_version: object, expected_format: str, expected_version: int
) -> None:
    """Raise a clear error when a file is of another format or version."""
    if found_format != expected_format:
        raise InputError(f"{path}: format is {found_format!r}, expected {expected_format!r}")
    if found_version != expected_version:
        raise FormatVersionError(
            f"{path}: format version {found_version} of {expected_format}, this sixdtg reads version "
            f"{expected_version}; rebuild it with this version of sixdtg"
        )


# --- dataset store (zarr v3) ---------------------------------------------------------------------
DATASET_FORMAT = "sixdtg-dataset"
DATASET_VERSION = 3
"""2: machine-independent benchmark identity (identity group, benchmark_hash, canonical stable poses,
visibility-grid targets); version 1 stores are rebuilt."""
SCENES_GROUP = "scenes"
"""``DATASET/scenes/shard-NNNNN``: one zarr group per shard of ``scenes_per_shard`` scenes."""
ASSETS_GROUP = "assets"
"""``DATASET/assets``: the asset table used by the scenes (ids, categories, stable poses)."""
SHARD_PREFIX = "shard-"
SPLITS = ("train", "test", "test_novel", "val")
"""Scene splits: train/test scenes use only seen objects; test_novel scenes use held-out objects; val
scenes (for model selection) are a seeded share of the would-be train scenes, also of seen objects."""
SUPPORT_TABLE, SUPPORT_CUBE = 0, 1
INSTANCE_TABLE = 0
"""Instance ids in a scene: 0 the table, 1..C the lift cubes, then the objects (see OBJECT_INSTANCE_BASE)."""
OBJECT_INSTANCE_BASE = 16
"""Object k of a scene (0-based, placement order) has instance id OBJECT_INSTANCE_BASE + k; cube j has 1 + j."""

ASSET_TABLE_ARRAYS = (
    ArraySpec("category", "int8", "(A,)", "category id of each asset (annotations/vocabulary.json order)"),
    ArraySpec("held_out", "bool", "(A,)", "asset is held out of train (used only in test_novel scenes)"),
    ArraySpec("stable_offsets", "int64", "(A+1,)", "packed offsets into stable_poses"),
    ArraySpec("stable_poses", "float64", "(S, 4, 4)", "T_support_obj: rests the object on the plane z = 0"),
    ArraySpec("stable_probs", "float64", "(S,)", "probability of each stable pose (trimesh), renormalised per asset"),
    ArraySpec("closing_offsets", "int64", "(A+1,)", "packed offsets into closing_reason and closing_opening"),
    ArraySpec("closing_reason", "int8", "(G,)", "the verdict's (a)-(b) on the object alone, per object-level grasp"),
    ArraySpec(
        "closing_opening", "float64", "(G,)", "the widest free opening on the object alone, metres (NaN if none)"
    ),
)
"""The asset table; attrs: asset_ids (list of str, index = asset index), library (path), library_digest."""

SCENE_ARRAYS = (
    ArraySpec("scene_index", "int64", "(K,)", "global index of each scene in the shard"),
    ArraySpec("scene_split", "int8", "(K,)", "index into SPLITS"),
    ArraySpec("obj_offsets", "int64", "(K+1,)", "packed offsets of the objects of each scene"),
    ArraySpec("obj_asset", "int32", "(O,)", "asset index (into the asset table)"),
    ArraySpec("obj_category", "int8", "(O,)", "category id"),
    ArraySpec("obj_pose", "float64", "(O, 4, 4)", "T_world_obj"),
    ArraySpec("obj_stable", "int32", "(O,)", "index of the stable pose used (within the asset's poses)"),
    ArraySpec("obj_support", "int8", "(O,)", "SUPPORT_TABLE or SUPPORT_CUBE"),
    ArraySpec("obj_cube", "int32", "(O,)", "index of the object's lift cube within the scene, -1 if none"),
    ArraySpec(
        "obj_pruned", "int32", "(O,)", "collision-free grasps of the object dropped by the verdict's (a) and (b)"
    ),
    ArraySpec(
        "obj_tasks_lost",
        "uint8",
        "(O,)",
        "bit mask of the tasks the object-level grasps carry and no scene-level grasp does",
    ),
    ArraySpec("cube_offsets", "int64", "(K+1,)", "packed offsets of the lift cubes of each scene"),
    ArraySpec("cube_pose", "float64", "(C, 4, 4)", "T_world_cube (cube centre)"),
    ArraySpec("cube_extents", "float64", "(C, 3)", "cube size, metres"),
    ArraySpec("skip_offsets", "int64", "(K+1,)", "packed offsets of the objects that could not be placed"),
    ArraySpec("skip_asset", "int32", "(Q,)", "asset index of each skipped object"),
    ArraySpec("grasp_offsets", "int64", "(K+1,)", "packed offsets of the scene-level grasps of each scene"),
    ArraySpec(
        "grasp_pose", "float32", "(G, 4, 4)", "T_world_gripper of each grasp that opens and closes on its object"
    ),
    ArraySpec("grasp_object", "int8", "(G,)", "object index within the scene (0-based, placement order)"),
    ArraySpec("grasp_task_mask", "uint8", "(G,)", "task bit mask (bit = task id); 0 = stable only"),
    ArraySpec("grasp_source", "int32", "(G,)", "row of the grasp in the asset's object-level grasps"),
    ArraySpec("grasp_width", "float32", "(G,)", "contact width, metres (NaN if unknown)"),
    ArraySpec("grasp_opening", "float32", "(G,)", "pre-grasp opening between the finger pads, metres"),
    ArraySpec("n_checked", "int64", "(K,)", "object-level grasps checked per scene"),
)
"""One shard of scenes; shard attrs: shard, first_scene, n_scenes."""


# --- rendered views and triplets (same dataset store) ----------------------------------------------
VIEWS_GROUP = "views"
"""``DATASET/views/shard-NNNNN``: ``views_per_shard`` views, each array sharded with one chunk per view."""
TRIPLETS_GROUP = "triplets"
"""``DATASET/triplets``: the triplet table, written when every view shard is complete."""
IDENTITY_GROUP = "identity"
"""``DATASET/identity``: ``scene_digest`` (K, 32) uint8, the sha256 of each scene's identity; attrs
``benchmark_hash`` and ``identity_version`` (:mod:`sixdtg.identity`)."""
RENDER_PENDING = ".render-pending.json"
"""While a render is under way: its render config and backend (JSON), written when it starts and deleted
when it completes (the root attributes then take them). A resumed render must match it."""
POINT_ENCODINGS = ("float32", "float16", "int16_mm")
"""How ``points`` are stored: float32 metres, float16 metres, or int16 millimetres (chosen by measurement,
see ``docs/dataset.md``)."""
NO_CATEGORY = -1
"""Category of points on the table or a lift cube."""

VIEW_ARRAYS = (
    ArraySpec("view_index", "int64", "(V,)", "global view index = scene_index * views_per_scene + j"),
    ArraySpec("scene_index", "int64", "(V,)", "scene of the view"),
    ArraySpec("T_world_cam", "float64", "(V, 4, 4)", "camera pose, OpenCV camera frame (x right, y down, z forward)"),
    ArraySpec("intrinsics", "float64", "(V, 6)", "fx, fy, cx, cy, width, height"),
    ArraySpec("points", "see POINT_ENCODINGS", "(V, N, 3)", "points in the camera frame, resampled to N"),
    ArraySpec(
        "instance",
        "int16",
        "(V, N)",
        "instance id of each point (INSTANCE_TABLE, 1 + cube, OBJECT_INSTANCE_BASE + object)",
    ),
    ArraySpec(
        "category", "int8", "(V, N)", "category id of the object under each point, NO_CATEGORY for table and cubes"
    ),
    ArraySpec("task_mask", "uint8", "(V, N)", "task bit mask: the point is a task-oriented point of its object"),
    ArraySpec("n_valid", "int64", "(V,)", "valid depth pixels before resampling"),
)

TRIPLET_ARRAYS = (
    ArraySpec("view_index", "int64", "(T,)", "view of the triplet"),
    ArraySpec("scene_index", "int64", "(T,)", "scene of the triplet"),
    ArraySpec(
        "object", "int8", "(T,)", "target object index within the scene (instance = OBJECT_INSTANCE_BASE + object)"
    ),
    ArraySpec("category", "int8", "(T,)", "target category id"),
    ArraySpec("task", "int8", "(T,)", "task id"),
    ArraySpec("split", "int8", "(T,)", "index into SPLITS"),
    ArraySpec("asset", "int32", "(T,)", "asset index of the target"),
    ArraySpec("n_points", "int32", "(T,)", "points of the target in the view"),
    ArraySpec("n_gt", "int32", "(T,)", "ground-truth task grasps of the target"),
)


def triplet_id(scene: int, view: int, obj: int, task: str) -> str:
    """Stable string id of a triplet: ``s<scene>-v<view in scene>-o<object>-<task>``."""
    return f"s{scene:06d}-v{view}-o{obj}-{task}"


def parse_triplet_id(tid: str) -> tuple[int, int, int, str]:
    """``(scene, view in scene, object, task)`` of a triplet id (:func:`triplet_id`); InputError if malformed."""
    try:
        s, v, o, task = tid.split("-", 3)
        if s[0] != "s" or v[0] != "v" or o[0] != "o":
            raise ValueError
        return int(s[1:]), int(v[1:]), int(o[1:]), task
    except (ValueError, IndexError):
        raise InputError(f"triplet id {tid!r} is not of the form s<scene>-v<view>-o<object>-<task>") from None


# --- the benchmark's two tracks ----------------------------------------------------------------------
ONE_STAGE = "one-stage"
"""Grasp poses predicted from the cloud (a predictions file)."""
TWO_STAGE = "two-stage"
"""A task label for each given candidate grasp (a two-stage file)."""
TRACKS = (TWO_STAGE, ONE_STAGE)
"""The tracks, in the order the leaderboard, its pages and its tables list them (the paper's order)."""
MANY_GRASPS = 100
"""A one-stage submission with more grasps than this for some triplet is flagged on the leaderboard:
success_rate@all rises with the number of grasps sent (random poses: 72% with 100, 92% with 1000)."""

# --- predictions file (benchmark submissions) ------------------------------------------------------
PREDICTIONS_FORMAT = "sixdtg-predictions"
PREDICTIONS_VERSION = 1
MAX_GRASPS_PER_TRIPLET = 1000
"""Cap on predicted grasps per triplet (a submission over it is refused, code E050)."""
MAX_PREDICTIONS_BYTES = 4 * 1024**3
"""Largest predictions file read."""
PREDICTION_ATTRS = ("format", "format_version", "dataset_hash", "split", "method")
PREDICTION_ARRAYS = (
    ArraySpec("triplet_ids", "fixed-length ASCII bytes", "(T,)", "stable triplet ids (sixdtg.format.triplet_id)"),
    ArraySpec(
        "offsets",
        "int64",
        "(T+1,)",
        "predictions of triplet i are rows offsets[i]:offsets[i+1]; offsets[0] = 0, offsets[T] = M",
    ),
    ArraySpec(
        "transforms",
        "float32 or float64",
        "(M, 4, 4)",
        "T_cam_gripper in the view's OpenCV camera frame, ACRONYM gripper convention",
    ),
    ArraySpec("scores", "float32 or float64", "(M,)", "confidence; higher is better (ranks the top-k)"),
    ArraySpec("widths", "float32 or float64", "(M,)", "optional: predicted opening, metres"),
)

# --- two-stage submissions (the paper's two-stage track) --------------------------------------------
TWO_STAGE_FORMAT = "sixdtg-two-stage"
TWO_STAGE_VERSION = 1
TWO_STAGE_ATTRS = ("format", "format_version", "dataset_hash", "split", "method")
TWO_STAGE_ARRAYS = (
    ArraySpec(
        "triplet_ids",
        "fixed-length ASCII bytes",
        "(T,)",
        "stable triplet ids (sixdtg.format.triplet_id), each triplet of the split once",
    ),
    ArraySpec(
        "offsets",
        "integer",
        "(T+1,)",
        "labels of triplet i are rows offsets[i]:offsets[i+1]; offsets[0] = 0, offsets[T] = M",
    ),
    ArraySpec("labels", "integer", "(M,)", "task id assigned to each candidate, in candidate order; -1 = none"),
    ArraySpec("scores", "float", "(M,)", "optional: confidence of each label (not scored)"),
)
"""Arrays and attributes are read and checked by :mod:`sixdtg.benchmark.two_stage_file`."""

# --- leaderboard entries ---------------------------------------------------------------------------
ENTRY_FORMAT = "sixdtg-leaderboard-entry"
ENTRY_VERSION = 2
"""Version 2 adds ``track``, ``uses_gt_grasps``, the kind ``bracket`` and ``grasps_per_triplet``;
version 1 entries are migrated on reading (:func:`sixdtg.benchmark.leaderboard.migrate_entry`)."""

# --- baseline checkpoints (torch.save of a dict; sixdtg.baselines.train) --------------------------
CHECKPOINT_FORMAT = "sixdtg-checkpoint"
CHECKPOINT_VERSION = 1
"""Keys: format, format_version, method, state_dict, model_config, train_config, dataset_hash (the
training dataset's benchmark hash), loss_history, train_seconds (training only, validation excluded)."""
HISTORY_FORMAT = "sixdtg-train-history"
HISTORY_VERSION = 1
"""The training history written beside a checkpoint (``NAME.history.json``): loss per step and the
validation metrics against step (:mod:`sixdtg.baselines.train`; drawn by ``sixdtg show curve``)."""
RESUME_FORMAT = "sixdtg-train-resume"
RESUME_VERSION = 1
"""The state a training run saves every few hundred steps (``NAME.resume.pt``, torch.save of a dict):
format, format_version, train_config, dataset_hash, step, model, optimizer, scaler, loss, terms, val,
seconds, validation_seconds, torch_rng. ``--resume`` continues from it; it is removed when the run ends."""

# --- figures and pages (sixdtg.viz) ---------------------------------------------------------------
FIGURE_FORMAT = "sixdtg-figure"
"""PNG text chunks: ``sixdtg:format`` = "sixdtg-figure v1", ``sixdtg:figure`` (kind), ``sixdtg:camera``."""
FIGURE_VERSION = 1
PAGE_FORMAT = "sixdtg-page"
"""HTML ``<meta name="sixdtg-format" content="sixdtg-page v1">`` in every generated page."""
PAGE_VERSION = 1
