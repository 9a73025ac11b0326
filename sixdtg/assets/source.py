"""The record every asset source (ACRONYM/AGD files, the procedural library) yields."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh


@dataclass(frozen=True)
class SourceObject:
    """One object as read from a source, before task labelling.

    asset_id : str, unique in the library (for ACRONYM files the file stem).
    category : 6DTG category name (see :mod:`sixdtg.vocab`).
    mesh : trimesh.Trimesh in metres, in the frame of the grasps (ACRONYM: scaled, un-centred).
    grasps : (G, 4, 4) float64, successful stable grasps ``T_obj_gripper`` (ACRONYM convention).
    grasp_index : (G,) int64, row of each grasp in the source file.
    quality : (G,) float64 in [0, 1].
    widths : (G,) float64 contact widths (m) of sampled grasps, or None (ACRONYM/AGD: unknown).
    task_sets : task name -> (K,) int64 indices into ``grasps`` (AGD ``good_*`` sets), may be empty.
    face_parts : (F,) int16 part index per mesh face, or None when the source has no part labels.
    part_names : names for the values of ``face_parts``.
    metadata : JSON-able dict (scale, mass, source paths, split, ...).
    """

    asset_id: str
    category: str
    mesh: trimesh.Trimesh
    grasps: np.ndarray
    grasp_index: np.ndarray
    quality: np.ndarray
    widths: np.ndarray | None = None
    task_sets: dict = field(default_factory=dict)
    face_parts: np.ndarray | None = None
    part_names: tuple = ()
    metadata: dict = field(default_factory=dict)
