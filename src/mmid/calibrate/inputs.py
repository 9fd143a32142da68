"""Reading the calibration's inputs from an ingest directory (``IngestLayout``): frame times,
event windows and counts, the D435i gyro, sensor sizes, the depth scale, and the camera models
from the rig or camera_info."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from mmid.errors import CalibrationInputError
from mmid.formats import arrow
from mmid.formats.files import read_json
from mmid.formats.frame_rows import has_frames, open_frames
from mmid.formats.ingest_layout import IngestLayout
from mmid.rig import CameraModel


def read_event_window(path: Path, t0: int, t1: int) -> tuple[np.ndarray, np.ndarray]:
    """x, y of the events with ``t0 <= t < t1`` of a time-sorted events parquet.

    Only the row groups whose ``t`` statistics overlap the window are read.
    """
    try:
        f = pq.ParquetFile(path)
    except (OSError, ValueError) as exc:
        raise CalibrationInputError(f"{path}: cannot read the events: {exc}") from exc
    md = f.metadata
    t_col = f.schema_arrow.get_field_index("t")
    groups = []
    for g in range(md.num_row_groups):
        st = md.row_group(g).column(t_col).statistics
        if st is None or not st.has_min_max or (st.max >= t0 and st.min < t1):
            groups.append(g)
    if not groups:
        return np.zeros(0, np.uint16), np.zeros(0, np.uint16)
    tab = f.read_row_groups(groups, columns=["t", "x", "y"])
    t = arrow.to_numpy(tab.column("t"))
    lo, hi = np.searchsorted(t, t0, side="left"), np.searchsorted(t, t1, side="left")
    return arrow.to_numpy(tab.column("x"))[lo:hi], arrow.to_numpy(tab.column("y"))[lo:hi]


def frame_times(layout: IngestLayout, stream: str) -> tuple[np.ndarray, np.ndarray]:
    """The frame ``index`` and sensor-clock ``t`` of ``stream``."""
    path = layout.frame_index(stream)
    try:
        tab = arrow.read_parquet(path, columns=["index", "t"])
    except (OSError, ValueError, KeyError) as exc:
        raise CalibrationInputError(f"{path}: cannot read the {stream} frame index: "
                                    f"{exc}") from exc
    return arrow.to_numpy(tab.column("index")).astype(np.int64), arrow.to_numpy(tab.column("t"))


def gyro_at(layout: IngestLayout, t_ref: np.ndarray) -> np.ndarray | None:
    """D435i gyro (rad/s, IMU frame) at reference times, (N, 3); None without an IMU stream."""
    path = layout.imu("d435i_imu")
    if not path.exists():
        return None
    tab = arrow.read_parquet(path, columns=["t", "gx", "gy", "gz"])
    t = arrow.to_numpy(tab.column("t")).astype(np.float64)
    if t.size < 2:
        return None
    tq = np.asarray(t_ref, dtype=np.float64)
    return np.stack([np.interp(tq, t, arrow.to_numpy(tab.column(c)))
                     for c in ("gx", "gy", "gz")], 1)


def event_counts(layout: IngestLayout, cam: str, t0: np.ndarray, t1: np.ndarray) -> np.ndarray:
    """Events in each window [t0, t1): from the time index where there is one (to its step),
    else from the ``t`` column."""
    info_path = layout.event_meta(cam)
    index_path = layout.event_index(cam)
    info = read_json(info_path) if info_path.exists() else {}
    if index_path.exists() and info.get("index_step_us"):
        index = np.load(index_path)
        step = int(info["index_step_us"])
        base = int(info.get("index_t0_us", info.get("t0_us", 0)))

        def row(t: np.ndarray) -> np.ndarray:
            k = np.clip((t - base) // step, 0, index.size - 1)
            return index[k]

        return row(t1) - row(t0)
    tt = arrow.to_numpy(arrow.read_parquet(layout.events(cam), columns=["t"]).column("t"))
    return np.searchsorted(tt, t1) - np.searchsorted(tt, t0)


def frames_size(layout: IngestLayout, stream: str) -> tuple[int, int] | None:
    """(width, height) of ``stream``'s frames; None without them."""
    if not has_frames(layout, stream):
        return None
    with open_frames(layout, stream) as rows:
        return int(rows.shape[2]), int(rows.shape[1])


def camera_size(layout: IngestLayout, cam: str) -> tuple[int, int] | None:
    """(width, height) of an event camera: its events' metadata, else its frames."""
    info = layout.event_meta(cam)
    if info.exists():
        d = read_json(info)
        return int(d["width"]), int(d["height"])
    return frames_size(layout, cam)


def depth_scale(layout: IngestLayout) -> float:
    """Metres per D435i depth unit: camera_info's ``depth_scale_m``, else 1 mm."""
    info = layout.camera_info("d435i_depth")
    if info.exists():
        s = read_json(info).get("depth_scale_m")
        if s:
            return float(s)
    return 0.001


def camera_model(rig_cam: CameraModel, layout: IngestLayout, stream: str,
                 size: tuple[int, int] | None, source: str) -> tuple[CameraModel, str]:
    """The camera model of a stream and where it came from: camera_info where asked and
    present, else the rig's, rescaled to the stream's resolution."""
    if source == "camera_info":
        info = layout.camera_info(stream)
        if info.exists():
            d = read_json(info)
            if np.any(np.asarray(d.get("K", [0]), dtype=np.float64) != 0):
                return CameraModel.from_dict(d), f"camera_info ({info})"
    if size is None:
        return rig_cam, "rig"
    return rig_cam.scaled(*size), "rig" if size == (rig_cam.width, rig_cam.height) else \
        f"rig scaled to {size[0]}x{size[1]}"
