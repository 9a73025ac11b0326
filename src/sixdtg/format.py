"""On-disk formats of sixdtg: versions, file names, array names, shapes, dtypes, units and frames.

This module is the one place that defines them; ``docs/formats.md`` explains them in prose. Every
file sixdtg writes records its format name and version. Units are metres and radians; a transform
``T_a_b`` (4, 4) maps points in frame b into frame a.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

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

NO_TASK = 0
"""Task mask of a stable grasp with no task."""


@dataclass(frozen=True)
class ArraySpec:
    path: str
    dtype: str
    shape: str
    doc: str


ASSET_ARRAYS = (
    ArraySpec("mesh/vertices", "float64", "(V, 3)", "object mesh vertices, metres, object frame (ACRONYM: scaled, un-centred)"),
    ArraySpec("mesh/faces", "int32", "(F, 3)", "triangle vertex indices"),
    ArraySpec("mesh/face_parts", "int16", "(F,)", "part index per face (procedural sources only); names in attr part_names"),
    ArraySpec("grasps/transforms", "float64", "(G, 4, 4)", "T_obj_gripper, ACRONYM Panda convention"),
    ArraySpec("grasps/source_index", "int64", "(G,)", "row of the grasp in the source ACRONYM file"),
    ArraySpec("grasps/quality", "float32", "(G,)", "grasp quality in [0, 1]"),
    ArraySpec("grasps/width", "float32", "(G,)", "distance between the finger-pad contacts, metres (NaN if a pad misses)"),
    ArraySpec("grasps/contacts", "float32", "(G, 2, 3)", "finger-pad contact points, object frame, metres"),
    ArraySpec("grasps/task_mask", "uint8", "(G,)", "bit t set when the grasp is a task-t grasp (task ids from annotations); 0 = stable only"),
    ArraySpec("task_points/points", "float32", "(P, 3)", "surface sample, object frame, metres"),
    ArraySpec("task_points/normals", "float32", "(P, 3)", "outward unit normals of the sample"),
    ArraySpec("task_points/mask", "uint8", "(P,)", "bit t set when the point is a task-t point"),
)
ASSET_ATTRS = ("format", "format_version", "asset_id", "category", "source", "part_names", "metadata_json")


def check_version(path, found_format, found_version, expected_format: str, expected_version: int):
    """Raise a clear error when a file is of another format or version."""
    if found_format != expected_format:
        raise InputError(f"{path}: format is {found_format!r}, expected {expected_format!r}")
    if found_version != expected_version:
        raise FormatVersionError(
            f"{path}: format version {found_version} of {expected_format}, this sixdtg reads version "
            f"{expected_version}; rebuild it with this version of sixdtg"
        )


