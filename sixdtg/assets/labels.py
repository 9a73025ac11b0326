"""Object-level task labels: the task of each stable grasp, and the task-oriented points of an object.

The paper labels object-level grasps "by the affordance at the grasp point" and then checks them by
hand. Our sources of affordance regions, in order of precedence for a given object:

* AGD ``good_<name>`` sets (:mod:`sixdtg.assets.acronym`): the listed grasps are task grasps.
* Procedural part labels: each part of a category maps to a task (``annotations/procedural_parts.json``).
  A grasp's contacts are found by ray casting from the finger pads; both contacts on parts of the
  same task give that task, and when they differ the category's ``precedence`` list decides.
* A per-point affordance file in 3D AffordanceNet's 18-name convention (:func:`load_affordance_npz`):
  the labelled point nearest to the grasp point (finger-pad centre) decides; every affordance with a
  score >= the threshold in ``annotations/affordancenet_map.json`` gives its mapped task.

The verification list (``annotations/verification.csv``) is applied last (:func:`apply_verification`).

Task-oriented points (:func:`task_points`): a surface sample with a task bit mask. A point is a task-t
point when it lies in the task-t region (a task-t part, or a task-t affordance point nearest to it),
or within ``contact_radius`` (default 1 cm) of a contact of a task-t grasp.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from sixdtg.config_check import check_fields
from sixdtg.errors import InputError
from sixdtg.vocab import Verification, affordancenet_map, procedural_parts, task_bit


@dataclass(frozen=True)
class LabelConfig:
    n_task_points: int = 2048
    """Surface points per object in ``task_points``."""
    contact_radius: float = 0.01
    """A surface point within this distance (m) of a task-t grasp contact is a task-t point."""

    def __post_init__(self):
        check_fields(self, "assets.labels", {"n_task_points": (1, 10**7), "contact_radius": (0, 1, "lo_open")})

    def to_dict(self) -> dict:
        return asdict(self)


def part_face_masks(category: str, face_parts: np.ndarray, part_names) -> np.ndarray:
    """(F,) uint8 task mask of every face, from its part (procedural objects)."""
    spec = procedural_parts()[category]["parts"]
    lut = np.zeros(len(part_names), dtype=np.uint8)
    for i, name in enumerate(part_names):
        if name not in spec:
            raise InputError(f"part {name!r} of a {category} has no task in annotations/procedural_parts.json")
        lut[i] = task_bit(spec[name])
    return lut[np.asarray(face_parts, dtype=np.int64)]


def label_from_contact_faces(category: str, face_masks: np.ndarray, contact_faces: np.ndarray) -> np.ndarray:
    """(G,) uint8 task mask from the faces (G, 2) under the two pad contacts (-1 = missed).

    Same task on both contacts -> that task; different tasks -> the first of the category's
    ``precedence`` carried by either contact; one contact only -> its task; none -> 0.
    """
    cf = np.asarray(contact_faces, dtype=np.int64)
    m = np.where(cf >= 0, face_masks[np.clip(cf, 0, None)], 0).astype(np.uint8)
    m1, m2 = m[:, 0], m[:, 1]
    out = np.where(m1 == m2, m1, 0).astype(np.uint8)
    one = (m1 == 0) ^ (m2 == 0)
    out[one] = (m1 | m2)[one]
    both = (m1 != 0) & (m2 != 0) & (m1 != m2)
    either = m1 | m2
    for t in procedural_parts()[category]["precedence"][::-1]:
        bit = np.uint8(task_bit(t))
        sel = both & ((either & bit) != 0)
        out[sel] = bit
    return out


def label_from_sets(n_grasps: int, task_sets: dict) -> np.ndarray:
    """(G,) uint8 mask from task name -> indices into the grasps (AGD good_* sets)."""
    out = np.zeros(n_grasps, dtype=np.uint8)
    for task, idx in task_sets.items():
        out[np.asarray(idx, dtype=np.int64)] |= np.uint8(task_bit(task))
    return out


def load_affordance_npz(path, category: str) -> tuple[np.ndarray, np.ndarray]:
    """Read a per-point affordance file and map it to 6DTG task masks.

    Layout (``docs/assets.md``): ``points`` (P, 3) float, object frame in metres (the frame of the
    mesh and its grasps); ``labels`` (P, 18) float in [0, 1], columns in 3D AffordanceNet's order;
    optional ``names`` (18,) str that must equal that order. Loaded with ``allow_pickle=False``.
    Returns points (P, 3) float64 and masks (P,) uint8.
    """
    path = Path(path)
    amap = affordancenet_map()
    names = amap["affordances"]
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: cannot read affordance npz ({exc})") from exc
    for key in ("points", "labels"):
        if key not in data:
            raise InputError(f"{path}: missing array {key!r}; expected points (P, 3) and labels (P, {len(names)})")
    pts, lab = data["points"], data["labels"]
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.issubdtype(pts.dtype, np.floating):
        raise InputError(f"{path}: points has shape {pts.shape} dtype {pts.dtype}, expected (P, 3) float")
    if lab.shape != (len(pts), len(names)) or not np.issubdtype(lab.dtype, np.floating):
        raise InputError(
            f"{path}: labels has shape {lab.shape} dtype {lab.dtype}, expected ({len(pts)}, {len(names)}) float"
        )
    if not (np.isfinite(pts).all() and np.isfinite(lab).all()):
        raise InputError(f"{path}: points or labels contain NaN or inf")
    if "names" in data and [str(n) for n in data["names"]] != names:
        raise InputError(f"{path}: names {list(data['names'])} differ from 3D AffordanceNet's order {names}")
    if category not in amap["categories"]:
        raise InputError(f"{path}: no affordance mapping for category {category!r}")
    masks = np.zeros(len(pts), dtype=np.uint8)
    for aff, task in amap["categories"][category].items():
        masks[lab[:, names.index(aff)] >= amap["threshold"]] |= np.uint8(task_bit(task))
    return pts.astype(np.float64), masks


def label_from_points(grasp_points: np.ndarray, points: np.ndarray, point_masks: np.ndarray) -> np.ndarray:
    """(G,) uint8: the mask of the labelled point nearest to each grasp point (G, 3)."""
    if len(grasp_points) == 0:
        return np.zeros(0, dtype=np.uint8)
    _, j = cKDTree(points).query(grasp_points)
    return point_masks[j].astype(np.uint8)


def apply_verification(asset_id: str, task_mask: np.ndarray, rows: list[Verification]) -> tuple[np.ndarray, int]:
    """Apply manual accept/reject rows for ``asset_id``: reject clears the task bit, accept sets it.

    Returns the new mask and the number of rows applied. A row whose grasp index is out of range is
    an error (it names the asset and the index).
    """
    out = np.array(task_mask, dtype=np.uint8, copy=True)
    n = 0
    for r in rows:
        if r.asset_id != asset_id:
            continue
        if not 0 <= r.grasp_index < len(out):
            raise InputError(
                f"verification list: {asset_id} grasp_index {r.grasp_index} is out of range [0, {len(out)})"
            )
        bit = np.uint8(task_bit(r.task))
        out[r.grasp_index] = (out[r.grasp_index] | bit) if r.accept else (out[r.grasp_index] & ~bit)
        n += 1
    return out, n


def task_points(
    mesh: trimesh.Trimesh,
    rng: np.random.Generator,
    cfg: LabelConfig,
    *,
    grasp_masks: np.ndarray,
    contacts: np.ndarray,
    face_masks: np.ndarray | None = None,
    region_points: np.ndarray | None = None,
    region_masks: np.ndarray | None = None,
):
    """Surface sample with task bit masks: points (P,3) f32, normals (P,3) f32, mask (P,) uint8.

    contacts (G, 2, 3) with NaN for missed pads; grasp_masks (G,) uint8.
    """
    # Even (Poisson-disk-like) sampling covers thin parts evenly; it can return fewer points, which
    # trimesh logs as a warning: that is expected here, and topped up uniformly below.
    tlog = logging.getLogger("trimesh")
    level = tlog.level
    tlog.setLevel(logging.ERROR)
    try:
        pts, fid = trimesh.sample.sample_surface_even(mesh, cfg.n_task_points, seed=int(rng.integers(2**31)))
    finally:
        tlog.setLevel(level)
    if len(pts) < cfg.n_task_points:
        extra, efid = trimesh.sample.sample_surface(mesh, cfg.n_task_points - len(pts), seed=int(rng.integers(2**31)))
        pts, fid = np.concatenate([pts, extra]), np.concatenate([fid, efid])
    mask = np.zeros(len(pts), dtype=np.uint8)
    if face_masks is not None:
        mask |= face_masks[fid]
    if region_points is not None and len(region_points):
        mask |= label_from_points(pts, region_points, region_masks)
    c = np.asarray(contacts, dtype=np.float64).reshape(-1, 3)
    cm = np.repeat(np.asarray(grasp_masks, dtype=np.uint8), 2)
    ok = np.isfinite(c).all(1) & (cm != 0)
    if ok.any():
        tree = cKDTree(c[ok])
        for i, nb in enumerate(tree.query_ball_point(pts, cfg.contact_radius)):
            if nb:
                mask[i] |= np.bitwise_or.reduce(cm[ok][nb])
    return pts.astype(np.float32), mesh.face_normals[fid].astype(np.float32), mask
