"""The contrast-threshold event model (numba).

Each pixel remembers the log intensity at its last event (its reference level). Between two
render steps the log intensity is taken to change linearly; every time it moves a threshold
(the pixel's own C_on or C_off, mismatched across pixels) away from the reference, the pixel
fires an event at the interpolated crossing time and the reference moves by that threshold, so
a large change in one step gives several events. A pixel that fired less than the refractory
period ago loses the crossing (its reference still moves). Background-activity noise comes on
top as Poisson events at a per-pixel rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np


@dataclass
class PixelState:
    """Per-pixel state carried across render steps."""

    ref: np.ndarray  # float64 reference log level
    t_last: np.ndarray  # float64 time of the last event (µs, reference clock)
    c_on: np.ndarray
    c_off: np.ndarray


def init_state(rng: np.random.Generator, log_i: np.ndarray, threshold: float, sigma: float
               ) -> PixelState:
    """Mismatched thresholds (N(C, sigma), floored at C/4) and staggered reference levels."""
    n = log_i.size
    c_on = np.maximum(rng.normal(threshold, sigma, n), 0.25 * threshold)
    c_off = np.maximum(rng.normal(threshold, sigma, n), 0.25 * threshold)
    # Start each pixel somewhere inside its dead band so the first events are not synchronous.
    ref = log_i.astype(np.float64) + rng.uniform(-1, 1, n) * 0.5 * np.minimum(c_on, c_off)
    return PixelState(ref, np.full(n, -np.inf), c_on, c_off)


@numba.njit(cache=True, inline="always")
def _pixel(l0, l1, ref, t_last, c_on, c_off, t0, dt, refractory, emit, i, out_t, out_i, out_p, k):
    """Crossings of one pixel in one step; writes them when ``emit``. Returns (k, ref, t_last)."""
    dl = l1 - l0
    while True:
        if l1 - ref >= c_on:
            level = ref + c_on
            pol = 1
            ref = level
        elif ref - l1 >= c_off:
            level = ref - c_off
            pol = 0
            ref = level
        else:
            break
        frac = (level - l0) / dl if dl != 0.0 else 1.0
        if frac < 0.0:
            frac = 0.0
        elif frac > 1.0:
            frac = 1.0
        t = t0 + frac * dt
        if t - t_last >= refractory:
            if emit:
                out_t[k] = t
                out_i[k] = i
                out_p[k] = pol
            k += 1
            t_last = t
    return k, ref, t_last


# Pixels per block of the parallel loops: a block's events are counted, then written from the
# block's offset, so the events come out in pixel order whatever the number of threads.
_BLOCK = 4096


@numba.njit(cache=True, parallel=True)
def step_events(l0, l1, ref, t_last, c_on, c_off, t0, t1, refractory):
    """Events of all pixels between t0 and t1 (µs), sorted by time; updates the state in place.

    Returns (t float64 µs, pixel index int64, polarity uint8).
    """
    n = l0.shape[0]
    dt = t1 - t0
    n_blocks = (n + _BLOCK - 1) // _BLOCK
    dummy_t = np.empty(0)
    dummy_i = np.empty(0, dtype=np.int64)
    dummy_p = np.empty(0, dtype=np.uint8)
    counts = np.zeros(n_blocks + 1, dtype=np.int64)
    for b in numba.prange(n_blocks):
        c = 0
        for i in range(b * _BLOCK, min(n, (b + 1) * _BLOCK)):
            c, _, _ = _pixel(l0[i], l1[i], ref[i], t_last[i], c_on[i], c_off[i], t0, dt,
                             refractory, False, i, dummy_t, dummy_i, dummy_p, c)
        counts[b + 1] = c
    offsets = np.cumsum(counts)
    out_t = np.empty(offsets[-1])
    out_i = np.empty(offsets[-1], dtype=np.int64)
    out_p = np.empty(offsets[-1], dtype=np.uint8)
    for b in numba.prange(n_blocks):
        k = offsets[b]
        for i in range(b * _BLOCK, min(n, (b + 1) * _BLOCK)):
            k, r, tl = _pixel(l0[i], l1[i], ref[i], t_last[i], c_on[i], c_off[i], t0, dt,
                              refractory, True, i, out_t, out_i, out_p, k)
            ref[i] = r
            t_last[i] = tl
    order = np.argsort(out_t, kind="mergesort")
    return out_t[order], out_i[order], out_p[order]


def log_intensity(grey: np.ndarray) -> np.ndarray:
    """The log photocurrent: radiance plus a small dark current, so dim scenes lose contrast.

    In float64: in float32, with the render noise drawn in float32 too, 3 of 6 short
    recordings' EVK4 clocks failed sync's gates where float64 passed all 6, for no cause found
    (benchmarks/history/synth.md)."""
    return np.log(grey + 0.01)


def background_events(rng: np.random.Generator, n_pixels: int, rate_hz: float, t0_us: float,
                      t1_us: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Poisson background activity: (t µs, pixel index, polarity), unsorted."""
    lam = rate_hz * n_pixels * (t1_us - t0_us) * 1e-6
    n = int(rng.poisson(lam)) if lam > 0 else 0
    t = rng.uniform(t0_us, t1_us, n)
    idx = rng.integers(0, n_pixels, n)
    pol = (rng.random(n) < 0.5).astype(np.uint8)
    return t, idx.astype(np.int64), pol
