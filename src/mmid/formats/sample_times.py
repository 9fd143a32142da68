"""The single definition of a sample, shared by reproject, render, calibrate and export.

A recording's samples are its D435i depth frames, in the reference clock, with the time of
each in every event camera's clock and the colour frame nearest to it:
``sample_times(ingest_dir, clocks, cameras)``. Frame times come from the ingest directory
(``IngestLayout.frame_index``), clocks from sync.json (``clock_mapping.load_sync``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mmid.errors import SyncInputError
from mmid.formats import arrow
from mmid.formats.clock_mapping import REFERENCE, ClockMap
from mmid.formats.ingest_layout import IngestLayout

DEPTH_STREAM = "d435i_depth"
COLOR_STREAM = "d435i_color"

# The keys of a recording's samples (``t_{cam}``: ``camera_time(cam)``).
SAMPLE = "sample"
DEPTH_FRAME = "depth_frame"
T_REF = "t_ref"
RGB_FRAME = "rgb_frame"


def camera_time(cam: str) -> str:
    """The key of the samples' times in camera ``cam``'s clock."""
    return f"t_{cam}"


def frame_times(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(index, t) of a frame stream's parquet, checked to be in time order."""
    try:
        table = arrow.read_parquet(path, columns=["index", "t"])
    except (OSError, ValueError, KeyError) as exc:
        raise SyncInputError(f"{path}: cannot read columns index, t: {exc}") from exc
    index = arrow.to_numpy(table.column("index")).astype(np.int64)
    t = arrow.to_numpy(table.column("t")).astype(np.int64)
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        r = int(back[0]) + 1
        raise SyncInputError(f"{path}: row {r}: timestamp {t[r]} goes back in time "
                             f"(previous row {t[r - 1]})")
    return index, t


def nearest_frames(t_query: np.ndarray, t_frames: np.ndarray, max_dt: float) -> np.ndarray:
    """Position of the frame nearest in time to each query time, -1 if none within ``max_dt``.

    ``t_frames`` must be sorted. Ties go to the earlier frame.
    """
    t_query = np.asarray(t_query, dtype=np.int64)
    out = np.full(t_query.shape, -1, dtype=np.int64)
    if t_frames.size == 0:
        return out
    right = np.clip(np.searchsorted(t_frames, t_query, side="left"), 0, t_frames.size - 1)
    left = np.clip(right - 1, 0, t_frames.size - 1)
    d_left = np.abs(t_query - t_frames[left])
    d_right = np.abs(t_frames[right] - t_query)
    best = np.where(d_left <= d_right, left, right)
    d_best = np.minimum(d_left, d_right)
    ok = d_best <= max_dt
    out[ok] = best[ok]
    return out


def sample_times(ingest_dir: Path, clocks: dict[str, ClockMap],
                 cameras: list[str]) -> dict[str, np.ndarray]:
    """The samples of a recording: one per D435i depth frame, the definition later stages share.

    Keys: ``sample`` (0..N-1), ``depth_frame`` (row of the d435i_depth frames), ``t_ref`` (the
    depth header stamp mapped to the reference clock), ``t_{cam}`` for each camera in
    ``cameras`` (``t_ref`` in that camera's clock) and ``rgb_frame`` (row of the d435i_color
    frame nearest in time, -1 if none lies within half a colour frame period). Samples whose
    event window lies outside a camera's events are kept: render handles empty windows.
    """
    ingest_dir = Path(ingest_dir)
    layout = IngestLayout(ingest_dir)
    depth_index, depth_t = frame_times(layout.frame_index(DEPTH_STREAM))
    ref = clocks.get(REFERENCE, ClockMap.identity())
    t_ref = ref.to_ref(depth_t)
    out: dict[str, np.ndarray] = {
        SAMPLE: np.arange(t_ref.size, dtype=np.int64),
        DEPTH_FRAME: depth_index,
        T_REF: t_ref,
    }
    for cam in cameras:
        if cam not in clocks:
            raise SyncInputError(f"{ingest_dir}: no clock mapping for camera {cam!r} "
                                 f"(have {', '.join(sorted(clocks))})")
        out[camera_time(cam)] = clocks[cam].to_sensor(t_ref)
    color_path = layout.frame_index(COLOR_STREAM)
    if color_path.exists():
        color_index, color_t = frame_times(color_path)
        color_ref = ref.to_ref(color_t)
        period = float(np.median(np.diff(color_ref))) if color_ref.size > 1 else 0.0
        pos = nearest_frames(t_ref, color_ref, period / 2.0)
        out[RGB_FRAME] = np.where(pos >= 0, color_index[np.maximum(pos, 0)], -1)
    else:
        out[RGB_FRAME] = np.full(t_ref.size, -1, dtype=np.int64)
    return out
