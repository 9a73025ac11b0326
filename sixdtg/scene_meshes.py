"""A scene's meshes as the physical verdict sees them (:class:`SceneMeshes`): world-frame triangles with
their bodies, and the bounding spheres of the compiled broad phase, built from the world triangles or
moved from each body's own-frame spheres (:class:`BodyBroad`, made once per asset). The broad phase only
chooses which triangles the exact tests of :mod:`sixdtg.verdict` look at; no decision depends on it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from sixdtg import detmath
from sixdtg import gripper as G

S_MAX = G.FINGER_INNER_X
THICK = G.FINGER_THICKNESS_X
HALF_Y = G.FINGER_HALF_Y
Z0, Z1 = G.FINGER_Z


def mesh_triangles(mesh) -> np.ndarray:
    """(F, 3, 3) a trimesh's triangles, float64: its vertices indexed by its faces (as the scorer reads an
    asset's stored vertices and faces)."""
    return np.asarray(mesh.vertices, np.float64)[np.asarray(mesh.faces, np.int64)]


def _spread3(x: np.ndarray) -> np.ndarray:
    """Bit i of each 10-bit integer of x moved to bit 3 i (a Morton code's spacing)."""
    x = x & 0x3FF
    x = (x | (x << 16)) & 0x30000FF
    x = (x | (x << 8)) & 0x300F00F
    x = (x | (x << 4)) & 0x30C30C3
    return (x | (x << 2)) & 0x9249249


def _dist(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Euclidean distances of the rows of a (..., 3) and b, summed x, y, z in that order."""
    d = a - b
    return np.sqrt((d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1]) + d[..., 2] * d[..., 2])


@dataclass
class SceneMeshes:
    """Every mesh of a scene as world-frame triangles: ``tri`` (F, 3, 3) float64 and ``body`` (F,) int32,
    the body index of each (``kinds[body]`` is ``"table"``, ``"cube"`` or ``"object"``, ``objects[k]`` the
    body of scene object k). The broad phase keeps the objects' triangle centres in a KD-tree (it only
    proposes triangles: the exact tests decide); the table's and cubes' few large triangles are always
    candidates."""

    tri: np.ndarray
    body: np.ndarray
    kinds: list
    objects: list
    _tree: cKDTree | None = field(default=None, repr=False)
    _small: np.ndarray | None = field(default=None, repr=False)
    _big: np.ndarray | None = field(default=None, repr=False)
    _reach: float = 0.0
    _broad: tuple | None = field(default=None, repr=False)
    _boxes: tuple | None = field(default=None, repr=False)
    _local: list | None = field(default=None, repr=False)

    @classmethod
    def from_parts(cls, parts) -> SceneMeshes:
        """From ``[(kind, triangles (F_i, 3, 3) world frame)]`` in body order."""
        tris, bodies, kinds, objects = [], [], [], []
        for b, (kind, t) in enumerate(parts):
            t = np.asarray(t, np.float64).reshape(-1, 3, 3)
            tris.append(t)
            bodies.append(np.full(len(t), b, np.int32))
            kinds.append(kind)
            if kind == "object":
                objects.append(b)
        return cls(np.concatenate(tris), np.concatenate(bodies), kinds, objects)

    @classmethod
    def of_scene(cls, table_tri, cubes, objects) -> SceneMeshes:
        """A scene's meshes in body order, as pruning and scoring both build them: the table's triangles
        ``table_tri`` (F, 3, 3) world frame, each lift cube ``(T_world_cube (4, 4), extents (3,))`` as
        trimesh's box, then each object ``(triangles (F_k, 3, 3) object frame, T_world_obj (4, 4)[,
        BodyBroad])``, so that object k of the scene is ``objects[k]``. Every transform is
        :mod:`sixdtg.detmath`'s. Given every object's :func:`body_broad` (made once per asset), the broad
        phase is those spheres moved into the world, not rebuilt (it only chooses what the exact tests
        look at: the decisions are the same)."""
        import trimesh

        objects = list(objects)
        parts = [("table", np.asarray(table_tri, np.float64))]
        for pose, extents in cubes:
            box = np.asarray(trimesh.creation.box(extents=extents).triangles, np.float64)
            parts.append(("cube", detmath.transform(pose, box)))
        fixed = len(parts)  # the table and the cubes: their spheres are built from the world triangles
        parts += [("object", detmath.transform(o[1], np.asarray(o[0], np.float64))) for o in objects]
        out = cls.from_parts(parts)
        if all(len(o) > 2 for o in objects):
            out._local = [(body_broad(t), None) for _, t in parts[:fixed]]
            out._local += [(o[2], np.asarray(o[1], np.float64)) for o in objects]
        return out

    def _index(self) -> None:
        if self._tree is not None:
            return
        obj = np.isin(self.body, [b for b, k in enumerate(self.kinds) if k == "object"])
        self._small = np.nonzero(obj)[0]
        self._big = np.nonzero(~obj)[0]
        centre = self.tri[self._small].mean(1)
        self._tree = cKDTree(centre if len(centre) else np.zeros((0, 3)))
        r = np.sqrt(((self.tri[self._small] - centre[:, None]) ** 2).sum(-1)).max() if len(centre) else 0.0
        self._reach = float(r) * (1 + 1e-6) + 1e-6

    def spheres(self) -> tuple[np.ndarray, np.ndarray]:
        """(centres (F, 3), radii (F,)) of a sphere around each triangle (grown past any rounding)."""
        t = self.tri
        c = ((t[:, 0] + t[:, 1]) + t[:, 2]) / 3.0
        r = np.maximum(np.maximum(_dist(t[:, 0], c), _dist(t[:, 1], c)), _dist(t[:, 2], c))
        return c, r * (1 + 1e-6) + 1e-7

    def clusters(
        self, centre: np.ndarray, start: np.ndarray, size: int = 8
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The triangles grouped into spatially close clusters for the compiled broad phase: ``(order (F,)
        triangle indices cluster by cluster, cluster start (C+1,) into order, cluster body (C,), centres
        (C, 3), radii (C,))``. Each body's triangles are sorted along a Morton curve of their centres and cut
        into runs of ``size``; ``centre`` (F, 3) and ``start`` are :meth:`spheres`' centres and
        :meth:`body_spheres`' body starts. (Only which triangles are looked at depends on this; the kernel
        sorts the ones it keeps back into index order, so no decision does.)"""
        F = len(self.tri)
        if F == 0:
            z = np.zeros(0, np.int64)
            return z, np.zeros(1, np.int64), z, np.zeros((0, 3)), np.zeros(0)
        counts = np.diff(start)
        full = np.nonzero(counts)[0]  # the bodies that have triangles (stored body by body)
        lo_b = np.minimum.reduceat(centre, start[full], axis=0)
        hi_b = np.maximum.reduceat(centre, start[full], axis=0)
        body = np.repeat(full, counts[full])
        ext = np.maximum((hi_b - lo_b).max(1), 1e-9)
        q = np.floor((centre - lo_b[np.searchsorted(full, body)]) / ext[np.searchsorted(full, body)][:, None] * 1023)
        q = q.astype(np.int64)
        code = _spread3(q[:, 0]) | (_spread3(q[:, 1]) << 1) | (_spread3(q[:, 2]) << 2)
        order = np.lexsort((code, body))  # stable: each body's triangles along its Morton curve
        rank = np.arange(F) - np.repeat(start[full], counts[full])  # position within its body
        first = rank % size == 0
        cstart = np.append(np.nonzero(first)[0], F).astype(np.int64)
        cbody = body[cstart[:-1]]
        v = self.tri[order]  # (F, 3, 3) in cluster order
        vmin = np.minimum(np.minimum(v[:, 0], v[:, 1]), v[:, 2])
        vmax = np.maximum(np.maximum(v[:, 0], v[:, 1]), v[:, 2])
        m = (np.minimum.reduceat(vmin, cstart[:-1], axis=0) + np.maximum.reduceat(vmax, cstart[:-1], axis=0)) / 2
        mm = np.repeat(m, np.diff(cstart), axis=0)
        r = np.maximum(np.maximum(_dist(v[:, 0], mm), _dist(v[:, 1], mm)), _dist(v[:, 2], mm))
        cr = np.maximum.reduceat(r, cstart[:-1]) * (1 + 1e-6) + 1e-7
        return order.astype(np.int64), cstart, cbody.astype(np.int64), m, cr

    def body_spheres(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(first triangle of each body (B+1,), centres (B, 3), radii (B,)): a sphere around each body
        (the triangles are stored body by body)."""
        B = len(self.kinds)
        start = np.searchsorted(self.body, np.arange(B + 1)).astype(np.int64)
        c, r = np.zeros((B, 3)), np.zeros(B)
        lo, hi = self.body_boxes()
        for b in range(B):
            v = self.tri[start[b] : start[b + 1]].reshape(-1, 3)
            if len(v):
                c[b] = (lo[b] + hi[b]) / 2
                r[b] = _dist(v, c[b]).max() * (1 + 1e-6) + 1e-7
        return start, c, r

    def body_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo (B, 3), hi (B, 3)) each body's world box (infinite where a body has no triangle)."""
        if self._boxes is None:
            B = len(self.kinds)
            t = self.tri
            vmin = np.minimum(np.minimum(t[:, 0], t[:, 1]), t[:, 2])
            vmax = np.maximum(np.maximum(t[:, 0], t[:, 1]), t[:, 2])
            start = np.searchsorted(self.body, np.arange(B + 1))
            lo, hi = np.full((B, 3), np.inf), np.full((B, 3), -np.inf)
            full = np.nonzero(np.diff(start))[0]
            if len(full):
                lo[full] = np.minimum.reduceat(vmin, start[full], axis=0)
                hi[full] = np.maximum.reduceat(vmax, start[full], axis=0)
            self._boxes = (lo, hi)
        return self._boxes

    def broad_phase(self) -> tuple:
        """The arrays of the compiled path's broad phase, made once per scene: ``(tri, body, body centres,
        body radii, cluster order, cluster starts, cluster bodies, cluster centres, cluster radii,
        triangle centres, triangle radii, group starts, group centres, group radii)``; a group is a run of
        ``GROUP`` consecutive clusters of one body (:meth:`groups`)."""
        if self._broad is None and self._local is not None:
            self._broad = self._moved_broad_phase()
        if self._broad is None:
            centre, radius = self.spheres()
            start, bc, br = self.body_spheres()
            cl = self.clusters(centre, start)
            self._broad = (self.tri, self.body, bc, br, *cl, centre, radius, *self.groups(cl[2], cl[3], cl[4]))
        return self._broad

    def _moved_broad_phase(self) -> tuple:
        """:meth:`broad_phase` from each body's :class:`BodyBroad`, its centres moved by the body's pose
        (radii grown by 1 nm over the rounding of the move)."""
        start = np.searchsorted(self.body, np.arange(len(self.kinds) + 1)).astype(np.int64)
        cols: dict[str, list] = {
            k: [] for k in ("order", "cs", "cb", "cc", "cr", "gs", "gc", "gr", "c", "r", "bc", "br")
        }
        n_ord = n_clu = 0
        for b, (L, pose) in enumerate(self._local):

            def move(p, pose=pose):
                return p if pose is None else detmath.transform(pose, p)

            grow = 0.0 if pose is None else 1e-9
            cols["order"].append(L.order + start[b])
            cols["cs"].append(L.cstart[:-1] + n_ord)
            cols["cb"].append(np.full(len(L.cradius), b, np.int64))
            cols["cc"].append(move(L.ccentre))
            cols["cr"].append(L.cradius + grow)
            cols["gs"].append(L.gstart[:-1] + n_clu)
            cols["gc"].append(move(L.gcentre))
            cols["gr"].append(L.gradius + grow)
            cols["c"].append(move(L.centre))
            cols["r"].append(L.radius + grow)
            cols["bc"].append(move(L.bcentre))
            cols["br"].append(L.bradius + (grow if L.bradius > 0 else 0.0))
            n_ord += len(L.order)
            n_clu += len(L.cradius)
        cat = {k: np.concatenate(v) if k not in ("bc", "br") else v for k, v in cols.items()}
        return (
            self.tri,
            self.body,
            np.asarray(cat["bc"], np.float64).reshape(-1, 3),
            np.asarray(cat["br"], np.float64),
            cat["order"].astype(np.int64),
            np.append(cat["cs"], n_ord).astype(np.int64),
            cat["cb"],
            cat["cc"].reshape(-1, 3),
            cat["cr"],
            cat["c"].reshape(-1, 3),
            cat["r"],
            np.append(cat["gs"], n_clu).astype(np.int64),
            cat["gc"].reshape(-1, 3),
            cat["gr"],
        )

    @staticmethod
    def groups(cbody: np.ndarray, cc: np.ndarray, cr: np.ndarray, size: int = 16):
        """Runs of ``size`` consecutive clusters of one body, with a sphere around each run's spheres:
        ``(group starts (G+1,) into the clusters, centres (G, 3), radii (G,))``. The compiled broad phase
        tests a group before its clusters; like the clusters, groups only choose what is looked at."""
        C = len(cbody)
        if C == 0:
            return np.zeros(1, np.int64), np.zeros((0, 3)), np.zeros(0)
        new_body = np.ones(C, bool)
        new_body[1:] = cbody[1:] != cbody[:-1]
        body_first = np.maximum.accumulate(np.where(new_body, np.arange(C), 0))
        first = ((np.arange(C) - body_first) % size) == 0
        gstart = np.append(np.nonzero(first)[0], C).astype(np.int64)
        lo = np.minimum.reduceat(cc - cr[:, None], gstart[:-1], axis=0)
        hi = np.maximum.reduceat(cc + cr[:, None], gstart[:-1], axis=0)
        m = (lo + hi) / 2
        d = cc - np.repeat(m, np.diff(gstart), axis=0)
        r = np.sqrt((d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) + d[:, 2] * d[:, 2]) + cr
        return gstart, m, np.maximum.reduceat(r, gstart[:-1]) * (1 + 1e-6) + 1e-7

    def near(self, T: np.ndarray) -> np.ndarray:
        """Indices of the triangles that may touch the gripper ``T`` (4, 4) at any opening: within the
        gripper's bounding sphere (grown by the largest object triangle), and every table and cube
        triangle."""
        self._index()
        centre_g, radius = _gripper_sphere()
        c = detmath.transform(T, centre_g[None])[0]
        idx = self._tree.query_ball_point(c, radius + self._reach)
        return np.sort(np.concatenate([self._small[np.asarray(idx, np.int64)], self._big]))


@dataclass(frozen=True)
class BodyBroad:
    """One body's broad-phase spheres in its own frame (:func:`body_broad`): its triangles' order by
    cluster, the cluster starts, centres and radii, the groups', each triangle's, and the body's."""

    order: np.ndarray
    cstart: np.ndarray
    ccentre: np.ndarray
    cradius: np.ndarray
    gstart: np.ndarray
    gcentre: np.ndarray
    gradius: np.ndarray
    centre: np.ndarray
    radius: np.ndarray
    bcentre: np.ndarray
    bradius: float


def body_broad(tri: np.ndarray) -> BodyBroad:
    """The broad-phase spheres of one body's triangles ``tri`` (F, 3, 3) in their own frame, to reuse in
    every scene that moves the body (:meth:`SceneMeshes.of_scene`)."""
    bp = SceneMeshes.from_parts([("object", tri)]).broad_phase()
    _, _, bc, br, order, cstart, _, cc, cr, centre, radius, gstart, gc, gr = bp
    return BodyBroad(order, cstart, cc, cr, gstart, gc, gr, centre, radius, bc[0], float(br[0]))


PALM = (np.asarray(G.PALM_BOUNDS[0], np.float64), np.asarray(G.PALM_BOUNDS[1], np.float64))
FINGER_REGION = (np.array([-(S_MAX + THICK), -HALF_Y, Z0]), np.array([S_MAX + THICK, HALF_Y, Z1]))
"""The box that both fingers sweep at every opening (gripper frame): nothing outside it and the palm
can change a verdict (the compiled path skips such triangles; the reference does not need to)."""


def _gripper_sphere() -> tuple[np.ndarray, float]:
    """(centre (3,), radius) of a sphere around the palm and the fingers' region, gripper frame."""
    lo = np.minimum(PALM[0], FINGER_REGION[0])
    hi = np.maximum(PALM[1], FINGER_REGION[1])
    return (lo + hi) / 2, float(np.sqrt((((hi - lo) / 2) ** 2).sum()))
