"""Clock synchronization: every sensor clock mapped onto the reference clock (the D435i's).

A mapping is ``t_ref = offset_us + (1 + drift) * t_sensor`` (docs/ARCHITECTURE.md). The DAVIS
clock is found by cross-correlating the gyro rate norms of the two IMUs (the norm does not
depend on the unknown rotation between them), the EVK4 clock (no IMU) by correlating its event
rate with the DAVIS event rate, checked against a second route through the gyro norm.

Each correlation is global first (the offset, over a plausible lag range), then repeated in
short windows along the recording whose offsets a robust line turns into offset and drift.
Every mapping carries its evidence (peak height, sharpness, width, ratio to the second peak,
window spread, residual, standard errors); weak evidence raises SyncError unless the sequence
sheet gives a manual offset. Event rates are compared as log rates with their slow part
removed, since the two cameras see different parts of the scene and so differ by a slowly
changing gain.

A mapping is refused rather than bent into shape when the windows say it is wrong: a fitted
drift beyond ``max_drift_ppm`` by more than twice its standard error (no crystal clock drifts
so far; a locked-on wrong feature or a warped stream does), fewer than
``min_window_fraction`` of the windows agreeing (a clock jump part way through), or a stated
uncertainty at the ends of the recording above ``max_error_stderr_us``. A drift the windows
pin poorly (short recordings) is shrunk towards 0 by a Gaussian prior (``drift_prior_ppm``)
and its evidence states the posterior: ``drift_stderr_ppm`` (after the prior; the raw fit is
``drift_fit_ppm`` +/- ``drift_fit_stderr_ppm``), ``drift_from`` (windows, prior, or both) and
``error_anywhere_stderr_us`` (1 sigma at the ends of the recording).

The EVK4's gyro route gives no offset of its own, only a check on the lobe: an event rate
trails the motion that causes it by a few ms (after the motion reverses, a pixel must change
by one to two contrast thresholds before it fires again; the synthetic recordings show 4 ms
at threshold 0.3 and 1.6 ms at 0.1, whatever the render rate), which the event-rate route,
where both cameras share the effect, does not see. That lag is steady along a recording, so
the gyro route's windows do measure the drift: the EVK4's drift joins them with the
event-rate route's (``join_drift``; that route's drift inherits the DAVIS drift's error), and
``drift_fit_ppm`` is then the joint drift before the prior (``drift_windows_ppm``: the
event-rate route alone; ``gyro_drift_route``: the other; ``drift_routes_sigma``: how far
apart they are).
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from mmid.errors import SyncError
from mmid.formats import arrow
from mmid.formats.files import atomic_path, dumps_json, read_json
from mmid.progress import Progress

log = logging.getLogger(__name__)

CLOCKS = ("d435i", "davis", "evk4")
REFERENCE = "d435i"

# The defaults of the config section "sync"; workflow/schemas/config/sync.schema.yaml mirrors
# them (a test keeps the two equal).
DEFAULT_OPTIONS: dict = {
    "rate_hz": 1000.0,
    "gyro_smooth_ms": 10.0,
    "max_imu_gap_ms": 20.0,
    "lag_range_s": 1.0,
    "lag_center": "zero",
    "min_overlap": 0.5,
    "window_s": 0.5,
    "window_search_ms": 20.0,
    "min_windows": 4,
    "min_window_fraction": 0.75,
    "min_motion_rad_s": 0.1,
    "min_gyro_peak": 0.7,
    "min_window_peak": 0.5,
    "min_peak_ratio": 1.1,
    "max_peak_width_ms": 1000.0,
    "max_residual_us": 10000.0,
    "max_offset_stderr_us": 1000.0,
    "max_drift_ppm": 200.0,
    "max_error_stderr_us": 2000.0,
    "drift_prior_ppm": 100.0,
    "event_bin_us": 1000,
    "event_smooth_ms": 5.0,
    "event_highpass_ms": 100.0,
    "event_transform": "log",
    "min_event_peak": 0.5,
    "min_event_window_peak": 0.3,
    "min_gyro_event_peak": 0.3,
    "max_loop_closure_us": 30000.0,
}


@dataclass(frozen=True)
class ClockMap:
    """``t_ref = offset_us + (1 + drift) * t_sensor``, times in int64 microseconds."""

    offset_us: float
    drift: float

    @classmethod
    def identity(cls) -> ClockMap:
        return cls(0.0, 0.0)

    def to_ref(self, t: np.ndarray | int) -> np.ndarray:
        """Sensor-clock times to the reference clock (float64 math, rounded to int64)."""
        t = np.asarray(t, dtype=np.float64)
        return np.rint(self.offset_us + (1.0 + self.drift) * t).astype(np.int64)

    def to_sensor(self, t_ref: np.ndarray | int) -> np.ndarray:
        """Reference-clock times to this sensor's clock: the inverse of ``to_ref``."""
        t_ref = np.asarray(t_ref, dtype=np.float64)
        return np.rint((t_ref - self.offset_us) / (1.0 + self.drift)).astype(np.int64)


def load_sync(path: str | Path) -> dict[str, ClockMap]:
    """The clock mappings of a recording's ``sync.json``: clock name -> ClockMap."""
    path = Path(path)
    try:
        doc = read_json(path)
    except (OSError, ValueError) as exc:
        raise SyncError(f"{path}: cannot read the sync file: {exc}") from exc
    clocks = doc.get("clocks") if isinstance(doc, dict) else None
    if not isinstance(clocks, dict) or REFERENCE not in clocks:
        raise SyncError(f"{path}: no 'clocks' mapping with the reference clock {REFERENCE!r}")
    out: dict[str, ClockMap] = {}
    for name, entry in clocks.items():
        try:
            out[name] = ClockMap(float(entry["offset_us"]), float(entry["drift"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise SyncError(f"{path}: clocks.{name}: needs numeric offset_us and drift "
                            f"({exc!r})") from exc
    return out


def _frame_times(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """(index, t) of a frame stream's parquet, checked to be in time order."""
    try:
        table = arrow.read_parquet(path, columns=["index", "t"])
    except (OSError, ValueError, KeyError) as exc:
        raise SyncError(f"{path}: cannot read columns index, t: {exc}") from exc
    index = arrow.to_numpy(table.column("index")).astype(np.int64)
    t = arrow.to_numpy(table.column("t")).astype(np.int64)
    back = np.flatnonzero(np.diff(t) < 0)
    if back.size:
        r = int(back[0]) + 1
        raise SyncError(f"{path}: row {r}: timestamp {t[r]} goes back in time "
                        f"(previous row {t[r - 1]})")
    return index, t


def nearest_frames(t_query: np.ndarray, t_frames: np.ndarray, max_dt: float) -> np.ndarray:
    """Position of the frame nearest in time to each query time, -1 if none within ``max_dt``.

    ``t_frames`` must be sorted. Ties go to the earlier frame.
    """
    t_query = np.asarray(t_query, dtype=np.int64)
    out = np.full(t_query.shape, -1, dtype=np.int64)
    if t_frames.size == 0:
        return out
    right = np.clip(np.searchsorted(t_frames, t_query, side="left"), 0, t_frames.size - 1)
    left = np.clip(right - 1, 0, t_frames.size - 1)
    d_left = np.abs(t_query - t_frames[left])
    d_right = np.abs(t_frames[right] - t_query)
    best = np.where(d_left <= d_right, left, right)
    d_best = np.minimum(d_left, d_right)
    ok = d_best <= max_dt
    out[ok] = best[ok]
    return out


def sample_times(ingest_dir: Path, clocks: dict[str, ClockMap],
                 cameras: list[str]) -> dict[str, np.ndarray]:
    """The samples of a recording: one per D435i depth frame, the definition later stages share.

    Keys: ``sample`` (0..N-1), ``depth_frame`` (row of frames/d435i_depth.npy), ``t_ref`` (the
    depth header stamp mapped to the reference clock), ``t_{cam}`` for each camera in
    ``cameras`` (``t_ref`` in that camera's clock) and ``rgb_frame`` (row of the d435i_color
    frame nearest in time, -1 if none lies within half a colour frame period). Samples whose
    event window lies outside a camera's events are kept: render handles empty windows.
    """
    ingest_dir = Path(ingest_dir)
    frames = ingest_dir / "frames"
    depth_index, depth_t = _frame_times(frames / "d435i_depth.parquet")
    ref = clocks.get(REFERENCE, ClockMap.identity())
    t_ref = ref.to_ref(depth_t)
    out: dict[str, np.ndarray] = {
        "sample": np.arange(t_ref.size, dtype=np.int64),
        "depth_frame": depth_index,
        "t_ref": t_ref,
    }
    for cam in cameras:
        if cam not in clocks:
            raise SyncError(f"{ingest_dir}: no clock mapping for camera {cam!r} "
                            f"(have {', '.join(sorted(clocks))})")
        out[f"t_{cam}"] = clocks[cam].to_sensor(t_ref)
    color_path = frames / "d435i_color.parquet"
    if color_path.exists():
        color_index, color_t = _frame_times(color_path)
        color_ref = ref.to_ref(color_t)
        period = float(np.median(np.diff(color_ref))) if color_ref.size > 1 else 0.0
        pos = nearest_frames(t_ref, color_ref, period / 2.0)
        out["rgb_frame"] = np.where(pos >= 0, color_index[np.maximum(pos, 0)], -1)
    else:
        out["rgb_frame"] = np.full(t_ref.size, -1, dtype=np.int64)
    return out


# --------------------------------------------------------------------------------------------
# Signals on uniform grids
# --------------------------------------------------------------------------------------------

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
            raise SyncError(f"event chunk {c}: timestamps are not sorted")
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


# --------------------------------------------------------------------------------------------
# Normalized cross-correlation
# --------------------------------------------------------------------------------------------

def _cross(f: np.ndarray, g: np.ndarray, lags: np.ndarray) -> np.ndarray:
    """sum_k f[k] g[k - L] for each L in ``lags`` (FFT convolution with the reversed g)."""
    size = f.size + g.size - 1
    nfft = 1 << max(int(size - 1).bit_length(), 1)
    full = np.fft.irfft(np.fft.rfft(f, nfft) * np.fft.rfft(g[::-1], nfft), nfft)[:size]
    idx = lags + g.size - 1
    ok = (idx >= 0) & (idx < full.size)
    out = np.zeros(lags.size)
    out[ok] = full[idx[ok]]
    return out


def _ncc_from_sums(n, sa, sb, sab, saa, sbb, min_overlap):
    with np.errstate(invalid="ignore", divide="ignore"):
        cov = n * sab - sa * sb
        var = (n * saa - sa * sa) * (n * sbb - sb * sb)
        r = cov / np.sqrt(np.maximum(var, 0.0))
    return np.where((n >= min_overlap) & (var > 0), r, np.nan)


def _standardized(s: Series) -> np.ndarray:
    v = s.values[s.valid]
    if v.size == 0:
        return np.zeros_like(s.values)
    sd = float(v.std())
    return (s.values - float(v.mean())) / (sd if sd > 0 else 1.0)


def ncc_lags(a: Series, b: Series, lags: np.ndarray, min_overlap: int) -> np.ndarray:
    """Normalized cross-correlation of ``a[k]`` with ``b[k - L]`` over the samples valid in
    both, for each integer lag L (NaN where fewer than ``min_overlap`` samples overlap).

    Pairing ``a[k]`` with ``b[k - L]`` means the offset ``t_a - t_b = a.t0 - b.t0 + L*step``.
    """
    ma, mb = a.valid.astype(np.float64), b.valid.astype(np.float64)
    # Centre and scale first: the sums then stay well conditioned in the FFT.
    va = _standardized(a) * ma
    vb = _standardized(b) * mb
    n = np.rint(_cross(ma, mb, lags))
    return _ncc_from_sums(n, _cross(va, mb, lags), _cross(ma, vb, lags), _cross(va, vb, lags),
                          _cross(va * va, mb, lags), _cross(ma, vb * vb, lags), min_overlap)


def ncc_window(a: Series, b: Series, k0: int, k1: int, lags: np.ndarray,
               min_overlap: int) -> np.ndarray:
    """``ncc_lags`` restricted to the samples ``a[k0:k1]`` (computed directly, for short
    windows and few lags)."""
    k = np.arange(k0, k1)
    j = k[None, :] - lags[:, None]
    inb = (j >= 0) & (j < b.values.size)
    jc = np.clip(j, 0, b.values.size - 1)
    m = a.valid[k][None, :] & inb & b.valid[jc]
    x = np.broadcast_to(a.values[k][None, :], m.shape)
    y = b.values[jc]
    xm, ym = np.where(m, x, 0.0), np.where(m, y, 0.0)
    n = m.sum(axis=1).astype(np.float64)
    return _ncc_from_sums(n, xm.sum(1), ym.sum(1), (xm * ym).sum(1), (xm * xm).sum(1),
                          (ym * ym).sum(1), min_overlap)


# --------------------------------------------------------------------------------------------
# Peaks, windows and the drift fit
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Peak:
    """The main peak of a correlation curve over offsets ``offsets_us``."""

    offset_us: float  # sub-sample refined
    height: float
    sharpness_per_ms2: float  # -curvature / height at the peak
    width_us: float  # full width at half maximum of the main lobe
    second: float  # highest local maximum outside the main lobe (or at the range's ends)
    second_offset_us: float
    ratio: float  # height / second
    at_edge: bool


def parabolic(y0: float, y1: float, y2: float) -> tuple[float, float, float]:
    """Vertex of the parabola through (-1, y0), (0, y1), (1, y2): (shift, height, y'')."""
    d2 = y0 - 2.0 * y1 + y2
    if not d2 < 0:
        return 0.0, y1, d2
    shift = float(np.clip(0.5 * (y0 - y2) / d2, -0.5, 0.5))
    return shift, y1 - 0.25 * (y0 - y2) * shift, d2


def find_peak(offsets_us: np.ndarray, r: np.ndarray) -> Peak | None:
    """Locate and describe the highest peak of ``r`` (NaN = no overlap); None if all NaN."""
    if not np.isfinite(r).any():
        return None
    step = float(offsets_us[1] - offsets_us[0]) if offsets_us.size > 1 else 1.0
    rr = np.where(np.isfinite(r), r, -np.inf)
    i = int(np.argmax(rr))
    n = r.size
    at_edge = i == 0 or i == n - 1 or not np.isfinite(r[i - 1]) or not np.isfinite(r[i + 1])
    if at_edge:
        shift, height, d2 = 0.0, float(r[i]), 0.0
    else:
        shift, height, d2 = parabolic(float(r[i - 1]), float(r[i]), float(r[i + 1]))
    half = height / 2.0
    lo = i
    while lo > 0 and rr[lo - 1] > half:
        lo -= 1
    hi = i
    while hi < n - 1 and rr[hi + 1] > half:
        hi += 1
    width = (hi - lo + 1) * step
    # The main lobe reaches twice the half-width either side; a second peak is a local
    # maximum beyond it (the curve still rising at the end of the range counts as one).
    excl = max(hi - i, i - lo, 1) * 2
    cand = np.zeros(n, dtype=bool)
    cand[1:-1] = (rr[1:-1] >= rr[:-2]) & (rr[1:-1] >= rr[2:])
    cand[0], cand[-1] = rr[0] >= rr[min(1, n - 1)], rr[-1] >= rr[max(n - 2, 0)]
    cand &= np.isfinite(r) & (np.abs(np.arange(n) - i) > excl)
    if cand.any():
        j = int(np.flatnonzero(cand)[np.argmax(rr[cand])])
        second, second_off = float(r[j]), float(offsets_us[j])
    else:
        second, second_off = 0.0, float(offsets_us[i])
    ratio = height / max(second, 1e-3)
    sharp = -d2 / (step / 1000.0) ** 2 / height if height > 0 else 0.0
    return Peak(float(offsets_us[i] + shift * step), float(height), float(sharp), float(width),
                second, second_off, float(min(ratio, 1e3)), bool(at_edge))


@dataclass(frozen=True)
class LineFit:
    """``offset(t_s) = c0 + slope * (t_s - t_mid)``, from per-window offsets."""

    t_mid: float
    c0: float
    slope: float
    slope_stderr: float
    residual_us: float  # robust std of the residuals (1.4826 MAD)
    inliers: np.ndarray

    def clock(self) -> ClockMap:
        # t_ref - t_s = c0 + s (t_s - t_mid)  =>  t_ref = (c0 - s t_mid) + (1 + s) t_s
        return ClockMap(self.c0 - self.slope * self.t_mid, self.slope)


def huber_line(x: np.ndarray, y: np.ndarray, w0: np.ndarray | None = None, k: float = 1.345,
               iters: int = 50, floor: float = 1.0) -> LineFit:
    """Robust straight line by iteratively reweighted least squares with Huber weights.

    ``w0`` are prior weights (the windows' precision); residuals are judged in units of
    precision, so a window that says little neither pulls the line nor counts as an outlier.
    """
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    w0 = np.ones_like(x) if w0 is None else np.asarray(w0, dtype=np.float64)
    w0 = w0 / w0.max() if w0.max() > 0 else np.ones_like(x)
    sw0 = np.sqrt(w0)
    t_mid = float(np.average(x, weights=w0))
    xc = x - t_mid
    w = w0.copy()
    scale = 1.0
    coef = np.array([float(np.median(y)), 0.0])
    for _ in range(iters):
        a = np.stack([np.ones_like(xc), xc], axis=1) * np.sqrt(w)[:, None]
        new, *_ = np.linalg.lstsq(a, y * np.sqrt(w), rcond=None)
        r = (y - new[0] - new[1] * xc) * sw0
        scale = max(1.4826 * float(np.median(np.abs(r - np.median(r)))), floor)
        u = np.abs(r) / (k * scale)
        w = w0 * np.where(u <= 1.0, 1.0, 1.0 / np.maximum(u, 1e-12))
        done = np.allclose(new, coef, rtol=0, atol=1e-9)
        coef = new
        if done:
            break
    r = y - coef[0] - coef[1] * xc
    inl = np.abs(r * sw0) <= 3.0 * scale
    wi = w0[inl]
    sxx = float(np.sum(wi * (xc[inl] - np.average(xc[inl], weights=wi)) ** 2)) if inl.sum() > 1 \
        else 0.0
    stderr = scale / np.sqrt(sxx) if sxx > 0 else float("inf")
    # Reported: the robust spread (µs) of the consistent windows about the line.
    resid = 1.4826 * float(np.median(np.abs(r[inl] - np.median(r[inl])))) if inl.any() else 0.0
    return LineFit(t_mid, float(coef[0]), float(coef[1]), float(stderr), resid, inl)


@dataclass(frozen=True)
class Windows:
    t_sensor: np.ndarray  # window centres, sensor clock
    offset_us: np.ndarray  # local offset t_ref - t_sensor (NaN where rejected)
    height: np.ndarray
    info: np.ndarray  # relative precision of each window's offset (1/variance, arbitrary unit)
    ok: np.ndarray
    length_us: float


def window_offsets(a: Series, b: Series, offset0: float, length_us: float, search_us: float,
                   min_peak: float, min_valid: float = 0.5) -> Windows:
    """Local offsets in consecutive windows of ``a`` (the reference), each found by a
    correlation search of +/- ``search_us`` around ``offset0``."""
    step = a.step
    base = a.t0 - b.t0
    l0 = int(round((offset0 - base) / step))
    m = max(int(np.ceil(search_us / step)), 2)
    lags = np.arange(l0 - m, l0 + m + 1)
    offs = base + lags * step
    # Windows cover the part of a that overlaps b at offset0.
    t_lo = max(a.t0, b.t0 + offset0)
    t_hi = min(a.times[-1], b.times[-1] + offset0)
    nwin = max(int((t_hi - t_lo) // length_us), 0)
    per = int(round(length_us / step))
    k_start = int(np.ceil((t_lo - a.t0) / step))
    ts, os_, hs, info, ok = [], [], [], [], []
    for w in range(nwin):
        k0 = k_start + w * per
        k1 = min(k0 + per, a.values.size)
        r = ncc_window(a, b, k0, k1, lags, int(min_valid * per))
        p = find_peak(offs, r)
        kk = np.arange(k0, k1)
        centre = float(a.t0 + step * kk[a.valid[kk]].mean()) if a.valid[kk].any() else \
            float(a.t0 + step * (k0 + k1 - 1) / 2.0)
        good = p is not None and not p.at_edge and p.height >= min_peak \
            and p.sharpness_per_ms2 > 0
        # Fisher information of a delay ~ integral of s'^2 = curvature x signal energy.
        va = a.values[kk][a.valid[kk]]
        energy = float(((va - va.mean()) ** 2).sum()) if va.size else 0.0
        info.append(p.sharpness_per_ms2 * p.height * energy if good else 0.0)
        off = p.offset_us if p is not None else np.nan
        ts.append(centre - (off if np.isfinite(off) else offset0))
        os_.append(off if good else np.nan)
        hs.append(p.height if p is not None else np.nan)
        ok.append(good)
    return Windows(np.array(ts), np.array(os_), np.array(hs), np.array(info),
                   np.array(ok, dtype=bool), float(length_us))


@dataclass(frozen=True)
class Estimate:
    """One clock mapping found by correlation, with the evidence for it."""

    name: str  # e.g. "davis: gyro |omega|"
    offsets_us: np.ndarray  # the global correlation curve
    ncc: np.ndarray
    peak: Peak | None
    windows: Windows | None
    fit: LineFit | None
    clock: ClockMap | None
    evidence: dict
    failures: list[str]


def estimate_clock(a: Series, b: Series, name: str, centre_us: float, opts: dict,
                   min_peak: float, min_window_peak: float, windows: bool = True,
                   combine: Callable[[LineFit], tuple[LineFit, dict]] | None = None
                   ) -> Estimate:
    """Mapping of b's clock onto a's clock from the correlation of the two signals.

    The global correlation over ``centre_us +/- lag_range_s`` finds the offset; windows
    along the recording then give local offsets and a robust line through them the drift.
    ``failures`` lists every evidence figure below its threshold (empty: the mapping holds).
    Without ``windows`` only the offset is estimated (drift 0). ``combine`` turns the
    windows' line into the one to use, before the prior, and adds evidence (the EVK4 joins
    an independent measurement of its drift: ``join_drift``).
    """
    step = a.step
    base = a.t0 - b.t0
    lc = int(round((centre_us - base) / step))
    m = int(np.ceil(float(opts["lag_range_s"]) * 1e6 / step))
    lags = np.arange(lc - m, lc + m + 1)
    offs = base + lags * step
    shorter = min(int(a.valid.sum()), int(b.valid.sum()))
    r = ncc_lags(a, b, lags, max(int(float(opts["min_overlap"]) * shorter), 3))
    peak = find_peak(offs, r)
    failures: list[str] = []
    ev: dict = {}
    if peak is None:
        failures.append("no overlap between the two signals within the lag range "
                        f"{centre_us / 1e6:+.3f} s +/- {opts['lag_range_s']} s")
        return Estimate(name, offs, r, None, None, None, None, ev, failures)
    ev.update(peak=round(peak.height, 4), peak_offset_us=round(peak.offset_us, 1),
              sharpness_per_ms2=round(peak.sharpness_per_ms2, 6),
              width_us=round(peak.width_us, 1), second_peak=round(peak.second, 4),
              second_peak_offset_us=round(peak.second_offset_us, 1),
              peak_ratio=round(peak.ratio, 3))
    if peak.at_edge:
        failures.append(f"peak at the edge of the lag range ({peak.offset_us / 1e6:+.3f} s; "
                        "sync.lag_range_s)")
    if peak.height < min_peak:
        failures.append(f"peak height {peak.height:.3f} < {min_peak}")
    if peak.ratio < float(opts["min_peak_ratio"]):
        failures.append(f"peak ratio {peak.ratio:.2f} < {opts['min_peak_ratio']} "
                        f"(second peak {peak.second:.3f} at {peak.second_offset_us / 1e6:+.4f} s;"
                        " sync.min_peak_ratio)")
    if peak.width_us > float(opts["max_peak_width_ms"]) * 1000.0:
        failures.append(f"peak width {peak.width_us / 1000:.1f} ms > "
                        f"{opts['max_peak_width_ms']} ms (sync.max_peak_width_ms)")
    if not windows:
        return Estimate(name, offs, r, peak, None, None, ClockMap(peak.offset_us, 0.0), ev,
                        failures)
    # Windows: as long as configured, but short enough to give min_windows of them.
    t_lo = max(a.t0, b.t0 + peak.offset_us)
    t_hi = min(a.times[-1], b.times[-1] + peak.offset_us)
    span = max(t_hi - t_lo, 0.0)
    n_min = int(opts["min_windows"])
    length = min(float(opts["window_s"]) * 1e6, span / max(n_min, 1))
    length = max(length, 20 * step)
    win = window_offsets(a, b, peak.offset_us, length, float(opts["window_search_ms"]) * 1000.0,
                         min_window_peak)
    ev.update(window_us=round(length, 1), windows_total=int(win.ok.size),
              windows_used=int(win.ok.sum()))
    fit = None
    clock = None
    if win.ok.sum() >= max(n_min, 2):
        raw = huber_line(win.t_sensor[win.ok], win.offset_us[win.ok], win.info[win.ok],
                         floor=0.05 * step)
        own = raw
        if combine is not None:
            raw, extra = combine(raw)
            ev.update(extra)
        fit = raw
        prior = float(opts["drift_prior_ppm"]) * 1e-6
        post_se = raw.slope_stderr
        if prior > 0 and np.isfinite(raw.slope_stderr):
            # A short recording pins the drift poorly; weighed against what clocks do (a
            # Gaussian prior of drift_prior_ppm), the drift shrinks towards 0 by how little
            # the windows say, and its stated uncertainty is the posterior's. A long
            # recording is left as measured.
            k = prior ** 2 / (prior ** 2 + raw.slope_stderr ** 2)
            fit = dataclasses.replace(raw, slope=raw.slope * k)
            post_se = float(np.sqrt(k) * raw.slope_stderr)
        elif prior > 0:
            fit = dataclasses.replace(raw, slope=0.0)
            post_se = prior
        clock = fit.clock()
        good = win.offset_us[win.ok]
        # How well the line pins the offset: the windows' spread over their square root.
        stderr = fit.residual_us / np.sqrt(max(int(fit.inliers.sum()), 1))
        # The mapping's uncertainty anywhere in the recording: the offset's at the middle
        # plus the drift's over half the span (1 sigma).
        half = 0.5 * float(win.t_sensor.max() - win.t_sensor.min() + win.length_us)
        err_any = float(np.hypot(stderr, min(post_se, 1.0) * half))
        ev.update(window_spread_us=round(1.4826 * float(np.median(np.abs(good - np.median(good)))), 2),
                  residual_us=round(fit.residual_us, 2),
                  drift_ppm=round(fit.slope * 1e6, 4),
                  drift_fit_ppm=round(raw.slope * 1e6, 4),
                  drift_fit_stderr_ppm=round(min(raw.slope_stderr * 1e6, 1e9), 4),
                  drift_stderr_ppm=round(min(post_se * 1e6, 1e9), 4),
                  drift_from="windows" if post_se < 0.5 * prior or prior <= 0 else "prior"
                  if post_se > 0.9 * prior else "windows and prior",
                  t_mid_sensor_us=round(fit.t_mid, 1), offset_mid_us=round(fit.c0, 2),
                  windows_inliers=int(fit.inliers.sum()),
                  offset_stderr_us=round(float(stderr), 2),
                  error_anywhere_stderr_us=round(err_any, 2))
        if fit.inliers.sum() < n_min:
            failures.append(f"only {int(fit.inliers.sum())} consistent windows < {n_min} "
                            "(sync.min_windows)")
        # Windows that found no peak near the global offset may be a clock that jumped part
        # way through, not just rest: too many of them and the line describes only part of
        # the recording.
        used = float(fit.inliers.sum()) / max(win.ok.size, 1)
        if used < float(opts["min_window_fraction"]):
            failures.append(f"only {int(fit.inliers.sum())} of {win.ok.size} windows agree with "
                            f"the offset ({used:.0%} < {float(opts['min_window_fraction']):.0%}; "
                            "a clock jump or long rest; sync.min_window_fraction)")
        if fit.residual_us > float(opts["max_residual_us"]):
            failures.append(f"residual after the drift fit {fit.residual_us:.0f} us > "
                            f"{opts['max_residual_us']} us (sync.max_residual_us)")
        if stderr > float(opts["max_offset_stderr_us"]):
            failures.append(f"offset standard error {stderr:.0f} us > "
                            f"{opts['max_offset_stderr_us']} us (sync.max_offset_stderr_us)")
        # A crystal clock drifts by tens of ppm: a fit that is beyond max_drift_ppm by more
        # than twice its own uncertainty is a wrong alignment (a drifting lobe, windows
        # locked on different features), not a clock; shrinking it would hide that. The
        # windows' own line is judged too: a joint error grown by a disagreement must not
        # let an implausible line pass.
        for line, which in ((raw, ""), (own, " (these windows alone)")):
            excess = abs(line.slope) - 2.0 * line.slope_stderr \
                if np.isfinite(line.slope_stderr) else abs(line.slope)
            if excess * 1e6 > float(opts["max_drift_ppm"]):
                failures.append(f"drift {line.slope * 1e6:.1f} +/- "
                                f"{line.slope_stderr * 1e6:.1f} ppm{which} beyond +/- "
                                f"{opts['max_drift_ppm']} ppm, implausible for a clock "
                                "(sync.max_drift_ppm)")
                break
        if err_any > float(opts["max_error_stderr_us"]):
            failures.append(f"mapping uncertainty {err_any:.0f} us (1 sigma, at the ends of the "
                            f"recording) > {opts['max_error_stderr_us']} us "
                            "(sync.max_error_stderr_us)")
    else:
        failures.append(f"only {int(win.ok.sum())} of {win.ok.size} windows with a clear peak "
                        f"(>= {min_window_peak}) < {n_min} (sync.min_windows)")
    return Estimate(name, offs, r, peak, win, fit, clock, ev, failures)


# --------------------------------------------------------------------------------------------
# Inputs: IMU tables and event streams
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Imu:
    t: np.ndarray  # float64 µs, the sensor's clock
    gyro: np.ndarray  # (N, 3) rad/s
    t_record: np.ndarray | None = None  # host clock, µs


@dataclass(frozen=True)
class EventStream:
    """Event timestamps of one camera, read in chunks (so a recording never sits in memory)."""

    chunks: Callable[[], Iterable[np.ndarray]]
    span: tuple[float, float]  # first and last event, the camera's clock
    count: int

    @classmethod
    def from_array(cls, t: np.ndarray, chunk: int = 1 << 20) -> EventStream:
        t = np.asarray(t, dtype=np.int64)
        span = (float(t[0]), float(t[-1])) if t.size else (0.0, -1.0)
        return cls(lambda: (t[i:i + chunk] for i in range(0, t.size, chunk)), span, int(t.size))

    @classmethod
    def from_parquet(cls, path: Path) -> EventStream:
        """Column ``t`` of an events parquet, row group by row group."""
        try:
            pf = pq.ParquetFile(path)
        except (OSError, ValueError) as exc:
            raise SyncError(f"{path}: cannot open the events: {exc}") from exc
        n_groups = pf.metadata.num_row_groups
        count = pf.metadata.num_rows
        if count == 0:
            return cls(lambda: iter(()), (0.0, -1.0), 0)
        first = arrow.to_numpy(pf.read_row_group(0, columns=["t"]).column("t"))
        last = arrow.to_numpy(pf.read_row_group(n_groups - 1, columns=["t"]).column("t"))
        span = (float(first[0]), float(last[-1]))

        def chunks() -> Iterator[np.ndarray]:
            f = pq.ParquetFile(path)
            prog = Progress(f"sync: reading {path.name}", total=count, logger=log)
            prev = None
            for g in range(f.metadata.num_row_groups):
                t = arrow.to_numpy(f.read_row_group(g, columns=["t"]).column("t"))
                if t.size and ((prev is not None and t[0] < prev) or np.any(np.diff(t) < 0)):
                    raise SyncError(f"{path}: row group {g}: timestamps are not sorted")
                if t.size:
                    prev = t[-1]
                prog.update(t.size)
                yield t
            prog.close()

        return cls(chunks, span, int(count))


def read_imu(path: Path) -> Imu:
    """Header stamps and gyro of an IMU table, checked to be in time order."""
    try:
        table = arrow.read_parquet(path)
    except (OSError, ValueError) as exc:
        raise SyncError(f"{path}: cannot read the IMU table: {exc}") from exc
    missing = [c for c in ("t", "gx", "gy", "gz") if c not in table.column_names]
    if missing:
        raise SyncError(f"{path}: missing column(s) {', '.join(missing)}")
    t = arrow.to_numpy(table.column("t")).astype(np.int64)
    gyro = np.stack([arrow.to_numpy(table.column(c)).astype(np.float64)
                     for c in ("gx", "gy", "gz")], axis=1)
    if t.size < 10:
        raise SyncError(f"{path}: only {t.size} IMU samples")
    back = np.flatnonzero(np.diff(t) <= 0)
    if back.size:
        r = int(back[0]) + 1
        raise SyncError(f"{path}: row {r}: timestamp {t[r]} does not advance "
                        f"(previous row {t[r - 1]})")
    bad = np.flatnonzero(~np.isfinite(gyro).all(axis=1))
    if bad.size:
        raise SyncError(f"{path}: row {int(bad[0])}: gyro is not finite")
    t_rec = arrow.to_numpy(table.column("t_record")).astype(np.int64) \
        if "t_record" in table.column_names else None
    return Imu(t.astype(np.float64), gyro, None if t_rec is None else t_rec.astype(np.float64))


# --------------------------------------------------------------------------------------------
# The mappings
# --------------------------------------------------------------------------------------------

def _gyro_pair(ref: Imu, sen: Imu, step: float, centre: float, opts: dict,
               offset: float | None) -> tuple[Series, Series]:
    """|omega| of both IMUs on grids that line up at ``centre``; with ``offset`` known
    roughly, the means are taken over the time both cover."""
    gap = float(opts["max_imu_gap_ms"]) * 1000.0
    sig = float(opts["gyro_smooth_ms"]) * 1000.0
    g0, n = grid(ref.t[0], ref.t[-1], step)
    h0, m = grid(sen.t[0], sen.t[-1], step, phase=-centre)
    span_a = span_b = None
    if offset is not None:
        lo, hi = max(ref.t[0], sen.t[0] + offset), min(ref.t[-1], sen.t[-1] + offset)
        if hi > lo:
            span_a, span_b = (lo, hi), (lo - offset, hi - offset)
    return (gyro_series(ref.t, ref.gyro, g0, step, n, gap, sig, span_a),
            gyro_series(sen.t, sen.gyro, h0, step, m, gap, sig, span_b))


def _lag_centre(ref: Imu, sen: Imu, opts: dict) -> float:
    if opts["lag_center"] == "record_time" and ref.t_record is not None \
            and sen.t_record is not None:
        # Both record times are the host clock, so their lags to the header stamps differ
        # by the clock offset (plus the difference of the transport latencies).
        return float(np.median(sen.t_record - sen.t) - np.median(ref.t_record - ref.t))
    return 0.0


def estimate_davis(ref: Imu, davis: Imu, opts: dict) -> Estimate:
    """DAVIS clock from the gyro norms: a first pass finds the offset, a second one repeats
    it with the gyro means taken over the common time span."""
    step = 1e6 / float(opts["rate_hz"])
    centre = _lag_centre(ref, davis, opts)
    a, b = _gyro_pair(ref, davis, step, centre, opts, None)
    first = estimate_clock(a, b, "davis: gyro |omega|", centre, opts,
                           float(opts["min_gyro_peak"]), float(opts["min_window_peak"]))
    if first.peak is None:
        return first
    a, b = _gyro_pair(ref, davis, step, centre, opts, first.peak.offset_us)
    est = estimate_clock(a, b, "davis: gyro |omega|", centre, opts,
                         float(opts["min_gyro_peak"]), float(opts["min_window_peak"]))
    motion = float(a.values[a.valid].std()) if a.valid.any() else 0.0
    est.evidence["motion_rad_s"] = round(motion, 4)
    est.evidence["lag_center_us"] = round(centre, 1)
    if motion < float(opts["min_motion_rad_s"]):
        est.failures.insert(0, f"too little motion: std of |omega| {motion:.3f} rad/s < "
                               f"{opts['min_motion_rad_s']} rad/s (sync.min_motion_rad_s)")
    return est


def _event_counts(stream: EventStream, step: float, clock: ClockMap | None = None) -> Series:
    lo, hi = stream.span
    if clock is not None:
        lo, hi = (float(clock.offset_us + (1.0 + clock.drift) * v) for v in (lo, hi))
    g0, n = grid(lo, hi, step)
    return bin_events(stream.chunks(), g0, step, n, (lo, hi), clock)


# The EVK4's drift route against the gyro norm: both signals as square roots (an event count
# is Poisson, and its square root has the same noise at any rate, so quiet and busy stretches
# weigh by what they say) with everything slower than this removed (the texture in view
# changes the rate's gain far more than it changes the motion's timing). Measured on the
# synthetic recordings (benchmarks/results/sync.md); module constants, not config options.
GYRO_DRIFT_HIGHPASS_MS = 30.0
GYRO_DRIFT_TRANSFORM = "sqrt"
# Failures of the gyro drift route that concern only its offset (it has no prior and a
# contrast-threshold lag of its own), not its drift: the route is still used for the drift.
_OFFSET_ONLY_FAILURES = ("mapping uncertainty", "offset standard error", "residual after")


def join_drift(fit: LineFit, base_stderr: float,
               other: tuple[float, float] | None) -> tuple[LineFit, dict]:
    """The windows' drift joined with an independent measurement of the same drift.

    ``base_stderr`` is what the windows inherit from the clock their reference signal was
    mapped with (the EVK4's event-rate route compares with DAVIS events in the reference
    clock, so the DAVIS drift's error passes on unchanged); ``other`` is (slope, stderr), or
    None. Inverse-variance weights; where the two disagree by more than their errors allow,
    the joint error grows by the Birge ratio (the disagreement in sigmas), so a disagreement
    is never hidden behind a small error. Returns the joined line and its evidence.
    """
    own = float(np.hypot(fit.slope_stderr, base_stderr))
    ev: dict = {"drift_windows_ppm": round(fit.slope * 1e6, 4),
                "drift_windows_stderr_ppm": round(min(own * 1e6, 1e9), 4)}
    if other is None or not (np.isfinite(other[1]) and other[1] > 0):
        return dataclasses.replace(fit, slope_stderr=own), ev
    s2, se2 = float(other[0]), float(other[1])
    w1 = 1.0 / own ** 2 if np.isfinite(own) and own > 0 else 0.0
    w2 = 1.0 / se2 ** 2
    slope = (w1 * fit.slope + w2 * s2) / (w1 + w2)
    se = 1.0 / np.sqrt(w1 + w2)
    z = abs(fit.slope - s2) / float(np.hypot(own, se2)) if w1 > 0 else 0.0
    se *= max(1.0, z)
    ev.update(drift_routes_sigma=round(z, 3))
    return dataclasses.replace(fit, slope=float(slope), slope_stderr=float(se)), ev


def estimate_evk4(ref: Imu, davis_events: EventStream, evk4_events: EventStream,
                  davis_clock: ClockMap, opts: dict, davis_drift_stderr: float = 0.0
                  ) -> tuple[Estimate, Estimate, Estimate | None, float | None]:
    """EVK4 clock by two routes: its event rate against the DAVIS event rate (mapped to the
    reference by the DAVIS clock, whose drift is known to ``davis_drift_stderr``), and
    against the reference gyro norm. The offset is the first route's (both cameras share the
    contrast-threshold lag); the drift joins both routes' windows (``join_drift``).

    Returns the event-rate route (the mapping), the gyro route's offset check, the gyro
    route's windows (None without a first offset) and the two routes' offset disagreement
    over the EVK4's span (the loop closure, µs)."""
    step = float(opts["event_bin_us"])
    sig = float(opts["event_smooth_ms"]) * 1000.0
    counts = _event_counts(evk4_events, step)
    hp = float(opts["event_highpass_ms"]) * 1000.0
    tf = str(opts["event_transform"])
    b = highpass(smooth(counts, sig), hp, tf)
    a_events = highpass(smooth(_event_counts(davis_events, step, davis_clock), sig), hp, tf)
    name_a = "evk4: event rate vs DAVIS event rate"
    min_peak, min_win = float(opts["min_event_peak"]), float(opts["min_event_window_peak"])
    route_a = estimate_clock(a_events, b, name_a, 0.0, opts, min_peak, min_win)
    gap = float(opts["max_imu_gap_ms"]) * 1000.0
    g0, n = grid(ref.t[0], ref.t[-1], step)
    span = None
    if route_a.peak is not None:
        o = route_a.peak.offset_us
        span = (max(ref.t[0], evk4_events.span[0] + o), min(ref.t[-1], evk4_events.span[1] + o))
    # The gyro norm knows nothing of the texture that modulates the event rate; smoothing the
    # rate like the gyro leaves the motion both share. The route is a check on the offset
    # (is it the same lobe?).
    gsig = float(opts["gyro_smooth_ms"]) * 1000.0
    a_gyro = gyro_series(ref.t, ref.gyro, g0, step, n, gap, gsig, span)
    b_gyro = smooth(counts, max(gsig, sig))
    route_b = estimate_clock(a_gyro, b_gyro, "evk4: event rate vs gyro |omega|", 0.0, opts,
                             float(opts["min_gyro_event_peak"]), 0.0, windows=False)
    route_g = None
    other = None
    if route_a.peak is not None:
        # Its drift, windowed near the first route's offset (the lag range only has to
        # cover the contrast-threshold lag) and without the prior, which is applied once,
        # to the joint drift.
        hpg = GYRO_DRIFT_HIGHPASS_MS * 1000.0
        ga = highpass(gyro_series(ref.t, ref.gyro, g0, step, n, gap, sig, span), hpg,
                      GYRO_DRIFT_TRANSFORM)
        gb = highpass(smooth(counts, sig), hpg, GYRO_DRIFT_TRANSFORM)
        g_opts = {**opts, "lag_range_s": 2.0 * float(opts["window_search_ms"]) / 1000.0,
                  "drift_prior_ppm": 0.0}
        route_g = estimate_clock(ga, gb, "evk4: event rate vs gyro |omega|, windows (drift)",
                                 route_a.peak.offset_us, g_opts,
                                 float(opts["min_gyro_event_peak"]), min_win)
        usable = route_g.fit is not None and not [
            f for f in route_g.failures if not f.startswith(_OFFSET_ONLY_FAILURES)]
        route_g.evidence["used_for_drift"] = bool(usable)
        if usable:
            other = (route_g.fit.slope, route_g.fit.slope_stderr)
        route_a = estimate_clock(a_events, b, name_a, 0.0, opts, min_peak, min_win,
                                 combine=lambda fit: join_drift(fit, davis_drift_stderr, other))
    loop = None
    if route_a.clock is not None and route_b.clock is not None:
        # Route b's offset holds for the middle of the recording (no drift of its own).
        mid = 0.5 * (evk4_events.span[0] + evk4_events.span[1])
        loop = float(abs(route_a.clock.offset_us + route_a.clock.drift * mid
                         - route_b.clock.offset_us))
    return route_a, route_b, route_g, loop


def _clock_entry(clock: ClockMap, method: str, evidence: dict) -> dict:
    return {"offset_us": round(float(clock.offset_us), 3), "drift": round(float(clock.drift), 12),
            "method": method, "evidence": evidence, "override": False}


def _override(entry: dict, est: Estimate | None, failures: list[str], manual_us: float,
              column: str, span: tuple[float, float] | None) -> dict:
    """A manual offset from the sequence sheet replaces the estimate. The drift is kept
    when the windows gave one that holds; the manual value is then the offset in the middle
    of the recording (without drift the two readings coincide)."""
    drift = 0.0
    held = est is not None and est.fit is not None and not [
        f for f in failures if any(w in f for w in ("windows", "residual", "drift", "standard error"))]
    if held:
        drift = est.fit.slope
    t_mid = 0.0 if span is None else 0.5 * (span[0] + span[1])
    clock = ClockMap(float(manual_us) - drift * t_mid if held else float(manual_us), drift)
    reason = f"manual offset {column}={manual_us} from the sequence sheet"
    if failures:
        reason += "; the estimate had: " + "; ".join(failures)
    entry = dict(entry)
    if est is not None and est.clock is not None:
        entry["estimate"] = {"offset_us": round(est.clock.offset_us, 3),
                             "drift": round(est.clock.drift, 12)}
    entry.update(offset_us=round(clock.offset_us, 3), drift=round(clock.drift, 12),
                 override=True, override_reason=reason,
                 drift_source="windows" if held else "none (set to 0)")
    return entry


def _manual_value(name: str, value: object) -> float | None:
    """A manual offset as the sequence sheet gives it: a number, or empty/None (estimate)."""
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    try:
        return float(value)
    except (TypeError, ValueError):
        raise SyncError(f"manual {name} offset {value!r} is not a number of microseconds") \
            from None


@dataclass
class SyncResult:
    doc: dict
    estimates: list[Estimate]
    failures: list[str]


def synchronize(ref: Imu, davis: Imu | None, davis_events: EventStream | None,
                evk4_events: EventStream | None, options: dict,
                manual: dict | None = None) -> SyncResult:
    """All clock mappings of a recording: the sync.json document, the estimates behind it and
    the failures that no manual offset covers (empty: the document is good)."""
    opts = {**DEFAULT_OPTIONS, **(options or {})}
    manual = {name: _manual_value(name, (manual or {}).get(name)) for name in ("davis", "evk4")}
    clocks: dict = {REFERENCE: {"offset_us": 0, "drift": 0.0, "method": "reference"}}
    estimates: list[Estimate] = []
    failures: list[str] = []

    m_davis = manual.get("davis")
    est_d = None
    if davis is not None:
        est_d = estimate_davis(ref, davis, opts)
        estimates.append(est_d)
    elif m_davis is None:
        failures.append("davis: no DAVIS IMU (imu/davis_imu.parquet) to correlate")
    clock_d = est_d.clock if est_d is not None else None
    entry = _clock_entry(clock_d or ClockMap.identity(), "gyro_xcorr",
                         est_d.evidence if est_d is not None else {})
    if m_davis is not None:
        span = (float(davis.t[0]), float(davis.t[-1])) if davis is not None else None
        entry = _override(entry, est_d, est_d.failures if est_d is not None else [], m_davis,
                          "davis_offset_us", span)
        clock_d = ClockMap(entry["offset_us"], entry["drift"])
    elif est_d is not None and est_d.failures:
        failures += [f"davis ({est_d.name}): {f}" for f in est_d.failures]
    clocks["davis"] = entry

    if evk4_events is not None and evk4_events.count:
        m_evk4 = manual.get("evk4")
        est_a = est_b = est_g = None
        loop = None
        if davis_events is None or not davis_events.count:
            if m_evk4 is None:
                failures.append("evk4: no DAVIS events (events/davis.parquet) to correlate")
        else:
            # Without a DAVIS mapping (it failed) the routes are still run for the figure.
            dav = clock_d or (ClockMap(est_d.peak.offset_us, 0.0)
                              if est_d is not None and est_d.peak is not None
                              else ClockMap.identity())
            # The DAVIS drift's uncertainty passes on to the EVK4's event-rate route; a
            # manual offset without a drift leaves only the prior's.
            dav_se = float(opts["drift_prior_ppm"]) * 1e-6
            if est_d is not None and clock_d is not None and clock_d.drift != 0.0:
                dav_se = float(est_d.evidence.get("drift_stderr_ppm", dav_se * 1e6)) * 1e-6
            est_a, est_b, est_g, loop = estimate_evk4(ref, davis_events, evk4_events, dav,
                                                      opts, dav_se)
            estimates += [est_a, est_b] + ([est_g] if est_g is not None else [])
        ev: dict = {} if est_a is None else dict(est_a.evidence)
        if est_g is not None:
            ev["gyro_drift_route"] = {k: est_g.evidence[k] for k in (
                "peak", "peak_offset_us", "windows_total", "windows_used", "windows_inliers",
                "drift_fit_ppm", "drift_fit_stderr_ppm", "used_for_drift")
                if k in est_g.evidence}
        if est_b is not None:
            ev["gyro_route"] = dict(est_b.evidence)
            if est_b.clock is not None:
                ev["gyro_route"].update(offset_us=round(est_b.clock.offset_us, 3),
                                        drift=round(est_b.clock.drift, 12))
        ev["loop_closure_us"] = None if loop is None else round(loop, 1)
        own = [] if est_a is None else [f"evk4 ({est_a.name}): {f}" for f in est_a.failures]
        if est_b is not None:
            own += [f"evk4 ({est_b.name}): {f}" for f in est_b.failures]
        if loop is not None and loop > float(opts["max_loop_closure_us"]):
            own.append(f"evk4: the two routes disagree by {loop:.0f} us > "
                       f"{opts['max_loop_closure_us']} us (loop closure; "
                       "sync.max_loop_closure_us)")
        entry = _clock_entry(est_a.clock if est_a is not None and est_a.clock is not None
                             else ClockMap.identity(), "event_rate_xcorr", ev)
        if m_evk4 is not None:
            entry = _override(entry, est_a, own, m_evk4, "evk4_offset_us", evk4_events.span)
        else:
            failures += own
        clocks["evk4"] = entry
    return SyncResult({"reference": REFERENCE, "clocks": clocks}, estimates, failures)


# --------------------------------------------------------------------------------------------
# The figure, the entry point, the command line
# --------------------------------------------------------------------------------------------

def plot_sync(estimates: list[Estimate], path: Path, title: str) -> None:
    """Correlation curves with their peaks (left) and per-window offsets with the drift fit
    (right), one row per mapping; written atomically as one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = max(len(estimates), 1)
    fig, axes = plt.subplots(rows, 2, figsize=(12, 3.2 * rows), squeeze=False)
    for (ax_c, ax_w), est in zip(axes, estimates, strict=False):
        ax_c.plot(est.offsets_us / 1e6, est.ncc, lw=0.8)
        if est.peak is not None:
            p = est.peak
            ax_c.plot([p.offset_us / 1e6], [p.height], "rv",
                      label=f"peak {p.height:.3f} at {p.offset_us / 1e3:+.3f} ms")
            ax_c.plot([p.second_offset_us / 1e6], [p.second], "kx",
                      label=f"second {p.second:.3f} (ratio {p.ratio:.2f})")
            ax_c.legend(fontsize=7, loc="lower right")
        ax_c.set_title(est.name, fontsize=9)
        ax_c.set_xlabel("offset t_ref - t_sensor (s)")
        ax_c.set_ylabel("normalized correlation")
        w = est.windows
        if w is None:
            ax_w.axis("off")
            ax_w.text(0.02, 0.5, f"{est.name}:\noffset only (a check on the lobe, no drift of "
                      "its own)", transform=ax_w.transAxes, fontsize=8)
        elif w.ok.size:
            t0 = float(w.t_sensor.min())
            finite = w.offset_us[np.isfinite(w.offset_us)]
            mid = est.fit.c0 if est.fit is not None else \
                float(np.median(finite)) if finite.size else 0.0
            x = (w.t_sensor - t0) / 1e6
            ax_w.plot(x[w.ok], w.offset_us[w.ok] - mid, "o", ms=3, label="window offsets")
            if not w.ok.any():
                ax_w.text(0.5, 0.5, "no window with a clear peak", transform=ax_w.transAxes,
                          ha="center")
            if (~w.ok).any():
                ax_w.plot(x[~w.ok], np.zeros((~w.ok).sum()), "rx", ms=4,
                          label="rejected windows")
            if est.fit is not None:
                xx = np.array([w.t_sensor.min(), w.t_sensor.max()])
                yy = est.fit.c0 + est.fit.slope * (xx - est.fit.t_mid) - mid
                ax_w.plot((xx - t0) / 1e6, yy, "k-",
                          label=f"fit: drift {est.fit.slope * 1e6:+.2f} ppm, "
                                f"residual {est.fit.residual_us:.0f} us")
            ax_w.legend(fontsize=7)
        if w is not None:
            ax_w.set_xlabel("time since the first window (s, sensor clock)")
            ax_w.set_ylabel("offset - offset at mid (us)")
        if est.failures:
            ax_w.set_title("FAILED: " + "; ".join(est.failures)[:110], fontsize=7, color="red")
    fig.suptitle(title, fontsize=10)
    # Fixed margins: tight_layout would draw the figure once more just to measure it.
    margin = 0.55 / (3.2 * rows)  # about half an inch, whatever the number of rows
    fig.subplots_adjust(left=0.07, right=0.98, bottom=margin, top=1 - 1.5 * margin,
                        hspace=0.55, wspace=0.22)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=80, metadata={"Software": None})
    plt.close(fig)


def _failed_figure(figure: Path) -> Path:
    return figure.with_name(figure.stem + ".failed" + figure.suffix)


def run_sync(ingest_dir: Path, out_json: Path, figure: Path, options: dict,
             manual: dict) -> dict:
    """Synchronize one recording's clocks: writes ``out_json`` (sync.json) and ``figure``.

    ``options`` is the validated config section ``sync``; ``manual`` maps ``davis`` and
    ``evk4`` to a manual offset (µs) from the sequence sheet or None. Weak evidence without a
    manual offset raises SyncError naming the recording and the failing figures; the
    diagnostic figure is then written next to ``figure`` as ``*.failed.png``.
    """
    ingest_dir, out_json, figure = Path(ingest_dir), Path(out_json), Path(figure)
    imu_dir, ev_dir = ingest_dir / "imu", ingest_dir / "events"
    ref_path = imu_dir / "d435i_imu.parquet"
    if not ref_path.exists():
        raise SyncError(f"{ingest_dir}: no reference IMU {ref_path}")
    ref = read_imu(ref_path)
    davis_path = imu_dir / "davis_imu.parquet"
    davis = read_imu(davis_path) if davis_path.exists() else None
    dav_ev = ev_dir / "davis.parquet"
    evk_ev = ev_dir / "evk4.parquet"
    result = synchronize(ref, davis,
                         EventStream.from_parquet(dav_ev) if dav_ev.exists() else None,
                         EventStream.from_parquet(evk_ev) if evk_ev.exists() else None,
                         options, manual)
    failed = _failed_figure(figure)
    if result.failures:
        plot_sync(result.estimates, failed, f"{ingest_dir}: clock synchronization FAILED")
        lines = "\n  ".join(result.failures)
        raise SyncError(f"{ingest_dir}: clock synchronization has too little evidence "
                        f"(figure {failed}):\n  {lines}\nA manual offset in the sequence sheet "
                        "(davis_offset_us / evk4_offset_us) overrides an estimate.")
    if failed.exists():
        failed.unlink()
    plot_sync(result.estimates, figure, f"{ingest_dir}: clock synchronization")
    with atomic_path(out_json) as tmp:
        tmp.write_text(dumps_json(result.doc))
    for name, c in result.doc["clocks"].items():
        log.info("sync %s: %s offset %.1f us drift %.3f ppm%s", ingest_dir, name,
                 c["offset_us"], c["drift"] * 1e6, " (manual override)" if c.get("override")
                 else "")
    return result.doc


def load_options(config_path: str | Path | None) -> dict:
    """The validated ``sync`` section of a config file (defaults when none is given)."""
    from mmid.config import load_config

    return load_config(config_path)["sync"]


def _cli(args: argparse.Namespace) -> int:
    figure = Path(args.figure) if args.figure else Path(args.out_json).with_suffix(".png")
    manual = {"davis": args.davis_offset_us, "evk4": args.evk4_offset_us}
    run_sync(Path(args.ingest_dir), Path(args.out_json), figure, load_options(args.config),
             manual)
    return 0


def add_cli(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("sync", help="map the DAVIS and EVK4 clocks onto the D435i clock",
                              description=run_sync.__doc__.splitlines()[0])
    p.add_argument("ingest_dir", metavar="INGEST_DIR")
    p.add_argument("out_json", metavar="OUT_JSON")
    p.add_argument("--figure", help="quality figure (default: OUT_JSON with .png)")
    p.add_argument("--config", help="config.yaml (its sync section; default: all defaults)")
    p.add_argument("--davis-offset-us", type=float, default=None,
                   help="manual DAVIS offset (µs), replaces the estimate")
    p.add_argument("--evk4-offset-us", type=float, default=None,
                   help="manual EVK4 offset (µs), replaces the estimate")
    p.set_defaults(func=_cli)
