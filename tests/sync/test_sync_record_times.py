"""The drift from the bag's record times (mmid.sync.record_times)."""

from __future__ import annotations

import numpy as np

from mmid.sync import Imu
from mmid.sync.record_times import envelope_line, record_time_drift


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
