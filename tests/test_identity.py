"""The benchmark identity: the same bytes whatever the BLAS kernel, numpy's SIMD level, the worker
count and the render backend ("another machine" played on this one), rendered points within the
stated tolerance, reference-build comparisons, and the exact arithmetic behind it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from sixdtg import detmath, identity

HELPER = Path(__file__).parent / "helpers" / "identity_build.py"
DISPATCH_GROUPS = ("X86_V3", "X86_V4", "AVX512_ICL", "AVX512_SPR")
"""numpy 2.4's names of its dispatch targets above the x86-64 baseline (AVX2/FMA3, then AVX-512)."""


def _enabled_dispatch_groups() -> list[str]:
    from numpy._core._multiarray_umath import __cpu_features__

    return [g for g in DISPATCH_GROUPS if __cpu_features__.get(g)]


def _env(**extra) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_CORETYPE", "NPY_DISABLE_CPU_FEATURES")}
    env.update(OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", PYTHONHASHSEED="0")
    env.update(extra)
    return env


def _run(args, env) -> dict:
    p = subprocess.run([sys.executable, str(HELPER), *args], env=env, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def _backend_works(name: str) -> bool:
    """Whether a render backend starts here (probed in a subprocess: a GL platform, once loaded, stays)."""
    code = f"from sixdtg.render import available_backend; available_backend({name!r})"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, timeout=300).returncode == 0


def _variants() -> dict:
    groups = _enabled_dispatch_groups()
    gl = "egl" if _backend_works("egl") else "raycast"  # the default build's backend
    v = {
        "default": ({}, ["--workers", "1", "--backend", gl]),
        "blas-haswell": ({"OPENBLAS_CORETYPE": "Haswell"}, ["--backend", gl]),
        "blas-sandybridge": ({"OPENBLAS_CORETYPE": "SandyBridge"}, ["--backend", gl]),
        "two-workers": ({}, ["--workers", "2", "--backend", gl]),
        "raycast": ({}, ["--backend", "raycast"]),
    }
    if _backend_works("osmesa"):
        v["osmesa"] = ({}, ["--backend", "osmesa"])
    if groups:
        v["numpy-no-simd-dispatch"] = ({"NPY_DISABLE_CPU_FEATURES": " ".join(groups)}, ["--backend", gl])
    return v


@pytest.fixture(scope="module")
def builds(tmp_path_factory):
    """One tiny build (assets -> scenes -> views) per numeric environment, two at a time."""
    root = tmp_path_factory.mktemp("identity")
    variants = _variants()

    def one(item):
        name, (extra, args) = item
        return name, _run([str(root / name / "data"), *args], _env(**extra)), root / name / "data"

    with ThreadPoolExecutor(2) as pool:
        return {name: (res, path) for name, res, path in pool.map(one, variants.items())}


def test_the_environments_take_effect():
    """Each variant really changes what the process computes with (else the identity test proves nothing)."""
    base = _run(["-", "--env-only"], _env())["env"]
    if base["blas_architecture"] is None:
        pytest.skip("threadpoolctl is not installed (pip install 'sixdtg[test]'), so the BLAS kernel cannot be read")
    for core, name in (("Haswell", "haswell"), ("SandyBridge", "sandybridge")):
        got = _run(["-", "--env-only"], _env(OPENBLAS_CORETYPE=core))["env"]["blas_architecture"]
        assert got and got[0].lower() == name, (core, got)
    groups = _enabled_dispatch_groups()
    if groups:
        got = _run(["-", "--env-only"], _env(NPY_DISABLE_CPU_FEATURES=" ".join(groups)))["env"]["cpu_features"]
        assert not set(groups) & set(got), (groups, got)
        assert set(groups) <= set(base["cpu_features"])


@pytest.mark.slow
def test_benchmark_hash_is_the_same_in_every_numeric_environment(builds):
    """The tiny build gives one benchmark hash, and one physical verdict for each ground-truth grasp, under
    every BLAS kernel, numpy SIMD level, worker count and render backend this machine can play."""
    hashes = {name: res["benchmark_hash"] for name, (res, _) in builds.items()}
    assert len(set(hashes.values())) == 1, hashes
    # the physical verdict is part of the benchmark: every ground-truth grasp's verdict, bit for bit, and
    # at least 99.5% of the ground truth holds at mu 0.8
    verdicts = {name: res["verdict_digest"] for name, (res, _) in builds.items()}
    assert len(set(verdicts.values())) == 1, verdicts
    res = next(iter(builds.values()))[0]
    assert res["ground_truth_grasps"] > 1000 and res["ground_truth_pass"] >= 0.995 * res["ground_truth_grasps"], res
    assert all(res["triplets"] > 0 for res, _ in builds.values())
    if "numpy-no-simd-dispatch" not in builds:
        pytest.skip("this CPU has no numpy dispatch group above the baseline to turn off; the other variants passed")


def point_agreement(a: dict, b: dict) -> tuple[float, float]:
    """Shares of view ``a``'s stored points that (1) are in view ``b`` too, as multisets of (x, y, z in
    millimetres, instance, task mask) rows, and (2) lie within one millimetre step (each coordinate) of a
    point of ``b`` with the same instance. As sets, because the points are stored in priority order: a
    pixel valid in one backend only shifts every later point by one place."""
    from collections import Counter

    from scipy.spatial import cKDTree

    ia, ib = np.round(a["points"] * 1000), np.round(b["points"] * 1000)
    ra = Counter(map(tuple, np.column_stack([ia, a["instance"], a["task_mask"]]).astype(np.int64).tolist()))
    rb = Counter(map(tuple, np.column_stack([ib, b["instance"], b["task_mask"]]).astype(np.int64).tolist()))
    same = sum((ra & rb).values()) / len(ia)
    dist, j = cKDTree(ib).query(ia, p=np.inf)
    near = float(np.mean((dist <= 1) & (a["instance"] == b["instance"][j])))
    return same, near


@pytest.mark.slow
def test_rendered_points_agree_across_backends_within_the_stated_bound(builds):
    """The stated bound (docs/dataset.md): at least 99.5% of the stored points identical between EGL,
    OSMesa and ray casting, and at least 99.99% within one millimetre step with the same instance."""
    from sixdtg.dataset import open_dataset

    ref = open_dataset(builds["default"][1])
    others = [
        n for n in ("osmesa", "raycast") if n in builds and builds[n][0]["backend"] != builds["default"][0]["backend"]
    ]
    if not others:
        pytest.skip("only one render backend works here (install libegl1 libegl-mesa0 libosmesa6)")
    for name in others:
        other = open_dataset(builds[name][1])
        assert other.benchmark_hash == ref.benchmark_hash
        shares = np.array([point_agreement(ref.view(v), other.view(v)) for v in range(ref.n_views)])
        assert shares[:, 0].mean() >= 0.995, (name, shares)
        assert shares[:, 1].mean() >= 0.9999, (name, shares)


def test_reference_comparison_names_what_differs():
    """Comparing a build with a reference record names the first differing scene and the toolkit and dependency
    versions that differ, or that the assets differ."""
    rng = np.random.default_rng(0)
    digests = rng.integers(0, 256, (5, 32), dtype=np.uint8)
    deps = {"numpy": "2.4.6", "trimesh": "5.2.5"}
    ref = identity.reference_record("a" * 64, digests, "0.2.0", deps)
    assert identity.compare_reference(ref, "a" * 64, digests, "0.2.0", deps) == {
        "matches": True,
        "differences": [],
        "first_scene": None,
    }
    other = digests.copy()
    other[3, 0] ^= 1
    other[4, 5] ^= 1
    cmp = identity.compare_reference(ref, "b" * 64, other, "0.3.0", {"numpy": "2.5.0", "trimesh": "5.2.5"})
    assert not cmp["matches"] and cmp["first_scene"] == 3
    text = identity.describe(dict(cmp, name="small.json"))
    assert "differs from the reference build (small.json)" in text
    assert "toolkit version 0.3.0 (reference 0.2.0)" in text and "numpy 2.5.0 (reference 2.4.6)" in text
    assert "scene 3 differs" in text and "trimesh" not in text
    # same scenes, other hash: the assets differ
    cmp = identity.compare_reference(ref, "c" * 64, digests, "0.2.0", deps)
    assert not cmp["matches"] and any("assets differ" in d for d in cmp["differences"])


def test_write_reference_never_overwrites_a_foreign_file(tmp_path):
    """write_reference replaces its own reference file and refuses to overwrite any other JSON file."""
    rec = identity.reference_record("a" * 64, np.zeros((2, 32), np.uint8), "0.2.0", {})
    mine = tmp_path / "small.reference.json"
    identity.write_reference(mine, rec)
    assert identity.load_reference(mine)["benchmark_hash"] == "a" * 64
    identity.write_reference(mine, dict(rec, benchmark_hash="b" * 64))  # our own file: replaced
    assert identity.load_reference(mine)["benchmark_hash"] == "b" * 64
    foreign = tmp_path / "notes.json"
    foreign.write_text('{"mine": 1}')
    with pytest.raises(Exception, match="not a sixdtg reference-build file"):
        identity.write_reference(foreign, rec)
    assert foreign.read_text() == '{"mine": 1}'


# --- the exact arithmetic ------------------------------------------------------------------------------


def test_exact_products_match_blas_to_rounding():
    """detmath's fixed-order products, transforms and rigid inverses equal numpy's to rounding and give the same bits
    in any memory layout."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(1)
    T = np.tile(np.eye(4), (50, 1, 1))
    T[:, :3, :3] = Rotation.random(50, random_state=2).as_matrix()
    T[:, :3, 3] = rng.normal(size=(50, 3))
    assert np.allclose(detmath.matmul(T[0], T), T[0] @ T, atol=1e-14, rtol=0)
    p = rng.normal(size=(7, 3))
    assert np.allclose(
        detmath.transform(T[:, None], p), np.einsum("nij,pj->npi", T[:, :3, :3], p) + T[:, None, :3, 3], atol=1e-14
    )
    assert np.allclose(detmath.inverse_rigid(T), np.linalg.inv(T), atol=1e-13)
    # the fixed order: the same inputs give the same bits, also in another memory layout
    assert detmath.matmul(T[0], T).tobytes() == detmath.matmul(np.asfortranarray(T[0]), T.copy()).tobytes()


def test_rotation_to_down_and_center_mass():
    """rotation_to_down turns any normal (both poles included) to -z with a proper rotation, and center_mass is
    trimesh's."""
    import trimesh

    rng = np.random.default_rng(3)
    for n in list(rng.normal(size=(20, 3))) + [np.array([0, 0, 1.0]), np.array([0, 0, -1.0])]:
        n = n / np.linalg.norm(n)
        R = detmath.rotation_to_down(n)
        assert np.allclose(R @ n, [0, 0, -1], atol=1e-12)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-12) and np.isclose(np.linalg.det(R), 1.0)
    m = trimesh.creation.cylinder(0.03, 0.1)
    m.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
    m.apply_translation([0.1, -0.2, 0.3])
    assert np.allclose(detmath.center_mass(m.vertices, m.faces), m.center_mass, atol=1e-12)


def test_stable_poses_are_canonical():
    """Rebuilt from the facet normals on a grid: rotations only, unit-sum probabilities, sorted."""
    import trimesh

    from sixdtg.scenes import stable_poses

    m = trimesh.creation.box(extents=[0.05, 0.08, 0.12])
    T, p = stable_poses(m, 0.005)
    assert len(T) == 6 and np.isclose(p.sum(), 1.0) and np.all(np.diff(p) <= 0)
    assert np.all(T[:, :3, 3] == 0)
    for R in T[:, :3, :3]:
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
        # the resting face is down: the box's lowest points lie on one face (4 corners at the minimum z)
        z = (m.vertices @ R.T)[:, 2]
        assert np.sum(np.isclose(z, z.min(), atol=1e-9)) == 4
    T2, p2 = stable_poses(m.copy(), 0.005)
    assert T.tobytes() == T2.tobytes() and p.tobytes() == p2.tobytes()


def test_visibility_grid_matches_the_ray_caster_on_its_pixels():
    """The float64 visibility ray cast sees what embree sees on the sampled pixels."""
    import trimesh

    from sixdtg.render import CameraConfig, Renderer, sample_camera_poses
    from sixdtg.visibility import sample_grid, visible_ids

    table = trimesh.creation.box(extents=[1.0, 1.2, 0.6])
    table.apply_translation([0, 0, -0.3])
    meshes = [
        table,
        trimesh.creation.icosphere(3, 0.05),
        trimesh.creation.box(extents=[0.1, 0.05, 0.2]),
        trimesh.creation.cylinder(0.03, 0.15),
    ]
    poses = [np.eye(4)] + [np.eye(4) for _ in range(3)]
    for T, xyz in zip(poses[1:], ([0.05, 0.0, 0.05], [-0.1, 0.1, 0.1], [0.0, -0.12, 0.075])):
        T[:3, 3] = xyz
    ids = [0, 16, 17, 18]
    cfg = CameraConfig()
    intr = cfg.resolved_intrinsics()
    cols, rows = sample_grid(intr.width, intr.height, 4)
    agree = total = 0
    with Renderer(intr, "raycast") as r:
        for T_wc in sample_camera_poses(np.random.default_rng(5), cfg, 3):
            _, inst = r.render(meshes, poses, ids, T_wc)
            vis = visible_ids(meshes, poses, ids, T_wc, intr, 4)
            ref = inst[np.ix_(rows, cols)]
            agree += int((vis == ref).sum())
            total += vis.size
            assert set(np.unique(vis)) >= {0, 16}
    assert agree / total >= 0.999, agree / total


@pytest.mark.slow
def test_build_and_info_report_the_reference_build(builds, tmp_path):
    """`sixdtg build --config` with a reference section says "matches"; `sixdtg info --reference` names
    the dependency and the first scene that differ in a tampered reference."""
    from click.testing import CliRunner

    from sixdtg.cli import main

    sys.path.insert(0, str(HELPER.parent))
    from identity_build import CONFIG

    src = builds["default"][1]
    details = tmp_path / "tiny.reference.json"
    r = CliRunner().invoke(main, ["info", str(src), "--write-reference", str(details)])
    assert r.exit_code == 0, r.output
    rec = json.loads(details.read_text())
    assert rec["benchmark_hash"] == builds["default"][0]["benchmark_hash"] and len(rec["scene_digests"]) == 4
    cfg = dict(
        CONFIG,
        assets={"library": str(src.parent / "data.library")},
        reference={"benchmark_hash": rec["benchmark_hash"], "details": details.name},
    )
    (tmp_path / "tiny.json").write_text(json.dumps(cfg))
    r = CliRunner().invoke(
        main,
        [
            "build",
            "--config",
            str(tmp_path / "tiny.json"),
            "--out",
            str(tmp_path / "again"),
            "--no-progress",
            "--backend",
            "raycast",
        ],
    )
    assert r.exit_code == 0, r.output
    assert "matches the reference build (tiny.json)" in r.output
    r = CliRunner().invoke(main, ["info", str(tmp_path / "again")])
    assert (
        "matches the reference build (tiny.json)" in r.output and f"benchmark hash: {rec['benchmark_hash']}" in r.output
    )
    # a reference from "another machine": other numpy, scene 2 different
    rec["scene_digests"][2] = "0" * 16
    rec["benchmark_hash"] = "f" * 64
    rec["dependencies"]["numpy"] = "0.0.1"
    (tmp_path / "other.reference.json").write_text(json.dumps(rec))
    r = CliRunner().invoke(
        main, ["info", str(tmp_path / "again"), "--reference", str(tmp_path / "other.reference.json")]
    )
    assert r.exit_code == 0, r.output
    line = [x for x in r.output.splitlines() if "reference build" in x][0]
    assert line.startswith("differs from the reference build (other.reference.json)")
    assert "(reference 0.0.1)" in line and "scene 2 differs" in line
    # a config whose reference section disagrees with its details file is refused before any work
    bad = dict(cfg, reference={"benchmark_hash": "e" * 64, "details": details.name})
    (tmp_path / "bad.json").write_text(json.dumps(bad))
    r = CliRunner().invoke(main, ["build", "--config", str(tmp_path / "bad.json"), "--out", str(tmp_path / "bad")])
    assert r.exit_code != 0 and "differs from the one in tiny.reference.json" in r.output
    assert not (tmp_path / "bad").exists()


def test_leaderboard_notice_names_the_missing_group(small_dataset):
    """The leaderboard notice names a dataset whose hash no entry has, and is silent when an entry has it."""
    from sixdtg.dataset import open_dataset

    ds = open_dataset(small_dataset)
    text = identity.leaderboard_notice(small_dataset, [{"dataset": {"hash": "0" * 64}}])
    assert text is not None and ds.benchmark_hash[:12] in text and "cannot join" in text
    assert identity.leaderboard_notice(small_dataset, [{"dataset": {"hash": ds.benchmark_hash}}]) is None


# --- the reference builds shipped in configs/ ------------------------------------------------------------

CONFIGS = Path(__file__).resolve().parents[1] / "configs"


def _configs_with_reference():
    out = {}
    for p in sorted(CONFIGS.glob("*.json")):
        cfg = json.loads(p.read_text())
        if isinstance(cfg, dict) and "reference" in cfg:
            out[p.name] = cfg
    return out


def test_every_shipped_reference_build_is_consistent_with_its_config():
    """Each shipped config's reference build has the config's benchmark hash, this toolkit and identity version, and
    a digest per scene."""
    from sixdtg import __version__

    refs = _configs_with_reference()
    assert {"small.json", "paper.json"} <= set(refs)
    for name, cfg in refs.items():
        rec = identity.load_reference(CONFIGS / cfg["reference"]["details"])
        assert rec["benchmark_hash"] == cfg["reference"]["benchmark_hash"], name
        assert rec["toolkit_version"] == __version__, f"{name}: reference built by another toolkit version"
        assert rec["identity_version"] == identity.IDENTITY_VERSION, name
        n = cfg.get("scenes", {}).get("n_scenes")
        if n is not None:
            assert len(rec["scene_digests"]) == n, name


def test_scene_digests_agree_between_configs_that_share_assets_and_seed():
    """Scene i depends on the library and the seed only: each small build is its paper build's first 200
    scenes (procedural and AGD). Two reference files written at different times and scales cross-check
    each other."""
    refs = _configs_with_reference()
    for a, b in (("small.json", "paper.json"), ("agd-small.json", "agd-paper.json")):
        small = identity.load_reference(CONFIGS / refs[a]["reference"]["details"])
        paper = identity.load_reference(CONFIGS / refs[b]["reference"]["details"])
        assert refs[a]["assets"] == refs[b]["assets"], (a, b)
        assert refs[a]["scenes"]["seed"] == refs[b]["scenes"]["seed"], (a, b)
        n = len(small["scene_digests"])
        assert n == 200 and paper["scene_digests"][:n] == small["scene_digests"], (a, b)


# --- stable poses: the quasi-static search done in exact arithmetic ------------------------------------


def _flat_bottom_bowl():
    """Procedural bowl 3 of seed 0 as the asset library stores it (through a PLY file): its centre of
    mass projects onto the centre of its flat bottom, where the bottom's triangles meet, so whether a
    bottom triangle counts as stable is decided by the last bits of the arithmetic."""
    import io

    import trimesh

    from sixdtg.assets import procedural

    mesh = procedural.make_object("bowl", 3, 0).mesh
    return trimesh.load(io.BytesIO(mesh.export(file_type="ply")), file_type="ply", force="mesh", process=False)


BOWL_GOLDEN_PROBS = [0.5874729335864824, 0.41252706641351766]
"""Stable-pose probabilities of :func:`_flat_bottom_bowl` (on its bottom, then upside down on its rim): the values
in the reference builds. trimesh's own search loses part of this bowl's probability and, with
OpenBLAS's AVX-512 kernel, its bottom pose altogether."""

STABLE_SNIPPET = """
import hashlib, json, sys
sys.path.insert(0, {tests!r})
from test_identity import _flat_bottom_bowl
import trimesh
from sixdtg.scenes import stable_poses
meshes = [_flat_bottom_bowl(), trimesh.creation.box(extents=[0.05, 0.08, 0.12]),
          trimesh.creation.cylinder(0.03, 0.1, sections=24), trimesh.creation.icosphere(2, 0.04)]
h = hashlib.sha256()
for m in meshes:
    T, p = stable_poses(m, 0.005)
    h.update(T.tobytes()); h.update(p.tobytes())
T, p = stable_poses(meshes[0], 0.005)
print(json.dumps({{"digest": h.hexdigest(), "bowl": p.tolist()}}))
"""


def test_pairwise_sum_is_numpys_summation_order():
    """detmath.pairwise_sum spells out numpy's own order: the same bits as ``sum`` over contiguous rows."""
    rng = np.random.default_rng(3)
    for n in [*range(0, 140), 255, 256, 257, 1000, 4097, 8192, 8193, 50_001]:
        a = rng.normal(size=(3, n)) * np.exp(rng.normal(size=(3, n)) * 4)
        assert detmath.pairwise_sum(a).tobytes() == a.sum(axis=1).tobytes(), n


def test_volume_center_mass_is_trimeshs_bit_for_bit():
    """The centre the stable-pose search uses is trimesh's mass-properties centre, to the last bit."""
    import trimesh

    rng = np.random.default_rng(4)
    meshes = [_flat_bottom_bowl(), trimesh.creation.cylinder(0.03, 0.1), trimesh.creation.annulus(0.02, 0.05, 0.03)]
    moved = trimesh.creation.capsule(0.08, 0.02)
    moved.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
    moved.apply_translation([0.3, -0.1, 0.2])
    for m in [*meshes, moved]:
        got = detmath.volume_center_mass(np.asarray(m.vertices)[np.asarray(m.faces)])
        assert got.tobytes() == np.asarray(m.center_mass, dtype=np.float64).tobytes()


def test_resting_facets_agree_with_trimesh_where_trimesh_is_well_posed():
    """The exact search finds trimesh's resting facets with trimesh's probabilities (to rounding) on
    shapes whose centre of mass projects clear of every facet edge (two independent codes agreeing)."""
    import trimesh

    from sixdtg.assets import procedural
    from sixdtg.scenes.stable_poses import resting_facets

    rng = np.random.default_rng(5)
    shapes = [
        trimesh.creation.box(extents=[0.05, 0.08, 0.12]),
        trimesh.creation.cylinder(0.03, 0.1, sections=11),
        trimesh.convex.convex_hull(rng.normal(size=(40, 3)) * [0.03, 0.05, 0.08]),
        procedural.make_object("mug", 2, 0).mesh,
        procedural.make_object("knife", 1, 0).mesh,
    ]
    for m in shapes:
        m = m.copy()
        m.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
        p, n = resting_facets(m)
        with np.errstate(all="ignore"):
            T, q = trimesh.poses.compute_stable_poses(m, sigma=0.0, n_samples=1, threshold=0.0)
        nq = -np.asarray(T)[:, 2, :3]
        assert len(p) == len(q) >= 2
        for pi, ni in zip(p, n):
            j = int(np.argmin(np.abs(nq - ni).max(1)))
            assert np.abs(nq[j] - ni).max() < 1e-9 and abs(q[j] - pi) < 1e-9
        assert abs(detmath.fsum(p) - 1.0) < 1e-9


@pytest.mark.slow
def test_flat_bottom_bowl_keeps_both_poses_on_every_blas_kernel_and_simd_level():
    """The bowl whose bottom pose trimesh's search decides by BLAS rounding: the golden probabilities,
    and the same bytes under every OpenBLAS kernel this CPU runs and with numpy's dispatch turned off."""
    from sixdtg.scenes import stable_poses

    T, p = stable_poses(_flat_bottom_bowl(), 0.005)
    assert p.tolist() == BOWL_GOLDEN_PROBS
    # outward normal of the resting facet: the bottom first, then the rim
    assert (-T[:, 2, :3] + 0.0).tolist() == [[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]]
    from numpy._core._multiarray_umath import __cpu_features__

    envs = {
        "default": {},
        "haswell": {"OPENBLAS_CORETYPE": "Haswell"},
        "sandybridge": {"OPENBLAS_CORETYPE": "SandyBridge"},
    }
    if __cpu_features__.get("AVX512F") and __cpu_features__.get("AVX512BW"):
        envs["skylakex"] = {"OPENBLAS_CORETYPE": "SkylakeX"}  # the kernel that dropped the bottom pose
    groups = _enabled_dispatch_groups()
    if groups:
        envs["numpy-no-dispatch"] = {"NPY_DISABLE_CPU_FEATURES": " ".join(groups)}
    code = STABLE_SNIPPET.format(tests=str(Path(__file__).parent))
    out = {}
    for name, extra in envs.items():
        r = subprocess.run([sys.executable, "-c", code], env=_env(**extra), capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
        out[name] = json.loads(r.stdout.strip().splitlines()[-1])
    assert len({o["digest"] for o in out.values()}) == 1, out
    assert all(o["bowl"] == BOWL_GOLDEN_PROBS for o in out.values()), out
