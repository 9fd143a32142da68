"""Clock mappings, the sync file and the sample definition."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from mmid.errors import SyncError
from mmid.sync import ClockMap, load_sync, nearest_frames, sample_times


def test_clockmap_round_trip_large_times() -> None:
    m = ClockMap(offset_us=-412_345.25, drift=87e-6)
    t = np.array([0, 1, 1_700_000_000_000_000, 123_456_789], dtype=np.int64)
    back = m.to_sensor(m.to_ref(t))
    assert back.dtype == np.int64
    assert np.all(np.abs(back - t) <= 1)
    assert m.to_ref(np.array([1_000_000]))[0] == round(-412_345.25 + (1 + 87e-6) * 1_000_000)
    ident = ClockMap.identity()
    assert np.array_equal(ident.to_ref(t), t) and np.array_equal(ident.to_sensor(t), t)


def _write_frames(path: Path, t: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(pa.table({"index": np.arange(t.size, dtype=np.int64),
                             "t": t.astype(np.int64), "t_record": t.astype(np.int64) + 900}),
                   path)


def test_sample_times(tmp_path: Path) -> None:
    depth_t = np.arange(10, dtype=np.int64) * 33_333 + 5_000_000
    # Colour frames start later and have one missing frame near depth frame 5.
    color_t = np.arange(3, 10, dtype=np.int64) * 33_333 + 5_000_000 + 4_000
    color_t = np.delete(color_t, 2)
    _write_frames(tmp_path / "frames" / "d435i_depth.parquet", depth_t)
    _write_frames(tmp_path / "frames" / "d435i_color.parquet", color_t)
    clocks = {"d435i": ClockMap.identity(), "davis": ClockMap(1000.0, 0.0),
              "evk4": ClockMap(-250_000.0, 50e-6)}
    s = sample_times(tmp_path, clocks, ["davis", "evk4"])
    assert np.array_equal(s["sample"], np.arange(10))
    assert np.array_equal(s["t_ref"], depth_t)
    assert np.array_equal(s["t_davis"], depth_t - 1000)
    assert np.all(np.abs(clocks["evk4"].to_ref(s["t_evk4"]) - depth_t) <= 1)
    assert s["rgb_frame"].tolist() == [-1, -1, -1, 0, 1, -1, 2, 3, 4, 5]
    with pytest.raises(SyncError, match="no clock mapping for camera 'evk4'"):
        sample_times(tmp_path, {"d435i": ClockMap.identity()}, ["evk4"])


def test_sample_times_rejects_unordered_frames(tmp_path: Path) -> None:
    _write_frames(tmp_path / "frames" / "d435i_depth.parquet", np.array([0, 10, 5, 20]))
    with pytest.raises(SyncError, match=r"d435i_depth.parquet: row 2"):
        sample_times(tmp_path, {"d435i": ClockMap.identity()}, [])


def test_nearest_frames_half_period() -> None:
    frames = np.array([0, 100, 200])
    got = nearest_frames(np.array([-51, -50, 49, 50, 151, 250, 251]), frames, 50)
    assert got.tolist() == [-1, 0, 0, 0, 2, 2, -1]


def test_load_sync(tmp_path: Path) -> None:
    p = tmp_path / "sync.json"
    p.write_text(json.dumps({"reference": "d435i", "clocks": {
        "d435i": {"offset_us": 0, "drift": 0.0, "method": "reference"},
        "davis": {"offset_us": 12.5, "drift": 1e-5, "method": "gyro_xcorr"}}}))
    clocks = load_sync(p)
    assert clocks == {"d435i": ClockMap(0.0, 0.0), "davis": ClockMap(12.5, 1e-5)}
    p.write_text(json.dumps({"clocks": {"d435i": {"offset_us": 0}}}))
    with pytest.raises(SyncError, match="clocks.d435i"):
        load_sync(p)
