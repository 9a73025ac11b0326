"""Tests of sixdtg.render: intrinsics, camera sampling, GL vs ray-cast rendering, clouds and noise.

One process can use only one PyOpenGL platform, so the GL renderer of this process is shared
(module fixture) and the other GL platform runs in a subprocess.
"""

from __future__ import annotations

import json
import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from sixdtg import render
from sixdtg.errors import ConfigError, InputError
from sixdtg.format import INSTANCE_TABLE, OBJECT_INSTANCE_BASE
from sixdtg.render import (
    CameraConfig,
    Intrinsics,
    Renderer,
    add_depth_noise,
    available_backend,
    depth_to_points,
    project_points,
    renderer,
    sample_camera_poses,
)

REALSENSE = Intrinsics.preset("realsense")
SCENE_IDS = [INSTANCE_TABLE, OBJECT_INSTANCE_BASE, OBJECT_INSTANCE_BASE + 1, OBJECT_INSTANCE_BASE + 2, 1]


def _T(xyz, yaw=0.0):
    T = trimesh.transformations.rotation_matrix(yaw, (0, 0, 1))
    T[:3, 3] = xyz
    return T


def make_scene():
    """Box table 1.0 x 1.2 x 0.6 (top at z = 0), a sphere, a box and a cylinder on it, and a cube."""
    meshes = [
        trimesh.creation.box((1.0, 1.2, 0.6)),
        trimesh.creation.icosphere(subdivisions=3, radius=0.05),
        trimesh.creation.box((0.08, 0.12, 0.10)),
        trimesh.creation.cylinder(radius=0.04, height=0.15, sections=48),
        trimesh.creation.box((0.05, 0.05, 0.05)),
    ]
    poses = [
        _T((0.0, 0.0, -0.3)),
        _T((0.10, 0.05, 0.05)),
        _T((-0.10, 0.10, 0.05), yaw=0.4),
        _T((0.0, -0.12, 0.075)),
        _T((0.15, -0.10, 0.025), yaw=0.2),
    ]
    return meshes, poses, list(SCENE_IDS)


def scene_cameras(n=2):
    return sample_camera_poses(np.random.default_rng(7), CameraConfig(), n)


@pytest.fixture(scope="module")
def gl():
    """This process's GL renderer at RealSense 640x480 (skips when no GL backend works here)."""
    backend = available_backend("auto")
    if backend == "raycast":
        reasons = []
        for platform in render.GL_BACKENDS:
            try:
                available_backend(platform)
            except Exception as exc:  # noqa: BLE001 - the reason goes into the skip message
                reasons.append(str(exc))
        pytest.skip("no GL render backend works on this machine: " + "; ".join(reasons))
    r = Renderer(REALSENSE, backend="auto")
    yield r
    r.close()


@pytest.fixture(scope="module")
def ray():
    r = Renderer(REALSENSE, backend="raycast")
    yield r
    r.close()


# --- intrinsics and config -----------------------------------------------------------------------
def test_presets_and_matrix():
    """The camera presets carry the Kinect Azure and RealSense intrinsics, the matrix is K, and an unknown preset is
    refused listing the known ones."""
    k = Intrinsics.preset("kinect_azure")
    assert (k.width, k.height, k.fx, k.fy, k.cx, k.cy) == (1280, 720, 631.55, 631.21, 638.44, 366.50)
    assert (REALSENSE.width, REALSENSE.height) == (640, 480)
    np.testing.assert_array_equal(REALSENSE.matrix(), [[616.37, 0, 310.26], [0, 616.20, 236.60], [0, 0, 1]])
    with pytest.raises(InputError, match=r"unknown camera intrinsics preset 'zed'.*kinect_azure, realsense"):
        Intrinsics.preset("zed")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(fx=-1.0), "fx must be > 0"),
        (dict(width=0), "width must be a positive integer"),
        (dict(height=2.5), "height must be a positive integer"),
        (dict(cx=float("nan")), "cx must be finite"),
        (dict(fy="600"), "fy must be a number"),
    ],
)
def test_bad_intrinsics(kwargs, match):
    """Non-positive, non-integer, non-finite or non-numeric intrinsics are refused naming the field."""
    values = dict(fx=600.0, fy=600.0, cx=320.0, cy=240.0, width=640, height=480) | kwargs
    with pytest.raises(InputError, match=match):
        Intrinsics(**values)


def test_camera_config_overrides_and_errors():
    """A camera config's fields override its preset, and each out-of-range or malformed field is a config error
    naming it."""
    cfg = CameraConfig(intrinsics="kinect_azure", width=640, fx=500)
    intr = cfg.resolved_intrinsics()
    assert (intr.width, intr.height, intr.fx, intr.fy) == (640, 720, 500.0, 631.21)
    assert CameraConfig().resolved_intrinsics() == REALSENSE
    cases = [
        (dict(intrinsics="zed"), r"unknown intrinsics preset 'zed'; presets are: kinect_azure, realsense"),
        (dict(width=0), "width must be a positive integer"),
        (dict(fx=0.0), "fx must be > 0"),
        (dict(distance=(1.3, 0.7)), "distance has min 1.3 > max 0.7"),
        (dict(distance=(0.0, 1.0)), "distance must be > 0"),
        (dict(distance=(1.0, 6.0)), "far clipping plane"),
        (dict(elevation_deg=(10.0, 90.0)), "elevation_deg must be < 90"),
        (dict(azimuth_deg=(0.0,)), r"azimuth_deg must be a pair \(min, max\)"),
        (dict(lookat_jitter=-0.1), "lookat_jitter must be >= 0"),
        (dict(lookat=(0.0, 0.0)), "lookat must be 3 finite numbers"),
    ]
    for kwargs, match in cases:
        with pytest.raises(ConfigError, match=match):
            CameraConfig(**kwargs)


# --- camera poses --------------------------------------------------------------------------------
def test_sample_camera_poses_geometry():
    """Sampled camera poses are rigid, look at the look-at point within the distance and elevation ranges with world
    up, and spread over the ranges."""
    cfg = CameraConfig(lookat=(0.1, -0.2, 0.05), lookat_jitter=0.0)
    poses = sample_camera_poses(np.random.default_rng(0), cfg, 200)
    assert poses.shape == (200, 4, 4) and poses.dtype == np.float64
    R, t = poses[:, :3, :3], poses[:, :3, 3]
    np.testing.assert_allclose(R @ R.transpose(0, 2, 1), np.broadcast_to(np.eye(3), R.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_array_equal(poses[:, 3], np.broadcast_to([0, 0, 0, 1.0], (200, 4)))
    to_target = np.asarray(cfg.lookat) - t
    dist = np.linalg.norm(to_target, axis=1)
    assert dist.min() >= 0.7 and dist.max() <= 1.3
    # The optical axis (+z of the OpenCV frame) points at the look-at point.
    np.testing.assert_allclose(R[:, :, 2], to_target / dist[:, None], atol=1e-12)
    elevation = np.degrees(np.arcsin(-R[:, 2, 2]))
    assert elevation.min() >= 10.0 and elevation.max() <= 50.0
    # Image right is horizontal and image down points down in the world: up is world +z.
    np.testing.assert_allclose(R[:, 2, 0], 0.0, atol=1e-12)
    assert np.all(R[:, 2, 1] < 0)
    # The samples spread over the ranges (not stuck at a value).
    azimuth = np.degrees(np.arctan2(-to_target[:, 1], -to_target[:, 0])) % 360
    assert np.ptp(dist) > 0.5 and np.ptp(elevation) > 35 and np.ptp(azimuth) > 300


def test_sample_camera_poses_jitter_and_determinism():
    """Camera poses are seeded, their optical axes pass within the look-at jitter box (and do move), and a negative
    count is refused."""
    cfg = CameraConfig()  # jitter 0.05 m around the table centre
    poses = sample_camera_poses(np.random.default_rng(3), cfg, 200)
    again = sample_camera_poses(np.random.default_rng(3), cfg, 200)
    np.testing.assert_array_equal(poses, again)
    assert not np.allclose(poses, sample_camera_poses(np.random.default_rng(4), cfg, 200))
    # The optical axis passes within the jitter box of the nominal look-at point.
    t, z = poses[:, :3, 3], poses[:, :3, 2]
    along = np.einsum("ij,ij->i", -t, z)
    closest = t + along[:, None] * z
    assert np.abs(closest[:, :2]).max() <= 0.05 * np.sqrt(2.25) + 1e-9
    # Jitter really moves the target: some axes miss the origin by more than a centimetre.
    assert np.linalg.norm(closest, axis=1).max() > 0.01
    assert sample_camera_poses(np.random.default_rng(0), cfg, 0).shape == (0, 4, 4)
    with pytest.raises(InputError, match="n must be a non-negative integer"):
        sample_camera_poses(np.random.default_rng(0), cfg, -1)


# --- clouds and noise ----------------------------------------------------------------------------
def test_depth_to_points_round_trip():
    """depth_to_points keeps the valid pixels in order with their depths as z, projecting back to the same pixel
    centres; a wrong shape is refused."""
    intr = Intrinsics(fx=300.0, fy=310.0, cx=80.3, cy=59.7, width=160, height=120)
    depth = np.random.default_rng(0).uniform(0.5, 2.0, size=(120, 160)).astype(np.float32)
    depth[10:20, 30:50] = 0.0
    points, pixels = depth_to_points(depth, intr)
    assert points.dtype == np.float32 and pixels.dtype == np.int64
    assert len(points) == len(pixels) == 120 * 160 - 200
    np.testing.assert_array_equal(pixels, np.flatnonzero(depth.ravel() > 0))
    np.testing.assert_array_equal(points[:, 2], depth.ravel()[pixels])
    # Projecting back lands in the same pixel, at its centre.
    uv = project_points(points, intr)
    np.testing.assert_allclose(uv - 0.5, np.stack([pixels % 160, pixels // 160], axis=1), atol=1e-3)
    np.testing.assert_array_equal(np.floor(uv).astype(np.int64), np.stack([pixels % 160, pixels // 160], 1))
    with pytest.raises(InputError, match=r"depth has shape \(120, 161\), expected \(120, 160\)"):
        depth_to_points(np.zeros((120, 161), np.float32), intr)


def test_depth_to_points_known_plane(ray):
    """A ray-cast plane facing the camera at 0.8 m gives z = 0.8; the tilted table top gives world z = 0."""
    plane = trimesh.Trimesh([[-2, -2, 0], [2, -2, 0], [2, 2, 0], [-2, 2, 0]], [[0, 1, 2], [0, 2, 3]])
    T_world_cam = render.look_at((0.0, -0.8, 0.0), (0.0, 0.0, 0.0), up=(0, 0, 1))
    facing = _T((0, 0, 0)) @ trimesh.transformations.rotation_matrix(np.pi / 2, (1, 0, 0))
    depth, ids = ray.render([plane], [facing], [5], T_world_cam)
    assert np.all(ids == 5)
    points, _ = depth_to_points(depth, REALSENSE)
    np.testing.assert_allclose(points[:, 2], 0.8, atol=1e-6)
    # Tilted: a sampled camera above the plane z = 0; every cloud point lies on it in the world.
    T = scene_cameras(1)[0]
    depth, _ = ray.render([plane], [np.eye(4)], [0], T)
    points, _ = depth_to_points(depth, REALSENSE)
    assert len(points) > 0.2 * depth.size
    world = points.astype(np.float64) @ T[:3, :3].T + T[:3, 3]
    assert np.abs(world[:, 2]).max() < 1e-4


def test_depth_noise_statistics():
    """Depth noise has the stated sigma and clip, leaves invalid pixels at zero, is seeded, does not modify its
    input, and refuses a negative sigma."""
    depth = np.ones((400, 500), np.float32)
    depth[:, :50] = 0.0
    noisy = add_depth_noise(depth, np.random.default_rng(0))
    assert noisy.dtype == np.float32 and noisy.shape == depth.shape
    assert np.all(noisy[:, :50] == 0.0)
    noise = noisy[:, 50:].astype(np.float64) - 1.0
    assert abs(noise.std() - 0.001) < 2e-5 and abs(noise.mean()) < 1e-5
    assert np.abs(noise).max() <= 0.005 + 1e-6
    # A tight clip truncates: no value beyond it, and the clip value itself is reached.
    clipped = add_depth_noise(depth, np.random.default_rng(0), sigma=0.001, clip=0.0015)[:, 50:] - 1.0
    assert np.abs(clipped).max() <= 0.0015 + 1e-6 and np.abs(clipped).max() > 0.0015 - 1e-6
    assert (np.abs(clipped) > 0.0015 - 1e-6).mean() == pytest.approx(0.1336, abs=0.005)  # P(|N| > 1.5 sigma)
    np.testing.assert_array_equal(noisy, add_depth_noise(depth, np.random.default_rng(0)))
    np.testing.assert_array_equal(depth[0, 60], 1.0)  # the input is not modified
    with pytest.raises(InputError, match="sigma must be a finite number >= 0"):
        add_depth_noise(depth, np.random.default_rng(0), sigma=-1.0)


# --- renderers -----------------------------------------------------------------------------------
def test_backend_names_and_errors(gl, caplog):
    """The GL renderer names and logs its backend, refuses rendering once closed, a second GL platform in the process
    and an unknown backend."""
    assert gl.backend in render.GL_BACKENDS
    assert available_backend("auto") == gl.backend
    assert available_backend("raycast") == "raycast"
    with caplog.at_level(logging.INFO, logger="sixdtg"):
        r = Renderer(Intrinsics(100.0, 100.0, 32.0, 24.0, 64, 48))
    assert r.backend == gl.backend
    assert f"render backend: {gl.backend} (64x48)" in caplog.text
    r.close()
    r.close()
    with pytest.raises(InputError, match="closed"):
        r.render([], [], [], np.eye(4))
    other = "osmesa" if gl.backend == "egl" else "egl"
    with pytest.raises(ConfigError, match=f"already initialised PyOpenGL with '{gl.backend}'.*cannot both"):
        Renderer(REALSENSE, backend=other)
    with pytest.raises(ConfigError, match="unknown render backend 'vulkan'; choose one of: auto, egl, osmesa, raycast"):
        Renderer(REALSENSE, backend="vulkan")


def test_render_input_errors(ray):
    """Mismatched lists, a malformed pose, a negative instance id and a non-orthonormal camera are refused naming
    what is wrong."""
    meshes, poses, ids = make_scene()
    T = scene_cameras(1)[0]
    with pytest.raises(InputError, match="got 5 meshes, 4 poses and 5 instance ids"):
        ray.render(meshes, poses[:4], ids, T)
    with pytest.raises(InputError, match=r"poses\[1\] has shape \(3, 4\), expected \(4, 4\)"):
        ray.render(meshes, [poses[0], poses[1][:3]] + poses[2:], ids, T)
    with pytest.raises(InputError, match=r"instance_ids\[0\] = -1"):
        ray.render(meshes, poses, [-1] + ids[1:], T)
    with pytest.raises(InputError, match="not orthonormal"):
        ray.render(meshes, poses, ids, 2 * T)


def _agreement(a, b):
    (da, ia), (db, ib) = a, b
    va, vb = da > 0, db > 0
    both = va & vb
    return {
        "valid_masks_agree": float((va == vb).mean()),
        "depth_within_1mm": float((np.abs(da - db)[both] < 1e-3).mean()),
        "ids_agree": float((ia == ib)[both].mean()),
        "valid_pixels": int(both.sum()),
    }


def test_gl_matches_raycast(gl, ray):
    """GL and ray casting agree on valid pixels, depth (1 mm) and instance ids in 99.9% of the pixels, and GL's table
    top lies on z = 0."""
    meshes, poses, ids = make_scene()
    for T in scene_cameras(2):
        g, r = gl.render(meshes, poses, ids, T), ray.render(meshes, poses, ids, T)
        for depth, inst in (g, r):
            assert depth.shape == (480, 640) and depth.dtype == np.float32
            assert inst.shape == (480, 640) and inst.dtype == np.int32
            np.testing.assert_array_equal(depth > 0, inst >= 0)
            assert set(np.unique(inst)) == {-1, *ids}  # every object is in view
        stats = _agreement(g, r)
        assert stats["valid_pixels"] > 0.3 * 640 * 480
        assert stats["valid_masks_agree"] >= 0.999, stats
        assert stats["depth_within_1mm"] >= 0.999, stats
        assert stats["ids_agree"] >= 0.999, stats
        # Depth is z along the optical axis: the table-top pixels lie on the plane z = 0.
        points, pixels = depth_to_points(g[0], REALSENSE)
        world = points.astype(np.float64) @ T[:3, :3].T + T[:3, 3]
        top = (g[1].ravel()[pixels] == INSTANCE_TABLE) & (world[:, 2] > -0.01)
        assert np.abs(world[top, 2]).max() < 1e-3


def _plane_depth(T, intr, offset):
    """Analytic depth of the world plane z = 0 through pixel positions (u + offset, v + offset)."""
    u = (np.arange(intr.width) + offset - intr.cx) / intr.fx
    v = (np.arange(intr.height) + offset - intr.cy) / intr.fy
    dz = T[2, 0] * u[None, :] + T[2, 1] * v[:, None] + T[2, 2]  # world z of the ray with unit depth
    with np.errstate(divide="ignore"):
        depth = -T[2, 3] / dz
    depth[(depth < render.ZNEAR) | (depth > render.ZFAR)] = 0.0
    return depth


def test_gl_samples_pixel_centres(gl):
    """GL depth of a tilted plane is the analytic depth through (u + 0.5, v + 0.5), not (u, v)."""
    plane = trimesh.Trimesh([[-9, -9, 0], [9, -9, 0], [9, 9, 0], [-9, 9, 0]], [[0, 1, 2], [0, 2, 3]])
    T = scene_cameras(1)[0]
    depth, _ = gl.render([plane], [np.eye(4)], [0], T)
    both = (depth > 0) & (_plane_depth(T, REALSENSE, 0.5) > 0)
    assert both.mean() > 0.5
    rel = np.abs(depth - _plane_depth(T, REALSENSE, 0.5))[both] / depth[both]
    rel_corner = np.abs(depth - _plane_depth(T, REALSENSE, 0.0))[both] / depth[both]
    assert np.quantile(rel, 0.999) < 2e-5 and np.median(rel_corner) > 20 * np.median(rel)


def test_backend_resolution_rules(monkeypatch):
    """auto falls back to ray casting; explicit GL backends explain why they cannot work."""
    monkeypatch.setattr(renderer, "gl_platform_in_process", lambda: "glx")
    assert available_backend("auto") == "raycast"
    with pytest.raises(ConfigError, match="already initialised PyOpenGL with 'glx'"):
        available_backend("egl")
    monkeypatch.setattr(renderer, "gl_platform_in_process", lambda: None)
    monkeypatch.setattr(renderer, "probe_cache", {"egl": (False, "no libEGL"), "osmesa": (False, "no libOSMesa")})
    assert available_backend("auto") == "raycast"
    with pytest.raises(ConfigError, match="render backend 'osmesa' does not work here: no libOSMesa"):
        available_backend("osmesa")
    monkeypatch.setattr(renderer, "probe_cache", {"egl": (False, "no libEGL"), "osmesa": (True, "ok")})
    assert available_backend("auto") == "osmesa"


def test_gl_decodes_large_ids_and_tracks_mesh_changes(gl):
    """GL decodes instance ids up to MAX_INSTANCE_ID, renders the same images twice, re-uploads a mesh moved in
    place, and refuses a larger id."""
    meshes, poses, _ = make_scene()
    big = [0, 255, 256, 65537, render.MAX_INSTANCE_ID]
    T = scene_cameras(1)[0]
    depth, inst = gl.render(meshes, poses, big, T)
    assert set(np.unique(inst)) == {-1, *big}
    # Same meshes again (cached GL meshes): same images; a mesh moved in place is re-uploaded.
    again = gl.render(meshes, poses, big, T)
    np.testing.assert_array_equal(depth, again[0])
    np.testing.assert_array_equal(inst, again[1])
    sphere = meshes[1]
    before = (inst == 255).sum()
    sphere.apply_translation((0.0, 0.0, 0.5))  # lifts it off the table, so it looks different
    moved = gl.render(meshes, poses, big, T)[1]
    assert (moved == 255).sum() != before
    with pytest.raises(InputError, match=r"instance_ids\[4\]"):
        gl.render(meshes, poses, big[:4] + [render.MAX_INSTANCE_ID + 1], T)


_OTHER_GL = """
import json, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from test_render import make_scene, scene_cameras, REALSENSE
from sixdtg.errors import ConfigError
from sixdtg.render import Renderer
try:
    r = Renderer(REALSENSE, backend=sys.argv[2])
except ConfigError as exc:
    print(json.dumps({"error": str(exc)}))
    sys.exit(0)
meshes, poses, ids = make_scene()
depth, inst = r.render(meshes, poses, ids, scene_cameras(1)[0])
np.savez(sys.argv[3], depth=depth, inst=inst)
print(json.dumps({"backend": r.backend}))
"""


def test_egl_and_osmesa_identical(gl, tmp_path):
    """EGL and OSMesa (the other in a subprocess) give identical instance images and depths within a few depth-buffer
    steps."""
    other = "osmesa" if gl.backend == "egl" else "egl"
    out = tmp_path / "other.npz"
    proc = subprocess.run(
        [sys.executable, "-c", _OTHER_GL, str(Path(__file__).parent), other, str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    answer = json.loads(proc.stdout.strip().splitlines()[-1])
    if "error" in answer:
        pytest.skip(f"only {gl.backend} works here, cannot compare with {other}: {answer['error']}")
    assert answer["backend"] == other
    meshes, poses, ids = make_scene()
    depth, inst = gl.render(meshes, poses, ids, scene_cameras(1)[0])
    theirs = np.load(out)
    np.testing.assert_array_equal(inst, theirs["inst"])
    np.testing.assert_array_equal(depth > 0, theirs["depth"] > 0)
    # pyrender reads EGL's depth from a 24-bit renderbuffer and OSMesa's from its default framebuffer,
    # so depths differ by a few depth-buffer steps (~3 um at 1.5 m with znear 0.05 m), never more.
    diff = np.abs(depth - theirs["depth"])
    assert diff.max() < 2e-5, diff.max()


def test_raycast_clips_near_and_far(ray):
    """Like GL, the ray caster sees only surfaces between ZNEAR and ZFAR along the optical axis."""
    wall = trimesh.creation.box((10.0, 10.0, 0.01))
    T_world_cam = np.eye(4)  # looking along world +z
    for z, seen in ((0.03, False), (4.9, True), (5.2, False)):
        depth, ids = ray.render([wall], [_T((0, 0, z))], [3], T_world_cam)
        assert np.all((depth > 0) == seen) and np.all((ids == 3) == seen), z
    # A near wall is skipped, and the far one behind it is seen (as GL clips the near one away).
    depth, ids = ray.render([wall, wall], [_T((0, 0, 0.02)), _T((0, 0, 1.0))], [1, 2], T_world_cam)
    assert np.all(ids == 2)
    np.testing.assert_allclose(depth, 1.0 - 0.005, atol=1e-6)
