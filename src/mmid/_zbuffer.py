"""Numba kernels of the reprojection: forward z-buffered depth splatting, and the map that
samples RGB backwards (the bilinear sampling itself is OpenCV's remap).

Both kernels loop over pixels once, in float64 arithmetic, and touch no Python object per pixel.
The z-buffer keeps the smallest depth written to a pixel, so the result does not depend on the
order in which source pixels are visited.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# FMA contraction and reciprocal division only: no assumption about NaN or infinity, which
# the validity tests rely on.
_FAST = {"contract", "arcp", "nsz"}


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FAST)
def splat_depth(depth, scale, rays, trans, k, d, r2max, half_x, half_y, out):
    """Forward-project ``depth * scale`` through ``rays`` into ``out`` (z-buffer, 0 = empty).

    depth: (Hs, Ws) any numeric dtype; rays: (Hs, Ws, 3) source rays (unit z, undistorted)
    already rotated into the target frame, so a point is ``rays * z + trans``; k, d: target
    intrinsics and plumb_bob distortion; r2max: the
    largest squared normalized radius the target sees (beyond it polynomial distortion can fold
    far-away points back into the image). half_x, half_y: half the footprint, in target pixels,
    of one source pixel at equal depth; the footprint scales with z_src / z_dst.
    """
    ht, wt = out.shape
    hs, ws = depth.shape
    inf = np.inf
    for i in range(ht):
        for j in range(wt):
            out[i, j] = inf
    fx, skew, cx, fy, cy = k[0, 0], k[0, 1], k[0, 2], k[1, 1], k[1, 2]
    k1, k2, p1, p2, k3 = d[0], d[1], d[2], d[3], d[4]
    t0, t1, t2 = trans[0], trans[1], trans[2]
    for i in range(hs):
        for j in range(ws):
            z = depth[i, j] * scale
            if not (z > 0.0):
                continue
            x = rays[i, j, 0] * z + t0
            y = rays[i, j, 1] * z + t1
            zc = rays[i, j, 2] * z + t2
            if zc <= 1e-6:
                continue
            inv = 1.0 / zc
            xn = x * inv
            yn = y * inv
            r2 = xn * xn + yn * yn
            if r2 > r2max:
                continue
            # plumb_bob, written out here: as a function call it costs a third of the loop
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            xd = xn * radial + 2.0 * p1 * xn * yn + p2 * (r2 + 2.0 * xn * xn)
            yd = yn * radial + p1 * (r2 + 2.0 * yn * yn) + 2.0 * p2 * xn * yn
            u = fx * xd + skew * yd + cx
            v = fy * yd + cy
            ratio = z * inv
            zc32 = np.float32(zc)
            hx = half_x * ratio
            hy = half_y * ratio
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

    depth_dst: (Ht, Wt) target depth in metres; rays: (Ht, Wt, 2) target rays; rot, trans:
    target -> source; k, d: source intrinsics; ws, hs: source size. occ: depth seen by the
    source camera (any size proportional to the RGB image, (0, 0) to skip the test); a point
    further than that depth by more than occ_rel * depth + occ_abs is hidden from the RGB
    camera. map_u, map_v (float32): source pixel coordinates, or -2 where the target pixel has
    no depth, falls outside the source image or is hidden: bilinear sampling there reads only
    remap's constant border, black.
    """
    ht, wt = depth_dst.shape
    ho, wo = occ.shape
    fx, skew, cx, fy, cy = k[0, 0], k[0, 1], k[0, 2], k[1, 1], k[1, 2]
    k1, k2, p1, p2, k3 = d[0], d[1], d[2], d[3], d[4]
    r00, r01, r02 = rot[0, 0], rot[0, 1], rot[0, 2]
    r10, r11, r12 = rot[1, 0], rot[1, 1], rot[1, 2]
    r20, r21, r22 = rot[2, 0], rot[2, 1], rot[2, 2]
    t0, t1, t2 = trans[0], trans[1], trans[2]
    u_max = ws - 1.0
    v_max = hs - 1.0
    for i in range(ht):
        for j in range(wt):
            map_u[i, j] = -2.0
            map_v[i, j] = -2.0
            z = depth_dst[i, j]
            if not (z > 0.0):
                continue
            xt = rays[i, j, 0] * z
            yt = rays[i, j, 1] * z
            x = r00 * xt + r01 * yt + r02 * z + t0
            y = r10 * xt + r11 * yt + r12 * z + t1
            zs = r20 * xt + r21 * yt + r22 * z + t2
            if zs <= 1e-6:
                continue
            inv = 1.0 / zs
            xn = x * inv
            yn = y * inv
            r2 = xn * xn + yn * yn
            if r2 > r2max:
                continue
            radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
            xd = xn * radial + 2.0 * p1 * xn * yn + p2 * (r2 + 2.0 * xn * xn)
            yd = yn * radial + p1 * (r2 + 2.0 * yn * yn) + 2.0 * p2 * xn * yn
            u = fx * xd + skew * yd + cx
            v = fy * yd + cy
            # inside the outermost pixel centres: bilinear sampling never reaches the border
            if not (u >= 0.0 and v >= 0.0 and u <= u_max and v <= v_max):
                continue
            if ho > 0:
                uo = math.floor((u + 0.5) * occ_sx)
                vo = math.floor((v + 0.5) * occ_sy)
                if uo >= 0 and vo >= 0 and uo < wo and vo < ho:
                    zo = occ[vo, uo]
                    if zo > 0.0 and zs > zo * (1.0 + occ_rel) + occ_abs:
                        continue
            map_u[i, j] = u
            map_v[i, j] = v
