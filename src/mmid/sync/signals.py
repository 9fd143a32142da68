"""Signals on uniform grids: resampled gyro norms and binned event counts, smoothed and
high-passed the same way for both sides of a correlation."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from mmid.errors import SyncInputError
from mmid.formats.clock_mapping import ClockMap
from mmid.sync.inputs import EventStream


@dataclass(frozen=True)
class Series:
    """A signal on a uniform grid: sample ``k`` is at ``t0 + k * step`` (µs, its own clock).

    ``values`` is 0 wherever ``valid`` is False, so sums over masked products need no branch.
    """

    values: np.ndarray
    valid: np.ndarray
    t0: float
    step: float

    @property
    def times(self) -> np.ndarray:
        return self.t0 + self.step * np.arange(self.values.size)


def grid(t_min: float, t_max: float, step: float, phase: float = 0.0) -> tuple[float, int]:
    """First time ``>= t_min`` congruent to ``phase`` modulo ``step``, and how many samples
    of spacing ``step`` fit up to ``t_max``."""
    t0 = phase + step * np.ceil((t_min - phase) / step)
    n = int(np.floor((t_max - t0) / step)) + 1
    return float(t0), max(n, 0)


def resample(t: np.ndarray, v: np.ndarray, t0: float, step: float, n: int,
             max_gap_us: float) -> Series:
    """Linear interpolation of samples ``(t, v)`` onto a grid; a grid point is invalid outside
    the samples' span or inside a gap wider than ``max_gap_us``."""
    t = np.asarray(t, dtype=np.float64)
    g = t0 + step * np.arange(n)
    values = np.interp(g, t, v)
    right = np.searchsorted(t, g, side="right")
    left = right - 1
    exact = (left >= 0) & (t[np.maximum(left, 0)] == g)
    gap = t[np.minimum(right, t.size - 1)] - t[np.maximum(left, 0)]
    valid = (g >= t[0]) & (g <= t[-1]) & (exact | (gap <= max_gap_us))
    return Series(np.where(valid, values, 0.0), valid, t0, step)


def smooth(s: Series, sigma_us: float) -> Series:
    """Zero-phase Gaussian smoothing that respects the mask (normalized convolution), so
    it lowers the noise of both signals without moving the correlation peak."""
    if sigma_us <= 0:
        return s
    from scipy.ndimage import gaussian_filter1d

    sig = sigma_us / s.step
    m = s.valid.astype(np.float64)
    num = gaussian_filter1d(s.values * m, sig, mode="constant")
    den = gaussian_filter1d(m, sig, mode="constant")
    with np.errstate(invalid="ignore", divide="ignore"):
        v = np.where(s.valid & (den > 1e-6), num / den, 0.0)
    return Series(v, s.valid, s.t0, s.step)


def highpass(s: Series, sigma_us: float, transform: str = "none") -> Series:
    """The signal (or its log) minus its Gaussian-smoothed self: keeps what changes faster
    than ``sigma_us``. A slow gain that differs between two cameras (each sees its own part
    of the scene) then no longer drags the correlation peak."""
    v = s.values
    if transform == "sqrt":
        v = np.sqrt(np.maximum(v, 0.0))
    elif transform == "log":
        # The floor keeps rest (a gyro norm of noise, a few background events) from
        # dominating the log.
        floor = max(float(np.median(v[s.valid])) * 0.05, 1e-9) if s.valid.any() else 1e-9
        v = np.where(s.valid, np.log(np.maximum(v, floor)), 0.0)
    out = Series(v, s.valid, s.t0, s.step)
    if sigma_us > 0:
        slow = smooth(out, sigma_us)
        v = np.where(s.valid, out.values - slow.values, 0.0)
        out = Series(v, s.valid, s.t0, s.step)
    return out


def gyro_series(t: np.ndarray, gyro: np.ndarray, t0: float, step: float, n: int,
                max_gap_us: float, sigma_us: float,
                mean_span: tuple[float, float] | None = None) -> Series:
    """|omega| on a grid: each axis resampled and smoothed, its mean removed, then the norm.

    Removing the mean (over ``mean_span``, the time both IMUs cover, when given) takes out
    the gyro bias; and because a mean, unlike a median, commutes with the unknown rotation
    between the two IMUs, both norms stay comparable. Smoothing the axes before the norm
    keeps the noise from lifting the norm near rest differently for the two sensors.
    """
    axes = [smooth(resample(t, gyro[:, i], t0, step, n, max_gap_us), sigma_us) for i in range(3)]
    valid = axes[0].valid
    times = t0 + step * np.arange(n)
    sel = valid if mean_span is None else valid & (times >= mean_span[0]) & (times <= mean_span[1])
    if not sel.any():
        sel = valid
    comps = [ax.values - (ax.values[sel].mean() if sel.any() else 0.0) for ax in axes]
    norm = np.sqrt(sum(c * c for c in comps))
    return Series(np.where(valid, norm, 0.0), valid, t0, step)


def bin_events(chunks: Iterable[np.ndarray], t0: float, step: float, n: int, span: tuple[float, float],
               clock: ClockMap | None = None) -> Series:
    """Event counts in bins of width ``step`` centred on the grid ``t0 + k * step``.

    ``chunks`` yields arrays of timestamps, each sorted; with ``clock`` they are first mapped
    to the reference clock (float64, unrounded). Bins inside ``span`` (the stream's first and
    last event, in the grid's clock) are valid, with zero counts meaning no events.
    """
    counts = np.zeros(n, dtype=np.float64)
    lo = t0 - step / 2.0
    for c, t in enumerate(chunks):
        tf = np.asarray(t, dtype=np.float64)
        if tf.size == 0:
            continue
        if clock is not None:
            tf = clock.offset_us + (1.0 + clock.drift) * tf
        if not np.all(tf[1:] >= tf[:-1]):
            raise SyncInputError(f"event chunk {c}: timestamps are not sorted")
        # Sorted times: a bin's count is the difference of two positions, which is several
        # times faster than binning every event (tens of millions per EVK4 recording).
        j0 = max(int(np.floor((tf[0] - lo) / step)), 0)
        j1 = min(int(np.floor((tf[-1] - lo) / step)) + 1, n)
        if j1 > j0:
            pos = np.searchsorted(tf, lo + step * np.arange(j0, j1 + 1), side="left")
            counts[j0:j1] += np.diff(pos)
    centres = t0 + step * np.arange(n)
    valid = (centres - step / 2.0 >= span[0]) & (centres + step / 2.0 <= span[1])
    return Series(np.where(valid, counts, 0.0), valid, t0, step)


def event_counts(stream: EventStream, step: float, clock: ClockMap | None = None) -> Series:
    """A stream's event counts on a grid of ``step`` over its span, in its own clock or,
    with ``clock``, the reference clock."""
    lo, hi = stream.span
    if clock is not None:
        lo, hi = (float(clock.offset_us + (1.0 + clock.drift) * v) for v in (lo, hi))
    g0, n = grid(lo, hi, step)
    return bin_events(stream.chunks(), g0, step, n, (lo, hi), clock)


def light_changes(counts: Series, short_us: float, long_us: float, ratio: float, pad_us: float
                  ) -> list[tuple[float, float]]:
    """Where the whole scene fired at once: a lamp switched on or off. The rate over
    ``short_us`` (Gaussian) jumps to more than ``ratio`` times the rate over ``long_us``, and
    by more than six Poisson deviations; motion cannot do that, a head's acceleration spreads
    its rise over tens of milliseconds (on the synthetic rows, motion reaches 1.8x, a switch
    18-21x). Each stretch is widened by ``pad_us`` on both sides. Returns the stretches
    (start, end) in the series' clock."""
    short, long = smooth(counts, short_us), smooth(counts, long_us)
    bins = max(2.0 * np.sqrt(np.pi) * short_us / counts.step, 1.0)  # the short window, in bins
    excess = (short.values - long.values) * bins
    hot = (counts.valid & (short.values > ratio * long.values)
           & (excess > 6.0 * np.sqrt(np.maximum(long.values * bins, 1.0))))
    if not hot.any():
        return []
    t = counts.times
    edges = np.flatnonzero(np.diff(np.concatenate([[0], hot.astype(np.int8), [0]])))
    out: list[tuple[float, float]] = []
    for a, b in zip(edges[0::2], edges[1::2], strict=True):
        lo, hi = float(t[a]) - pad_us, float(t[b - 1]) + pad_us
        if out and lo <= out[-1][1]:
            out[-1] = (out[-1][0], hi)
        else:
            out.append((lo, hi))
    return out


def without(s: Series, stretches: list[tuple[float, float]]) -> Series:
    """``s`` with the samples inside ``stretches`` (its clock) no longer valid."""
    if not stretches:
        return s
    t = s.times
    keep = np.ones(t.size, dtype=bool)
    for lo, hi in stretches:
        keep &= (t < lo) | (t > hi)
    return Series(np.where(keep, s.values, 0.0), s.valid & keep, s.t0, s.step)


def per_stretch_gain(s: Series, cuts: list[tuple[float, float]]) -> Series:
    """``s`` divided, between consecutive ``cuts``, by its mean there: a gain that changes at
    the cuts (the room's light level between two switches) no longer shows. Without cuts,
    ``s`` as it is."""
    if not cuts:
        return s
    t = s.times
    v = s.values.copy()
    bounds = [-np.inf] + [c for cut in cuts for c in cut] + [np.inf]
    for lo, hi in zip(bounds[0::2], bounds[1::2], strict=True):
        sel = s.valid & (t > lo) & (t < hi)
        if sel.any():
            mean = float(v[sel].mean())
            v[sel] = v[sel] / mean if mean > 0 else 0.0
    return Series(np.where(s.valid, v, 0.0), s.valid, s.t0, s.step)
