"""What the 3-D figures (and the 3-D pages) read from a dataset: the dataset itself, the store behind a
figure (its reader, scene config and, once rendered, its Dataset), a scene's object meshes and poses, a
view or triplet named by index or id, and the points that frame a mesh in a picture."""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from sixdtg.assets.library import AssetLibrary
from sixdtg.dataset import Dataset, Triplet, open_dataset
from sixdtg.errors import InputError
from sixdtg.reader import StoreReader
from sixdtg.scenes import SceneConfig


@dataclass
class FigureStore:
    """A figure's view of a store: its reader (scenes must be complete) and, once rendered, its Dataset."""

    path: Path
    reader: object  # sixdtg.reader.StoreReader
    scene_cfg: object
    ds: object  # Dataset, or None when the views are not rendered

    @property
    def attrs(self) -> dict:
        return self.reader.attrs


def open_store(dataset) -> FigureStore:
    """The :class:`FigureStore` of a dataset path or :class:`sixdtg.dataset.Dataset`."""
    if isinstance(dataset, Dataset):
        return FigureStore(dataset.path, dataset.reader, dataset.scene_cfg, dataset)
    reader = StoreReader(Path(dataset)).require("scenes")
    ds = open_dataset(reader.path) if reader.attrs.get("render_complete") else None
    return FigureStore(reader.path, reader, SceneConfig.from_dict(reader.scene_config), ds)


def as_dataset(dataset) -> Dataset:
    """``dataset`` itself when it is a :class:`sixdtg.dataset.Dataset`, else the one opened at its path."""
    return dataset if isinstance(dataset, Dataset) else open_dataset(dataset)


def check_scene(st: FigureStore, scene) -> int:
    """``scene`` as an int; InputError unless it is an integer index of one of the store's scenes."""
    n = st.scene_cfg.n_scenes
    if isinstance(scene, bool) or not isinstance(scene, (int, np.integer)):
        raise InputError(f"{st.path}: scene must be an integer index, got {scene!r}")
    if not 0 <= int(scene) < n:
        raise InputError(f"{st.path}: scene {scene} out of range: the dataset has {n} scenes (0..{n - 1})")
    return int(scene)


@functools.lru_cache(maxsize=64)
def _asset_mesh(lib_path: str, asset_id: str) -> trimesh.Trimesh:
    return AssetLibrary(lib_path)[asset_id].mesh


def scene_objects(st: FigureStore, sc) -> list[tuple[trimesh.Trimesh, np.ndarray, int]]:
    """(mesh, T_world_obj, category id) of every object of a scene."""
    table = st.reader.assets
    lib = st.attrs.get("library", table.library)
    return [
        (_asset_mesh(str(lib), table.ids[o.asset]), np.asarray(o.pose, np.float64), int(table.category[o.asset]))
        for o in sc.objects
    ]


def resolve_view(ds, view_or_triplet):
    """(view index, Triplet or None) from a view index, a triplet id, a triplet index string or a Triplet."""
    if isinstance(view_or_triplet, Triplet):
        return view_or_triplet.view, view_or_triplet
    if isinstance(view_or_triplet, (int, np.integer)) and not isinstance(view_or_triplet, bool):
        v = int(view_or_triplet)
    elif isinstance(view_or_triplet, str) and view_or_triplet.strip().isdigit():
        v = int(view_or_triplet)
    elif isinstance(view_or_triplet, str):
        t = ds[ds.index_of(view_or_triplet.strip())]
        return t.view, t
    else:
        raise InputError(f"expected a view index or a triplet id, got {view_or_triplet!r}")
    if not 0 <= v < ds.n_views:
        raise InputError(f"{ds.path}: view {v} out of range: the dataset has {ds.n_views} views (0..{ds.n_views - 1})")
    return v, None


def scene_of_view(ds, view: int):
    """The scene (as the reader gives it) that view ``view`` of a rendered dataset shows."""
    return ds.reader.scene(view // ds.render_cfg.views_per_scene)


# --- geometry that frames a picture ----------------------------------------------------------------


def box_mesh(ext) -> trimesh.Trimesh:
    """A box of extents ``ext`` centred on its frame (a lift cube)."""
    return trimesh.creation.box(extents=np.asarray(ext, dtype=np.float64))


def outline_points(mesh: trimesh.Trimesh, T, n: int = 256) -> np.ndarray:
    """Up to ``n`` vertices of the mesh's convex hull in the world frame: its extent as seen from any
    side (the corners of its own bounding box, rotated, can stand far off a tilted object)."""
    v = np.asarray(mesh.convex_hull.vertices, np.float64)
    if len(v) > n:
        v = v[np.linspace(0, len(v) - 1, n).round().astype(np.int64)]
    return v @ np.asarray(T)[:3, :3].T + np.asarray(T)[:3, 3]


def box_corners(mesh: trimesh.Trimesh, T) -> np.ndarray:
    """(8, 3) world corners of the mesh's own bounding box, posed by ``T``."""
    b = np.asarray(mesh.bounds)
    c = np.array([[b[i, 0], b[j, 1], b[k, 2]] for i in (0, 1) for j in (0, 1) for k in (0, 1)])
    return c @ np.asarray(T)[:3, :3].T + np.asarray(T)[:3, 3]
