"""Placing the objects of one scene: split, categories, stable pose, yaw, position, lift cube."""

from __future__ import annotations

import fcl
import numpy as np

from sixdtg import detmath, seeds
from sixdtg import format as fmt
from sixdtg.collision import AABB_MARGIN
from sixdtg.reader import Cube, Scene, SceneObject
from sixdtg.scenes.asset_table import SceneAsset
from sixdtg.scenes.config import SceneConfig, Table
from sixdtg.scenes.pruning import box_model, table_model
from sixdtg.vocab import vocabulary

# --- one scene -------------------------------------------------------------------------------------


def _fcl_obj(model, T):
    return fcl.CollisionObject(model, fcl.Transform(np.ascontiguousarray(T[:3, :3]), np.ascontiguousarray(T[:3, 3])))


def _aabb(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return points.min(0), points.max(0)


def _too_close(new_objs, placed, clearance: float, new_boxes=None, placed_boxes=None) -> bool:
    """True when a new geometry touches a placed one or comes nearer than ``clearance``. With world
    boxes for both (``(lo, hi)`` each), a pair whose boxes are farther apart than ``clearance +
    collision.AABB_MARGIN`` is settled without fcl: the same answer, since the distance is at least the
    gap between the boxes."""
    req = fcl.DistanceRequest()
    creq = fcl.CollisionRequest()
    for i, a in enumerate(new_objs):
        for j, b in enumerate(placed):
            if new_boxes is not None and placed_boxes is not None:
                (alo, ahi), (blo, bhi) = new_boxes[i], placed_boxes[j]
                gap = np.maximum(np.maximum(blo - ahi, alo - bhi), 0.0)
                if float(np.sqrt((gap * gap).sum())) > clearance + AABB_MARGIN:
                    continue
            if fcl.collide(a, b, creq, fcl.CollisionResult()) > 0:
                return True
            if fcl.distance(a, b, req, fcl.DistanceResult()) < clearance:
                return True
    return False


def generate_scene(index: int, assets: list[SceneAsset], arrays: dict, table: Table, cfg: SceneConfig) -> Scene:
    """Place the objects of scene ``index`` (randomness from ``default_rng([seed, index])``)."""
    voc = vocabulary()
    rng = np.random.default_rng([cfg.seed, index])
    u = rng.random()
    split = 2 if u < cfg.novel_scene_fraction else (0 if rng.random() < cfg.train_fraction else 1)
    if split == 0 and np.random.default_rng([cfg.seed, index, seeds.VAL_STREAM]).random() < cfg.val_fraction:
        split = fmt.SPLITS.index("val")  # seen objects, like train
    held = arrays["held_out"]
    cats = arrays["category"]
    by_cat = {}
    for c in np.unique(cats):
        seen = np.nonzero((cats == c) & ~held)[0]
        novel = np.nonzero((cats == c) & held)[0]
        pool = novel if split == 2 and len(novel) else seen
        if len(pool):
            by_cat[int(c)] = pool
    avail = sorted(by_cat)
    n = int(rng.integers(cfg.min_objects, cfg.max_objects + 1))
    n = min(n, len(avail))
    chosen = rng.choice(avail, size=n, replace=False)
    lifted = {voc.category_id(c) for c in voc.lifted}
    placed_fcl: list = []
    placed_boxes: list = []  # world (lo, hi) of each placed geometry, in the order of placed_fcl
    table_obj = None if table.is_box else _fcl_obj(table_model(table), np.eye(4))
    objects, cubes, skipped = [], [], []
    for c in chosen:
        ai = int(rng.choice(by_cat[int(c)]))
        a = assets[ai]
        lift = int(c) in lifted
        ok = False
        for _ in range(cfg.max_tries):
            si = int(rng.integers(len(a.stable)))
            # all pose arithmetic elementwise (sixdtg.detmath): placement decisions must not depend on BLAS
            R = detmath.matmul(detmath.rot_z(rng.uniform(0, 2 * np.pi)), a.stable[si])
            xy = rng.normal(0.0, cfg.sigma, 2)
            hull = detmath.transform(R, a.hull)
            com = detmath.transform(R, a.com)
            support = cfg.lift_height if lift else 0.0
            T = R.copy()
            T[:2, 3] += xy - com[:2]
            T[2, 3] += support + cfg.support_gap - hull[:, 2].min()
            foot = hull[:, :2] + (xy - com[:2])
            if not table.contains_xy(foot, cfg.table.margin).all():
                continue
            new = [_fcl_obj(a.model, T)]
            new_boxes = [_aabb(detmath.transform(T, a.hull))]
            cube = None
            if lift:
                h = cfg.cube_xy / 2
                cube_foot = xy + np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
                if not table.contains_xy(cube_foot, cfg.table.margin).all():
                    continue
                Tc = np.eye(4)
                Tc[:3, 3] = [xy[0], xy[1], cfg.lift_height / 2]
                ext = np.array([cfg.cube_xy, cfg.cube_xy, cfg.lift_height])
                cube = Cube(Tc, ext)
                new.append(_fcl_obj(box_model(tuple(ext)), Tc))
                new_boxes.append((Tc[:3, 3] - ext / 2, Tc[:3, 3] + ext / 2))
            if _too_close(new, placed_fcl, cfg.clearance, new_boxes, placed_boxes):
                continue
            if table_obj is not None and any(
                fcl.collide(o, table_obj, fcl.CollisionRequest(), fcl.CollisionResult()) for o in new
            ):
                continue  # a mesh table's lip, bump or frame
            placed_fcl.extend(new)
            placed_boxes.extend(new_boxes)
            ci = -1
            if cube is not None:
                ci = len(cubes)
                cubes.append(cube)
            objects.append(SceneObject(ai, T, si, fmt.SUPPORT_CUBE if lift else fmt.SUPPORT_TABLE, ci))
            ok = True
            break
        if not ok:
            skipped.append(ai)
    return Scene(index, split, objects, cubes, skipped)
