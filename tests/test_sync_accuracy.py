"""Clock synchronization accuracy on small synthetic recordings made here.

The generator is deliberately simple: head turns about a mostly vertical axis, two IMUs
(rotated against each other, each with its own bias, noise and clock) and event rates that
follow |omega| times a texture seen along the heading, drawn as Poisson events.
"""

from __future__ import annotations

import numpy as np
import pytest

from mmid.sync import ClockMap, EventStream, Imu, synchronize

T0_US = 100_000_000


def _rot(rng: np.random.Generator) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


class Motion:
    """Smooth random head turns (sin^2 rate profiles) plus a slow sway, rad/s."""

    def __init__(self, rng: np.random.Generator, duration_s: float) -> None:
        starts, t = [], 0.2
        while t < duration_s - 0.2:
            starts.append(t)
            t += rng.uniform(0.5, 1.4)
        n = len(starts)
        self.start = np.array(starts)
        self.dur = rng.uniform(0.3, 0.8, n)
        axis = np.stack([0.3 * rng.normal(size=n), np.ones(n), 0.3 * rng.normal(size=n)], 1)
        self.axis = axis / np.linalg.norm(axis, axis=1, keepdims=True)
        self.peak = rng.uniform(0.5, 2.0, n) * rng.choice([-1.0, 1.0], n)
        self.sway = rng.uniform(0.05, 0.15, 3)
        self.sway_f = rng.uniform(0.2, 0.5, 3)
        self.sway_p = rng.uniform(0, 2 * np.pi, 3)

    def omega(self, tau: np.ndarray) -> np.ndarray:
        w = self.sway * np.sin(2 * np.pi * self.sway_f * tau[:, None] + self.sway_p)
        # Each turn touches only its own stretch of the sorted times (a long recording has
        # a hundred turns and millions of times).
        order = np.argsort(tau, kind="stable")
        ts = tau[order]
        for s, d, ax, pk in zip(self.start, self.dur, self.axis, self.peak, strict=True):
            sel = order[np.searchsorted(ts, s, "left"):np.searchsorted(ts, s + d, "left")]
            w[sel] += (pk * np.sin(np.pi * (tau[sel] - s) / d) ** 2)[:, None] * ax
        return w


def make_recording(seed: int, duration_s: float = 20.0, gyro_density: float = 3e-4,
                   davis_k: float = 100_000.0, evk4_k: float = 300_000.0,
                   with_events: bool = True, lazy: bool = False) -> dict:
    """IMUs and event streams of one recording, with its true clocks. With ``lazy`` the
    events are drawn whenever a stream is read (other draws than without it)."""
    rng = np.random.default_rng(seed)
    motion = Motion(rng, duration_s)
    clocks = {name: ClockMap(float(rng.uniform(-5e5, 5e5)), float(rng.uniform(-1e-4, 1e-4)))
              for name in ("davis", "evk4")}

    def imu(rate_hz: float, phase_us: float, rot: np.ndarray, clock: ClockMap | None) -> Imu:
        t_true = T0_US + phase_us + np.arange(0, duration_s * 1e6, 1e6 / rate_hz)
        t_true = t_true + rng.uniform(-20, 20, t_true.size)
        g = motion.omega((t_true - T0_US) / 1e6) @ rot.T
        g += rng.uniform(-0.01, 0.01, 3) + rng.normal(0, gyro_density * np.sqrt(rate_hz), g.shape)
        t = np.rint(t_true) if clock is None else clock.to_sensor(t_true)
        return Imu(np.asarray(t, dtype=np.float64), g)

    ref = imu(200.0, 0.0, np.eye(3), None)
    davis = imu(1000.0, 137.0, _rot(rng), clocks["davis"])
    span = (T0_US, T0_US + duration_s * 1e6)
    if not with_events:
        return {"ref": ref, "davis": davis, "clocks": clocks, "span": span}

    # Event rates along a fine grid: |omega| times the texture in view, plus a background.
    dt = 100.0
    tb = T0_US + np.arange(0, duration_s * 1e6, dt)
    w = motion.omega((tb - T0_US) / 1e6)
    heading = np.cumsum(w[:, 1]) * dt * 1e-6
    speed = np.linalg.norm(w, axis=1)
    # Events come from the edges inside a camera's field of view: the rate is |omega| times
    # the texture integrated over the view. The cameras' views differ in width, so their
    # rates differ by a slowly changing gain (as they do on the rig).
    phi = np.linspace(heading.min() - 1.0, heading.max() + 1.0, 4096)
    f = rng.uniform(0.5, 30.0, 60)
    tex = np.exp(0.7 * np.sin(np.outer(phi, f) + rng.uniform(0, 2 * np.pi, 60)).sum(1)
                 / np.sqrt(30))
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (tex[1:] + tex[:-1]) * np.diff(phi))])

    def events(k: float, fov_rad: float, clock: ClockMap) -> EventStream:
        gain = (np.interp(heading + fov_rad / 2, phi, cum)
                - np.interp(heading - fov_rad / 2, phi, cum)) / fov_rad
        rate = k * speed * gain + 2000.0
        counts = rng.poisson(np.clip(rate, 0, None) * dt * 1e-6)
        if not lazy:
            t_true = np.repeat(tb, counts) + rng.uniform(0, dt, counts.sum())
            return EventStream.from_array(np.sort(clock.to_sensor(t_true)))
        # Drawn a block at a time from fixed seeds, whenever the stream is read: a long
        # recording holds tens of millions of events, which need never sit in memory.
        per = 10_000  # fine-grid bins per block (1 s)
        seeds = rng.integers(0, 2**63, size=-(-tb.size // per))

        def block(j: int) -> np.ndarray:
            r = np.random.default_rng(seeds[j])
            c = counts[j * per:(j + 1) * per]
            t_true = np.repeat(tb[j * per:(j + 1) * per], c) + r.uniform(0, dt, int(c.sum()))
            return clock.to_sensor(np.sort(t_true))

        nonempty = np.flatnonzero(np.add.reduceat(counts, np.arange(0, tb.size, per)))
        span = (float(block(nonempty[0])[0]), float(block(nonempty[-1])[-1]))
        return EventStream(lambda: (block(j) for j in nonempty), span, int(counts.sum()))

    return {"ref": ref, "davis": davis, "davis_events": events(davis_k, 1.1, clocks["davis"]),
            "evk4_events": events(evk4_k, 1.2, clocks["evk4"]), "clocks": clocks,
            "span": span}


def max_error_us(est: ClockMap, true: ClockMap, span_ref: tuple[float, float]) -> float:
    """Largest disagreement of two mappings over the recording (µs, reference clock)."""
    t = true.to_sensor(np.array(span_ref)).astype(np.float64)
    d = (est.offset_us - true.offset_us) + (est.drift - true.drift) * t
    return float(np.abs(d).max())


def mid_error_us(est: ClockMap, true: ClockMap, span_ref: tuple[float, float]) -> float:
    """Offset error in the middle of the recording (µs)."""
    t_mid = 0.5 * (span_ref[0] + span_ref[1])
    t_s = float(true.to_sensor(t_mid))
    return float(est.offset_us + est.drift * t_s - (true.offset_us + true.drift * t_s))


def _clock(doc: dict, name: str) -> ClockMap:
    c = doc["clocks"][name]
    return ClockMap(c["offset_us"], c["drift"])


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
    the length (its precision grows with duration^1.5; benchmarks/results/sync.md). The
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
