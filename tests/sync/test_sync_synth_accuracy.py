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
from mmid.synth.clocks import (
    record_times_ns,
    recording_clocks,
    recording_t0_us,
    session_generator,
)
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
    child random generators (clocks 0, extrinsics 1, trajectory 2, IMUs 8 and 9). Each is
    (stamps, gyro, record times): the record times (µs, host clock) are drawn by the writer's
    model (``record_times_ns``, the spec's latency and jitter) from a generator of their own,
    so they are distributed as a bag's, not equal to them."""
    spec = resolve_spec(spec)
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(spec["seed"]).spawn(12)]
    clocks = recording_clocks(rngs[0], spec)
    spec = {**spec, "t0_us": recording_t0_us(rngs[0], spec)}
    pert = session_generator(spec["rig_session"], "rig_session") if spec["rig_session"] \
        else rngs[1]
    poses, _ = true_extrinsics(pert, rig, spec["perturbation"])
    traj = make_trajectory(rngs[2], spec["environment"], float(spec["duration_s"]),
                           spec["trajectory"])
    t0 = float(spec["t0_us"])
    t1 = t0 + round(spec["duration_s"] * 1e6)
    rates = spec["rates"]
    imus = {}
    rec_rng = np.random.default_rng(np.random.SeedSequence(spec["seed"]).spawn(14)[13])
    host = int(spec["clocks"]["host_offset_us"])
    for name, clock, rng, latency in (
            ("d435i_imu", clocks["d435i"], rngs[8], spec["latency_us"]["d435i_imu"]),
            ("davis_imu", clocks["davis"], rngs[9], spec["latency_us"]["davis"])):
        stamps, t_ref = _sensor_grid(clock, t0, t1, float(rates[f"{name.split('_')[0]}_imu_hz"]),
                                     0.0)
        s = simulate_imu(rng, traj, t_ref, t0, poses[name],
                         float(rates[f"{name.split('_')[0]}_imu_hz"]), spec["imu"])
        t_rec = record_times_ns(rec_rng, s.t_ref_us, host, float(latency),
                                float(spec["latency_us"]["jitter"])) // 1000
        imus[name] = (stamps, s.gyro, t_rec)
    return imus, clocks, (t0, t1)


def synth_imu_pair(imus: dict, record_times: bool = True) -> tuple[Imu, Imu]:
    """The reference and DAVIS ``Imu`` of ``synth_imus``' streams, with or without their
    record times."""
    return tuple(Imu(imus[n][0].astype(np.float64), imus[n][1],
                     imus[n][2].astype(np.float64) if record_times else None)
                 for n in ("d435i_imu", "davis_imu"))


def errors_us(est: dict, true, span: tuple[float, float]) -> dict:
    """A sync.json entry's error against a true clock over the reference span: at its start,
    middle and end (µs, signed), the largest anywhere (µs) and the drift's (ppm)."""
    clock = ClockMap(est["offset_us"], est["drift"])
    t_ref = np.linspace(span[0], span[1], 201)
    t_s = true.to_sensor(t_ref)
    err = clock.offset_us + (1.0 + clock.drift) * t_s - t_ref
    return {"start": float(err[0]), "mid": float(err[100]), "end": float(err[-1]),
            "anywhere": float(np.abs(err).max()), "drift_ppm": (clock.drift - true.drift) * 1e6}


def test_imu_helper_matches_make_arrays(rig) -> None:
    spec = {"id": "t", "seed": 7, "duration_s": 0.5, "render_rate_hz": 50.0, "scale": TINY}
    rec = make_arrays(spec, rig)
    imus, clocks, _ = synth_imus(spec, rig)
    for name in ("d435i_imu", "davis_imu"):
        assert np.array_equal(imus[name][0], rec.imu[name].t)
        assert np.array_equal(imus[name][1], rec.imu[name].samples.gyro)
    assert clocks["davis"] == rec.clocks["davis"]


# Measured over seeds 1-15 (benchmarks/history/sync.md): with the record times the error
# anywhere is at most 87 us at 5 s and 53 us at 10.7 s, the drift within 4.1 / 1.4 ppm; the
# windows alone reach 166 / 138 us at the recordings' ends, 60 / 20 ppm.
@pytest.mark.parametrize("duration_s, max_anywhere_us, max_drift_ppm",
                         [(40.0, 100.0, 2.0), (10.7, 100.0, 3.0), (5.0, 120.0, 8.0)])
def test_davis_over_seeds(rig, duration_s, max_anywhere_us, max_drift_ppm) -> None:
    for seed in SEEDS:
        imus, clocks, span = synth_imus({"id": "t", "seed": seed, "duration_s": duration_s}, rig)
        res = synchronize(*synth_imu_pair(imus), None, None, {})
        assert not [f for f in res.failures if f.clock == "davis"], (seed, res.failures)
        entry = res.doc["clocks"]["davis"]
        assert entry["evidence"]["record_time_route"]["used_for_drift"] is True
        e = errors_us(entry, clocks["davis"], span)
        # At every point of the recording, its ends included (the bound is 0.2 ms).
        assert max(abs(e["start"]), abs(e["end"]), e["anywhere"]) <= max_anywhere_us, (seed, e)
        assert abs(e["drift_ppm"]) <= max_drift_ppm, (seed, e)
        # The stated drift uncertainty is honest: the error lies within 3 of it.
        stated = entry["evidence"]["drift_stderr_ppm"]
        assert abs(e["drift_ppm"]) <= 3.0 * stated, (seed, e, stated)


def test_davis_windows_alone_state_their_uncertainty(rig) -> None:
    # Without record times (a bag whose recorder kept none, or record_time_drift: false) the
    # windows alone pin a 5 s drift only to tens of ppm, and say so.
    for seed in SEEDS:
        imus, clocks, span = synth_imus({"id": "t", "seed": seed, "duration_s": 5.0}, rig)
        for imu_pair, opts in ((synth_imu_pair(imus, record_times=False), {}),
                               (synth_imu_pair(imus), {"record_time_drift": False})):
            res = synchronize(*imu_pair, None, None, opts)
            entry = res.doc["clocks"]["davis"]
            assert "record_time_route" not in entry["evidence"]
            e = errors_us(entry, clocks["davis"], span)
            assert e["anywhere"] <= 200.0, (seed, e)
            assert abs(e["drift_ppm"]) <= 3.0 * entry["evidence"]["drift_stderr_ppm"], (seed, e)


def test_record_times_that_contradict_the_windows_are_left_out(rig) -> None:
    # A latency floor creeping by 300 ppm along the DAVIS IMU's messages: the record times
    # then say a drift the motion contradicts, and the windows decide alone.
    imus, clocks, span = synth_imus({"id": "t", "seed": 2, "duration_s": 5.0}, rig)
    ref, dav = synth_imu_pair(imus)
    creeping = Imu(dav.t, dav.gyro, dav.t_record + 300e-6 * (dav.t - dav.t[0]))
    res = synchronize(ref, creeping, None, None, {})
    alone = synchronize(ref, dav, None, None, {"record_time_drift": False})
    route = res.doc["clocks"]["davis"]["evidence"]["record_time_route"]
    assert route["used_for_drift"] is False and route["sigma_from_windows"] > 5.0
    for key in ("offset_us", "drift"):
        assert res.doc["clocks"]["davis"][key] == alone.doc["clocks"]["davis"][key]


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
        e = errors_us(entry, rec20.clocks[name], span)
        assert e["anywhere"] <= tol, (name, e)
        assert abs(e["drift_ppm"]) <= 3.0 * entry["evidence"]["drift_stderr_ppm"], (name, e)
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
