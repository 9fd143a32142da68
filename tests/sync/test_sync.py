"""Clock mappings, the sync file and the sample definition."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from mmid.errors import SyncInputError
from mmid.sync import ClockMap, load_sync, nearest_frames, sample_times
from mmid.sync.correlation import find_peak, ncc_lags, ncc_window
from mmid.sync.drift import huber_line, join_drift
from mmid.sync.signals import Series, bin_events, resample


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
    with pytest.raises(SyncInputError, match="no clock mapping for camera 'evk4'"):
        sample_times(tmp_path, {"d435i": ClockMap.identity()}, ["evk4"])


def test_sample_times_rejects_unordered_frames(tmp_path: Path) -> None:
    _write_frames(tmp_path / "frames" / "d435i_depth.parquet", np.array([0, 10, 5, 20]))
    with pytest.raises(SyncInputError, match=r"d435i_depth.parquet: row 2"):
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
    with pytest.raises(SyncInputError, match="clocks.d435i"):
        load_sync(p)


def test_ncc_lags_matches_direct_sums() -> None:
    rng = np.random.default_rng(1)
    a = Series(rng.normal(size=300), rng.random(300) > 0.1, 0.0, 1.0)
    b = Series(rng.normal(size=250), rng.random(250) > 0.1, 0.0, 1.0)
    a = Series(np.where(a.valid, a.values, 0.0), a.valid, 0.0, 1.0)
    b = Series(np.where(b.valid, b.values, 0.0), b.valid, 0.0, 1.0)
    lags = np.arange(-40, 41)
    fft = ncc_lags(a, b, lags, 10)
    direct = ncc_window(a, b, 0, a.values.size, lags, 10)
    np.testing.assert_allclose(fft, direct, atol=1e-9)
    for i, lag in enumerate(lags[::20]):
        k = np.arange(300)
        j = k - lag
        m = (j >= 0) & (j < 250)
        m[m] &= a.valid[k[m]] & b.valid[j[m]]
        r = np.corrcoef(a.values[k[m]], b.values[j[m]])[0, 1]
        assert abs(fft[i * 20] - r) < 1e-9


def test_find_peak_subsample_and_second_peak() -> None:
    offs = np.arange(-300, 301) * 1000.0
    true = 12_345.0
    r = np.exp(-0.5 * ((offs - true) / 40_000.0) ** 2) + 0.4 * np.exp(
        -0.5 * ((offs + 200_000.0) / 10_000.0) ** 2)
    p = find_peak(offs, r)
    assert abs(p.offset_us - true) < 20.0
    assert abs(p.second_offset_us + 200_000.0) <= 1000.0
    assert p.ratio == pytest.approx(p.height / p.second)
    assert not p.at_edge and p.sharpness_per_ms2 > 0
    edge = find_peak(offs, np.linspace(0, 1, offs.size))
    assert edge.at_edge


def test_huber_line_ignores_outliers() -> None:
    rng = np.random.default_rng(2)
    x = np.linspace(1e8, 1.3e8, 30)
    y = 5000.0 + 40e-6 * (x - 1e8) + rng.normal(0, 20, x.size)
    y[[3, 17]] += 8000.0
    fit = huber_line(x, y)
    assert abs(fit.slope - 40e-6) < 3e-6
    assert not fit.inliers[3] and not fit.inliers[17] and fit.inliers.sum() == 28
    clock = fit.clock()
    t = np.array([1e8, 1.2e8])
    np.testing.assert_allclose(clock.to_ref(t) - t, 5000.0 + 40e-6 * (t - 1e8), atol=30)


def test_resample_and_bin_events() -> None:
    t = np.array([0.0, 10.0, 20.0, 100.0, 110.0])
    s = resample(t, t * 2, 0.0, 5.0, 25, max_gap_us=30.0)
    assert s.valid[:5].all() and not s.valid[5:20].any() and s.valid[20:23].all()
    assert s.values[1] == 10.0 and not s.valid[23:].any()
    clock = ClockMap(1000.0, 0.0)
    ev = bin_events([np.array([0, 4, 5, 9]), np.array([10, 10])], 1000.0, 10.0, 3,
                    (995.0, 1015.0), clock)
    # Bins centred at 1000, 1010, 1020 (reference clock), each [c - 5, c + 5).
    assert ev.values.tolist() == [2.0, 4.0, 0.0] and ev.valid.tolist() == [True, True, False]


def test_bin_events_matches_per_event_binning() -> None:
    # Counting by positions in sorted chunks gives what binning every event gives, across
    # chunk borders and with times outside the grid; unsorted input is refused.
    rng = np.random.default_rng(5)
    t = np.sort(rng.integers(-3000, 103_000, 20_000))
    clock = ClockMap(250.5, 80e-6)
    ev = bin_events([t[:7000], t[7000:7001], t[7001:]], 1000.0, 1000.0, 100,
                    (0.0, 1e6), clock)
    k = np.floor((clock.offset_us + (1 + clock.drift) * t.astype(float) - 500.0) / 1000.0)
    k = k[(k >= 0) & (k < 100)].astype(np.int64)
    assert ev.values.tolist() == np.bincount(k, minlength=100).astype(float).tolist()
    with pytest.raises(SyncInputError, match="chunk 1: timestamps are not sorted"):
        bin_events([t[:10], t[10:20][::-1]], 1000.0, 1000.0, 100, (0.0, 1e6))


def test_join_drift_weighs_and_owns_up_to_disagreement() -> None:
    x = np.linspace(0.0, 1e8, 50)
    fit = huber_line(x, 100.0 + 20e-6 * x + np.random.default_rng(0).normal(0, 50, x.size))
    se = fit.slope_stderr
    # Alone, the windows keep their slope but inherit the reference clock's uncertainty.
    alone, ev = join_drift(fit, 3 * se, None)
    assert alone.slope == fit.slope and alone.slope_stderr == pytest.approx(np.sqrt(10) * se)
    assert ev["drift_windows_stderr_ppm"] == pytest.approx(np.sqrt(10) * se * 1e6, rel=1e-3)
    # An agreeing measurement as good as the windows: the mean, sqrt(2) more precise.
    both, ev = join_drift(fit, 0.0, (fit.slope + 0.5 * se, se))
    assert both.slope == pytest.approx(fit.slope + 0.25 * se)
    assert both.slope_stderr == pytest.approx(se / np.sqrt(2))
    assert ev["drift_routes_sigma"] == pytest.approx(0.5 / np.sqrt(2), abs=1e-3)
    # Disagreeing by 4 sigma: the joint error grows by that ratio.
    far, ev = join_drift(fit, 0.0, (fit.slope + 4 * np.sqrt(2) * se, se))
    assert ev["drift_routes_sigma"] == pytest.approx(4.0, abs=1e-3)
    assert far.slope_stderr == pytest.approx(4.0 * se / np.sqrt(2))
    # A much better measurement dominates.
    good, _ = join_drift(fit, 0.0, (fit.slope + 0.1 * se, se / 10))
    assert good.slope == pytest.approx(fit.slope + 0.1 * se * 100 / 101)


def test_schema_defaults_mirror_the_module() -> None:
    from mmid.config import load_config
    from mmid.sync import DEFAULT_OPTIONS

    assert load_config({})["sync"] == DEFAULT_OPTIONS
