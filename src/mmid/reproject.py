"""Reprojection of D435i depth and RGB into each event camera, one depth frame at a time.

Depth: every valid source pixel is lifted along its undistorted ray, moved into the target
frame and projected with the target's distortion; a z-buffer keeps the nearest surface whatever
the order of writes (numba kernel in ``mmid._zbuffer``). Where the target has more pixels per
degree than the source, each source pixel covers a footprint scaled by that ratio and by the
depth change, so a surface leaves no pinholes; nothing is interpolated across discontinuities
and disoccluded pixels stay 0 (invalid).

RGB: sampled backwards from the target's reprojected depth: each valid target pixel's 3D point
is projected into the colour camera and sampled bilinearly (OpenCV's remap, 1/32-pixel
steps), unless the colour camera sees a nearer surface there (the point is hidden from it), in
which case the pixel stays 0.
"""

from __future__ import annotations

import argparse
import logging
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq

from mmid import _zbuffer
from mmid.errors import ConfigError, MmidError
from mmid.formats import arrow
from mmid.formats.files import atomic_path, read_json, write_json
from mmid.formats.npy import NpyOut, NpyRows
from mmid.progress import Progress
from mmid.rig import CameraModel, invert_transform

log = logging.getLogger(__name__)

DEFAULTS = {
    "splat_margin": 0.1,
    "occlusion_rel": 0.03,
    "occlusion_abs_m": 0.02,
    "rgb": True,
}


def max_radius2(cam: CameraModel, margin: float = 1.1) -> float:
    """Largest squared normalized radius (undistorted) that lands inside ``cam``, times margin².

    Points outside it are dropped before distortion: a polynomial distortion model is only
    valid inside the field of view and can fold points far outside back into the image.
    Computed once per camera object: calibration sets up a reprojection per trial pose.
    """
    return cam.cached("_max_radius2", lambda: _border_radius2(cam)) * margin * margin


def _border_radius2(cam: CameraModel) -> float:
    if not cam.has_distortion:
        return float("inf")
    w, h = cam.width, cam.height
    xs = np.arange(-1.0, w + 1.0)
    ys = np.arange(-1.0, h + 1.0)
    border = np.concatenate([
        np.stack([xs, np.full_like(xs, -1.0)], 1), np.stack([xs, np.full_like(xs, h)], 1),
        np.stack([np.full_like(ys, -1.0), ys], 1), np.stack([np.full_like(ys, w), ys], 1)])
    n = cam.undistort_points(border)
    return float(np.max(np.sum(n * n, axis=1)))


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
            raise MmidError(f"depth image is {depth.shape[1]}x{depth.shape[0]}, the source "
                            f"camera {self.src.width}x{self.src.height}")
        if out is None:
            out = np.empty((self.dst.height, self.dst.width), np.float32)
        _zbuffer.splat_depth(np.ascontiguousarray(depth), float(scale), self._rays,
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
            raise MmidError(f"RGB image is {rgb.dtype}{list(rgb.shape)}, the colour camera "
                            f"needs uint8[{self.src.height}, {self.src.width}, 3]")
        if depth_src is None:
            occ = np.zeros((0, 0), np.float32)
            sx = sy = 1.0
        else:
            occ = np.ascontiguousarray(depth_src, dtype=np.float32)
            sx, sy = occ.shape[1] / self.src.width, occ.shape[0] / self.src.height
        map_u, map_v = self._map
        _zbuffer.rgb_source_map(np.ascontiguousarray(depth_dst, dtype=np.float32), self._rays,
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


# --- I/O -------------------------------------------------------------------------------


def load_calibration(path: Path) -> dict[str, dict]:
    """calibration.json's cameras: name -> {"model": CameraModel, "T_cam_ref": 4x4, ...}."""
    doc = read_json(path)
    cams = doc.get("cameras")
    if not isinstance(cams, dict):
        raise ConfigError(f"{path}: no 'cameras' object")
    out: dict[str, dict] = {}
    for name, c in cams.items():
        try:
            out[name] = dict(c, model=CameraModel.from_dict(c),
                             T_cam_ref=np.asarray(c["T_cam_ref"], dtype=np.float64))
        except (KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{path}: camera {name!r} is incomplete: {exc}") from exc
    return out


def _depth_scale(ingest_dir: Path, calib: dict) -> float:
    info = ingest_dir / "camera_info" / "d435i_depth.json"
    if info.exists():
        scale = read_json(info).get("depth_scale_m")
        if scale:
            return float(scale)
    return float(calib.get("depth_scale_m", 0.001))


def _load_frames(ingest_dir: Path, stream: str) -> NpyRows:
    path = ingest_dir / "frames" / f"{stream}.npy"
    try:
        return NpyRows(path)
    except (OSError, ValueError) as exc:
        raise MmidError(f"{path}: cannot read the {stream} frames: {exc}") from exc


def _samples(ingest_dir: Path, sync_json: Path, cameras: list[str]) -> dict[str, np.ndarray]:
    from mmid import sync  # the single definition of a sample, shared with render and export

    clocks = sync.load_sync(sync_json)
    s = sync.sample_times(ingest_dir, clocks, cameras)
    return {k: np.asarray(v) for k, v in s.items()}


def _plot_density(figure: Path, fractions: dict[str, np.ndarray], t_ref: np.ndarray) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3), dpi=100)
    t = (t_ref - t_ref[0]) / 1e6 if t_ref.size else t_ref
    for cam, f in fractions.items():
        ax.plot(t, 100 * f, label=cam, lw=1)
    ax.set_xlabel("time since first depth frame [s]")
    ax.set_ylabel("valid depth pixels [%]")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    ax.set_title("reprojected depth: valid-pixel density per frame")
    fig.tight_layout()
    with atomic_path(figure) as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})
    plt.close(fig)


def run_reproject(ingest_dir: Path, sync_json: Path, calib_json: Path, out_dir: Path,
                  figure: Path, options: dict, cameras: list[str]) -> dict:
    """Write ``out_dir/{cam}/{depth.npy, rgb.npy, samples.parquet}`` for every event camera.

    Streams frame by frame into the output files; returns a summary (frames, mean valid
    fraction per camera).
    """
    ingest_dir, out_dir, figure = Path(ingest_dir), Path(out_dir), Path(figure)
    opts = {**DEFAULTS, **(options or {})}
    unknown = sorted(set(opts) - set(DEFAULTS))
    if unknown:
        raise ConfigError(f"reproject options: unknown key(s) {', '.join(unknown)}")
    calib = load_calibration(Path(calib_json))
    for need in ("d435i_depth", *cameras):
        if need not in calib:
            raise ConfigError(f"{calib_json}: no calibration for camera {need!r}")
    samples = _samples(ingest_dir, Path(sync_json), cameras)
    n = int(samples["sample"].size)
    if n == 0:
        raise MmidError(f"{ingest_dir}: no depth frames to reproject")
    depth = _load_frames(ingest_dir, "d435i_depth")
    scale = _depth_scale(ingest_dir, calib["d435i_depth"])
    depth_cam = calib["d435i_depth"]["model"]
    if depth.shape[1:] != (depth_cam.height, depth_cam.width):
        raise MmidError(f"{ingest_dir}/frames/d435i_depth.npy: frames are "
                        f"{depth.shape[2]}x{depth.shape[1]}, calibration {calib_json} says "
                        f"{depth_cam.width}x{depth_cam.height}")
    T_ref_depth = invert_transform(calib["d435i_depth"]["T_cam_ref"])  # noqa: N806
    do_rgb = bool(opts["rgb"])
    rgb = None
    if do_rgb:
        rgb = _load_frames(ingest_dir, "d435i_color")
        color = calib.get("d435i_color")
        color_cam = color["model"] if color else None
        if color_cam is None:
            raise ConfigError(f"{calib_json}: no calibration for camera 'd435i_color'")
        color_cam = color_cam.scaled(rgb.shape[2], rgb.shape[1])
        T_color_ref = color["T_cam_ref"]  # noqa: N806
        # The occlusion test needs depth as the colour camera sees it; at the depth stream's
        # pixel count it costs one more depth splat per frame, not a full-resolution one.
        occ_w = min(color_cam.width, depth_cam.width)
        occ_cam = color_cam.scaled(occ_w, round(color_cam.height * occ_w / color_cam.width))
        to_color = DepthReprojector(depth_cam, occ_cam, T_color_ref @ T_ref_depth,
                                    opts["splat_margin"])
    summary: dict = {"frames": n, "cameras": {}}
    fractions: dict[str, np.ndarray] = {}
    with atomic_path(out_dir) as tmp:
        tmp.mkdir(parents=True)
        cam_setup = {}
        for cam in cameras:
            model = calib[cam]["model"]
            T_cam_ref = calib[cam]["T_cam_ref"]  # noqa: N806
            (tmp / cam).mkdir()
            entry = {
                "model": model,
                "depth": DepthReprojector(depth_cam, model, T_cam_ref @ T_ref_depth,
                                          opts["splat_margin"]),
                "depth_out": NpyOut(tmp / cam / "depth.npy", np.float32,
                                    (n, model.height, model.width)),
                "valid": np.zeros(n, np.float64),
            }
            if do_rgb:
                entry["rgb"] = RgbReprojector(color_cam, model,
                                              T_color_ref @ invert_transform(T_cam_ref),
                                              opts["occlusion_rel"], opts["occlusion_abs_m"])
                entry["rgb_out"] = NpyOut(tmp / cam / "rgb.npy", np.uint8,
                                          (n, model.height, model.width, 3))
            cam_setup[cam] = entry
        # every frame is read and computed into the same buffers (NpyOut copies them out):
        # fresh frame-sized arrays would cost a page fault per 4 KiB, every frame
        d = np.empty(depth.shape[1:], depth.dtype)
        rgb_in = np.empty(rgb.shape[1:], rgb.dtype) if rgb is not None else None
        occ_buf = np.empty((occ_cam.height, occ_cam.width), np.float32) if do_rgb else None
        for e in cam_setup.values():
            e["dd"] = np.empty((e["model"].height, e["model"].width), np.float32)
            e["rgb_buf"] = np.empty((*e["dd"].shape, 3), np.uint8)
        prog = Progress(f"reproject {ingest_dir.parent.name}", total=n, logger=log)
        for k in range(n):
            depth.row(int(samples["depth_frame"][k]), d)
            occ = None
            rgb_i = int(samples["rgb_frame"][k]) if "rgb_frame" in samples else -1
            if do_rgb and rgb_i >= 0:
                occ = to_color(d, scale, out=occ_buf)
                rgb.row(rgb_i, rgb_in)
            for e in cam_setup.values():
                dd = e["depth"](d, scale, out=e["dd"])
                e["depth_out"].write(k, dd)
                e["valid"][k] = float(np.count_nonzero(dd)) / dd.size
                if do_rgb:
                    if rgb_i >= 0:
                        e["rgb_out"].write(k, e["rgb"](rgb_in, dd, occ, out=e["rgb_buf"]))
                    else:
                        e["rgb_buf"].fill(0)
                        e["rgb_out"].write(k, e["rgb_buf"])
            prog.update()
        prog.close()
        depth.close()
        if rgb is not None:
            rgb.close()
        for cam, e in cam_setup.items():
            e["depth_out"].close()
            if do_rgb:
                e["rgb_out"].close()
            t_cam_key = f"t_{cam}"
            if t_cam_key not in samples:
                raise MmidError(f"sample_times for {ingest_dir} gave no {t_cam_key}")
            table = arrow.table({
                "sample": samples["sample"].astype(np.int64),
                "t_ref": samples["t_ref"].astype(np.int64),
                "t_cam": samples[t_cam_key].astype(np.int64),
                "depth_frame": samples["depth_frame"].astype(np.int64),
                "rgb_frame": samples.get("rgb_frame", np.full(n, -1)).astype(np.int64),
                "valid_fraction": e["valid"],
            })
            pq.write_table(table, tmp / cam / "samples.parquet", compression="zstd")
            fractions[cam] = e["valid"]
            summary["cameras"][cam] = {
                "valid_fraction_mean": float(e["valid"].mean()),
                "valid_fraction_min": float(e["valid"].min()),
            }
    _plot_density(figure, fractions, samples["t_ref"].astype(np.int64))
    for cam, s in summary["cameras"].items():
        log.info("%s: %d frames, valid depth %.1f%% on average (min %.1f%%)", cam, n,
                 100 * s["valid_fraction_mean"], 100 * s["valid_fraction_min"])
    return summary


def add_cli(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("reproject", help="depth and RGB into each event camera")
    p.add_argument("ingest_dir", type=Path)
    p.add_argument("sync_json", type=Path)
    p.add_argument("calib_json", type=Path)
    p.add_argument("out_dir", type=Path)
    p.add_argument("--figure", type=Path, help="valid-density figure (default out_dir/../qa/)")
    p.add_argument("--cameras", nargs="+", default=["davis", "evk4"])
    p.add_argument("--options", type=Path, help="JSON file with the reproject options")
    p.add_argument("--summary", type=Path, help="write the summary JSON here")

    def _run(args: argparse.Namespace) -> int:
        options = read_json(args.options) if args.options else {}
        figure = args.figure or args.out_dir.parent / "qa" / "valid_density.png"
        summary = run_reproject(args.ingest_dir, args.sync_json, args.calib_json, args.out_dir,
                                figure, options, args.cameras)
        if args.summary:
            write_json(args.summary, summary)
        return 0

    p.set_defaults(func=_run)
