"""Reprojection throughput: D435i depth 1280x720 into the DAVIS (346x260) and the EVK4
(1280x720), numba kernel side by side with a plain numpy implementation of the same algorithm
(z-buffer, footprint splatting), one core.

    .venv/bin/python benchmarks/bench_reproject.py [--frames 30]

Prints one table (markdown) with frames/s of each, their agreement, and the per-frame cost of
the whole reproject step (depth into the camera, depth into the colour camera for the
occlusion test, RGB sampling).
"""

from __future__ import annotations

# Measured at the CPU level the stages run at (mmid.cpu_level), set before numpy is imported.
from mmid.cpu_level import pin_environment

pin_environment()

import argparse
import os
import platform
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from mmid.reproject import DepthReprojector, RgbReprojector  # noqa: E402
from mmid.reproject.geometry import camera_rays, max_radius2  # noqa: E402
from mmid.rig import load_rig  # noqa: E402


def synthetic_depth(cam, seed: int) -> np.ndarray:
    """A slanted floor-to-wall ramp with boxes in front: discontinuities everywhere."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:cam.height, 0:cam.width].astype(np.float64)
    d = 2.0 + 2.5 * (1 - v / cam.height) + 0.5 * np.sin(u / 97.0)
    for _ in range(12):
        x0, y0 = rng.integers(0, cam.width - 50), rng.integers(0, cam.height - 50)
        w, h = rng.integers(40, 300), rng.integers(40, 250)
        d[y0:y0 + h, x0:x0 + w] = rng.uniform(0.6, 2.0)
    d[rng.random(d.shape) < 0.01] = 0  # holes, as the D435i leaves them
    return np.rint(d * 1000).astype(np.uint16)


def numpy_reference(depth: np.ndarray, scale: float, rays: np.ndarray, t: np.ndarray, dst,
                    r2max: float, half_x: float, half_y: float) -> np.ndarray:
    """The kernel's algorithm in plain numpy: vectorised per footprint offset."""
    z = depth.reshape(-1).astype(np.float64) * scale
    ok = z > 0
    z = z[ok]
    r = rays.reshape(-1, 2)[ok].astype(np.float64)
    p = np.stack([r[:, 0] * z, r[:, 1] * z, z], 1) @ t[:3, :3].T + t[:3, 3]
    zc = p[:, 2]
    keep = zc > 1e-6
    p, zc, z = p[keep], zc[keep], z[keep]
    xn, yn = p[:, 0] / zc, p[:, 1] / zc
    keep = xn * xn + yn * yn <= r2max
    xn, yn, zc, z = xn[keep], yn[keep], zc[keep], z[keep]
    xd, yd = dst.distort_normalized(xn, yn)
    k = dst.K
    u = k[0, 0] * xd + k[0, 1] * yd + k[0, 2]
    v = k[1, 1] * yd + k[1, 2]
    ratio = z / zc
    hx, hy = half_x * ratio, half_y * ratio
    u0, u1 = np.ceil(u - hx), np.floor(u + hx)
    v0, v1 = np.ceil(v - hy), np.floor(v + hy)
    nu = u1 < u0
    u0[nu] = u1[nu] = np.floor(u[nu] + 0.5)
    nv = v1 < v0
    v0[nv] = v1[nv] = np.floor(v[nv] + 0.5)
    u0, u1, v0, v1 = (a.astype(np.int64) for a in (u0, u1, v0, v1))
    buf = np.full(dst.width * dst.height, np.inf)
    span_u = int((u1 - u0).max(initial=0)) + 1
    span_v = int((v1 - v0).max(initial=0)) + 1
    for dv in range(span_v):
        for du in range(span_u):
            uu, vv = u0 + du, v0 + dv
            m = (uu <= u1) & (vv <= v1) & (uu >= 0) & (vv >= 0) & (uu < dst.width) & (
                vv < dst.height)
            np.minimum.at(buf, vv[m] * dst.width + uu[m], zc[m])
    buf[np.isinf(buf)] = 0
    return buf.reshape(dst.height, dst.width).astype(np.float32)


def rate(fn, frames: list, min_s: float = 1.0) -> tuple[float, float]:
    """(frames per CPU second of this process, frames per wall second).

    The per-core figure is the CPU-time one: on a shared machine the wall clock also counts
    the time other processes hold the core.
    """
    fn(frames[0])  # warm-up (numba compile, caches)
    n, c0, t0 = 0, time.process_time(), time.perf_counter()
    while True:
        for f in frames:
            fn(f)
            n += 1
        el = time.process_time() - c0
        if el >= min_s:
            return n / el, n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=30)
    args = ap.parse_args()
    rig = load_rig("calibration/rig.yaml")
    src = rig.cameras["d435i_depth"]
    color = rig.cameras["d435i_color"]
    frames = [synthetic_depth(src, s) for s in range(args.frames)]
    rgb = np.random.default_rng(0).integers(0, 255, (color.height, color.width, 3), np.uint8)
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores visible, numba threads "
          f"{os.environ['NUMBA_NUM_THREADS']}; source depth {src.width}x{src.height}\n")
    print("| target | numba frames/s per core (wall) | numpy frames/s per core (wall) | "
          "speed-up | pixels agreeing | full step frames/s per core (depth + occlusion + RGB) |")
    print("|---|---|---|---|---|---|")
    for name in ("davis", "evk4"):
        dst = rig.cameras[name]
        t = rig.T_a_b(name, "d435i_depth")
        rp = DepthReprojector(src, dst, t)
        rays = camera_rays(src)
        r2 = max_radius2(dst)

        def fast(d, rp=rp):
            return rp(d, 0.001)

        def slow(d, dst=dst, t=t, rays=rays, r2=r2, rp=rp):
            return numpy_reference(d, 0.001, rays, t, dst, r2, rp._half_x, rp._half_y)

        # FMA contraction in the kernel moves a few projections across a pixel boundary
        agree = np.mean([np.mean(np.isclose(fast(f), slow(f), rtol=1e-5, atol=0))
                         for f in frames[:3]])
        occ_cam = color.scaled(src.width, src.height)
        to_color = DepthReprojector(src, occ_cam, rig.T_a_b("d435i_color", "d435i_depth"))
        rgb_rp = RgbReprojector(color, dst, rig.T_a_b("d435i_color", name))

        def full(d, rp=rp, to_color=to_color, rgb_rp=rgb_rp):
            dd = rp(d, 0.001)
            rgb_rp(rgb, dd, to_color(d, 0.001))

        f_cpu, f_wall = rate(fast, frames)
        s_cpu, s_wall = rate(slow, frames[:4], min_s=2.0)
        u_cpu, _ = rate(full, frames)
        print(f"| {name} {dst.width}x{dst.height} | {f_cpu:.1f} ({f_wall:.1f}) | "
              f"{s_cpu:.2f} ({s_wall:.2f}) | {f_cpu / s_cpu:.0f}x | {100 * agree:.3f}% | "
              f"{u_cpu:.1f} |")


if __name__ == "__main__":
    main()
