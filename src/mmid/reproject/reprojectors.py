"""Reprojection of D435i depth and RGB into each event camera, one depth frame at a time.

Depth: every valid source pixel is lifted along its undistorted ray, moved into the target
frame and projected with the target's distortion; a z-buffer keeps the nearest surface whatever
the order of writes (numba kernel in ``mmid.reproject.kernels``). Where the target has more pixels per
degree than the source, each source pixel covers a footprint scaled by that ratio and by the
depth change, so a surface leaves no pinholes; nothing is interpolated across discontinuities
and disoccluded pixels stay 0 (invalid).

RGB: sampled backwards from the target's reprojected depth: each valid target pixel's 3D point
is projected into the colour camera and sampled bilinearly (OpenCV's remap, 1/32-pixel
steps), unless the colour camera sees a nearer surface there (the point is hidden from it), in
which case the pixel stays 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from mmid.errors import ReprojectInputError
from mmid.reproject import kernels
from mmid.reproject.geometry import camera_rays, max_radius2, ray_planes
from mmid.rig import CameraModel


@dataclass
class DepthReprojector:
    """Depth from camera ``src`` into camera ``dst`` (``T_dst_src``), set up once per pair.

    Calling it on a depth image (any dtype; ``scale`` turns it into metres) returns the target
    depth, float32 metres, 0 where invalid.
    """

    src: CameraModel
    dst: CameraModel
    T_dst_src: np.ndarray  # noqa: N815 - the transform's name
    splat_margin: float = 0.1

    def __post_init__(self) -> None:
        t = np.asarray(self.T_dst_src, dtype=np.float64)
        self._rot = np.ascontiguousarray(t[:3, :3])
        self._trans = np.ascontiguousarray(t[:3, 3])
        self._rays = ray_planes(self.src)
        self._r2max = max_radius2(self.dst)
        grow = 1.0 + self.splat_margin
        self._half_x = 0.5 * grow * self.dst.K[0, 0] / self.src.K[0, 0]
        self._half_y = 0.5 * grow * self.dst.K[1, 1] / self.src.K[1, 1]

    def __call__(self, depth: np.ndarray, scale: float = 1.0,
                 out: np.ndarray | None = None) -> np.ndarray:
        depth = np.asarray(depth)
        if depth.shape != (self.src.height, self.src.width):
            raise ReprojectInputError(f"depth image is {depth.shape[1]}x{depth.shape[0]}, the source "
                            f"camera {self.src.width}x{self.src.height}")
        if out is None:
            out = np.empty((self.dst.height, self.dst.width), np.float32)
        kernels.splat_depth(np.ascontiguousarray(depth), float(scale), self._rays,
                             self._rot, self._trans, self.dst.K, self.dst.D, self._r2max,
                             self._half_x, self._half_y, out)
        return out


def reproject_depth(depth_m: np.ndarray, src: CameraModel, dst: CameraModel,
                    T_dst_src: np.ndarray, *, scale: float = 1.0,  # noqa: N803
                    splat_margin: float = 0.1) -> np.ndarray:
    """Depth image of camera ``src`` (metres, or raw units times ``scale``) seen from ``dst``.

    Returns (dst.height, dst.width) float32 metres, z along the target's optical axis, 0 invalid.
    """
    return DepthReprojector(src, dst, T_dst_src, splat_margin)(depth_m, scale)


@dataclass
class RgbReprojector:
    """RGB of camera ``src`` sampled at the points a target camera ``dst`` sees.

    ``T_src_dst`` maps target points into the colour camera. The occlusion depth
    (``depth_src``) may be given at any uniform rescale of the colour camera.
    """

    src: CameraModel
    dst: CameraModel
    T_src_dst: np.ndarray  # noqa: N815
    occlusion_rel: float = 0.03
    occlusion_abs_m: float = 0.02

    def __post_init__(self) -> None:
        t = np.asarray(self.T_src_dst, dtype=np.float64)
        self._rot = np.ascontiguousarray(t[:3, :3])
        self._trans = np.ascontiguousarray(t[:3, 3])
        self._rays = ray_planes(self.dst)
        self._r2max = max_radius2(self.src)
        # the remap's source coordinates, reused every frame
        self._map = (np.empty((self.dst.height, self.dst.width), np.float32),
                     np.empty((self.dst.height, self.dst.width), np.float32))

    def __call__(self, rgb: np.ndarray, depth_dst: np.ndarray,
                 depth_src: np.ndarray | None = None,
                 out: np.ndarray | None = None) -> np.ndarray:
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape != (self.src.height, self.src.width, 3) \
                or rgb.dtype != np.uint8:
            raise ReprojectInputError(f"RGB image is {rgb.dtype}{list(rgb.shape)}, the colour camera "
                            f"needs uint8[{self.src.height}, {self.src.width}, 3]")
        if depth_src is None:
            occ = np.zeros((0, 0), np.float32)
            sx = sy = 1.0
        else:
            occ = np.ascontiguousarray(depth_src, dtype=np.float32)
            sx, sy = occ.shape[1] / self.src.width, occ.shape[0] / self.src.height
        map_u, map_v = self._map
        kernels.rgb_source_map(np.ascontiguousarray(depth_dst, dtype=np.float32), self._rays,
                                self._rot, self._trans, self.src.K, self.src.D, self._r2max,
                                float(self.src.width), float(self.src.height), occ, sx, sy,
                                self.occlusion_rel, self.occlusion_abs_m, map_u, map_v)
        shape = (self.dst.height, self.dst.width, 3)
        if out is None:
            out = np.empty(shape, np.uint8)
        elif out.shape != shape or out.dtype != np.uint8 or not out.flags.c_contiguous:
            # cv2.remap would quietly write a new array and leave this one as it was
            raise ValueError(f"out is {out.dtype}{list(out.shape)}, needs uint8{list(shape)}")
        # OpenCV's bilinear remap (vectorised, 1/32-pixel steps) samples in a third of the
        # time of the scalar loop it replaced (EVK4 at 1280x720: 33 -> 21 ms with the map).
        cv2.remap(np.ascontiguousarray(rgb), map_u, map_v, cv2.INTER_LINEAR, dst=out,
                  borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0))
        return out


def reproject_rgb(rgb: np.ndarray, src: CameraModel, depth_dst: np.ndarray, dst: CameraModel,
                  T_src_dst: np.ndarray, *, depth_src: np.ndarray | None = None,  # noqa: N803
                  occlusion_rel: float = 0.03, occlusion_abs_m: float = 0.02) -> np.ndarray:
    """RGB image of camera ``src`` resampled pixel-aligned with ``dst``.

    ``depth_dst``: the target's depth (from :func:`reproject_depth`); ``depth_src``: depth seen
    by the colour camera (at its resolution or a uniform rescale of it) for the occlusion test.
    Pixels without depth, outside the colour image, or hidden from it are 0.
    """
    return RgbReprojector(src, dst, T_src_dst, occlusion_rel, occlusion_abs_m)(
        rgb, depth_dst, depth_src)


def reproject_depth_numpy(depth_m: np.ndarray, src: CameraModel, dst: CameraModel,
                          T_dst_src: np.ndarray) -> np.ndarray:  # noqa: N803
    """Plain numpy reference (nearest pixel, z-buffer by sorting), for the benchmark and tests."""
    rays = camera_rays(src).reshape(-1, 2).astype(np.float64)
    z = np.asarray(depth_m, dtype=np.float64).ravel()
    ok = z > 0
    p = np.empty((int(ok.sum()), 3))
    p[:, :2] = rays[ok] * z[ok, None]
    p[:, 2] = z[ok]
    q = p @ T_dst_src[:3, :3].T + T_dst_src[:3, 3]
    q = q[q[:, 2] > 1e-6]
    n2 = (q[:, 0] ** 2 + q[:, 1] ** 2) / q[:, 2] ** 2
    q = q[n2 <= max_radius2(dst)]
    uv, zc = dst.project(q)
    iu = np.floor(uv[:, 0] + 0.5).astype(np.int64)
    iv = np.floor(uv[:, 1] + 0.5).astype(np.int64)
    inside = (iu >= 0) & (iv >= 0) & (iu < dst.width) & (iv < dst.height)
    flat = iv[inside] * dst.width + iu[inside]
    zc = zc[inside]
    order = np.lexsort((zc, flat))
    flat, zc = flat[order], zc[order]
    first = np.ones(flat.size, bool)
    first[1:] = flat[1:] != flat[:-1]
    out = np.zeros(dst.width * dst.height, np.float32)
    out[flat[first]] = zc[first]
    return out.reshape(dst.height, dst.width)
