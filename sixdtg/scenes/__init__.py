"""Cluttered tabletop scenes: object placement, lift cubes, and collision-free scene-level grasps.

Recipe (the paper's, "following ACRONYM", with Contact-GraspNet's table and stable-pose choice):

* Scene i draws all its randomness from ``default_rng([seed, i])``, so any scene can be rebuilt alone
  and the result does not depend on the number of workers.
* Its split is drawn first: ``test_novel`` with probability ``novel_scene_fraction``, else ``train``
  or ``test`` by ``train_fraction``. train/test scenes use only seen objects; ``test_novel`` scenes
  use held-out objects where the category has them.
* 3-6 objects (``min_objects``..``max_objects``) of different categories are placed one by one. Each
  gets a stable pose (the quasi-static search, :func:`resting_facets`, probability > ``stable_threshold``,
  chosen uniformly as in Contact-GraspNet), a uniform yaw, and a centre of mass at a position drawn
  from a 2-D Gaussian (``sigma``) around the table centre. A position is rejected when the object's
  footprint leaves the table top (minus ``margin``) or when it comes closer than ``clearance`` to an
  object or cube placed before (python-fcl distance). After ``max_tries`` rejections the object is
  skipped and the skip is recorded.
* Objects of lifted categories (``annotations/vocabulary.json``: knife, scissors) rest on a cube that
  puts their lowest point ``lift_height`` (5 cm) above the table, centred under their centre of mass.
* Every object-level grasp is moved into the world frame. It is dropped when the gripper, as fcl boxes
  at full opening, touches the table, a cube or another object. The object itself is not checked
  again: a rigid motion does not change gripper-object contact, so the object-level check
  (collision-free at full opening for sampled grasps, the source's own check for ACRONYM/AGD) is the
  tolerance, unchanged.

The world frame has z up, the table top at z = 0 and its centre at the origin.

Modules: :mod:`~sixdtg.scenes.config` (configs and the table), :mod:`~sixdtg.scenes.asset_table` (the assets as
the builder sees them, the asset table), :mod:`~sixdtg.scenes.stable_poses` (stable resting poses), :mod:`~sixdtg.scenes.placement` (one scene's objects),
:mod:`~sixdtg.scenes.pruning` (its collision-free grasps) and :mod:`~sixdtg.scenes.build` (the stage).
Scenes are read back through :class:`sixdtg.reader.StoreReader`.
"""

from sixdtg.scenes.asset_table import SceneAsset, asset_table, load_scene_assets
from sixdtg.scenes.build import build_scenes, build_shard, summarize_scenes
from sixdtg.scenes.config import SceneConfig, Table, TableConfig, make_table
from sixdtg.scenes.placement import generate_scene
from sixdtg.scenes.pruning import prune_grasps, scene_geometry
from sixdtg.scenes.stable_poses import stable_poses

__all__ = [
    "SceneAsset",
    "SceneConfig",
    "Table",
    "TableConfig",
    "asset_table",
    "build_scenes",
    "build_shard",
    "generate_scene",
    "load_scene_assets",
    "make_table",
    "prune_grasps",
    "scene_geometry",
    "stable_poses",
    "summarize_scenes",
]
