"""Ingested recordings with known clocks, for the sync accuracy tests."""

from __future__ import annotations

import numpy as np

from mmid.sync import ClockMap, EventStream, Imu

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

