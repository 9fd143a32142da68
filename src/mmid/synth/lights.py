"""Indoor light over time: mains flicker and lights switched on or off mid-recording.

The room's lamps run on the mains: their output ripples at twice its frequency (100 Hz from
50 Hz mains, 120 Hz from 60 Hz), by ``flicker`` of its mean (0 for DC-driven LEDs, some tenths
for fluorescent tubes and cheap LED drivers). At each time in ``switch_s`` the lamps go off
(to ``off_level`` of their light: what comes in through windows and doors) or back on, over
``ramp_ms``. The level multiplies every surface's radiance alike; the event cameras see it
as it is at each instant (so 100 Hz flicker fires events all over the scene), the frame
cameras as its mean over their exposure. The D435i's depth (its own infrared projector) does
not see it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Samples per flicker period when the event simulation follows the light between renders, and
# the step through a switch's ramp: fine enough that the linear interpolation between two
# samples is within a few percent of the log intensity's curve.
SAMPLES_PER_PERIOD = 16
RAMP_SAMPLES = 8


@dataclass(frozen=True)
class Lights:
    flicker_hz: float  # 2 x mains; 0 when the amplitude is 0
    amplitude: float
    phase: float  # rad, of the ripple at tau = 0
    switch_s: tuple[float, ...]  # s since the start; the lamps start on
    off_level: float
    ramp_s: float

    @property
    def steady(self) -> bool:
        return self.amplitude == 0 and not self.switch_s

    def level(self, tau: np.ndarray | float) -> np.ndarray:
        """The light's factor on every radiance at ``tau`` (s); 1 = the lamps on, no ripple."""
        tau = np.asarray(tau, dtype=np.float64)
        on = np.ones_like(tau)
        for k, ts in enumerate(self.switch_s):
            # each switch toggles (off, on, off, ...): a smooth step over the ramp
            u = np.clip((tau - ts) / max(self.ramp_s, 1e-9), 0.0, 1.0)
            on = on + (-1.0) ** (k + 1) * (u * u * (3 - 2 * u))
        on = np.clip(on, 0.0, 1.0)
        lamps = 1.0 + self.amplitude * np.cos(2 * np.pi * self.flicker_hz * tau + self.phase)
        return self.off_level + (1 - self.off_level) * on * lamps

    def exposure_mean(self, tau: float, exposure_s: float) -> float:
        """The level's mean over an exposure ending at ``tau``."""
        n = max(8, int(np.ceil(exposure_s * max(self.flicker_hz, 1.0) * SAMPLES_PER_PERIOD)))
        t = tau - exposure_s + (np.arange(n) + 0.5) * (exposure_s / n)
        return float(self.level(t).mean())

    def substeps(self, tau0: float, tau1: float) -> int:
        """How many steps the event simulation takes from ``tau0`` to ``tau1`` to follow the
        light (1 where it is steady)."""
        n = 1
        if self.amplitude > 0:
            n = max(n, int(np.ceil((tau1 - tau0) * self.flicker_hz * SAMPLES_PER_PERIOD)))
        for ts in self.switch_s:
            if ts + self.ramp_s > tau0 and ts < tau1:
                n = max(n, int(np.ceil((tau1 - tau0) / self.ramp_s * RAMP_SAMPLES)))
        return n

    def to_dict(self) -> dict:
        return {"flicker_hz": self.flicker_hz, "amplitude": self.amplitude,
                "phase_rad": self.phase, "switch_s": list(self.switch_s),
                "off_level": self.off_level, "ramp_ms": self.ramp_s * 1e3}


def make_lights(rng: np.random.Generator, spec: dict) -> Lights:
    """The recording's lights from ``spec["lights"]``; the ripple's phase drawn from ``rng``."""
    amp = float(spec["flicker"])
    return Lights(flicker_hz=2.0 * float(spec["mains_hz"]) if amp > 0 else 0.0,
                  amplitude=amp, phase=float(rng.uniform(0, 2 * np.pi)),
                  switch_s=tuple(sorted(float(t) for t in spec["switch_s"])),
                  off_level=float(spec["off_level"]), ramp_s=float(spec["ramp_ms"]) * 1e-3)
