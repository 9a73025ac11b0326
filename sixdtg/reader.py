"""The one reader of a dataset store: every module that reads a store goes through here.

A store (``docs/formats.md``) is a zarr v3 folder written by the stages: the asset table
(``assets/``), scene shards (``scenes/NNNNN``), view shards (``views/NNNNN``) and the triplet table.
:class:`StoreReader` opens one, checks its format, version and completeness, and gives

* the asset table (:class:`AssetTable`: ids, categories, stable poses);
* scene ``i`` as named records (:class:`Scene` of :class:`SceneObject` and :class:`Cube`);
* the scene-level grasps of a scene, optionally of one object and one task
  (:meth:`StoreReader.grasps`), reading only the chunks that hold them;
* whole scene shards (:meth:`StoreReader.scene_shard`, what scoring and summaries stream through) and
  their iteration.

Array names come from :data:`sixdtg.format.SCENE_ARRAYS` and :data:`sixdtg.format.ASSET_TABLE_ARRAYS`.
Each reader holds one cache: the last few whole shards it read and the open chunk handles. The per-view
arrays and the triplet table are read by :class:`sixdtg.dataset.Dataset`, which is built on this reader.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Collection, Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from sixdtg import format as fmt
from sixdtg import store
from sixdtg.errors import InputError
from sixdtg.vocab import has_task

SCENE_FIELDS = tuple(a.path for a in fmt.SCENE_ARRAYS)
"""Every array of a scene shard, in :data:`sixdtg.format.SCENE_ARRAYS` order."""
GRASP_FIELDS = tuple(n.removeprefix("grasp_") for n in SCENE_FIELDS if n.startswith("grasp_") and n != "grasp_offsets")
"""The per-grasp arrays of a scene, without their ``grasp_`` prefix: pose, object, task_mask, source, width."""


# --- records ----------------------------------------------------------------------------------------


class SceneObject(NamedTuple):
    """One placed object of a scene (placement order; object k has instance id OBJECT_INSTANCE_BASE + k).

    A named record: read its fields by name (``o.asset``, ``o.pose``)."""

    asset: int
    """Row of the asset table."""
    pose: np.ndarray
    """(4, 4) float64 T_world_obj."""
    stable: int
    """Index of the stable pose used, within the asset's stable poses."""
    support: int
    """:data:`sixdtg.format.SUPPORT_TABLE` or :data:`sixdtg.format.SUPPORT_CUBE`."""
    cube: int
    """Index of the object's lift cube within the scene, -1 if it stands on the table."""


class Cube(NamedTuple):
    """A lift cube of a scene: its (4, 4) T_world_cube (centre) and its (3,) size in metres."""

    pose: np.ndarray
    extents: np.ndarray


@dataclass
class Scene:
    """One scene: its global index, split (index into :data:`sixdtg.format.SPLITS`), placed objects,
    lift cubes and the asset rows of the objects that could not be placed."""

    index: int
    split: int
    objects: list[SceneObject] = field(default_factory=list)
    cubes: list[Cube] = field(default_factory=list)
    skipped: list[int] = field(default_factory=list)

    @property
    def split_name(self) -> str:
        return fmt.SPLITS[self.split]


@dataclass(frozen=True)
class AssetTable:
    """The store's asset table: row ``i`` is asset ``ids[i]`` of the library at ``library``."""

    ids: list[str]
    category: np.ndarray
    """(A,) int category id per row."""
    library: str
    arrays: dict[str, np.ndarray]
    """Every array of :data:`sixdtg.format.ASSET_TABLE_ARRAYS` by name."""

    def __len__(self) -> int:
        return len(self.ids)

    def stable_poses(self, i: int) -> np.ndarray:
        """(S_i, 4, 4) T_support_obj stable poses of row ``i``."""
        o = self.arrays["stable_offsets"]
        return self.arrays["stable_poses"][o[i] : o[i + 1]]


# --- the reader ---------------------------------------------------------------------------------------


class StoreReader:
    """Read access to a store of any stage: ``StoreReader(path)``, then :meth:`require` the stage needed.

    Shards are cached per reader: the last ``shard_cache`` whole scene shards and up to 64 open chunk
    handles. Builders that write a store open a new reader once its scenes are complete.
    """

    def __init__(self, path: store.StrPath, *, shard_cache: int = 4) -> None:
        self.path = Path(path)
        self.attrs = store.root_attrs(self.path)
        if self.attrs.get("format") is None:
            raise InputError(f"{self.path}: not a sixdtg dataset store")
        fmt.check_version(
            self.path,
            self.attrs.get("format"),
            self.attrs.get("format_version"),
            fmt.DATASET_FORMAT,
            fmt.DATASET_VERSION,
        )
        self._shards: OrderedDict[tuple[int, tuple[str, ...]], dict[str, np.ndarray]] = OrderedDict()
        self._shard_cache = shard_cache
        self._handles: OrderedDict[int, dict[str, Any]] = OrderedDict()
        self._assets: AssetTable | None = None

    # --- stages and configs
    def require(self, stage: str) -> StoreReader:
        """Raise InputError naming the command to run when ``stage`` ("scenes" or "render") is not complete."""
        if stage == "scenes" and not self.attrs.get("scenes_complete"):
            raise InputError(
                f"{self.path}: scenes are not complete; finish them first with 'sixdtg build-scenes' (same command)"
            )
        if stage == "render" and not self.attrs.get("render_complete"):
            raise InputError(
                f"{self.path}: views are not rendered (or the render did not finish); run 'sixdtg render {self.path}'"
            )
        if stage not in ("scenes", "render"):
            raise ValueError(f"unknown stage {stage!r}")
        return self

    @property
    def scenes_per_shard(self) -> int:
        return int(self.scene_config["scenes_per_shard"])

    @property
    def scene_config(self) -> dict[str, Any]:
        """The scene stage's config as stored (a dict of :class:`sixdtg.scenes.SceneConfig` fields)."""
        return self.attrs["config"]["scenes"]

    @property
    def n_scenes(self) -> int:
        return int(self.scene_config["n_scenes"])

    # --- the asset table
    @property
    def assets(self) -> AssetTable:
        if self._assets is None:
            arrays, attrs = store.read_group(self.path / fmt.ASSETS_GROUP)
            self._assets = AssetTable(
                list(attrs["asset_ids"]),
                np.asarray(arrays["category"]),
                str(attrs.get("library", self.attrs.get("library", ""))),
                arrays,
            )
        return self._assets

    # --- scene shards
    def shard_names(self) -> list[str]:
        """The complete scene shards, in order."""
        return store.complete_groups(self.path / fmt.SCENES_GROUP)

    def scene_shard(self, shard: int, names: Iterable[str] | None = None) -> dict[str, np.ndarray]:
        """Arrays of one whole scene shard (``names``: a subset of :data:`SCENE_FIELDS`, default all)."""
        key = (int(shard), tuple(names) if names is not None else SCENE_FIELDS)
        if key in self._shards:
            self._shards.move_to_end(key)
            return self._shards[key]
        for (s, have), arrays in self._shards.items():  # a cached read of more arrays serves a subset
            if s == key[0] and set(key[1]) <= set(have):
                return {n: arrays[n] for n in key[1]}
        arrays, _ = store.read_group(self.path / fmt.SCENES_GROUP / store.shard_name(shard), list(key[1]))
        self._shards[key] = arrays
        while len(self._shards) > self._shard_cache:
            self._shards.popitem(last=False)
        return arrays

    def iter_scene_shards(self, names: Iterable[str] | None = None) -> Iterator[tuple[str, dict[str, np.ndarray]]]:
        """Yield ``(shard name, arrays)`` of every complete scene shard (not cached: one pass)."""
        sdir = self.path / fmt.SCENES_GROUP
        for name in self.shard_names():
            arrays, _ = store.read_group(sdir / name, list(names) if names is not None else None)
            yield name, arrays

    def locate(self, scene: int) -> tuple[int, int]:
        """``(shard, row within the shard)`` of a scene."""
        if not 0 <= scene < self.n_scenes:
            raise InputError(f"{self.path}: scene {scene} out of range [0, {self.n_scenes})")
        return divmod(int(scene), self.scenes_per_shard)

    def scene(self, index: int) -> Scene:
        """Scene ``index`` as named records."""
        shard, k = self.locate(index)
        return scene_from_shard(self.scene_shard(shard), k)

    def scene_rows(self, index: int, names: Collection[str]) -> dict[str, np.ndarray]:
        """The rows of scene ``index`` of the named arrays (``obj_*``, ``grasp_*``, ``cube_*``, ``skip_*``),
        sliced by their offsets out of the cached whole shard."""
        shard, k = self.locate(index)
        need = set(names) | {f"{_group_of(n)}_offsets" for n in names}
        a = self.scene_shard(shard, [n for n in SCENE_FIELDS if n in need])
        return {n: a[n][slice(*_bounds(a, _group_of(n), k))] for n in names}

    # --- scene-level grasps
    def grasps(
        self, scene: int, object: int | None = None, task: int | None = None, names: Collection[str] = GRASP_FIELDS
    ) -> dict[str, np.ndarray]:
        """The grasp arrays (``names`` of :data:`GRASP_FIELDS`) of one scene, of object ``object`` and task
        ``task`` when given, reading only the chunks that hold the scene."""
        shard, k = self.locate(scene)
        h = self._grasp_handles(shard)
        g0, g1 = int(h["offsets"][k]), int(h["offsets"][k + 1])
        want = (
            set(names) | ({"object"} if object is not None else set()) | ({"task_mask"} if task is not None else set())
        )
        g = {n: h[n][g0:g1] for n in GRASP_FIELDS if n in want}
        if object is None and task is None:
            return {n: g[n] for n in names}
        sel = select_grasps(g["object"], g["task_mask"] if task is not None else None, object, task)
        return {n: g[n][sel] for n in names}

    def _grasp_handles(self, shard: int) -> dict[str, Any]:
        if shard in self._handles:
            self._handles.move_to_end(shard)
            return self._handles[shard]
        sp = self.path / fmt.SCENES_GROUP / store.shard_name(shard)
        arrs = store.open_arrays(sp, ["grasp_offsets", *(f"grasp_{n}" for n in GRASP_FIELDS)])
        out: dict[str, Any] = {n.removeprefix("grasp_"): a for n, a in arrs.items()}
        out["offsets"] = out["offsets"][...]
        self._handles[shard] = out
        while len(self._handles) > 64:
            self._handles.popitem(last=False)
        return out


# --- helpers on shard arrays ----------------------------------------------------------------------------


def _group_of(name: str) -> str:
    return name.split("_", 1)[0] if name.split("_", 1)[0] in ("obj", "cube", "skip", "grasp") else "scene"


def _bounds(a: dict[str, np.ndarray], group: str, k: int) -> tuple[int, int]:
    if group == "scene":
        return k, k + 1
    o = a[f"{group}_offsets"]
    return int(o[k]), int(o[k + 1])


def scene_from_shard(a: dict[str, np.ndarray], k: int) -> Scene:
    """Scene row ``k`` of a whole shard's arrays as records."""
    o0, o1 = _bounds(a, "obj", k)
    c0, c1 = _bounds(a, "cube", k)
    q0, q1 = _bounds(a, "skip", k)
    objs = [
        SceneObject(
            int(a["obj_asset"][i]),
            a["obj_pose"][i],
            int(a["obj_stable"][i]),
            int(a["obj_support"][i]),
            int(a["obj_cube"][i]),
        )
        for i in range(o0, o1)
    ]
    cubes = [Cube(a["cube_pose"][j], a["cube_extents"][j]) for j in range(c0, c1)]
    return Scene(
        int(a["scene_index"][k]), int(a["scene_split"][k]), objs, cubes, [int(x) for x in a["skip_asset"][q0:q1]]
    )


def select_grasps(
    objects: np.ndarray, task_masks: np.ndarray | None, object: int | None, task: int | None
) -> np.ndarray:
    """(G,) bool: the grasps of ``object`` (all when None) that carry ``task`` (any when None): "the grasps
    of object k with task bit t", written once."""
    sel = np.ones(len(objects), bool) if object is None else (np.asarray(objects) == object)
    if task is not None:
        sel &= has_task(task_masks, task)
    return sel


def grasp_object_rows(a: dict[str, np.ndarray]) -> np.ndarray:
    """(G,) int64 row in the shard's ``obj_*`` arrays of each grasp of a whole shard."""
    counts = np.diff(a["grasp_offsets"])
    return np.repeat(np.asarray(a["obj_offsets"][:-1], np.int64), counts) + np.asarray(a["grasp_object"], np.int64)
