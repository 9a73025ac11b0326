"""Which object each of a sparse grid of pixel rays sees: the machine-independent visibility test.

The rendered point clouds come from GL (llvmpipe, whose code is compiled for the CPU it runs on) or
from embree (float32, with a kernel per instruction set), so a silhouette pixel can differ between
machines. The decision that defines the benchmark, which objects are visible enough to be a triplet's
target, is therefore taken here, from a ray cast of our own in float64 that uses only elementwise
IEEE-754 arithmetic (``+ - * /``, no BLAS, no fused multiply-add, no transcendental function): every
machine gives the same answer.

Rays go through the centres of every ``stride``-th pixel in each direction, starting at pixel
``stride // 2``; the pixel-centre convention is the renderer's (``sixdtg.render``). A ray sees the
nearest surface with depth in [ZNEAR, ZFAR] (Moller-Trumbore, double-sided, edges inclusive); equal
depths go to the triangle listed first. Candidate (triangle, ray) pairs come from each triangle's
projected bounding box, widened by 1e-6 pixels, so that the cull never drops a true hit; a triangle
with a vertex nearer than ZNEAR is tested against every ray.
"""

from __future__ import annotations

import numpy as np

from sixdtg import detmath
from sixdtg.render import ZFAR, ZNEAR


def sample_grid(width: int, height: int, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """Column and row indices (nx,), (ny,) int64 of the sampled pixels."""
    return np.arange(stride // 2, width, stride, dtype=np.int64), np.arange(stride // 2, height, stride, dtype=np.int64)


def _camera_triangles(meshes, poses, ids, T_world_cam: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All meshes as one: vertices (V, 3) float64 in the camera frame, faces (F, 3) and instance ids (F,) int64."""
    T_cw = detmath.inverse_rigid(T_world_cam)
    verts, faces, inst, base = [], [], [], 0
    for mesh, pose, i in zip(meshes, poses, ids):
        v = detmath.transform(
            detmath.matmul(T_cw, np.asarray(pose, dtype=np.float64)), np.asarray(mesh.vertices, dtype=np.float64)
        )
        f = np.asarray(mesh.faces, dtype=np.int64)
        verts.append(v)
        faces.append(f + base)
        inst.append(np.full(len(f), int(i), dtype=np.int64))
        base += len(v)
    vc = np.concatenate(verts)  # (V, 3) camera frame
    fa = np.concatenate(faces)  # (F, 3)
    return vc, fa, np.concatenate(inst)


def visible_ids(meshes, poses, ids, T_world_cam: np.ndarray, intrinsics, stride: int = 8) -> np.ndarray:
    """(ny, nx) int64 instance id seen by each sampled pixel ray; -1 where no surface is hit.

    meshes : objects with ``vertices`` (V, 3) and ``faces`` (F, 3); poses : their (4, 4) T_world_mesh;
    ids : their instance ids; T_world_cam : (4, 4) OpenCV camera pose; intrinsics : ``sixdtg.render.Intrinsics``.
    """
    fx, fy, cx, cy = float(intrinsics.fx), float(intrinsics.fy), float(intrinsics.cx), float(intrinsics.cy)
    cols, rows = sample_grid(int(intrinsics.width), int(intrinsics.height), stride)
    nx, ny = len(cols), len(rows)
    out = np.full(nx * ny, -1, dtype=np.int64)
    if not meshes or nx == 0 or ny == 0:
        return out.reshape(ny, nx)
    vc, fa, tri_inst = _camera_triangles(meshes, poses, ids, T_world_cam)
    # ray directions with unit z, so that the ray parameter of a hit is its depth
    dx = (cols.astype(np.float64) + 0.5 - cx) / fx
    dy = (rows.astype(np.float64) + 0.5 - cy) / fy

    zv = vc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = fx * vc[:, 0] / zv + cx
        wv = fy * vc[:, 1] / zv + cy
    a, b, c = fa[:, 0], fa[:, 1], fa[:, 2]
    front = (zv[a] > ZNEAR) & (zv[b] > ZNEAR) & (zv[c] > ZNEAR)
    # sample-grid index ranges of each triangle's projected bounding box (elementwise min / max:
    # axis reductions over 3 values are slow in numpy)
    eps, off = 1e-6, stride // 2 + 0.5
    umin = np.minimum(np.minimum(uv[a], uv[b]), uv[c])
    umax = np.maximum(np.maximum(uv[a], uv[b]), uv[c])
    wmin = np.minimum(np.minimum(wv[a], wv[b]), wv[c])
    wmax = np.maximum(np.maximum(wv[a], wv[b]), wv[c])
    with np.errstate(invalid="ignore"):
        i0 = np.where(front, np.ceil((umin - eps - off) / stride), 0).astype(np.int64)
        i1 = np.where(front, np.floor((umax + eps - off) / stride), nx - 1).astype(np.int64)
        j0 = np.where(front, np.ceil((wmin - eps - off) / stride), 0).astype(np.int64)
        j1 = np.where(front, np.floor((wmax + eps - off) / stride), ny - 1).astype(np.int64)
    i0, j0 = np.clip(i0, 0, nx), np.clip(j0, 0, ny)
    i1, j1 = np.clip(i1, -1, nx - 1), np.clip(j1, -1, ny - 1)
    wi, wj = i1 - i0 + 1, j1 - j0 + 1
    keep = (wi > 0) & (wj > 0)
    t_idx = np.nonzero(keep)[0]
    if len(t_idx) == 0:
        return out.reshape(ny, nx)
    wi, wj, i0, j0 = wi[t_idx], wj[t_idx], i0[t_idx], j0[t_idx]
    counts = wi * wj
    pair_tri = np.repeat(t_idx, counts)
    # position of each pair inside its triangle's box, row-major over (j, i)
    start = np.repeat(np.cumsum(counts) - counts, counts)
    k = np.arange(len(pair_tri), dtype=np.int64) - start
    wi_p = np.repeat(wi, counts)
    pi = np.repeat(i0, counts) + k % wi_p
    pj = np.repeat(j0, counts) + k // wi_p
    ray = pj * nx + pi

    d = np.stack([dx[pi], dy[pj], np.ones(len(pi))], axis=1)
    v0 = vc[fa[pair_tri, 0]]
    e1 = vc[fa[pair_tri, 1]] - v0
    e2 = vc[fa[pair_tri, 2]] - v0
    det, uu, vv, t = detmath.ray_triangle(d, v0, e1, e2)  # rays from the camera centre (the origin)
    hit = (det != 0.0) & (uu >= 0.0) & (vv >= 0.0) & (uu + vv <= 1.0) & (t >= ZNEAR) & (t <= ZFAR)
    if not hit.any():
        return out.reshape(ny, nx)
    hr, ht, htri = ray[hit], t[hit], pair_tri[hit]
    order = np.lexsort((htri, ht, hr))
    hr, htri = hr[order], htri[order]
    first = np.ones(len(hr), bool)
    first[1:] = hr[1:] != hr[:-1]
    out[hr[first]] = tri_inst[htri[first]]
    return out.reshape(ny, nx)
