"""Numba kernels of the reprojection: forward z-buffered depth splatting, and the map that
samples RGB backwards (the bilinear sampling itself is OpenCV's remap).

Both kernels work a row at a time (the splat a source row, the map a target row) in two loops:
a branch-free one that projects the whole row (LLVM turns it into SIMD code, which is why the
rays are stored as planes, one contiguous row per coordinate), then a scalar one for what cannot
be vectorised, the z-buffer's scattered writes and the occlusion look-up. Arithmetic is float64 and no Python object is
touched per pixel. The z-buffer keeps the smallest depth written to a pixel, so the result does
not depend on the order in which source pixels are visited.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# FMA contraction and reciprocal division only: no assumption about NaN or infinity, which
# the validity tests rely on.
_FAST = {"contract", "arcp", "nsz"}


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FAST, inline="always")
def _distort_project(xn, yn, k, d):
    """Normalized undistorted (xn, yn) -> (u, v, r2) through plumb_bob and the intrinsics."""
    k1, k2, p1, p2, k3 = d[0], d[1], d[2], d[3], d[4]
    r2 = xn * xn + yn * yn
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = xn * radial + 2.0 * p1 * xn * yn + p2 * (r2 + 2.0 * xn * xn)
    yd = yn * radial + p1 * (r2 + 2.0 * yn * yn) + 2.0 * p2 * xn * yn
    return k[0, 0] * xd + k[0, 1] * yd + k[0, 2], k[1, 1] * yd + k[1, 2], r2


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FAST)
def splat_depth(depth, scale, rays, rot, trans, k, d, r2max, half_x, half_y, out):
    """Forward-project ``depth * scale`` through ``rays`` into ``out`` (z-buffer, 0 = empty).

    depth: (Hs, Ws) any numeric dtype; rays: (2, Hs, Ws) source rays (x, y of the unit-z,
    undistorted ray), one plane per coordinate; rot, trans: source -> target, so a point is
    ``rot @ (x, y, 1) * z + trans``; k, d: target intrinsics and plumb_bob distortion; r2max: the
    largest squared normalized radius the target sees (beyond it polynomial distortion can fold
    far-away points back into the image). half_x, half_y: half the footprint, in target pixels,
    of one source pixel at equal depth; the footprint scales with z_src / z_dst.
    """
    ht, wt = out.shape
    hs, ws = depth.shape
    inf = np.float32(np.inf)
    out[:] = inf
    r00, r01, r02 = rot[0, 0], rot[0, 1], rot[0, 2]
    r10, r11, r12 = rot[1, 0], rot[1, 1], rot[1, 2]
    r20, r21, r22 = rot[2, 0], rot[2, 1], rot[2, 2]
    t0, t1, t2 = trans[0], trans[1], trans[2]
    u_row = np.empty(ws)
    v_row = np.empty(ws)
    ratio_row = np.empty(ws)
    z_row = np.empty(ws, np.float32)  # target depth, inf where the pixel writes nothing
    for i in range(hs):
        src, rx, ry = depth[i], rays[0, i], rays[1, i]
        for j in range(ws):
            z = src[j] * scale
            # rotating the ray here costs the vector loop next to nothing, and spares every
            # new pose (calibration builds dozens) a rotated copy of the source's rays
            xr = np.float64(rx[j])
            yr = np.float64(ry[j])
            zc = (r20 * xr + r21 * yr + r22) * z + t2
            inv = 1.0 / zc
            u, v, r2 = _distort_project(((r00 * xr + r01 * yr + r02) * z + t0) * inv,
                                        ((r10 * xr + r11 * yr + r12) * z + t1) * inv, k, d)
            u_row[j] = u
            v_row[j] = v
            ratio_row[j] = z * inv
            ok = (z > 0.0) & (zc > 1e-6) & (r2 <= r2max)
            z_row[j] = np.float32(zc) if ok else inf
        for j in range(ws):
            zc32 = z_row[j]
            if not (zc32 < inf):
                continue
            u = u_row[j]
            v = v_row[j]
            hx = half_x * ratio_row[j]
            hy = half_y * ratio_row[j]
            if hx < 0.5 and hy < 0.5:
                # footprint below a pixel: the nearest pixel only (the common, fast case)
                iu = math.floor(u + 0.5)
                iv = math.floor(v + 0.5)
                if iu >= 0 and iv >= 0 and iu < wt and iv < ht:
                    # min() compiles without a branch: the z-test outcome is unpredictable
                    out[iv, iu] = min(out[iv, iu], zc32)
                continue
            u0 = math.ceil(u - hx)
            u1 = math.floor(u + hx)
            if u1 < u0:
                u0 = math.floor(u + 0.5)
                u1 = u0
            v0 = math.ceil(v - hy)
            v1 = math.floor(v + hy)
            if v1 < v0:
                v0 = math.floor(v + 0.5)
                v1 = v0
            if u1 < 0 or v1 < 0 or u0 > wt - 1 or v0 > ht - 1:
                continue
            if hx < 1.0 and hy < 1.0:
                # at most 2x2 pixels (the case of a target a little finer than the source):
                # four writes, no loop, where the footprint's edge inside the image stands in
                # for one outside it (min() makes writing a pixel twice harmless)
                if u0 < 0:
                    u0 = u1
                elif u1 > wt - 1:
                    u1 = u0
                if v0 < 0:
                    v0 = v1
                elif v1 > ht - 1:
                    v1 = v0
                out[v0, u0] = min(out[v0, u0], zc32)
                out[v0, u1] = min(out[v0, u1], zc32)
                out[v1, u0] = min(out[v1, u0], zc32)
                out[v1, u1] = min(out[v1, u1], zc32)
                continue
            u0 = max(u0, 0)
            v0 = max(v0, 0)
            u1 = min(u1, wt - 1)
            v1 = min(v1, ht - 1)
            for vv in range(v0, v1 + 1):
                for uu in range(u0, u1 + 1):
                    out[vv, uu] = min(out[vv, uu], zc32)
    for i in range(ht):
        for j in range(wt):
            if out[i, j] == inf:
                out[i, j] = 0.0


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FAST)
def rgb_source_map(depth_dst, rays, rot, trans, k, d, r2max, ws, hs, occ, occ_sx, occ_sy,
                   occ_rel, occ_abs, map_u, map_v):
    """Where in the source (colour) image each target pixel's 3D point lies, for cv2.remap.

    depth_dst: (Ht, Wt) target depth in metres; rays: (2, Ht, Wt) target rays, one plane per
    coordinate; rot, trans: target -> source; k, d: source intrinsics; ws, hs: source size.
    occ: depth seen by the source camera (any size proportional to the RGB image, (0, 0) to
    skip the test); a point further than that depth by more than occ_rel * depth + occ_abs is
    hidden from the RGB camera. map_u, map_v (float32): source pixel coordinates, or -2 where
    the target pixel has no depth, falls outside the source image or is hidden: bilinear
    sampling there reads only remap's constant border, black.
    """
    ht, wt = depth_dst.shape
    ho, wo = occ.shape
    r00, r01, r02 = rot[0, 0], rot[0, 1], rot[0, 2]
    r10, r11, r12 = rot[1, 0], rot[1, 1], rot[1, 2]
    r20, r21, r22 = rot[2, 0], rot[2, 1], rot[2, 2]
    t0, t1, t2 = trans[0], trans[1], trans[2]
    u_max = ws - 1.0
    v_max = hs - 1.0
    u_row = np.empty(wt)
    v_row = np.empty(wt)
    zs_row = np.empty(wt)
    for i in range(ht):
        dst, rx, ry, mu, mv = depth_dst[i], rays[0, i], rays[1, i], map_u[i], map_v[i]
        for j in range(wt):
            z = np.float64(dst[j])
            xt = rx[j] * z
            yt = ry[j] * z
            zs = r20 * xt + r21 * yt + r22 * z + t2
            inv = 1.0 / zs
            u, v, r2 = _distort_project((r00 * xt + r01 * yt + r02 * z + t0) * inv,
                                        (r10 * xt + r11 * yt + r12 * z + t1) * inv, k, d)
            # inside the outermost pixel centres: bilinear sampling never reaches the border
            ok = (z > 0.0) & (zs > 1e-6) & (r2 <= r2max) & (u >= 0.0) & (v >= 0.0) \
                & (u <= u_max) & (v <= v_max)
            mu[j] = np.float32(u) if ok else np.float32(-2.0)
            mv[j] = np.float32(v) if ok else np.float32(-2.0)
            u_row[j] = u
            v_row[j] = v
            zs_row[j] = zs
        if ho == 0:
            continue
        for j in range(wt):
            if mu[j] < 0.0:
                continue
            uo = math.floor((u_row[j] + 0.5) * occ_sx)
            vo = math.floor((v_row[j] + 0.5) * occ_sy)
            if uo >= 0 and vo >= 0 and uo < wo and vo < ho:
                zo = occ[vo, uo]
                if zo > 0.0 and zs_row[j] > zo * (1.0 + occ_rel) + occ_abs:
                    mu[j] = -2.0
                    mv[j] = -2.0
