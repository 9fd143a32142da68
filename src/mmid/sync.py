"""Clock synchronization: every sensor clock mapped onto the reference clock (the D435i's).

A mapping is ``t_ref = offset_us + (1 + drift) * t_sensor`` (docs/ARCHITECTURE.md). The DAVIS
clock is found by cross-correlating the gyro rate norms of the two IMUs (the norm does not
depend on the unknown rotation between them), the EVK4 clock (no IMU) by correlating its event
rate with the DAVIS event rate, checked against a second route through the gyro norm.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from mmid.errors import SyncError
from mmid.io import read_json

CLOCKS = ("d435i", "davis", "evk4")
REFERENCE = "d435i"


@dataclass(frozen=True)
class ClockMap:
    """``t_ref = offset_us + (1 + drift) * t_sensor``, times in int64 microseconds."""

    offset_us: float
    drift: float

    @classmethod
    def identity(cls) -> ClockMap:
        return cls(0.0, 0.0)

    def to_ref(self, t: np.ndarray | int) -> np.ndarray:
        """Sensor-clock times to the reference clock (float64 math, rounded to int64)."""
        t = np.asarray(t, dtype=np.float64)
        return np.rint(self.offset_us + (1.0 + self.drift) * t).astype(np.int64)

    def to_sensor(self, t_ref: np.ndarray | int) -> np.ndarray:
        """Reference-clock times to this sensor's clock: the inverse of ``to_ref``."""
        t_ref = np.asarray(t_ref, dtype=np.float64)
        return np.rint((t_ref - self.offset_us) / (1.0 + self.drift)).astype(np.int64)


def load_sync(path: str | Path) -> dict[str, ClockMap]:
    """The clock mappings of a recording's ``sync.json``: clock name -> ClockMap."""
    path = Path(path)
    try:
        doc = read_json(path)
    except (OSError, ValueError) as exc:
        raise SyncError(f"{path}: cannot read the sync file: {exc}") from exc
    clocks = doc.get("clocks") if isinstance(doc, dict) else None
    if not isinstance(clocks, dict) or REFERENCE not in clocks:
        raise SyncError(f"{path}: no 'clocks' mapping with the reference clock {REFERENCE!r}")
    out: dict[str, ClockMap] = {}
    for name, entry in clocks.items():
        try:
            out[name] = ClockMap(float(entry["offset_us"]), float(entry["drift"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise SyncError(f"{path}: clocks.{name}: needs numeric offset_us and drift "
                            f"({exc!r})") from exc
    return out


def _frame_times(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(index, t) of a frame stream's parquet, checked to be in time order."""
    try:
        table = pq.read_table(path, columns=["index", "t"])
    except (OSError, ValueError, KeyError) as exc:
        raise SyncError(f"{path}: cannot read columns index, t: {exc}") from exc
    index = table.column("index").to_numpy().astype(np.int64)
    t = table.column("t").to_numpy().astype(np.int64)
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        r = int(back[0]) + 1
        raise SyncError(f"{path}: row {r}: timestamp {t[r]} goes back in time "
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

    Keys: ``sample`` (0..N-1), ``depth_frame`` (row of frames/d435i_depth.npy), ``t_ref`` (the
    depth header stamp mapped to the reference clock), ``t_{cam}`` for each camera in
    ``cameras`` (``t_ref`` in that camera's clock) and ``rgb_frame`` (row of the d435i_color
    frame nearest in time, -1 if none lies within half a colour frame period). Samples whose
    event window lies outside a camera's events are kept: render handles empty windows.
    """
    ingest_dir = Path(ingest_dir)
    frames = ingest_dir / "frames"
    depth_index, depth_t = _frame_times(frames / "d435i_depth.parquet")
    ref = clocks.get(REFERENCE, ClockMap.identity())
    t_ref = ref.to_ref(depth_t)
    out: dict[str, np.ndarray] = {
        "sample": np.arange(t_ref.size, dtype=np.int64),
        "depth_frame": depth_index,
        "t_ref": t_ref,
    }
    for cam in cameras:
        if cam not in clocks:
            raise SyncError(f"{ingest_dir}: no clock mapping for camera {cam!r} "
                            f"(have {', '.join(sorted(clocks))})")
        out[f"t_{cam}"] = clocks[cam].to_sensor(t_ref)
    color_path = frames / "d435i_color.parquet"
    if color_path.exists():
        color_index, color_t = _frame_times(color_path)
        color_ref = ref.to_ref(color_t)
        period = float(np.median(np.diff(color_ref))) if color_ref.size > 1 else 0.0
        pos = nearest_frames(t_ref, color_ref, period / 2.0)
        out["rgb_frame"] = np.where(pos >= 0, color_index[np.maximum(pos, 0)], -1)
    else:
        out["rgb_frame"] = np.full(t_ref.size, -1, dtype=np.int64)
    return out
