"""Per-camera ray geometry the reprojection kernels share: undistorted rays, stored as planes,
and the radius inside which a camera's distortion model holds. Cached on the camera object."""

from __future__ import annotations

import numpy as np

from mmid.rig import CameraModel


def max_radius2(cam: CameraModel, margin: float = 1.1) -> float:
    """Largest squared normalized radius (undistorted) that lands inside ``cam``, times margin².

    Points outside it are dropped before distortion: a polynomial distortion model is only
    valid inside the field of view and can fold points far outside back into the image
    (``CameraModel.border_radius2``, computed once per camera object: calibration sets up a
    reprojection per trial pose).
    """
    return cam.border_radius2() * margin * margin


def camera_rays(cam: CameraModel) -> np.ndarray:
    """(H, W, 2) float32 normalized undistorted coordinates of every pixel centre."""
    return np.ascontiguousarray(cam.rays()[..., :2], dtype=np.float32)


def ray_planes(cam: CameraModel) -> np.ndarray:
    """(2, H, W) float32 planes of :func:`camera_rays`, the layout the kernels vectorise over.

    Read interleaved, a row's coordinates defeat SIMD loads: the projection loop ran three
    times slower. Built once per camera object and read-only, like its rays.
    """
    def make() -> np.ndarray:
        planes = np.ascontiguousarray(np.moveaxis(camera_rays(cam), -1, 0))
        planes.flags.writeable = False
        return planes

    return cam.cached("_ray_planes", make)
