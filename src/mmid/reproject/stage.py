"""The reproject stage: one recording's depth (and RGB) into every event camera, frame by frame.

Writes the aligned directory (``mmid.formats.aligned_layout``) and the valid-density figure.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from mmid.errors import ConfigError, ReprojectInputError
from mmid.formats import arrow
from mmid.formats.aligned_layout import SAMPLE_COLUMNS, AlignedLayout
from mmid.formats.calibration_result import CalibratedCamera, read_calibration
from mmid.formats.clock_mapping import load_sync
from mmid.formats.files import atomic_path, read_json
from mmid.formats.frame_rows import RecordedRows, check_frame_indices, open_frames
from mmid.formats.ingest_layout import IngestLayout
from mmid.formats.npy import NpyOut, NpyRows
from mmid.formats.sample_times import sample_times
from mmid.progress import Phases, Progress
from mmid.reproject.figures import plot_density
from mmid.reproject.reprojectors import DepthReprojector, RgbReprojector
from mmid.rig import invert_transform

log = logging.getLogger(__name__)

DEFAULTS = {
    "splat_margin": 0.1,
    "occlusion_rel": 0.03,
    "occlusion_abs_m": 0.02,
    "rgb": True,
}


def _depth_scale(ingest_dir: Path, calib: CalibratedCamera) -> float:
    info = IngestLayout(ingest_dir).camera_info("d435i_depth")
    if info.exists():
        scale = read_json(info).get("depth_scale_m")
        if scale:
            return float(scale)
    return 0.001 if calib.depth_scale_m is None else calib.depth_scale_m


def _load_frames(ingest_dir: Path, stream: str) -> NpyRows | RecordedRows:
    try:
        return open_frames(IngestLayout(ingest_dir), stream)
    except (OSError, ValueError) as exc:
        raise ReprojectInputError(f"{ingest_dir}: cannot read the {stream} frames: "
                                  f"{exc}") from exc


def _samples(ingest_dir: Path, sync_json: Path, cameras: list[str]) -> dict[str, np.ndarray]:
    s = sample_times(ingest_dir, load_sync(sync_json), cameras)
    return {k: np.asarray(v) for k, v in s.items()}


def run_reproject(ingest_dir: Path, sync_json: Path, calib_json: Path, out_dir: Path,
                  figure: Path, options: dict, cameras: list[str]) -> dict:
    """Write the aligned directory ``out_dir`` (``AlignedLayout``) for every event camera.

    Streams frame by frame into the output files; returns a summary (frames, mean valid
    fraction per camera).
    """
    ingest_dir, out_dir, figure = Path(ingest_dir), Path(out_dir), Path(figure)
    opts = {**DEFAULTS, **(options or {})}
    unknown = sorted(set(opts) - set(DEFAULTS))
    if unknown:
        raise ConfigError(f"reproject options: unknown key(s) {', '.join(unknown)}")
    calib = read_calibration(Path(calib_json))
    for need in ("d435i_depth", *cameras):
        if need not in calib:
            raise ConfigError(f"{calib_json}: no calibration for camera {need!r}")
    samples = _samples(ingest_dir, Path(sync_json), cameras)
    n = int(samples["sample"].size)
    if n == 0:
        raise ReprojectInputError(f"{ingest_dir}: no depth frames to reproject")
    depth = _load_frames(ingest_dir, "d435i_depth")
    check_frame_indices(depth, samples["depth_frame"], "d435i_depth", ReprojectInputError)
    scale = _depth_scale(ingest_dir, calib["d435i_depth"])
    depth_cam = calib["d435i_depth"].model
    if depth.shape[1:] != (depth_cam.height, depth_cam.width):
        raise ReprojectInputError(f"{depth.path}: frames are "
                        f"{depth.shape[2]}x{depth.shape[1]}, calibration {calib_json} says "
                        f"{depth_cam.width}x{depth_cam.height}")
    T_ref_depth = invert_transform(calib["d435i_depth"].T_cam_ref)  # noqa: N806
    do_rgb = bool(opts["rgb"])
    rgb = None
    if do_rgb:
        rgb = _load_frames(ingest_dir, "d435i_color")
        if "rgb_frame" in samples:
            check_frame_indices(rgb, samples["rgb_frame"], "d435i_color", ReprojectInputError)
        color = calib.get("d435i_color")
        color_cam = color.model if color else None
        if color_cam is None:
            raise ConfigError(f"{calib_json}: no calibration for camera 'd435i_color'")
        color_cam = color_cam.scaled(rgb.shape[2], rgb.shape[1])
        T_color_ref = color.T_cam_ref  # noqa: N806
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
        out = AlignedLayout(tmp)
        for cam in cameras:
            model = calib[cam].model
            T_cam_ref = calib[cam].T_cam_ref  # noqa: N806
            out.camera_dir(cam).mkdir()
            entry = {
                "model": model,
                "depth": DepthReprojector(depth_cam, model, T_cam_ref @ T_ref_depth,
                                          opts["splat_margin"]),
                "depth_out": NpyOut(out.depth(cam), np.float32,
                                    (n, model.height, model.width)),
                "valid": np.zeros(n, np.float64),
            }
            if do_rgb:
                entry["rgb"] = RgbReprojector(color_cam, model,
                                              T_color_ref @ invert_transform(T_cam_ref),
                                              opts["occlusion_rel"], opts["occlusion_abs_m"])
                entry["rgb_out"] = NpyOut(out.rgb(cam), np.uint8,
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
        phases = Phases()
        for k in range(n):
            phases.start()
            depth.row(int(samples["depth_frame"][k]), d)
            phases.mark("read depth")
            occ = None
            rgb_i = int(samples["rgb_frame"][k]) if "rgb_frame" in samples else -1
            if do_rgb and rgb_i >= 0:
                occ = to_color(d, scale, out=occ_buf)
                phases.mark("depth into the colour camera")
                rgb.row(rgb_i, rgb_in)
                phases.mark("read colour")
            for cam, e in cam_setup.items():
                dd = e["depth"](d, scale, out=e["dd"])
                e["valid"][k] = float(np.count_nonzero(dd)) / dd.size
                phases.mark(f"{cam} depth")
                e["depth_out"].write(k, dd)
                phases.mark(f"{cam} write")
                if do_rgb:
                    if rgb_i >= 0:
                        e["rgb"](rgb_in, dd, occ, out=e["rgb_buf"])
                    else:
                        e["rgb_buf"].fill(0)
                    phases.mark(f"{cam} rgb")
                    e["rgb_out"].write(k, e["rgb_buf"])
                    phases.mark(f"{cam} write")
            prog.update()
        prog.close()
        phases.log(f"reproject {ingest_dir.parent.name}", n, "frame", log)
        depth.close()
        if rgb is not None:
            rgb.close()
        for cam, e in cam_setup.items():
            e["depth_out"].close()
            if do_rgb:
                e["rgb_out"].close()
            t_cam_key = f"t_{cam}"
            if t_cam_key not in samples:
                raise ReprojectInputError(f"sample_times for {ingest_dir} gave no {t_cam_key}")
            columns = {
                "sample": samples["sample"].astype(np.int64),
                "t_ref": samples["t_ref"].astype(np.int64),
                "t_cam": samples[t_cam_key].astype(np.int64),
                "depth_frame": samples["depth_frame"].astype(np.int64),
                "rgb_frame": samples.get("rgb_frame", np.full(n, -1)).astype(np.int64),
                "valid_fraction": e["valid"],
            }
            table = arrow.table({c: columns[c] for c in SAMPLE_COLUMNS})
            pq.write_table(table, out.samples(cam), compression="zstd")
            fractions[cam] = e["valid"]
            summary["cameras"][cam] = {
                "valid_fraction_mean": float(e["valid"].mean()),
                "valid_fraction_min": float(e["valid"].min()),
            }
    plot_density(figure, fractions, samples["t_ref"].astype(np.int64))
    for cam, s in summary["cameras"].items():
        log.info("%s: %d frames, valid depth %.1f%% on average (min %.1f%%)", cam, n,
                 100 * s["valid_fraction_mean"], 100 * s["valid_fraction_min"])
    return summary
