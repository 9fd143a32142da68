"""Sensor clocks of the synthetic rig.

Every clock maps onto the reference (D435i) clock as ``t_ref = offset_us + (1 + drift) * t``
(docs/ARCHITECTURE.md). The host clock that stamps bag record times is the reference plus a
large epoch-like offset; each message arrives at the host after a latency plus jitter.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Clock:
    """A sensor clock: ``t_ref = offset_us + (1 + drift) * t_sensor`` (µs)."""

    offset_us: float
    drift: float

    def to_ref(self, t_sensor: np.ndarray | float) -> np.ndarray:
        return self.offset_us + (1.0 + self.drift) * np.asarray(t_sensor, dtype=np.float64)

    def to_sensor(self, t_ref: np.ndarray | float) -> np.ndarray:
        return (np.asarray(t_ref, dtype=np.float64) - self.offset_us) / (1.0 + self.drift)

    def to_sensor_us(self, t_ref: np.ndarray | float) -> np.ndarray:
        """Sensor-clock stamps as the driver writes them: int64 µs."""
        return np.rint(self.to_sensor(t_ref)).astype(np.int64)


REFERENCE = Clock(0.0, 0.0)


def draw_clocks(rng: np.random.Generator, clocks_spec: dict,
                session_rng: np.random.Generator | None = None) -> dict[str, Clock]:
    """The d435i (identity), davis and evk4 clocks; values given in the spec win over draws.

    DAVIS and EVK4 are drawn independently, so nothing ties one to the other. With
    ``session_rng`` (the rig session's generator, the same for every recording of the
    session) each drift is the session's, plus a wander of ``session_drift_wander_ppm``
    (Gaussian, from ``rng``) for the crystal's temperature between recordings: one set of
    crystals drifts alike all session, while the offsets stay the recording's own (the
    drivers restart between bags).
    """
    out = {"d435i": REFERENCE}
    max_off = float(clocks_spec["max_offset_us"])
    max_drift = float(clocks_spec["max_drift_ppm"])
    wander = float(clocks_spec.get("session_drift_wander_ppm", 0.0))
    for name in ("davis", "evk4"):
        off = rng.uniform(-max_off, max_off)
        drift_ppm = rng.uniform(-max_drift, max_drift)
        if session_rng is not None:
            # from session_rng, the recording's own draw from rng made all the same, so its
            # offsets stay as they were without a session
            drift_ppm = session_rng.uniform(-max_drift, max_drift)
        if clocks_spec.get(f"{name}_offset_us") is not None:
            off = float(clocks_spec[f"{name}_offset_us"])
        if clocks_spec.get(f"{name}_drift_ppm") is not None:
            drift_ppm = float(clocks_spec[f"{name}_drift_ppm"])
        out[name] = Clock(float(np.round(off, 3)), float(drift_ppm) * 1e-6)
    if session_rng is not None and wander > 0:
        for name in ("davis", "evk4"):
            if clocks_spec.get(f"{name}_drift_ppm") is None:
                c = out[name]
                out[name] = Clock(c.offset_us, c.drift + float(rng.normal(0.0, wander)) * 1e-6)
    return out


def session_generator(session: str, what: str) -> np.random.Generator:
    """The generator a rig session's recordings share for ``what`` (``rig_session`` for the
    extrinsics, ``rig_session_clocks`` for the drifts): seeded from the session's name."""
    digest = hashlib.sha256(f"{what}:{session}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def recording_clocks(rng: np.random.Generator, spec: dict) -> dict[str, Clock]:
    """A resolved spec's true clocks (``rng``: the recording's clock generator): its own,
    their drift its rig session's where the spec names one; with ``session_clock:
    continuous`` the session's offsets too (the drivers ran through the session, so one clock
    each, no wander)."""
    session = spec.get("rig_session")
    if not session:
        return draw_clocks(rng, spec["clocks"])
    shared = session_generator(session, "rig_session_clocks")
    if spec["clocks"]["session_clock"] == "continuous":
        return draw_clocks(shared, spec["clocks"])
    return draw_clocks(rng, spec["clocks"], shared)


def recording_t0_us(rng: np.random.Generator, spec: dict) -> int:
    """The reference time of a recording's start: the spec's ``t0_us``, or in a continuous
    rig session (``session_clock: continuous``) that plus where the recording falls in the
    session, drawn from ``rng`` (the clock generator, after ``recording_clocks``) over
    ``session_span_s``. Each recording's start is drawn on its own, so two may overlap in time:
    their scenes are independent, and it is the one clock they share that is tested."""
    t0 = int(spec["t0_us"])
    if spec.get("rig_session") and spec["clocks"]["session_clock"] == "continuous":
        t0 += int(round(rng.uniform(0.0, float(spec["clocks"]["session_span_s"])) * 1e6))
    return t0


def record_times_ns(rng: np.random.Generator, t_ready_ref_us: np.ndarray, host_offset_us: int,
                    latency_us: float, jitter_us: float) -> np.ndarray:
    """Bag record times (host clock, ns) of messages ready at ``t_ready_ref_us``.

    Transport adds a fixed latency and a one-sided (exponential) jitter, so a message is never
    recorded before it exists; one topic is a FIFO, so its messages keep their order (a late
    message holds up the next). The host clock runs ``host_offset_us`` ahead of the reference.
    """
    t = np.asarray(t_ready_ref_us, dtype=np.float64)
    delay = latency_us + rng.exponential(jitter_us, size=t.shape) if jitter_us > 0 else latency_us
    arrival = np.maximum.accumulate(np.rint(t + delay).astype(np.int64)) if t.size else t.astype(np.int64)
    return (arrival + np.int64(host_offset_us)) * 1000
