"""Coarse alignment, one pair at a time: the rotation that maps the predicted view onto the
observed one, from a homography of SIFT matches (APS frames) or an ECC warp (event images)."""

from __future__ import annotations

import cv2
import numpy as np

from mmid.calibrate.geometry import homography_to_rotation, rotation_from_warp
from mmid.calibrate.images import masked_blur
from mmid.calibrate.pairs import Prepared
from mmid.errors import CalibrationInputError


def coarse_rotation(p: Prepared, k: np.ndarray) -> tuple[np.ndarray | None, str]:
    """Rotation correction of one pair from a homography (pred -> obs), or None and why."""
    if p.kind == "grey":
        r, why = _rotation_from_features(p, k)
        if r is not None:
            return r, why
        r, why_ecc = _rotation_from_ecc(p, k)
        return r, f"{why}; {why_ecc}"
    return _rotation_from_ecc(p, k)


def _rotation_from_features(p: Prepared, k: np.ndarray) -> tuple[np.ndarray | None, str]:
    sift = cv2.SIFT_create(nfeatures=2000)
    k1, d1 = sift.detectAndCompute(p.pred_grey, p.pred_valid.astype(np.uint8) * 255)
    k2, d2 = sift.detectAndCompute(p.obs_grey, p.obs_valid.astype(np.uint8) * 255)
    if d1 is None or d2 is None or len(k1) < 8 or len(k2) < 8:
        return None, "too few SIFT keypoints"
    matches = cv2.BFMatcher(cv2.NORM_L2).knnMatch(d1, d2, k=2)
    good = [m[0] for m in matches if len(m) == 2 and m[0].distance < 0.8 * m[1].distance]
    if len(good) < 12:
        return None, f"{len(good)} SIFT matches pass the ratio test"
    a = np.float64([k1[m.queryIdx].pt for m in good])
    b = np.float64([k2[m.trainIdx].pt for m in good])
    h, inl = cv2.findHomography(a, b, cv2.USAC_MAGSAC, 2.0, maxIters=5000, confidence=0.999)
    if h is None or int(inl.sum()) < 10:
        return None, "no homography (USAC_MAGSAC)"
    try:
        r = homography_to_rotation(h, k, k)
    except CalibrationInputError as exc:
        # matches on something that moved (a person walking through) or on one line can
        # give a homography with no rotation in it: this pair says nothing, the others may
        return None, str(exc)
    return p.motion.T @ r, f"{int(inl.sum())}/{len(good)} inliers"


# The ECC's finest level is at most this wide: it only starts the fine stage, whose widest
# blur spans several pixels of it, and a full-resolution EVK4 level cost four times the
# half-resolution one for no gain in the result.
ECC_MAX_WIDTH = 640


def ecc_levels(width: int, max_width: int = ECC_MAX_WIDTH) -> tuple[float, float]:
    """Scales (coarse, fine) of the two ECC levels: the fine one the largest power-of-two
    reduction of ``width`` within ``max_width``, the coarse one half of it."""
    fine = 1.0
    while width * fine > max_width:
        fine /= 2
    return fine / 2, fine


def _rotation_from_ecc(p: Prepared, k: np.ndarray) -> tuple[np.ndarray | None, str]:
    # template = observation, input = prediction: the warp maps observed pixels to predicted.
    mask = (p.pred_valid & p.obs_valid).astype(np.uint8)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-6)
    h, w_px = mask.shape
    levels = ecc_levels(w_px)
    # 1.5 px of blur at the finer level, both levels (area-averaged down from there)
    sigma = 1.5 / levels[1]
    tpl0 = masked_blur(p.obs, p.obs_valid, sigma)
    inp0 = masked_blur(p.pred, p.pred_valid, sigma)
    # A Euclidean warp (pan, tilt, roll near the centre) is all a small rotation needs; a
    # full homography over partial overlap wanders off into perspective terms.
    w = np.eye(3)
    scale = 1.0  # of the level the warp w is in
    cc = float("nan")
    try:
        # coarse first for a wider basin, then the finer level
        for level in levels:
            if level == 1.0:
                tpl, inp, m = tpl0, inp0, mask
            else:
                size = (max(1, round(w_px * level)), max(1, round(h * level)))
                tpl, inp = (cv2.resize(a, size, interpolation=cv2.INTER_AREA)
                            for a in (tpl0, inp0))
                m = cv2.resize(mask, size, interpolation=cv2.INTER_NEAREST)
            s = np.diag([level / scale, level / scale, 1.0])
            w = s @ w @ np.linalg.inv(s)
            cc, w2 = cv2.findTransformECC(tpl, inp, w[:2].astype(np.float32),
                                          cv2.MOTION_EUCLIDEAN, crit, m, 5)
            w[:2] = w2
            scale = level
    except cv2.error as exc:
        return None, f"ECC did not converge ({str(exc).strip().splitlines()[-1][:80]})"
    s = np.diag([1 / scale, 1 / scale, 1.0])
    w = s @ w @ np.linalg.inv(s)
    r_obs_to_pred = rotation_from_warp(w, k, mask > 0)
    return p.motion.T @ r_obs_to_pred.T, f"ECC correlation {cc:.3f}"
