"""The offset search: normalized cross-correlation of two signals over a range of lags, the
main peak of the curve described (height, sharpness, width, second peak), and the same search
repeated in short windows along the recording (the local offsets the drift is fitted to)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mmid.sync.signals import Series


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
class Windows:
    """Local offsets in consecutive windows along a recording (``window_offsets``)."""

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
