"""Tests of the procedural object library (sixdtg.assets.procedural)."""

from __future__ import annotations

import functools
import json
import time

import numpy as np
import pytest
import trimesh

from sixdtg.assets import procedural as P
from sixdtg.assets import procedural_families as PF
from sixdtg.assets.procedural_geometry import split_z
from sixdtg.errors import ConfigError, InputError
from sixdtg.gripper import MAX_WIDTH
from sixdtg.vocab import procedural_parts

CATEGORIES = tuple(procedural_parts())
# the categories and parts with category-specific checks below must exist in the annotations
SPECIFIC = {
    "mug": {"handle", "rim", "inner", "body", "bottom"},
    "knife": {"handle", "blade"},
    "bowl": {"rim", "wall", "inner", "foot"},
    "hat": {"crown", "brim"},
}
for _cat, _parts in SPECIFIC.items():
    assert _cat in CATEGORIES and _parts <= set(procedural_parts()[_cat]["parts"])

# (lo, hi) bounding-box extents in metres, per axis
EXTENTS = {
    "mug": ((0.080, 0.059, 0.079), (0.130, 0.0745, 0.111)),
    "bottle": ((0.044, 0.044, 0.149), (0.0725, 0.0725, 0.301)),
    "knife": ((0.19, 0.015, 0.008), (0.36, 0.06, 0.0165)),
    "hat": ((0.169, 0.169, 0.07), (0.36, 0.35, 0.18)),
    "bowl": ((0.119, 0.119, 0.049), (0.201, 0.201, 0.091)),
    "scissors": ((0.09, 0.05, 0.004), (0.21, 0.13, 0.016)),
}
CONTACT_MAX = 0.075
assert CONTACT_MAX < MAX_WIDTH


def cases():
    """(category, index, seed) covering every family twice (two seeds)."""
    out = []
    for cat in CATEGORIES:
        n = len(P.families(cat))
        out += [(cat, i, 0) for i in range(n)]
        out += [(cat, n + i, 5) for i in range(n)]
    return out


CASES = cases()


@functools.cache
def obj(cat: str, index: int, seed: int = 0) -> P.ProceduralObject:
    return P.make_object(cat, index, seed)


def part_faces(o, name):
    return np.nonzero(o.face_parts == o.part_names.index(name))[0]


def test_every_category_has_families():
    """Every procedural category has at least three distinct families, and 33 consecutive indices cycle through all
    of them."""
    assert set(CATEGORIES) == set(PF.FAMILIES)
    for cat in CATEGORIES:
        fams = P.families(cat)
        assert len(fams) >= 3 and len(set(fams)) == len(fams)
        # 33 consecutive indices show every family
        assert {fams[i % len(fams)] for i in range(33)} == set(fams)
        assert [obj(cat, i).family for i in range(len(fams))] == list(fams)


@pytest.mark.parametrize("cat,index,seed", CASES)
def test_mesh_is_closed_volume_and_labelled(cat, index, seed):
    """Every family's object (two seeds) is a closed volume of bounded size and face count, every required part has
    faces, it stands at the origin within its category's extents, and its params are JSON-able."""
    o = obj(cat, index, seed)
    m = o.mesh
    assert isinstance(m, trimesh.Trimesh)
    assert o.asset_id == f"proc_{cat}_{index:03d}"
    assert o.category == cat and o.family in P.families(cat)
    assert m.is_watertight and m.is_winding_consistent and m.is_volume
    assert m.volume > 0
    assert 300 <= len(m.faces) <= 8000
    assert o.part_names == tuple(procedural_parts()[cat]["parts"].keys())
    assert o.face_parts.shape == (len(m.faces),) and o.face_parts.dtype == np.int16
    assert o.face_parts.min() >= 0 and o.face_parts.max() < len(o.part_names)
    area = np.bincount(o.face_parts, weights=m.area_faces, minlength=len(o.part_names))
    optional = PF.OPTIONAL_PARTS.get(cat, frozenset())
    for name, a in zip(o.part_names, area):
        if name not in optional:
            assert a > 1e-6, f"{o.asset_id} ({o.family}): part {name} has no faces"
    # frame: lowest point on z = 0, bounding-box centre on the z axis
    lo, hi = m.bounds
    assert abs(lo[2]) < 1e-6
    assert abs(lo[0] + hi[0]) < 1e-6 and abs(lo[1] + hi[1]) < 1e-6
    elo, ehi = EXTENTS[cat]
    assert np.all(m.extents >= elo) and np.all(m.extents <= ehi), (o.family, m.extents)
    # params are JSON-able and carry seed and index
    p = json.loads(json.dumps(o.params))
    assert p["seed"] == seed and p["index"] == index


def test_optional_parts_appear_in_some_family():
    """Each optional part has faces in at least one family."""
    for cat, names in PF.OPTIONAL_PARTS.items():
        for name in names:
            fams = P.families(cat)
            got = [len(part_faces(obj(cat, i), name)) > 0 for i in range(len(fams))]
            assert any(got), f"{cat}.{name} never has faces"


def test_determinism():
    """The same category, index and seed give the same object; another index of the same family or another seed gives
    another."""
    for cat in CATEGORIES:
        a = P.make_object(cat, 4, seed=11)
        b = P.make_object(cat, 4, seed=11)
        assert np.array_equal(a.mesh.vertices, b.mesh.vertices)
        assert np.array_equal(a.mesh.faces, b.mesh.faces)
        assert np.array_equal(a.face_parts, b.face_parts)
        assert a.params == b.params
        n = len(P.families(cat))
        c = P.make_object(cat, 4 + n, seed=11)  # same family, other index
        assert c.family == a.family
        same_shape = c.mesh.vertices.shape == a.mesh.vertices.shape
        assert not same_shape or not np.allclose(c.mesh.vertices, a.mesh.vertices)
        d = P.make_object(cat, 4, seed=12)
        assert d.params != a.params


def test_build_time():
    """A procedural object builds in under 0.2 s (median) and 1 s at most."""
    times = []
    for cat in CATEGORIES:
        for i in range(len(P.families(cat))):
            t0 = time.perf_counter()
            P.make_object(cat, i, seed=3)
            times.append(time.perf_counter() - t0)
    assert float(np.median(times)) < 0.2
    assert max(times) < 1.0  # generous: the test machine is shared


def test_mug_has_cavity_handle_and_rim_band():
    """Every mug family is hollow with a handle, its rim faces lie in the top band above body and inner, a ray down
    the axis meets the inner bottom, and its body can be wrapped."""
    for i in range(len(P.families("mug"))):
        o = obj("mug", i)
        m = o.mesh
        assert m.volume < 0.6 * m.convex_hull.volume
        assert len(part_faces(o, "handle")) > 0
        rim = part_faces(o, "rim")
        w = m.area_faces[rim]
        axis = (m.triangles_center[rim][:, :2] * w[:, None]).sum(0) / w.sum()
        top = m.vertices[:, 2].max()
        loc, _, tri = m.ray.intersects_location(
            [[axis[0], axis[1], top + 0.05]], [[0.0, 0.0, -1.0]], multiple_hits=False
        )
        assert len(loc) == 1
        assert loc[0, 2] < 0.015 and loc[0, 2] < top - 0.05
        assert o.face_parts[tri[0]] == o.part_names.index("inner")
        # rim faces lie in the top band; body and inner faces below it
        zmin = m.vertices[m.faces[rim]][:, :, 2].min()
        assert zmin >= top - PF.MUG_RIM_BAND - 1e-6
        for name in ("body", "inner"):
            f = part_faces(o, name)
            assert m.vertices[m.faces[f]][:, :, 2].max() <= top - PF.MUG_RIM_BAND + 1e-6
        # the body can be wrapped: outer diameter across the handle-free axis
        assert m.extents[1] < CONTACT_MAX


def test_bowl_rim_band_and_open_top():
    """Every bowl family is hollow and open at the top, its rim in the top band, and a ray down the axis meets the
    inner bottom."""
    for i in range(len(P.families("bowl"))):
        o = obj("bowl", i)
        m = o.mesh
        top = m.vertices[:, 2].max()
        rim = part_faces(o, "rim")
        assert m.vertices[m.faces[rim]][:, :, 2].min() >= top - PF.BOWL_RIM_BAND - 1e-6
        assert m.volume < 0.5 * m.convex_hull.volume
        loc, _, tri = m.ray.intersects_location([[0.0, 0.0, top + 0.05]], [[0.0, 0.0, -1.0]], multiple_hits=False)
        assert len(loc) == 1 and loc[0, 2] < 0.03
        assert o.face_parts[tri[0]] == o.part_names.index("inner")


def test_hat_is_an_open_shell():
    """Every hat family is an open shell whose crown has head size and is met from below the centre high up."""
    for i in range(len(P.families("hat"))):
        o = obj("hat", i)
        m = o.mesh
        assert m.volume < 0.2 * m.convex_hull.volume
        crown = part_faces(o, "crown")
        c = m.vertices[m.faces[crown]].reshape(-1, 3)
        width = c.max(0) - c.min(0)
        assert 0.169 <= width[0] <= 0.211 and 0.169 <= width[1] <= 0.211
        # from below the centre a ray enters the hollow and meets the crown high up
        centre = (c.max(0) + c.min(0)) / 2.0
        loc, _, tri = m.ray.intersects_location([[centre[0], centre[1], -0.01]], [[0.0, 0.0, 1.0]], multiple_hits=False)
        assert len(loc) == 1 and loc[0, 2] > 0.06
        assert o.face_parts[tri[0]] == o.part_names.index("crown")


def test_knife_blade_thinner_than_handle():
    """Every knife family lies flat along x with a thin blade (1.5 to 3 mm) and a thick handle (9 to 16 mm)."""
    for i in range(len(P.families("knife"))):
        o = obj("knife", i)
        v = o.mesh.vertices
        f = o.mesh.faces
        blade = v[f[part_faces(o, "blade")]].reshape(-1, 3)
        handle = v[f[part_faces(o, "handle")]].reshape(-1, 3)
        tb = np.ptp(blade[:, 2])
        th = np.ptp(handle[:, 2])
        assert 0.0015 - 1e-6 <= tb <= 0.003 + 1e-6
        assert 0.009 - 1e-6 <= th <= 0.016 + 1e-6
        assert tb < 0.35 * th
        # lying flat: the long axis is x, the thin axis z
        assert o.mesh.extents[0] > 5 * o.mesh.extents[1] > 5 * o.mesh.extents[2]


def _antipodal_fraction(o, k, n=120, seed=0):
    """Fraction of points sampled on part ``k`` whose inward ray meets an opposite wall within CONTACT_MAX."""
    m = o.mesh
    idx = np.nonzero(o.face_parts == k)[0]
    rng = np.random.default_rng(seed)
    a = m.area_faces[idx]
    f = rng.choice(idx, n, p=a / a.sum())
    w = rng.dirichlet([1.0, 1.0, 1.0], n)
    pts = (m.triangles[f] * w[:, :, None]).sum(1)
    nrm = m.face_normals[f]
    loc, ray, tri = m.ray.intersects_location(pts - 1e-5 * nrm, -nrm, multiple_hits=False)
    dist = np.linalg.norm(loc - pts[ray], axis=1)
    opposite = (m.face_normals[tri] * nrm[ray]).sum(1) < -0.7
    ok = np.zeros(n, dtype=bool)
    ok[ray[(dist < CONTACT_MAX) & (dist > 2e-4) & opposite]] = True
    return ok.mean()


@pytest.mark.parametrize("cat", CATEGORIES)
def test_every_task_region_is_graspable(cat):
    """Every part of every family is graspable (antipodal within the opening) and the parts cover every task of the
    category."""
    parts = procedural_parts()[cat]["parts"]
    tasks_seen = set()
    for i in range(len(P.families(cat))):
        o = obj(cat, i)
        for k, name in enumerate(o.part_names):
            if not np.any(o.face_parts == k):
                assert name in PF.OPTIONAL_PARTS.get(cat, ())
                continue
            frac = _antipodal_fraction(o, k)
            assert frac >= 0.15, f"{o.asset_id} ({o.family}): part {name} graspable at {frac:.2f}"
            tasks_seen.add(parts[name])
    assert tasks_seen == set(parts.values())


def test_bad_inputs():
    """Unknown categories (the error lists the known ones), bad indices and a negative seed are refused; a numpy
    integer index works."""
    with pytest.raises(InputError) as e:
        P.make_object("teapot", 0)
    for cat in CATEGORIES:
        assert cat in str(e.value)
    with pytest.raises(InputError) as e:
        P.families("teapot")
    assert all(cat in str(e.value) for cat in CATEGORIES)
    cat = CATEGORIES[0]
    for bad in (-1, 1.5, "3", True, None):
        with pytest.raises(InputError):
            P.make_object(cat, bad)
    with pytest.raises(InputError):
        P.make_object(cat, 0, seed=-2)
    assert P.make_object(cat, np.int64(2)).asset_id == f"proc_{cat}_002"


def test_part_names_checked_against_annotations(monkeypatch):
    """A part name that the annotations do not know is a config error."""
    real = procedural_parts()
    cat = CATEGORIES[0]
    fake = {c: dict(v) for c, v in real.items()}
    parts = dict(fake[cat]["parts"])
    parts["renamed_" + next(iter(parts))] = parts.pop(next(iter(parts)))
    fake[cat] = {"parts": parts, "precedence": real[cat]["precedence"]}
    monkeypatch.setattr(P, "procedural_parts", lambda: fake)
    P.catalog.cache_clear()
    try:
        with pytest.raises(ConfigError):
            P.make_object(cat, 0)
    finally:
        P.catalog.cache_clear()


def test_split_keeps_mesh_closed():
    """Splitting a mesh at z planes keeps it closed with the same volume, no face straddles a cut, and every face
    keeps its group."""
    box = trimesh.creation.box((1.0, 1.0, 1.0))
    V, F = box.vertices.copy(), box.faces.copy()
    g = np.arange(len(F))
    for z in (-0.25, 0.0, 0.3):
        V, F, g = split_z(V, F, g, z)
    m = trimesh.Trimesh(V, F, process=False)
    assert m.is_watertight and m.is_volume
    assert abs(m.volume - 1.0) < 1e-12
    zs = m.vertices[m.faces][:, :, 2]
    for z in (-0.25, 0.0, 0.3):  # no face straddles a cut plane
        assert not np.any((zs.min(1) < z - 1e-12) & (zs.max(1) > z + 1e-12))
    assert set(g) == set(range(len(box.faces)))
