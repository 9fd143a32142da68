"""The drift from the bag's record times (mmid.sync.record_times)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mmid.config import load_config
from mmid.ingest import run_ingest
from mmid.sync import Imu, run_sync
from mmid.sync.record_times import envelope_line, record_time_drift
from mmid.synth import run_synth

ROOT = Path(__file__).resolve().parents[2]


def _records(rng: np.random.Generator, t_host: np.ndarray, latency_us: float) -> np.ndarray:
    """Record times as a recorder sees them: a floor plus exponential jitter, FIFO order."""
    return np.maximum.accumulate(np.rint(t_host + latency_us + rng.exponential(800.0, t_host.size)))


def test_envelope_line_finds_the_floor_through_jitter_and_a_stall() -> None:
    rng = np.random.default_rng(5)
    t = 14e6 + np.arange(0, 5e6, 1000.0)  # 1 kHz for 5 s
    t_host = 3e9 + (1 + 60e-6) * t
    t_rec = _records(rng, t_host, 2500.0)
    t_rec[2000:2400] += 20_000.0  # the recorder stalls for 0.4 s
    line = envelope_line(t, np.maximum.accumulate(t_rec))
    assert abs(line.slope - 60e-6) < 2e-6
    assert line.slope_stderr < 2e-6
    # Too short for a robust line: no answer rather than a poor one.
    assert envelope_line(t[:1500], t_rec[:1500]) is None


def _imus(rng: np.random.Generator, host_step_us: float) -> tuple[Imu, Imu]:
    """A reference IMU at 200 Hz and a DAVIS one at 1 kHz drifting by -70 ppm, recorded by a
    host whose clock runs 30 ppm fast against the reference and is stepped by
    ``host_step_us`` half way (NTP)."""
    t_ref = 14e6 + np.arange(0, 5e6, 5000.0)
    t_dav = 9e6 + np.arange(0, 5e6, 1000.0)

    def host(t: np.ndarray) -> np.ndarray:
        return 1.7e15 + (1 + 30e-6) * t + np.where(t > 16.5e6, host_step_us, 0.0)

    ref = Imu(t_ref, np.zeros((t_ref.size, 3)), _records(rng, host(t_ref), 1500.0))
    dav_in_ref = 5e6 + (1 - 70e-6) * t_dav
    dav = Imu(t_dav, np.zeros((t_dav.size, 3)), _records(rng, host(dav_in_ref), 2500.0))
    return ref, dav


def test_record_time_drift_cancels_the_host_clocks_drift() -> None:
    ref, dav = _imus(np.random.default_rng(6), 0.0)
    got, stderr, ev = record_time_drift(ref, dav)
    assert abs(got + 70e-6) < 4e-6 and stderr < 4e-6
    assert abs(ev["reference_vs_host_ppm"] - 30.0) < 4.0
    # Without record times there is no such measurement.
    assert record_time_drift(Imu(ref.t, ref.gyro), dav) is None


def test_a_stepped_host_clock_says_how_little_it_knows() -> None:
    # A 5 ms step is no straight envelope: the stated error grows to hundreds of ppm, so the
    # join with the windows' drift all but ignores it.
    got, stderr, _ = record_time_drift(*_imus(np.random.default_rng(6), 5000.0))
    assert stderr > 50e-6
    assert abs(got + 70e-6) < 2.0 * stderr


def _evk4_drift_error(tmp: Path, driver: str, seed: int) -> tuple[float, dict]:
    """An EVK4 clock from a synthetic bag through ingest and sync: its drift's error (ppm)
    against the truth, and the record-time route's evidence."""
    cfg = load_config({})
    spec = {**cfg["synth"], "id": f"rt_{driver}", "seed": seed, "environment": "office",
            "lighting": "bright", "bag_format": "mcap", "evk4_driver": driver,
            "duration_s": 5.0, "render_rate_hz": 250.0,
            "scale": {"d435i_color": 0.1, "d435i_depth": 0.1, "davis": 0.6, "evk4": 0.2}}
    run_synth(spec, ROOT / "calibration" / "rig.yaml", tmp / "bag", tmp / "truth.npz",
              tmp / "truth.json")
    run_ingest(tmp / "bag", tmp / "ingest", dict(cfg["ingest"]))
    doc = run_sync(tmp / "ingest", tmp / "sync.json", tmp / "sync.png", cfg["sync"],
                   {"davis": None, "evk4": None})
    truth = json.loads((tmp / "truth.json").read_text())["clocks"]["evk4"]
    est = doc["clocks"]["evk4"]
    return (est["drift"] - truth["drift"]) * 1e6, est["evidence"]["record_time_route"]


def test_the_evk4s_messages_record_times_pin_its_drift(tmp_path: Path) -> None:
    # metavision's 1-ms evt3 packets reach the latency floor: the route holds the drift to
    # a few ppm (the windows alone: 28 ppm off on this recording)
    err, route = _evk4_drift_error(tmp_path / "evt3", "metavision_evt3", 12)
    assert route["used_for_drift"] and not route["envelope_scattered"]
    assert abs(err) < 8.0


def test_fast_packets_queued_behind_the_jitter_are_left_out() -> None:
    # prophesee's 100-us packets wait behind each other in the topic's FIFO: few ever reach
    # the latency floor, the envelope scatters, and the route is shown but not used
    from mmid.sync.drift import LineFit
    from mmid.sync.estimators import MAX_EVENT_ENVELOPE_RESIDUAL_US, _join_record_drift
    from mmid.sync.record_times import stamps_drift

    rng = np.random.default_rng(5)
    t_imu = np.arange(0.0, 5e6, 5000.0)
    ref = Imu(t_imu, np.zeros((t_imu.size, 3)), _records(rng, t_imu, 1500.0))
    fits = {}
    for step_us in (100.0, 1000.0):
        t = np.arange(0.0, 5e6, step_us)
        drift, stderr, ev = stamps_drift(ref, t, _records(rng, t * (1 + 40e-6), 1500.0))
        windows = LineFit(t_mid=2.5e6, c0=0.0, slope=40e-6, slope_stderr=20e-6, residual_us=1.0,
                          inliers=np.arange(9))
        _, extra = _join_record_drift(windows, (drift, stderr, ev), 0.0, None,
                                      MAX_EVENT_ENVELOPE_RESIDUAL_US)
        fits[step_us] = (drift, ev["envelope_residual_us"][0], extra["record_time_route"])
    drift, resid, route = fits[100.0]
    assert resid > MAX_EVENT_ENVELOPE_RESIDUAL_US and route["envelope_scattered"]
    assert not route["used_for_drift"]
    drift, resid, route = fits[1000.0]
    assert resid < MAX_EVENT_ENVELOPE_RESIDUAL_US and route["used_for_drift"]
    assert abs(drift - 40e-6) < 5e-6
