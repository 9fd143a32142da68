"""The drift: a robust line through the windows' local offsets (``huber_line``), an
independent measurement of the same drift joined to it (``join_drift``), and the Gaussian
prior that shrinks a poorly pinned drift towards 0 (``shrink_drift``, ``apply_drift_prior``)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from mmid.formats.clock_mapping import ClockMap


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


def shrink_drift(slope: float, stderr: float, prior: float) -> tuple[float, float]:
    """A drift measured as ``slope`` +/- ``stderr`` weighed against a Gaussian prior of
    standard deviation ``prior`` (no prior: 0): the posterior drift and its standard error."""
    if prior > 0 and np.isfinite(stderr):
        k = prior ** 2 / (prior ** 2 + stderr ** 2)
        return slope * k, float(np.sqrt(k) * stderr)
    if prior > 0:
        return 0.0, prior
    return slope, stderr


def apply_drift_prior(raw: LineFit, prior: float) -> tuple[LineFit, float]:
    """The line with its drift weighed against a Gaussian prior of standard deviation
    ``prior`` (no prior: 0), and the drift's posterior standard error.

    A short recording pins the drift poorly; weighed against what clocks do (a Gaussian prior
    of drift_prior_ppm), the drift shrinks towards 0 by how little the windows say, and its
    stated uncertainty is the posterior's. A long recording is left as measured.
    """
    slope, post_se = shrink_drift(raw.slope, raw.slope_stderr, prior)
    fit = raw if prior <= 0 else dataclasses.replace(raw, slope=slope)
    return fit, post_se


def error_anywhere(offset_stderr: float, drift_stderr: float, half_span: float) -> float:
    """A mapping's 1-sigma uncertainty anywhere in the recording (µs): the offset's at the
    windows' middle with the drift's over half their span (a drift error past 1, a drift the
    windows do not pin, counted as 1)."""
    return float(np.hypot(offset_stderr, min(drift_stderr, 1.0) * half_span))


def drift_from(post_se: float, prior: float) -> str:
    """What pinned the drift: ``windows``, ``prior`` or ``windows and prior``."""
    return "windows" if post_se < 0.5 * prior or prior <= 0 else "prior" \
        if post_se > 0.9 * prior else "windows and prior"
