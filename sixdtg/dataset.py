"""Reading a finished dataset: (point cloud, object, task) triplets with their ground truth.

``open_dataset(path)`` gives a :class:`Dataset`: ``len(ds)``, ``ds[i]``, ``ds[id]`` and
``ds.iter_split(name)`` yield :class:`Triplet` records. It is built on the one store reader
(:class:`sixdtg.reader.StoreReader`) for the scenes and their grasps, and reads the per-view arrays
and the triplet table itself. The render stage that writes them is :mod:`sixdtg.render.views`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sixdtg import format as fmt
from sixdtg import store
from sixdtg.errors import InputError
from sixdtg.reader import StoreReader, grasp_object_rows, select_grasps
from sixdtg.render.config import RenderConfig, decode_points
from sixdtg.scenes.config import SceneConfig
from sixdtg.vocab import count_task, vocabulary


def dataset_summary(path: store.StrPath) -> dict[str, Any]:
    ds = open_dataset(path)
    voc = vocabulary()
    per_split = {s: int(np.count_nonzero(ds.table["split"] == i)) for i, s in enumerate(fmt.SPLITS)}
    per_task = {t: int(np.count_nonzero(ds.table["task"] == i)) for i, t in enumerate(voc.tasks)}
    return {
        "scenes": ds.n_scenes,
        "views": ds.n_views,
        "triplets": len(ds),
        "triplets_per_split": per_split,
        "triplets_per_task": per_task,
        "content_hash": ds.content_hash,
        "benchmark_hash": ds.benchmark_hash,
    }


# --- reading ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Triplet:
    """One (point cloud, object, task) triplet with its ground truth, in the view's camera frame.

    points (N, 3) float32; instance (N,) int16; category_labels (N,) int8; task_mask (N,) uint8;
    gt_grasps (K, 4, 4) T_cam_gripper of the target's scene-level grasps for the task; gt_widths (K,)
    their contact widths and gt_openings (K,) their pre-grasp openings (metres, the opening between the
    finger pads that the ground truth's pruning found free, :mod:`sixdtg.scenes.sweep`);
    stable_grasps (S, 4, 4) / stable_widths (S,) / stable_openings (S,): all the target's scene-level
    grasps (two-stage protocol).
    """

    id: str
    index: int
    split: str
    scene: int
    view: int
    object: int
    instance: int
    category: str
    task: str
    points: np.ndarray
    instance_labels: np.ndarray
    category_labels: np.ndarray
    task_mask: np.ndarray
    T_world_cam: np.ndarray
    intrinsics: np.ndarray
    gt_grasps: np.ndarray
    gt_widths: np.ndarray
    stable_grasps: np.ndarray
    stable_widths: np.ndarray
    gt_openings: np.ndarray
    stable_openings: np.ndarray


class Dataset:
    """Read access to a finished dataset: ``len(ds)``, ``ds[i]``, ``ds[id]``, ``ds.iter_split(name)``.

    Access to a triplet reads one chunk of each per-view array (zarr shard index), so its cost does
    not grow with the dataset; iterating a split streams in view order with bounded caches.
    """

    def __init__(self, path: store.StrPath) -> None:
        self.path = Path(path)
        self.reader = StoreReader(self.path).require("render")
        """The store's reader: scenes, their grasps and the asset table (:mod:`sixdtg.reader`)."""
        attrs = self.reader.attrs
        self.attrs = attrs
        self.content_hash = attrs["content_hash"]
        self.benchmark_hash = attrs["benchmark_hash"]
        """The machine-independent identity (:mod:`sixdtg.identity`): predictions and results key on it."""
        self.scene_cfg = SceneConfig.from_dict(attrs["config"]["scenes"])
        self.render_cfg = RenderConfig.from_dict(attrs["render_config"])
        self.table, _ = store.read_group(self.path / fmt.TRIPLETS_GROUP)
        self.n_scenes = self.scene_cfg.n_scenes
        self.n_views = self.n_scenes * self.render_cfg.views_per_scene
        self._ids: list[str] | None = None
        self._index: dict[str, int] | None = None
        self._handles: dict[int, tuple[Path, dict[str, Any]]] = {}
        self._cameras: tuple[int | None, np.ndarray | None] = (None, None)

    def __len__(self) -> int:
        return len(self.table["task"])

    @property
    def ids(self) -> list[str]:
        if self._ids is None:
            voc = vocabulary()
            vps = self.render_cfg.views_per_scene
            t = self.table
            self._ids = [
                fmt.triplet_id(int(s), int(v) % vps, int(o), voc.tasks[k])
                for s, v, o, k in zip(t["scene_index"], t["view_index"], t["object"], t["task"])
            ]
        return self._ids

    def index_of(self, tid: str) -> int:
        if self._index is None:
            self._index = {t: i for i, t in enumerate(self.ids)}
        try:
            return self._index[tid]
        except KeyError:
            fmt.parse_triplet_id(tid)
            raise InputError(f"{self.path}: no triplet {tid!r}") from None

    def split_indices(self, split: str) -> np.ndarray:
        if split not in fmt.SPLITS:
            raise InputError(f"unknown split {split!r}; valid splits: {', '.join(fmt.SPLITS)}")
        return np.nonzero(self.table["split"] == fmt.SPLITS.index(split))[0]

    def _shard(self, view: int) -> tuple[Path, dict[str, Any]]:
        s = view // self.render_cfg.views_per_shard
        if s not in self._handles:
            if len(self._handles) > 8:
                self._handles.pop(next(iter(self._handles)))
            sp = self.path / fmt.VIEWS_GROUP / store.shard_name(s)
            names = [a.path for a in fmt.VIEW_ARRAYS]
            try:
                self._handles[s] = (sp, store.open_arrays(sp, names))
            except InputError as exc:
                raise InputError(f"{exc}; rebuild it: delete {sp} and rerun 'sixdtg render {self.path}'") from None
        return self._handles[s]

    def view(self, view: int) -> dict[str, np.ndarray]:
        """Arrays of one view (points decoded to float32 metres)."""
        if not 0 <= view < self.n_views:
            raise InputError(f"view {view} out of range [0, {self.n_views})")
        sp, h = self._shard(view)
        r = view - (view // self.render_cfg.views_per_shard) * self.render_cfg.views_per_shard
        try:
            out = {k: store.read_row(a, r, sp) for k, a in h.items()}
        except InputError as exc:
            raise InputError(f"{exc}; rebuild it: delete {sp} and rerun 'sixdtg render {self.path}'") from None
        out["points"] = decode_points(out["points"], self.render_cfg.point_encoding)
        return out

    def camera(self, view: int) -> np.ndarray:
        """(4, 4) T_world_cam of a view (each view shard's cameras are read once, whole)."""
        s, r = divmod(int(view), self.render_cfg.views_per_shard)
        shard, cameras = self._cameras
        if shard != s or cameras is None:
            a, _ = store.read_group(self.path / fmt.VIEWS_GROUP / store.shard_name(s), ["T_world_cam"])
            cameras = a["T_world_cam"]
            self._cameras = (s, cameras)
        return cameras[r]

    def __getitem__(self, key: int | np.integer | str) -> Triplet:
        i = self.index_of(key) if isinstance(key, str) else int(key)
        if not 0 <= i < len(self):
            raise IndexError(f"triplet index {i} out of range [0, {len(self)})")
        t = self.table
        v = int(t["view_index"][i])
        return self._make(i, self.view(v))

    def _make(self, i: int, vw: dict[str, np.ndarray]) -> Triplet:
        voc = vocabulary()
        t = self.table
        scene, k, task = int(t["scene_index"][i]), int(t["object"][i]), int(t["task"][i])
        g = self.reader.grasps(scene)
        T_cw = np.linalg.inv(vw["T_world_cam"])
        mine = select_grasps(g["object"], None, k, None)
        gt = select_grasps(g["object"], g["task_mask"], k, task)
        to_cam = lambda P: T_cw @ P.astype(np.float64)  # noqa: E731
        return Triplet(
            id=self.ids[i],
            index=i,
            split=fmt.SPLITS[int(t["split"][i])],
            scene=scene,
            view=int(t["view_index"][i]),
            object=k,
            instance=fmt.OBJECT_INSTANCE_BASE + k,
            category=voc.categories[int(t["category"][i])],
            task=voc.tasks[task],
            points=vw["points"],
            instance_labels=vw["instance"],
            category_labels=vw["category"],
            task_mask=vw["task_mask"],
            T_world_cam=vw["T_world_cam"],
            intrinsics=vw["intrinsics"],
            gt_grasps=to_cam(g["pose"][gt]),
            gt_widths=g["width"][gt],
            stable_grasps=to_cam(g["pose"][mine]),
            stable_widths=g["width"][mine],
            gt_openings=g["opening"][gt],
            stable_openings=g["opening"][mine],
        )

    def iter_split(self, split: str) -> Iterator[Triplet]:
        """Yield the triplets of a split in view order, reading each view once."""
        idx = self.split_indices(split)
        order = idx[np.argsort(self.table["view_index"][idx], kind="stable")]
        cur: int = -1
        vw: dict[str, np.ndarray] = {}  # read at the first triplet (its view is never -1)
        for i in order:
            v = int(self.table["view_index"][i])
            if v != cur:
                cur, vw = v, self.view(v)
            yield self._make(int(i), vw)


def open_dataset(path: store.StrPath) -> Dataset:
    """Open a finished sixdtg dataset for reading."""
    return Dataset(path)


def grasps_per_category_task(path: store.StrPath) -> dict[str, dict[str, int]]:
    """Scene-level task grasps per category and task: ``{category: {task: count}}``."""
    voc = vocabulary()
    out = {c: {t: 0 for t in voc.tasks_of(c)} for c in voc.categories}
    names = ("obj_offsets", "obj_category", "grasp_offsets", "grasp_object", "grasp_task_mask")
    for _, a in StoreReader(path).iter_scene_shards(names):
        cats = a["obj_category"][grasp_object_rows(a)]
        for c in voc.categories:
            sel = cats == voc.category_id(c)
            for t in voc.tasks_of(c):
                out[c][t] += count_task(a["grasp_task_mask"][sel], t)
    return {c: v for c, v in out.items() if any(v.values())}
