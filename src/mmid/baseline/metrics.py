"""Depth metrics of the two papers, on one predicted and one ground-truth depth map.

Two families, both over the valid ground-truth pixels only (depth > 0 and finite):

- The dataset paper's (Tables IV and V), on *normalized* depth ``n = clip(d, 0, d_max) / d_max``
  (so values lie in [0, 1] and the data range is 1): MSE, RMSE, MAE, PSNR = 10 log10(1 / MSE),
  SSIM (Wang et al. 2004 with the scikit-image defaults: 7x7 uniform window, K1 = 0.01,
  K2 = 0.03, sample covariance, data range 1; the SSIM map is averaged over the valid pixels
  at least 3 pixels from the border), NCC (zero-mean normalized cross-correlation).
- The E2Depth line's (optical-flow-compensation paper, Table II), in metres, with the
  prediction clipped to [min_depth, d_max] and pixels whose ground truth lies in
  [min_depth, d_max]: Abs Rel, Sq Rel, RMSE, RMSE log, SI log (eq. 4 of that paper:
  mean(r^2) - mean(r)^2 with r = log pred - log gt, no square root), accuracy thresholds
  delta < 1.25^k (share of pixels with max(pred/gt, gt/pred) below it) and the average
  absolute error over pixels with ground truth at most each cut-off depth.

The delta thresholds are scale invariant, so the one computed in metres is the value of
the dataset paper's Table V too.

An undefined value (no valid pixel, a constant image for NCC, no pixel under a cut-off)
is NaN, never a made-up number.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import uniform_filter

SSIM_WIN = 7
SSIM_K1, SSIM_K2 = 0.01, 0.03

NORMALIZED_METRICS = ("mse", "rmse", "mae", "psnr", "ssim", "ncc")
DELTA_METRICS = ("delta1", "delta2", "delta3")
METRIC_METRICS = ("abs_rel", "sq_rel", "rmse_m", "rmse_log", "si_log")


def metric_names(cutoffs: list[float]) -> list[str]:
    """Column names of :func:`depth_metrics`, in a fixed order."""
    return [*NORMALIZED_METRICS, *DELTA_METRICS, *METRIC_METRICS,
            *(cutoff_name(c) for c in cutoffs)]


def cutoff_name(cutoff: float) -> str:
    return f"avg_err_{cutoff:g}m"


def normalize_depth(depth: np.ndarray, d_max: float) -> np.ndarray:
    """Depth in metres to [0, 1]: clipped to [0, d_max] and divided by d_max (0 stays 0)."""
    return np.clip(np.nan_to_num(depth, nan=0.0, posinf=0.0, neginf=0.0), 0.0, d_max) / d_max


def valid_mask(depth: np.ndarray) -> np.ndarray:
    return np.isfinite(depth) & (depth > 0)


def ssim_map(a: np.ndarray, b: np.ndarray, data_range: float = 1.0,
             win: int = SSIM_WIN) -> np.ndarray:
    """The SSIM map of two grey images, computed the way scikit-image's default does."""
    a = a.astype(np.float64)
    b = b.astype(np.float64)
    npix = win * win
    cov_norm = npix / (npix - 1)  # sample covariance
    ux = uniform_filter(a, size=win)
    uy = uniform_filter(b, size=win)
    uxx = uniform_filter(a * a, size=win)
    uyy = uniform_filter(b * b, size=win)
    uxy = uniform_filter(a * b, size=win)
    vx = cov_norm * (uxx - ux * ux)
    vy = cov_norm * (uyy - uy * uy)
    vxy = cov_norm * (uxy - ux * uy)
    c1 = (SSIM_K1 * data_range) ** 2
    c2 = (SSIM_K2 * data_range) ** 2
    return ((2 * ux * uy + c1) * (2 * vxy + c2)) / ((ux ** 2 + uy ** 2 + c1) * (vx + vy + c2))


def masked_ssim(pred: np.ndarray, gt: np.ndarray, mask: np.ndarray, data_range: float = 1.0,
                win: int = SSIM_WIN) -> float:
    """Mean SSIM over the masked pixels that lie away from the border (as scikit-image crops)."""
    pad = (win - 1) // 2
    smap = ssim_map(pred, gt, data_range, win)
    inner = np.zeros_like(mask)
    inner[pad:mask.shape[0] - pad, pad:mask.shape[1] - pad] = True
    sel = mask & inner
    return float(smap[sel].mean()) if sel.any() else math.nan


def ncc(a: np.ndarray, b: np.ndarray) -> float:
    a = a.astype(np.float64) - a.mean()
    b = b.astype(np.float64) - b.mean()
    den = math.sqrt(float(np.sum(a * a)) * float(np.sum(b * b)))
    return float(np.sum(a * b)) / den if den > 0 else math.nan


def depth_metrics(pred_m: np.ndarray, gt_m: np.ndarray, d_max: float, min_depth: float,
                  cutoffs: list[float]) -> dict[str, float]:
    """Every metric of one predicted depth map against its ground truth (both in metres)."""
    if pred_m.shape != gt_m.shape or pred_m.ndim != 2:
        raise ValueError(f"prediction {pred_m.shape} and ground truth {gt_m.shape} must be "
                         "equal 2-D shapes")
    pred_m = pred_m.astype(np.float64)
    gt_m = gt_m.astype(np.float64)
    out = dict.fromkeys(metric_names(cutoffs), math.nan)
    mask = valid_mask(gt_m)
    if mask.any():
        pn = normalize_depth(pred_m, d_max)
        gn = normalize_depth(gt_m, d_max)
        err = pn[mask] - gn[mask]
        mse = float(np.mean(err ** 2))
        out["mse"] = mse
        out["rmse"] = math.sqrt(mse)
        out["mae"] = float(np.mean(np.abs(err)))
        out["psnr"] = 10.0 * math.log10(1.0 / mse) if mse > 0 else math.inf
        out["ssim"] = masked_ssim(pn, gn, mask)
        out["ncc"] = ncc(pn[mask], gn[mask])

    sel = mask & (gt_m >= min_depth) & (gt_m <= d_max)
    if sel.any():
        g = gt_m[sel]
        p = np.clip(np.nan_to_num(pred_m[sel], nan=min_depth), min_depth, d_max)
        diff = p - g
        ratio = np.maximum(p / g, g / p)
        for k, name in enumerate(DELTA_METRICS, start=1):
            out[name] = float(np.mean(ratio < 1.25 ** k))
        r = np.log(p) - np.log(g)
        out["abs_rel"] = float(np.mean(np.abs(diff) / g))
        out["sq_rel"] = float(np.mean(diff ** 2 / g))
        out["rmse_m"] = math.sqrt(float(np.mean(diff ** 2)))
        out["rmse_log"] = math.sqrt(float(np.mean(r ** 2)))
        out["si_log"] = float(np.mean(r ** 2) - np.mean(r) ** 2)
        for c in cutoffs:
            under = g <= c
            if under.any():
                out[cutoff_name(c)] = float(np.mean(np.abs(diff[under])))
    return out


def mean_metrics(rows: list[dict[str, float]], names: list[str]) -> dict[str, float]:
    """Per-metric mean over samples, ignoring the samples where a metric is undefined."""
    out = {}
    for name in names:
        vals = np.array([r[name] for r in rows], dtype=np.float64)
        vals = vals[np.isfinite(vals)]
        out[name] = float(vals.mean()) if vals.size else math.nan
    return out
