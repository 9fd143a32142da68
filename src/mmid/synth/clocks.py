"""Sensor clocks of the synthetic rig.

Every clock maps onto the reference (D435i) clock as ``t_ref = offset_us + (1 + drift) * t``
(docs/ARCHITECTURE.md). The host clock that stamps bag record times is the reference plus a
large epoch-like offset; each message arrives at the host after a latency plus jitter.
"""

from __future__ import annotations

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


def draw_clocks(rng: np.random.Generator, clocks_spec: dict) -> dict[str, Clock]:
    """The d435i (identity), davis and evk4 clocks; values given in the spec win over draws.

    DAVIS and EVK4 are drawn independently, so nothing ties one to the other.
    """
    out = {"d435i": REFERENCE}
    max_off = float(clocks_spec["max_offset_us"])
    max_drift = float(clocks_spec["max_drift_ppm"])
    for name in ("davis", "evk4"):
        off = rng.uniform(-max_off, max_off)
        drift_ppm = rng.uniform(-max_drift, max_drift)
        if clocks_spec.get(f"{name}_offset_us") is not None:
            off = float(clocks_spec[f"{name}_offset_us"])
        if clocks_spec.get(f"{name}_drift_ppm") is not None:
            drift_ppm = float(clocks_spec[f"{name}_drift_ppm"])
        out[name] = Clock(float(np.round(off, 3)), float(drift_ppm) * 1e-6)
    return out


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
