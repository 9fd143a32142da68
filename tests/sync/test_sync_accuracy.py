"""Clock synchronization accuracy on small synthetic recordings made here.

The generator is deliberately simple: head turns about a mostly vertical axis, two IMUs
(rotated against each other, each with its own bias, noise and clock) and event rates that
follow |omega| times a texture seen along the heading, drawn as Poisson events."""

from __future__ import annotations

import pytest
from helpers.sync_recordings import _clock, make_recording, max_error_us, mid_error_us

from mmid.sync import ClockMap, Imu, synchronize


def test_davis_accuracy_over_seeds() -> None:
    """Offsets up to +/-0.5 s, drift up to +/-100 ppm: DAVIS within 0.2 ms and 5 ppm."""
    for seed in range(5):
        rec = make_recording(100 + seed, duration_s=40.0, with_events=False)
        res = synchronize(rec["ref"], rec["davis"], None, None, {})
        assert res.failures == [], (seed, res.failures)
        est, true = _clock(res.doc, "davis"), rec["clocks"]["davis"]
        assert abs(mid_error_us(est, true, rec["span"])) <= 200.0, (seed, est, true)
        assert max_error_us(est, true, rec["span"]) <= 200.0, (seed, est, true)
        assert abs(est.drift - true.drift) <= 5e-6, (seed, est, true)


def test_evk4_accuracy_over_seeds() -> None:
    """The EVK4 through the DAVIS event rate: within 1 ms; the gyro route agrees."""
    for seed in range(5):
        rec = make_recording(200 + seed, duration_s=12.0, davis_k=300_000.0, evk4_k=900_000.0)
        res = synchronize(rec["ref"], rec["davis"], rec["davis_events"], rec["evk4_events"], {})
        assert res.failures == [], (seed, res.failures)
        est, true = _clock(res.doc, "evk4"), rec["clocks"]["evk4"]
        assert abs(mid_error_us(est, true, rec["span"])) <= 1000.0, (seed, est, true)
        ev = res.doc["clocks"]["evk4"]["evidence"]
        assert 0 <= ev["loop_closure_us"] <= 30_000.0
        assert ev["peak"] > 0.5 and ev["gyro_route"]["peak"] > 0.3
        assert abs(mid_error_us(_clock(res.doc, "davis"), rec["clocks"]["davis"],
                                rec["span"])) <= 200.0


def test_evk4_accuracy_long_recordings() -> None:
    """The issue's EVK4 figures, 1 ms anywhere and 5 ppm, over five seeds of 120 s: the
    cameras' views differ, so each window's offset scatters by ~1.5 ms and the drift needs
    the length (its precision grows with duration^1.5; benchmarks/history/sync.md). The
    drift joins the event-rate route (on a DAVIS clock good to ~0.3 ppm) and the gyro route."""
    for seed in range(1000, 1005):
        rec = make_recording(seed, duration_s=120.0, davis_k=300_000.0, evk4_k=900_000.0,
                             lazy=True)
        res = synchronize(rec["ref"], rec["davis"], rec["davis_events"], rec["evk4_events"], {})
        assert res.failures == [], (seed, res.failures)
        for name, tol in (("davis", 200.0), ("evk4", 1000.0)):
            est, true = _clock(res.doc, name), rec["clocks"][name]
            drift_err = abs(est.drift - true.drift)
            assert max_error_us(est, true, rec["span"]) <= tol, (seed, name, est, true)
            assert drift_err <= 5e-6, (seed, name, drift_err)
            stated = res.doc["clocks"][name]["evidence"]["drift_stderr_ppm"] * 1e-6
            assert drift_err <= 3.0 * stated, (seed, name, drift_err, stated)
        ev = res.doc["clocks"]["evk4"]["evidence"]
        assert ev["gyro_drift_route"]["used_for_drift"] is True
        assert ev["drift_routes_sigma"] >= 0.0


def test_record_time_centres_a_far_offset() -> None:
    """A DAVIS clock 3 s away is outside the lag range around zero; the bag's record times
    (host clock for both IMUs) bring the search to it."""
    rec = make_recording(42, duration_s=12.0, with_events=False)
    true = rec["clocks"]["davis"]
    far = ClockMap(true.offset_us + 3e6 * (1 + true.drift), true.drift)
    t_dav = rec["davis"].t - 3e6
    host = 1.7e15
    ref = Imu(rec["ref"].t, rec["ref"].gyro, rec["ref"].t + host + 1500.0)
    davis = Imu(t_dav, rec["davis"].gyro, far.to_ref(t_dav) + host + 2500.0)
    near = synchronize(ref, davis, None, None, {})
    assert near.failures
    res = synchronize(ref, davis, None, None, {"lag_center": "record_time"})
    assert res.failures == []
    assert res.doc["clocks"]["davis"]["evidence"]["lag_center_us"] == pytest.approx(
        far.offset_us + far.drift * 1.05e8, abs=2000)
    assert abs(mid_error_us(_clock(res.doc, "davis"), far, rec["span"])) <= 200.0

