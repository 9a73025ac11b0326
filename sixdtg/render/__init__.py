"""Rendering: cameras (intrinsics, poses), depth and instance-id images of mesh scenes, point clouds.

The camera and renderer modules know nothing of datasets or zarr: they take meshes, poses and instance
ids and return arrays; the views module is the stage that writes them to a store. ``docs/render.md``
explains the choices in prose.

Conventions (Contact-GraspNet's renderer, pyrender's OpenGL cameras):

* Units are metres; angles are degrees, in config fields named ``*_deg`` only. A transform ``T_a_b`` (4, 4)
  float64 maps points in frame b into frame a. The world has z up and the table top at z = 0.
* Camera poses are ``T_world_cam`` in the **OpenCV** convention: x right, y down, z forward (the
  optical axis). pyrender (OpenGL) cameras look along -z with y up, so the pyrender camera pose is
  ``T_world_cam @ diag(1, -1, -1, 1)``.
* **Pixel centres.** Pixel (u, v) (column, row) covers the continuous image square
  [u, u + 1) x [v, v + 1); its centre is (u + 0.5, v + 0.5) and its ray is
  ``((u + 0.5 - cx) / fx, (v + 0.5 - cy) / fy, 1)`` in the camera frame. This is what pyrender's
  projection matrix and OpenGL's rasteriser sample (``IntrinsicsCamera`` maps x/z to
  ``fx x / z + cx`` in window coordinates, and GL samples at window pixel centres), so the ray-cast
  backend and :func:`depth_to_points` use the same rule. A point projects to pixel
  ``floor(fx x / z + cx)``.
* Depth images are (H, W) float32 metres along the optical axis (z in the camera frame, not the ray
  length); 0 marks no surface. Instance-id images are (H, W) int32; -1 marks background.
* Surfaces are double-sided: a depth camera sees a face from either side, so the GL backends draw
  every triangle in both windings (pyrender culls back faces) and the ray caster accepts any hit.
  Only surfaces between ``ZNEAR`` and ``ZFAR`` along the optical axis are seen, in both backends.

Modules: :mod:`~sixdtg.render.camera` (intrinsics, camera poses, projection, point clouds),
:mod:`~sixdtg.render.renderer` (the :class:`Renderer` and its backends) and :mod:`~sixdtg.render.views`
(the render stage: ``sixdtg render DATASET`` turns scenes into labelled views and triplets).
"""

from sixdtg.render.camera import (
    CV_TO_GL,
    PRESETS,
    ZFAR,
    ZNEAR,
    Camera,
    CameraConfig,
    Intrinsics,
    add_depth_noise,
    depth_to_points,
    look_at,
    project_points,
    sample_camera_poses,
    world_to_pixels,
)
from sixdtg.render.renderer import BACKENDS, GL_BACKENDS, MAX_INSTANCE_ID, Renderer, available_backend

__all__ = [
    "BACKENDS",
    "CV_TO_GL",
    "GL_BACKENDS",
    "MAX_INSTANCE_ID",
    "PRESETS",
    "ZFAR",
    "ZNEAR",
    "Camera",
    "CameraConfig",
    "Intrinsics",
    "Renderer",
    "add_depth_noise",
    "available_backend",
    "depth_to_points",
    "look_at",
    "project_points",
    "sample_camera_poses",
    "world_to_pixels",
]
