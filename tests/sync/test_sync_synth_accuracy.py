"""Clock-sync accuracy on the project's synthetic recordings (mmid.synth), over seeds.

Offsets and drifts are the synth's own draws (``clocks``: up to +/-0.5 s, +/-100 ppm). What
meets which target, measured (benchmarks/history/sync.md has the table):
- DAVIS (gyro norms): 40 s recordings meet 0.2 ms anywhere and 5 ppm; 20 s meet 0.2 ms but
  the drift only to ~7 ppm; 5 s (the demo) meet 0.2 ms but the drift only to ~45 ppm, which
  the stated drift_stderr_ppm covers.
- EVK4 (offset: event rates against the DAVIS's; drift: joined with its event rate against
  the gyro norm): 1 ms anywhere in 20 s recordings at tiny resolution, the drift to 30-50 ppm
  (stated). The 5 ppm needs about 120 s (met on five seeds of a slow walk down the corridor
  in benchmarks/bench_sync.py --synth-evk4 120, too slow to render here; the in-test
  generator's 120 s recordings test it in tests/sync/test_sync_accuracy.py).
The DAVIS needs only the IMUs, so its long recordings are built from the synth's own pieces
with make_arrays' random streams (a test checks that they equal make_arrays' IMU streams);
the EVK4 needs rendered events, so it gets whole make_arrays recordings at tiny scales.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mmid.rig import load_rig
from mmid.sync import Check, ClockMap, EventStream, Imu, synchronize
from mmid.synth import make_arrays, resolve_spec
from mmid.synth.clocks import draw_clocks
from mmid.synth.imu import simulate_imu
from mmid.synth.recording import _sensor_grid, true_extrinsics
from mmid.synth.trajectory import make_trajectory

ROOT = Path(__file__).resolve().parents[2]
SEEDS = (1, 2, 3, 4, 5)
TINY = {"d435i_color": 0.05, "d435i_depth": 0.05, "davis": 0.25, "evk4": 0.0625}


@pytest.fixture(scope="module")
def rig():
    return load_rig(ROOT / "calibration" / "rig.yaml")


def synth_imus(spec: dict, rig) -> tuple[dict, dict, tuple[float, float]]:
    """The two IMU streams of ``make_arrays(spec, rig)`` without rendering anything: the same
    child random generators (clocks 0, extrinsics 1, trajectory 2, IMUs 8 and 9)."""
    spec = resolve_spec(spec)
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(spec["seed"]).spawn(12)]
    clocks = draw_clocks(rngs[0], spec["clocks"])
    poses, _ = true_extrinsics(rngs[1], rig, spec["perturbation"])
    traj = make_trajectory(rngs[2], spec["environment"], float(spec["duration_s"]),
                           spec["trajectory"])
    t0 = float(spec["t0_us"])
    t1 = t0 + round(spec["duration_s"] * 1e6)
    rates = spec["rates"]
    imus = {}
    for name, clock, rng in (("d435i_imu", clocks["d435i"], rngs[8]),
                             ("davis_imu", clocks["davis"], rngs[9])):
        stamps, t_ref = _sensor_grid(clock, t0, t1, float(rates[f"{name.split('_')[0]}_imu_hz"]),
                                     0.0)
        s = simulate_imu(rng, traj, t_ref, t0, poses[name],
                         float(rates[f"{name.split('_')[0]}_imu_hz"]), spec["imu"])
        imus[name] = (stamps, s.gyro)
    return imus, clocks, (t0, t1)


def errors_us(est: dict, true, span: tuple[float, float]) -> tuple[float, float, float]:
    """(error in the middle, largest error anywhere, drift error in ppm) of a sync.json entry
    against a true clock, over the reference span."""
    clock = ClockMap(est["offset_us"], est["drift"])
    t_ref = np.linspace(span[0], span[1], 201)
    t_s = true.to_sensor(t_ref)
    err = clock.offset_us + (1.0 + clock.drift) * t_s - t_ref
    return float(err[100]), float(np.abs(err).max()), (clock.drift - true.drift) * 1e6


def test_imu_helper_matches_make_arrays(rig) -> None:
    spec = {"id": "t", "seed": 7, "duration_s": 0.5, "render_rate_hz": 50.0, "scale": TINY}
    rec = make_arrays(spec, rig)
    imus, clocks, _ = synth_imus(spec, rig)
    for name in ("d435i_imu", "davis_imu"):
        assert np.array_equal(imus[name][0], rec.imu[name].t)
        assert np.array_equal(imus[name][1], rec.imu[name].samples.gyro)
    assert clocks["davis"] == rec.clocks["davis"]


@pytest.mark.parametrize("duration_s, max_anywhere_us, max_drift_ppm",
                         [(40.0, 200.0, 5.0), (5.0, 200.0, None)])
def test_davis_over_seeds(rig, duration_s, max_anywhere_us, max_drift_ppm) -> None:
    for seed in SEEDS:
        imus, clocks, span = synth_imus({"id": "t", "seed": seed, "duration_s": duration_s}, rig)
        ref = Imu(imus["d435i_imu"][0].astype(np.float64), imus["d435i_imu"][1])
        dav = Imu(imus["davis_imu"][0].astype(np.float64), imus["davis_imu"][1])
        res = synchronize(ref, dav, None, None, {})
        assert not [f for f in res.failures if f.clock == "davis"], (seed, res.failures)
        entry = res.doc["clocks"]["davis"]
        mid, anywhere, drift_err = errors_us(entry, clocks["davis"], span)
        assert anywhere <= max_anywhere_us, (seed, duration_s, mid, anywhere, drift_err)
        stated = entry["evidence"]["drift_stderr_ppm"]
        if max_drift_ppm is not None:
            assert abs(drift_err) <= max_drift_ppm, (seed, duration_s, drift_err)
        # The stated drift uncertainty is honest: the error lies within 3 of it.
        assert abs(drift_err) <= 3.0 * stated, (seed, duration_s, drift_err, stated)


@pytest.fixture(scope="module")
def rec20(rig):
    """A 20 s make_arrays recording at tiny scales (about 10 s of CPU): events and IMUs."""
    return make_arrays({"id": "t", "seed": 3, "duration_s": 20.0, "render_rate_hz": 200.0,
                        "scale": TINY}, rig)


def _sync(rec, evk4_t: np.ndarray | None = None):
    imu = rec.imu
    ref = Imu(imu["d435i_imu"].t.astype(np.float64), imu["d435i_imu"].samples.gyro)
    dav = Imu(imu["davis_imu"].t.astype(np.float64), imu["davis_imu"].samples.gyro)
    evk4 = rec.events["evk4"].t if evk4_t is None else evk4_t
    return synchronize(ref, dav, EventStream.from_array(rec.events["davis"].t),
                       EventStream.from_array(evk4), {})


def test_evk4_on_a_20s_recording(rec20) -> None:
    res = _sync(rec20)
    assert not res.failures, res.failures
    span = (float(rec20.t0_us), float(rec20.t1_us))
    for name, tol in (("davis", 200.0), ("evk4", 1000.0)):
        entry = res.doc["clocks"][name]
        mid, anywhere, drift_err = errors_us(entry, rec20.clocks[name], span)
        assert anywhere <= tol, (name, mid, anywhere, drift_err)
        assert abs(drift_err) <= 3.0 * entry["evidence"]["drift_stderr_ppm"], (name, drift_err)
    # The gyro route (EVK4 rate against |omega|) is a coarse check: the contrast threshold
    # makes the rate trail the motion by a few ms (the module docstring of mmid.sync.estimators).
    assert res.doc["clocks"]["evk4"]["evidence"]["loop_closure_us"] < 10_000


def test_implausible_evk4_drift_is_refused(rec20) -> None:
    # The EVK4 stamps warped by 600 ppm: windows that agree on a drift no crystal clock has
    # mean a wrong alignment, so the recording stops instead of shrinking it to a prior.
    t = rec20.events["evk4"].t
    warped = t[0] + np.rint((t - t[0]) * (1.0 + 600e-6)).astype(np.int64)
    res = _sync(rec20, warped)
    assert any(f.clock == "evk4" and f.check is Check.DRIFT for f in res.failures), \
        res.failures


def test_evk4_clock_jump_is_refused(rec20) -> None:
    # The EVK4 clock jumps by 40 ms half way through: the windows of one half find no peak
    # near the offset, and a line through the other half must not pass for the recording.
    t = rec20.events["evk4"].t
    jumped = np.where(t >= t[t.size // 2], t + 40_000, t)
    res = _sync(rec20, jumped)
    assert any(f.clock == "evk4" and f.check is Check.WINDOW_FRACTION for f in res.failures), \
        res.failures
