"""Extrinsic calibration of the event cameras against the D435i, refined from the rig's prior.

The prior is the physical mounting in ``calibration/rig.yaml``. Refinement is a visual alignment
on several synchronized frame pairs, in two stages:

1. Coarse, per pair (homography): the D435i RGB frame is reprojected with its depth into the
   event camera at the prior pose (an undistorted pinhole view with the camera's K), so what
   is left between this *predicted* view and the observed one is mostly the rotation error,
   for which the two views are related by H = K R K^-1 whatever the depth. DAVIS: SIFT, ratio
   test, USAC_MAGSAC homography between predicted grey and the APS frame (ECC where features
   are too few); EVK4: a Euclidean ECC warp, on two pyramid levels, between the predicted
   event image and an event-count image of a short window around the RGB time. Each becomes
   a rotation (projected onto SO(3)); the chordal mean of the pairs that agree with the
   median starts stage 2.
2. Fine, joint over all pairs (depth-aware): the depth-lifted 3D points of the predicted view
   are moved by a correction (rotation about the camera centre by default; with
   ``estimate: pose`` also translation, under a Gaussian prior) and projected into the
   observed image; robust Gauss-Newton maximises the agreement of edge images (per-pair
   affine gain) coarse to fine over blur levels. The D435i gyro compensates the rig's
   rotation between the RGB frame and the APS frame, and predicts which edges fire events
   (rotational flow); the event lag is estimated with the extrinsics.

A correction larger than the configured bound, or one that does not improve the edge-alignment
score, is refused: the prior is kept and ``flag`` says why (with a warning in the log).
"""

from __future__ import annotations

import argparse
import logging
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
import pyarrow.parquet as pq

from mmid import drawing
from mmid.errors import CalibrationError, ConfigError, MmidError
from mmid.formats import arrow
from mmid.formats.files import read_json, write_json
from mmid.progress import Progress
from mmid.reproject import DepthReprojector, RgbReprojector
from mmid.rig import (
    CameraModel,
    invert_transform,
    load_rig,
    make_transform,
    rotation_angle_deg,
)

log = logging.getLogger(__name__)

DEFAULTS: dict = {
    "intrinsics": "rig",
    "pairs": 8,
    "estimate": "rotation",
    "estimate_by_camera": {"davis": "pose", "evk4": "auto"},
    "pose_min_focal_px": 500.0,
    "max_rotation_deg": 3.0,
    "max_translation_m": 0.03,
    "translation_prior_m": 0.01,
    "min_improvement": 0.005,
    "min_alignment": 0.15,
    "min_pairs": 2,
    "event_window_us": 10000,
    "max_frame_dt_us": 20000,
    "min_events": 2000,
    "blur_px": [3.0, 1.5, 0.8],
    "max_points": 20000,
    "iterations": 15,
    "step_tol_px": 0.005,
    "event_lag_prior_s": 0.005,
}

EVENT_CAMERAS = ("davis", "evk4")


# --- geometry ----------------------------------------------------------------------------


def project_to_so3(m: np.ndarray) -> np.ndarray:
    """The rotation nearest to ``m`` (Frobenius norm)."""
    u, _, vt = np.linalg.svd(np.asarray(m, dtype=np.float64))
    r = u @ vt
    if np.linalg.det(r) < 0:
        u[:, -1] *= -1
        r = u @ vt
    return r


def homography_to_rotation(h: np.ndarray, k1: np.ndarray, k2: np.ndarray) -> np.ndarray:
    """Rotation R with H ~ K2 R K1^-1 (H maps camera-1 pixels to camera-2 pixels).

    Exact for a pure rotation about the camera centre (or structure at infinity); the scale of
    H is removed and the result projected onto SO(3).
    """
    m = np.linalg.inv(k2) @ np.asarray(h, dtype=np.float64) @ k1
    d = np.linalg.det(m)
    if not np.isfinite(d) or abs(d) < 1e-12:
        raise CalibrationError("degenerate homography: it has no rotation part")
    m = m / np.cbrt(d)
    return project_to_so3(m)


def rotation_between_rays(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation R minimising sum |b_i - R a_i|^2 over unit rays (Kabsch / Wahba)."""
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    return project_to_so3(b.T @ a)


def rotation_from_warp(w: np.ndarray, k: np.ndarray, mask: np.ndarray,
                       step: int = 8) -> np.ndarray:
    """The rotation whose image motion best matches an image warp (2x3 or 3x3) over ``mask``.

    A Euclidean or affine warp is no rotation homography, and projecting its matrix onto SO(3)
    halves the pan and tilt; fitting rays through the warped pixels does not.
    """
    wm = np.eye(3)
    wm[: w.shape[0]] = w
    v, u = np.nonzero(mask[::step, ::step])
    x = np.stack([u * step, v * step, np.ones(u.size)], 1).astype(np.float64)
    if x.shape[0] < 3:
        raise CalibrationError("warp-to-rotation: too few valid pixels")
    y = x @ wm.T
    kinv = np.linalg.inv(k)
    return rotation_between_rays(x @ kinv.T, (y / y[:, 2:3]) @ kinv.T)


def rotation_vector(r: np.ndarray) -> np.ndarray:
    v, _ = cv2.Rodrigues(np.asarray(r, dtype=np.float64))
    return v.ravel()


def rotation_from_vector(v: np.ndarray) -> np.ndarray:
    r, _ = cv2.Rodrigues(np.asarray(v, dtype=np.float64).reshape(3, 1))
    return r


def pinhole(cam: CameraModel) -> CameraModel:
    """The camera without its distortion: the image plane every alignment works in."""
    # one per camera object, so its rays are computed once too
    return cam.cached("_pinhole",
                      lambda: CameraModel(cam.width, cam.height, cam.K.copy(), np.zeros(5)))


def _undistort_maps(cam: CameraModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    uv, _ = cam.project(pinhole(cam).rays().reshape(-1, 3))
    mx = uv[:, 0].reshape(cam.height, cam.width).astype(np.float32)
    my = uv[:, 1].reshape(cam.height, cam.width).astype(np.float32)
    valid = (mx >= 0) & (my >= 0) & (mx <= cam.width - 1) & (my <= cam.height - 1)
    return mx, my, valid


def undistort_image(img: np.ndarray, cam: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """Resample ``img`` (seen by ``cam``) into ``pinhole(cam)``; returns image and valid mask."""
    if not cam.has_distortion:
        return img.astype(np.float32), np.ones(img.shape[:2], bool)
    mx, my, valid = cam.cached("_undistort_maps", lambda: _undistort_maps(cam))
    out = cv2.remap(img.astype(np.float32), mx, my, cv2.INTER_LINEAR,
                    borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return out, valid.copy()


# --- images ------------------------------------------------------------------------------


def event_image(x: np.ndarray, y: np.ndarray, width: int, height: int) -> np.ndarray:
    """Events per pixel (both polarities), float32 (height, width)."""
    x = np.asarray(x, dtype=np.int64)
    y = np.asarray(y, dtype=np.int64)
    ok = (x >= 0) & (y >= 0) & (x < width) & (y < height)
    counts = np.bincount(y[ok] * width + x[ok], minlength=width * height)
    return counts.reshape(height, width).astype(np.float32)


def grey(rgb: np.ndarray) -> np.ndarray:
    rgb = np.asarray(rgb, dtype=np.float32)
    return rgb[..., 0] * 0.299 + rgb[..., 1] * 0.587 + rgb[..., 2] * 0.114


def masked_blur(img: np.ndarray, mask: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian blur that ignores masked-out pixels (normalized convolution)."""
    if sigma <= 0:
        return np.where(mask, img, 0).astype(np.float32)
    m = mask.astype(np.float32)
    num = cv2.GaussianBlur(np.where(mask, img, 0).astype(np.float32), (0, 0), sigma)
    den = cv2.GaussianBlur(m, (0, 0), sigma)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = np.where(den > 1e-3, num / den, 0)
    return out.astype(np.float32)


def log_edges(grey_img: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Gradient magnitude of log intensity: where an event camera fires when things move."""
    lg = np.log(np.maximum(grey_img.astype(np.float32), 1.0) / 255.0)
    lg = masked_blur(lg, mask, 0.7)
    gx = cv2.Sobel(lg, cv2.CV_32F, 1, 0, ksize=3) / 8
    gy = cv2.Sobel(lg, cv2.CV_32F, 0, 1, ksize=3) / 8
    return np.sqrt(gx * gx + gy * gy)


def predicted_events(grey_img: np.ndarray, mask: np.ndarray, pin: CameraModel,
                     omega_cam: np.ndarray | None, min_rate: float = 0.1) -> np.ndarray:
    """Where events fire: |grad log I . flow| for the rotational flow of ``omega_cam`` (rad/s,
    camera frame), or |grad log I| when the rotation is too slow to dominate the flow.

    Edges parallel to the motion make no events; predicting that keeps them from pulling the
    alignment.
    """
    lg = np.log(np.maximum(grey_img.astype(np.float32), 1.0) / 255.0)
    lg = masked_blur(lg, mask, 0.7)
    gx = cv2.Sobel(lg, cv2.CV_32F, 1, 0, ksize=3) / 8
    gy = cv2.Sobel(lg, cv2.CV_32F, 0, 1, ksize=3) / 8
    if omega_cam is None or np.linalg.norm(omega_cam) < min_rate:
        return np.sqrt(gx * gx + gy * gy)
    r = pin.rays()
    pdot = -np.cross(np.asarray(omega_cam, dtype=np.float64), r)  # static points, rotating camera
    fx, fy = pin.K[0, 0], pin.K[1, 1]
    du = fx * (pdot[..., 0] - r[..., 0] * pdot[..., 2])
    dv = fy * (pdot[..., 1] - r[..., 1] * pdot[..., 2])
    speed = np.sqrt(du * du + dv * dv)
    speed = np.where(speed > 0, speed, 1.0)
    return np.abs(gx * du / speed + gy * dv / speed).astype(np.float32)


def observed_feature(kind: str, img: np.ndarray) -> np.ndarray:
    """The signal compared with the prediction: APS grey, or compressed event counts."""
    if kind == "grey":
        return img.astype(np.float32)
    return np.sqrt(img.astype(np.float32))


def depth_edges(depth: np.ndarray, rel: float = 0.05) -> np.ndarray:
    """Pixels next to a depth discontinuity (relative jump above ``rel``) or a hole."""
    d = depth.astype(np.float64)
    e = np.zeros(d.shape, bool)
    for axis in (0, 1):
        a = np.take(d, range(d.shape[axis] - 1), axis=axis)
        b = np.take(d, range(1, d.shape[axis]), axis=axis)
        valid = (a > 0) & (b > 0)
        jump = valid & (np.abs(a - b) > rel * np.minimum(a, b))
        sl_a = [slice(None)] * 2
        sl_b = [slice(None)] * 2
        sl_a[axis] = slice(0, -1)
        sl_b[axis] = slice(1, None)
        # mark the nearer side: the silhouette of the foreground
        e[tuple(sl_a)] |= jump & (a < b)
        e[tuple(sl_b)] |= jump & (b < a)
    return e


# --- one frame pair ----------------------------------------------------------------------


@dataclass
class Pair:
    """One synchronized frame pair of a recording, in the D435i's and the camera's images."""

    depth_m: np.ndarray  # d435i_depth, float32 metres
    rgb: np.ndarray  # d435i_color, uint8 (H, W, 3)
    observed: np.ndarray  # camera image as recorded (distorted): APS grey or event counts
    kind: str  # "grey" or "events"
    where: str = ""  # recording and sample, for messages
    omega_ref: np.ndarray | None = None  # rig angular velocity at the RGB time (rad/s, ref frame)
    dt_us: float = 0.0  # observation time minus RGB time (reference clock)


@dataclass
class Geometry:
    """The cameras involved and the fixed D435i transforms (ref = d435i_color)."""

    depth_cam: CameraModel
    color_cam: CameraModel
    cam: CameraModel
    T_ref_depth: np.ndarray  # noqa: N815
    T_ref_color: np.ndarray = field(default_factory=lambda: np.eye(4))  # noqa: N815


@dataclass
class Prepared:
    """A pair rendered at the prior: predicted pinhole view and its 3D points."""

    depth: np.ndarray  # predicted depth in pinhole(cam)
    pred: np.ndarray  # predicted feature image (pinhole), float32
    pred_valid: np.ndarray
    pred_grey: np.ndarray  # uint8, for feature matching
    obs: np.ndarray  # observed feature image (pinhole)
    obs_valid: np.ndarray
    obs_grey: np.ndarray  # uint8, for feature matching / figures
    kind: str
    where: str
    motion: np.ndarray  # rotation of the camera from the RGB time to the observation's
    omega_cam: np.ndarray | None  # camera angular velocity (rad/s), None without a gyro
    dt_s: float  # observation time minus RGB time
    fine_pred: np.ndarray  # what the fine stage compares: log-intensity edges (grey) or the
    fine_obs: np.ndarray  # predicted event image (events), and the observation's counterpart


def prepare_pair(pair: Pair, geo: Geometry, T_cam_ref: np.ndarray) -> Prepared:  # noqa: N803
    """Render the pair's predicted view at ``T_cam_ref`` and undistort its observation."""
    pin = pinhole(geo.cam)
    T_cam_depth = T_cam_ref @ geo.T_ref_depth  # noqa: N806
    depth = DepthReprojector(geo.depth_cam, pin, T_cam_depth)(pair.depth_m)
    occ_cam = geo.color_cam.scaled(geo.depth_cam.width,
                                   round(geo.color_cam.height * geo.depth_cam.width
                                         / geo.color_cam.width))
    occ = DepthReprojector(geo.depth_cam, occ_cam,
                           invert_transform(geo.T_ref_color) @ geo.T_ref_depth)(pair.depth_m)
    T_color_cam = invert_transform(geo.T_ref_color) @ invert_transform(T_cam_ref)  # noqa: N806
    rgb = RgbReprojector(geo.color_cam, pin, T_color_cam)(pair.rgb, depth, occ)
    g = grey(rgb)
    valid = (depth > 0) & rgb.any(axis=2)
    valid = cv2.erode(valid.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    omega_cam = None
    motion = np.eye(3)
    if pair.omega_ref is not None:
        omega_cam = T_cam_ref[:3, :3] @ np.asarray(pair.omega_ref, dtype=np.float64)
        # body-frame rotation over dt: static points turn the other way in the camera
        motion = rotation_from_vector(-omega_cam * pair.dt_us * 1e-6)
    obs_img, obs_valid = undistort_image(pair.observed, geo.cam)
    obs_valid = cv2.erode(obs_valid.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    if pair.kind == "grey":
        pred = g
        obs_grey = np.clip(obs_img, 0, 255).astype(np.uint8)
    else:
        pred = predicted_events(g, valid, pin, omega_cam)
        o = observed_feature("events", obs_img)
        top = float(np.percentile(o[obs_valid], 99.5)) if obs_valid.any() else 1.0
        obs_grey = np.clip(o * 255 / max(top, 1e-6), 0, 255).astype(np.uint8)
    obs = observed_feature(pair.kind, obs_img) if pair.kind == "events" else obs_img
    if pair.kind == "grey":
        # edges, not intensities: the APS and the colour camera's grey differ per surface
        # (tint, response), which no global gain absorbs, while their edges sit together
        fine_pred, fine_obs = log_edges(g, valid), log_edges(obs_img, obs_valid)
    else:
        fine_pred, fine_obs = pred, obs
    return Prepared(depth, pred.astype(np.float32), valid,
                    np.clip(g, 0, 255).astype(np.uint8), obs.astype(np.float32), obs_valid,
                    obs_grey, pair.kind, pair.where, motion, omega_cam, pair.dt_us * 1e-6,
                    fine_pred.astype(np.float32),
                    fine_obs.astype(np.float32))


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
    return p.motion.T @ homography_to_rotation(h, k, k), f"{int(inl.sum())}/{len(good)} inliers"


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


# --- fine alignment ----------------------------------------------------------------------


def _bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``img`` (H, W) or (H, W, C) at (u, v): (N,) or (N, C)."""
    h, w = img.shape[:2]
    u0 = np.clip(np.floor(u).astype(np.int64), 0, w - 2)
    v0 = np.clip(np.floor(v).astype(np.int64), 0, h - 2)
    a = u - u0
    b = v - v0
    if img.ndim == 3:
        a, b = a[:, None], b[:, None]
    return ((1 - a) * (1 - b) * img[v0, u0] + a * (1 - b) * img[v0, u0 + 1]
            + (1 - a) * b * img[v0 + 1, u0] + a * b * img[v0 + 1, u0 + 1])


def _project(k: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    z = p[:, 2]
    return k[0, 0] * p[:, 0] / z + k[0, 2], k[1, 1] * p[:, 1] / z + k[1, 2]


@dataclass
class PairSamples:
    points: np.ndarray  # (N, 3) predicted-view points, prior camera frame
    a: np.ndarray  # predicted feature at the level's blur
    field: np.ndarray  # (H, W, 3): observed feature at the level's blur, its x and y gradient
    obs_valid: np.ndarray
    omega: np.ndarray | None  # camera angular velocity, for the motion over dt (+ event lag)
    dt_s: float
    lagged: bool  # an event observation: its edges trail by the estimated event lag

    @property
    def obs(self) -> np.ndarray:
        return self.field[..., 0]

    def lag_axis(self) -> np.ndarray:
        """d(rotation vector of the motion)/d(lag angle): a positive lag shows the scene as it
        was a moment earlier (static points turn with the camera's rotation, back in time)."""
        n = 0.0 if self.omega is None or not self.lagged else np.linalg.norm(self.omega)
        return self.omega / n if n > 0 else np.zeros(3)

    def motion(self, lag_rad: float) -> np.ndarray:
        if self.omega is None:
            return np.eye(3)
        return rotation_from_vector(-self.omega * self.dt_s + self.lag_axis() * lag_rad)


def _level_samples(p: Prepared, pin: CameraModel, sigma: float, max_points: int) -> PairSamples:
    pred = masked_blur(p.fine_pred, p.pred_valid, sigma)
    obs = masked_blur(p.fine_obs, p.obs_valid, sigma)
    sel = p.pred_valid & ~depth_edges(p.depth)
    sel = cv2.erode(sel.astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
    iv, iu = np.nonzero(sel)
    if iv.size > max_points:
        # keep the most informative pixels: strong predicted gradients
        gmag = np.hypot(cv2.Sobel(pred, cv2.CV_32F, 1, 0), cv2.Sobel(pred, cv2.CV_32F, 0, 1))
        order = top_indices(gmag[iv, iu], max_points)
        iv, iu = iv[order], iu[order]
    rays = pin.rays()[iv, iu]
    pts = rays * p.depth[iv, iu, None].astype(np.float64)
    a = pred[iv, iu].astype(np.float64)
    gx = cv2.Sobel(obs, cv2.CV_32F, 1, 0, ksize=3) / 8
    gy = cv2.Sobel(obs, cv2.CV_32F, 0, 1, ksize=3) / 8
    return PairSamples(pts, a, np.dstack([obs, gx, gy]), p.obs_valid, p.omega_cam, p.dt_s,
                    p.kind == "events")


def level_blur_px(blur_px: float, pin: CameraModel) -> float:
    """A configured blur level (pixels at a DAVIS346-like focal length of 255 px) in ``pin``'s
    pixels. The fine stage and the scores take a level's blur from here alone, so the finest
    level's memoised samples are found again by the same number."""
    return float(blur_px) * max(pin.K[0, 0] / 255.0, 0.5)


class LevelSamples:
    """Every pair's fine-stage samples at one blur, memoised for the last blur asked: the
    finest level's serve its refinement and both alignment scores (each set is a few
    full-size blurred images a pair, so only one is kept)."""

    def __init__(self, prepared: list[Prepared], pin: CameraModel, max_points: int) -> None:
        self.prepared, self.pin, self.max_points = prepared, pin, max_points
        self._sigma: float | None = None
        self._samples: list[PairSamples] = []

    def __call__(self, sigma: float) -> list[PairSamples]:
        if sigma != self._sigma:
            self._samples = []  # free the last level before building the next
            self._samples = [_level_samples(p, self.pin, sigma, self.max_points)
                             for p in self.prepared]
            self._sigma = sigma
        return self._samples


def top_indices(values: np.ndarray, k: int) -> np.ndarray:
    """Indices of the ``k`` largest values, largest first, ties in index order: what
    ``np.argsort(-values, kind="stable")[:k]`` gives, sorting only the candidates."""
    if k >= values.size:
        return np.argsort(-values, kind="stable")
    kth = np.partition(values, values.size - k)[values.size - k]
    cand = np.flatnonzero(values >= kth)
    return cand[np.argsort(-values[cand], kind="stable")][:k]


def _normalize(x: np.ndarray) -> np.ndarray:
    s = x.std()
    return (x - x.mean()) / (s if s > 0 else 1.0)


def alignment_score(samples: list[PairSamples], pin: CameraModel, rot: np.ndarray,
                    trans: np.ndarray, lag_rad: float = 0.0) -> float:
    """Mean over pairs of the correlation between prediction and observation after (R, t)."""
    scores = []
    for s in samples:
        q = (s.points @ rot.T + trans) @ s.motion(lag_rad).T
        u, v = _project(pin.K, q)
        inside = _inside(s, u, v, q)
        if inside.sum() < 50:
            continue
        b = _bilinear(s.obs, u[inside], v[inside])
        scores.append(float(np.mean(_normalize(s.a[inside]) * _normalize(b))))
    return float(np.mean(scores)) if scores else float("nan")


def _inside(s: PairSamples, u: np.ndarray, v: np.ndarray, q: np.ndarray) -> np.ndarray:
    h, w = s.obs.shape
    ok = (q[:, 2] > 1e-3) & (u >= 0) & (v >= 0) & (u <= w - 1) & (v <= h - 1)
    ui = np.clip(np.rint(u).astype(np.int64), 0, w - 1)
    vi = np.clip(np.rint(v).astype(np.int64), 0, h - 1)
    return ok & s.obs_valid[vi, ui]


def refine_fine(prepared: list[Prepared], pin: CameraModel, rot0: np.ndarray,
                options: dict, level_samples: LevelSamples | None = None,
                ) -> tuple[np.ndarray, np.ndarray, float, list[dict]]:
    """Joint robust Gauss-Newton over all pairs for the correction (R, t) of the prior, and
    for event pairs the event lag: returns (R, t, lag_rad, levels).

    The correction acts on points of the prior camera frame: p_true = R p_prior + t. Events
    fire once the log intensity has changed by the contrast threshold, so an event image
    shows edges a little behind where they are: past the middle of an edge's ramp, by a
    fraction of its width. That lag is a distance in the image, not a time (on mmid.synth
    about 0.5 px whether the camera turns at 0.6 or 1.5 rad/s), so it is one angle shared by
    all pairs along each pair's turn (M_k = exp(-omega_k dt_k + lag w_k), w_k the unit turn
    axis, lag > 0 when edges trail), kept apart from the rotation by the pairs' different
    turn directions, under a Gaussian prior of event_lag_prior_s at the pairs' median rate.
    ``level_samples`` (of ``prepared``) is where the samples of each level come from.
    """
    if level_samples is None:
        level_samples = LevelSamples(prepared, pin, int(options["max_points"]))
    estimate_t = options["estimate"] == "pose"
    rot, trans = rot0.copy(), np.zeros(3)
    nbase = 6 if estimate_t else 3
    rates = [float(np.linalg.norm(p.omega_cam)) for p in prepared
             if p.kind == "events" and p.omega_cam is not None]
    use_lag = float(options["event_lag_prior_s"]) > 0 and any(r > 0 for r in rates)
    npar = nbase + (1 if use_lag else 0)
    lag_sd = float(options["event_lag_prior_s"]) * (float(np.median(rates)) if rates else 0.0)
    lag = 0.0
    levels = []
    blur_fine = float(options["blur_px"][-1])
    for sigma0 in options["blur_px"]:
        sigma = level_blur_px(sigma0, pin)
        samples = level_samples(sigma)
        # the level is done once a step moves the image by a small fraction of its blur:
        # at the finest level step_tol_px, far below what the edges locate (converging
        # further took up to three times the iterations for no change in the result)
        tol_px = float(options["step_tol_px"]) * (float(sigma0) / blur_fine if blur_fine > 0
                                                  else 1.0)
        depths = [s.points[:, 2] for s in samples if len(s.points)]
        z_typ = float(np.median(np.concatenate(depths))) if depths else 1.0
        it = 0
        for it in range(int(options["iterations"])):  # noqa: B007 - reported below
            hess = np.zeros((npar + 2 * len(samples),) * 2)
            grad = np.zeros(npar + 2 * len(samples))
            sq, n_all = 0.0, 0
            for j, s in enumerate(samples):
                m = s.motion(lag)
                q = (s.points @ rot.T + trans) @ m.T
                u, v = _project(pin.K, q)
                ok = _inside(s, u, v, q)
                if ok.sum() < 50:
                    continue
                q, u, v = q[ok], u[ok], v[ok]
                bg = _bilinear(s.field, u, v)
                b = bg[:, 0]
                a = s.a[ok]
                mu_a, sd_a = a.mean(), a.std() or 1.0
                mu_b, sd_b = b.mean(), b.std() or 1.0
                an = (a - mu_a) / sd_a
                bn = (b - mu_b) / sd_b
                gxs = bg[:, 1] / sd_b
                gys = bg[:, 2] / sd_b
                # d(u, v)/d(rotation, translation) for a left perturbation of the points
                x, y, z = q[:, 0], q[:, 1], q[:, 2]
                fx, fy = pin.K[0, 0], pin.K[1, 1]
                du = np.stack([-fx * x * y / z**2, fx * (1 + x**2 / z**2), -fx * y / z,
                               fx / z, np.zeros_like(z), -fx * x / z**2], 1)
                dv = np.stack([-fy * (1 + y**2 / z**2), fy * x * y / z**2, fy * x / z,
                               np.zeros_like(z), fy / z, -fy * y / z**2], 1)
                jf = gxs[:, None] * du[:, :nbase] + gys[:, None] * dv[:, :nbase]
                jg = np.zeros((jf.shape[0], npar))
                # the correction acts before the pair's motion M: M exp(d) = exp(M d) M
                jg[:, :3] = jf[:, :3] @ m
                if estimate_t:
                    jg[:, 3:6] = jf[:, 3:6] @ m
                if use_lag and s.lagged and s.omega is not None:
                    # d/d(lag) of exp(axis lag) q: a left rotation about the lag axis
                    jg[:, nbase] = jf[:, :3] @ s.lag_axis()
                # residual: gain * an + bias - bn, the gain at its least-squares value (the
                # correlation); Jacobian wrt (xi, gain, bias) so the step projects them out
                gain = float(np.clip(np.mean(an * bn), 0.05, 1.0))
                r = gain * an - bn
                mad = np.median(np.abs(r)) * 1.4826 + 1e-9
                c = 1.345 * mad
                wgt = np.minimum(1.0, c / np.maximum(np.abs(r), 1e-12))
                # the pair's rows touch the shared parameters and its own gain and bias
                # only: its block of the normal equations, scattered into place
                jac = np.empty((r.size, npar + 2))
                jac[:, :npar] = -jg
                jac[:, npar] = an
                jac[:, npar + 1] = 1.0
                cols = np.r_[:npar, npar + 2 * j, npar + 2 * j + 1]
                hess[np.ix_(cols, cols)] += jac.T @ (jac * wgt[:, None])
                grad[cols] += jac.T @ (wgt * r)
                sq += float(np.sum(wgt * r * r))
                n_all += r.size
            if n_all == 0:
                raise CalibrationError("no predicted pixel lands in the observed images")
            s2 = sq / n_all
            if estimate_t:
                prior = s2 / float(options["translation_prior_m"]) ** 2
                hess[3:6, 3:6] += np.eye(3) * prior
                grad[3:6] += prior * trans
            if use_lag:
                prior = s2 / lag_sd ** 2
                hess[nbase, nbase] += prior
                grad[nbase] += prior * lag
            hess[np.diag_indices_from(hess)] += 1e-9
            step = -np.linalg.solve(hess, grad)
            dr = rotation_from_vector(step[:3])
            rot = dr @ rot
            trans = dr @ trans + (step[3:6] if estimate_t else 0.0)
            if use_lag:
                lag += float(step[nbase])
            log.debug("blur %.1f px, iteration %d: step %.2e rad, %.2e m, lag %.2e rad",
                      sigma, it + 1, np.linalg.norm(step[:3]),
                      np.linalg.norm(step[3:6]) if estimate_t else 0.0,
                      step[nbase] if use_lag else 0.0)
            # the lag is an image angle too: its step moves the event pairs' edges
            moved_px = pin.K[0, 0] * max(np.linalg.norm(step[:3]),
                                         np.linalg.norm(step[3:6]) / z_typ if estimate_t else 0.0,
                                         abs(float(step[nbase])) if use_lag else 0.0)
            if moved_px < tol_px:
                break
        levels.append({"blur_px": sigma, "iterations": it + 1,
                       "rotation_deg": rotation_angle_deg(rot),
                       "translation_m": float(np.linalg.norm(trans)),
                       "event_lag_px": lag * pin.K[0, 0]})
    return rot, trans, lag, levels


def _robust_rotation_mean(rots: list[np.ndarray], tol_deg: float = 0.5) -> tuple[np.ndarray, list[bool]]:
    vecs = np.array([rotation_vector(r) for r in rots])
    med = np.median(vecs, axis=0)
    keep = [rotation_angle_deg(rotation_from_vector(v).T @ rotation_from_vector(med)) <= tol_deg
            for v in vecs]
    if not any(keep):
        return rotation_from_vector(med), keep
    # chordal mean of the inliers
    m = sum(rotation_from_vector(v) for v, k in zip(vecs, keep, strict=True) if k)
    return project_to_so3(m), keep


# --- before/after figures ----------------------------------------------------------------


def edge_distance_px(prepared: list[Prepared], geo: Geometry, pairs: list[Pair],
                     T_cam_ref: np.ndarray, cap_px: float = 5.0) -> float:  # noqa: N803
    """Mean distance (px, each capped at ``cap_px``) from reprojected depth edges to the
    nearest observed edge: the depth-edge reprojection error measurable without ground truth
    (silhouettes usually show as image edges, so it is a proxy, not the truth's figure).
    """
    pin = pinhole(geo.cam)
    dists = []
    for p, pair in zip(prepared, pairs, strict=True):
        t = make_transform(p.motion, np.zeros(3)) @ T_cam_ref
        depth = DepthReprojector(geo.depth_cam, pin, t @ geo.T_ref_depth)(pair.depth_m)
        e = depth_edges(depth) & p.obs_valid
        obs_edges = _observed_edges(p)
        if not e.any() or not obs_edges.any():
            continue
        dt = cv2.distanceTransform((~obs_edges).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        dists.append(np.minimum(dt[e], cap_px))
    if not dists:
        return float("nan")
    return float(np.mean(np.concatenate(dists)))


def _observed_edges(p: Prepared) -> np.ndarray:
    img = cv2.GaussianBlur(p.obs_grey, (0, 0), 1.0)
    e = cv2.Canny(img, 30, 90) > 0
    return e & p.obs_valid


# --- the whole estimate for one camera ---------------------------------------------------


def choose_estimate(estimate: str, focal_px: float, pose_min_focal_px: float) -> str:
    """``pose`` or ``rotation``; ``auto`` is pose where the camera's focal length (pixels)
    reaches ``pose_min_focal_px``, rotation below it.

    Why: a translation error of the mounting shows as parallax of about f * dt / z between
    near and far structure, and only where that is well above what the event image locates
    (a fraction of a pixel) does the pose fit find the translation instead of absorbing model
    error into it. Measured on the four demo rows (benchmarks/results/calibrate.md): the EVK4
    at f = 250 px (320x180) is worse in pose (0.07-0.27 deg) than rotation-only (0.09-0.18);
    at its native f = 1000 px pose reaches 0.017-0.077 deg, rotation-only 0.054-0.149.
    """
    if estimate == "auto":
        return "pose" if focal_px >= pose_min_focal_px else "rotation"
    return estimate


def calibrate_camera(pairs: list[Pair], geo: Geometry, T_prior: np.ndarray,  # noqa: N803
                     options: dict, name: str = "camera") -> dict:
    """Refine ``T_cam_ref`` from the prior on ``pairs``; the prior is kept (and flagged) when
    there is too little evidence or the result is refused. Returns the calibration entry
    (without intrinsics) plus ``_prepared`` for the figures.
    """
    opts = {**DEFAULTS, **options}
    pin = pinhole(geo.cam)
    opts["estimate"] = choose_estimate(opts["estimate_by_camera"].get(name, opts["estimate"]),
                                       float(pin.K[0, 0]), float(opts["pose_min_focal_px"]))
    prepared = [prepare_pair(p, geo, T_prior) for p in pairs]
    entry: dict = {"T_cam_ref_prior": T_prior.tolist(), "refined": False, "flag": None,
                   "estimate": opts["estimate"], "pairs": [],
                   "method": "homography (coarse) + depth-aware photometric "
                   f"alignment ({opts['estimate']})"}
    coarse = []
    for p in prepared:
        r, why = coarse_rotation(p, pin.K)
        entry["pairs"].append({"where": p.where, "coarse": why,
                               "coarse_rotation_deg": None if r is None
                               else rotation_angle_deg(r)})
        if r is not None:
            coarse.append(r)
    sigma_fine = level_blur_px(opts["blur_px"][-1], pin)
    level_samples = LevelSamples(prepared, pin, int(opts["max_points"]))

    def prior_scores() -> dict:
        # scored after the refinement where there is one: it leaves the finest level's
        # samples memoised
        return {"edge_alignment": alignment_score(level_samples(sigma_fine), pin, np.eye(3),
                                                  np.zeros(3)),
                "edge_distance_px": edge_distance_px(prepared, geo, pairs, T_prior)}

    result_T = T_prior  # noqa: N806
    if len(pairs) < int(opts["min_pairs"]):
        before = entry["before"] = prior_scores()
        entry["flag"] = (f"only {len(pairs)} usable frame pairs "
                         f"(min_pairs {opts['min_pairs']}): prior kept")
    else:
        if coarse:
            rot0, keep = _robust_rotation_mean(coarse)
            entry["coarse_pairs_agreeing"] = int(sum(keep))
        else:
            rot0 = np.eye(3)
            entry["coarse_pairs_agreeing"] = 0
        entry["coarse_rotation_deg"] = rotation_angle_deg(rot0)
        rot, trans, lag, levels = refine_fine(prepared, pin, rot0, opts, level_samples)
        before = entry["before"] = prior_scores()
        entry["levels"] = levels
        entry["event_lag_px"] = lag * pin.K[0, 0]
        # the same lag as a time at the event pairs' median rate (0 without event pairs)
        rates = [np.linalg.norm(p.omega_cam) for p in prepared
                 if p.kind == "events" and p.omega_cam is not None]
        entry["event_lag_us"] = lag / float(np.median(rates)) * 1e6 if lag and rates else 0.0
        corr = make_transform(rot, trans)
        cand = corr @ T_prior
        after = {"edge_alignment": alignment_score(level_samples(sigma_fine), pin, rot, trans,
                                                   lag_rad=lag),
                 "edge_distance_px": edge_distance_px(prepared, geo, pairs, cand)}
        entry["candidate"] = after
        entry["correction_rotation_deg"] = rotation_angle_deg(rot)
        entry["correction_translation_m"] = float(np.linalg.norm(trans))
        if rotation_angle_deg(rot) > float(opts["max_rotation_deg"]):
            entry["flag"] = (f"refinement rotates {rotation_angle_deg(rot):.2f} deg from the "
                             f"prior, beyond max_rotation_deg {opts['max_rotation_deg']}")
        elif np.linalg.norm(trans) > float(opts["max_translation_m"]):
            entry["flag"] = (f"refinement moves {np.linalg.norm(trans) * 1000:.1f} mm from "
                             f"the prior, beyond max_translation_m {opts['max_translation_m']}")
        elif not after["edge_alignment"] >= float(opts["min_alignment"]):
            entry["flag"] = (f"the observations do not match the prediction: edge alignment "
                             f"{after['edge_alignment']:.4f} after refinement, below "
                             f"min_alignment {opts['min_alignment']}")
        elif not (after["edge_alignment"] >= before["edge_alignment"]
                  + float(opts["min_improvement"])):
            entry["flag"] = (f"refinement does not improve the edge alignment "
                             f"({before['edge_alignment']:.4f} -> {after['edge_alignment']:.4f},"
                             f" min_improvement {opts['min_improvement']})")
        else:
            result_T = cand  # noqa: N806
            entry["refined"] = True
    if entry["flag"]:
        log.warning("%s: %s", name, entry["flag"])
        entry["after"] = before
    else:
        entry["after"] = entry["candidate"]
        log.info("%s: refined by %.3f deg, %.1f mm; edge alignment %.4f -> %.4f, edge distance "
                 "%.2f -> %.2f px", name, entry["correction_rotation_deg"],
                 1000 * entry["correction_translation_m"], before["edge_alignment"],
                 entry["after"]["edge_alignment"], before["edge_distance_px"],
                 entry["after"]["edge_distance_px"])
    entry["T_cam_ref"] = np.asarray(result_T).tolist()
    entry["_prepared"] = prepared
    return entry


# --- I/O: the frame pairs of a session ---------------------------------------------------


def read_event_window(path: Path, t0: int, t1: int) -> tuple[np.ndarray, np.ndarray]:
    """x, y of the events with ``t0 <= t < t1`` of a time-sorted events parquet.

    Only the row groups whose ``t`` statistics overlap the window are read.
    """
    try:
        f = pq.ParquetFile(path)
    except (OSError, ValueError) as exc:
        raise MmidError(f"{path}: cannot read the events: {exc}") from exc
    md = f.metadata
    t_col = f.schema_arrow.get_field_index("t")
    groups = []
    for g in range(md.num_row_groups):
        st = md.row_group(g).column(t_col).statistics
        if st is None or not st.has_min_max or (st.max >= t0 and st.min < t1):
            groups.append(g)
    if not groups:
        return np.zeros(0, np.uint16), np.zeros(0, np.uint16)
    tab = f.read_row_groups(groups, columns=["t", "x", "y"])
    t = arrow.to_numpy(tab.column("t"))
    lo, hi = np.searchsorted(t, t0, side="left"), np.searchsorted(t, t1, side="left")
    return arrow.to_numpy(tab.column("x"))[lo:hi], arrow.to_numpy(tab.column("y"))[lo:hi]


def _frame_table(ingest_dir: Path, stream: str) -> tuple[np.ndarray, np.ndarray]:
    path = ingest_dir / "frames" / f"{stream}.parquet"
    try:
        tab = arrow.read_parquet(path, columns=["index", "t"])
    except (OSError, ValueError, KeyError) as exc:
        raise MmidError(f"{path}: cannot read the {stream} frame index: {exc}") from exc
    return arrow.to_numpy(tab.column("index")).astype(np.int64), arrow.to_numpy(tab.column("t"))


def _gyro_at(ingest_dir: Path, t_ref: np.ndarray) -> np.ndarray | None:
    """D435i gyro (rad/s, IMU frame) at reference times, (N, 3); None without an IMU stream."""
    path = ingest_dir / "imu" / "d435i_imu.parquet"
    if not path.exists():
        return None
    tab = arrow.read_parquet(path, columns=["t", "gx", "gy", "gz"])
    t = arrow.to_numpy(tab.column("t")).astype(np.float64)
    if t.size < 2:
        return None
    tq = np.asarray(t_ref, dtype=np.float64)
    return np.stack([np.interp(tq, t, arrow.to_numpy(tab.column(c)))
                     for c in ("gx", "gy", "gz")], 1)


def _event_counts(ingest_dir: Path, cam: str, t0: np.ndarray, t1: np.ndarray) -> np.ndarray:
    """Events in each window [t0, t1): from the time index where there is one (to its step),
    else from the ``t`` column."""
    info_path = ingest_dir / "events" / f"{cam}.json"
    index_path = ingest_dir / "events" / f"{cam}.index.npy"
    info = read_json(info_path) if info_path.exists() else {}
    if index_path.exists() and info.get("index_step_us"):
        index = np.load(index_path)
        step = int(info["index_step_us"])
        base = int(info.get("index_t0_us", info.get("t0_us", 0)))

        def row(t: np.ndarray) -> np.ndarray:
            k = np.clip((t - base) // step, 0, index.size - 1)
            return index[k]

        return row(t1) - row(t0)
    tt = arrow.to_numpy(arrow.read_parquet(ingest_dir / "events" / f"{cam}.parquet",
                                           columns=["t"]).column("t"))
    return np.searchsorted(tt, t1) - np.searchsorted(tt, t0)


def _camera_size(ingest_dir: Path, cam: str) -> tuple[int, int] | None:
    info = ingest_dir / "events" / f"{cam}.json"
    if info.exists():
        d = read_json(info)
        return int(d["width"]), int(d["height"])
    frames = ingest_dir / "frames" / f"{cam}.npy"
    if frames.exists():
        a = np.load(frames, mmap_mode="r")
        return int(a.shape[2]), int(a.shape[1])
    return None


def select_pairs(ingest_dir: Path, sync_json: Path, cam: str, n_pairs: int,
                 options: dict, r_ref_imu: np.ndarray | None = None) -> list[Pair]:
    """Up to ``n_pairs`` frame pairs of one recording for camera ``cam``, spread over time.

    The recording is cut into ``n_pairs`` spans and each gives one sample: for the DAVIS the
    one with the shortest gap between the RGB and the APS frame (weighted by the gyro rate;
    the gyro compensates rotation over the gap, not translation), for the EVK4 the fastest
    rotation among windows with enough events (rotational flow then dominates, which the
    predicted event image models). ``r_ref_imu`` rotates D435i gyro readings into the
    reference frame.
    """
    from mmid import sync

    clocks = sync.load_sync(sync_json)
    samples = sync.sample_times(ingest_dir, clocks, [cam])
    have_rgb = np.flatnonzero(np.asarray(samples["rgb_frame"]) >= 0)
    if have_rgb.size == 0:
        return []
    color_index, color_t = _frame_table(ingest_dir, "d435i_color")
    color_ref = clocks.get("d435i", sync.ClockMap.identity()).to_ref(color_t)
    pos_of = {int(i): k for k, i in enumerate(color_index)}
    rgb_rows = np.asarray(samples["rgb_frame"])[have_rgb]
    t_rgb = np.array([color_ref[pos_of[int(i)]] for i in rgb_rows], dtype=np.int64)
    gyro = _gyro_at(ingest_dir, t_rgb)
    rate = np.ones(t_rgb.size) if gyro is None else np.linalg.norm(gyro, axis=1) + 1e-3
    r_ref_imu = np.eye(3) if r_ref_imu is None else np.asarray(r_ref_imu, dtype=np.float64)
    half = int(options["event_window_us"]) // 2
    if cam == "davis":
        d_index, d_t = _frame_table(ingest_dir, "davis")
        d_ref = clocks[cam].to_ref(d_t)
        pos = sync.nearest_frames(t_rgb, d_ref, float(options["max_frame_dt_us"]))
        ok = pos >= 0
        dt = np.where(ok, d_ref[np.maximum(pos, 0)] - t_rgb, 0)
        # the gyro compensates rotation over the gap, not translation: prefer short gaps,
        # then slow turns (the compensation's error grows with the rate)
        cost = np.abs(dt) * (1.0 + rate)
        extra = np.where(ok, d_index[np.maximum(pos, 0)], -1)
    else:
        t_cam = clocks[cam].to_sensor(t_rgb)
        counts = _event_counts(ingest_dir, cam, t_cam - half, t_cam + half)
        ok = counts >= int(options["min_events"])
        extra = t_cam
        dt = np.zeros(t_rgb.size)
        # the fastest turn, whatever its axis: choosing pan and tilt in turn (so that both
        # edge directions show) helped estimate: pose but left the dim corridor's EVK4 edge
        # error at 1.0 px instead of 0.76 (benchmarks/results/calibrate.md)
        cost = -rate
    spans = np.array_split(np.arange(t_rgb.size), max(1, n_pairs))
    chosen = []
    for span in spans:
        span = span[ok[span]]
        if span.size:
            chosen.append(int(span[np.argmin(cost[span])]))  # first of equal costs
    size = _camera_size(ingest_dir, cam)
    depth = np.load(ingest_dir / "frames" / "d435i_depth.npy", mmap_mode="r")
    rgb = np.load(ingest_dir / "frames" / "d435i_color.npy", mmap_mode="r")
    scale = _depth_scale_of(ingest_dir)
    out = []
    if cam == "davis":
        aps = np.load(ingest_dir / "frames" / "davis.npy", mmap_mode="r")
    for c in chosen:
        s = int(have_rgb[c])
        where = f"{ingest_dir}: sample {s}"
        d = np.asarray(depth[int(samples["depth_frame"][s])], dtype=np.float32) * scale
        col = np.asarray(rgb[int(rgb_rows[c])])
        if cam == "davis":
            obs = np.asarray(aps[int(extra[c])], dtype=np.float32)
            kind = "grey"
        else:
            x, y = read_event_window(ingest_dir / "events" / f"{cam}.parquet",
                                     int(extra[c]) - half, int(extra[c]) + half)
            obs = event_image(x, y, *size)
            kind = "events"
        omega = None
        if gyro is not None:
            # the mean rate over the gap, for the motion compensation
            g = _gyro_at(ingest_dir, np.array([t_rgb[c] + dt[c] / 2.0]))[0]
            omega = r_ref_imu @ g
        out.append(Pair(d, col, obs, kind, where, omega, float(dt[c])))
    return out


def _depth_scale_of(ingest_dir: Path) -> float:
    info = ingest_dir / "camera_info" / "d435i_depth.json"
    if info.exists():
        s = read_json(info).get("depth_scale_m")
        if s:
            return float(s)
    return 0.001


def _intrinsics(rig_cam: CameraModel, ingest_dirs: list[Path], stream: str,
                size: tuple[int, int] | None, source: str) -> tuple[CameraModel, str]:
    """The camera model of a stream: camera_info where asked and present, else the rig's,
    rescaled to the stream's resolution."""
    if source == "camera_info":
        info = ingest_dirs[0] / "camera_info" / f"{stream}.json"
        if info.exists():
            d = read_json(info)
            if np.any(np.asarray(d.get("K", [0]), dtype=np.float64) != 0):
                return CameraModel.from_dict(d), f"camera_info ({info})"
    if size is None:
        return rig_cam, "rig"
    return rig_cam.scaled(*size), "rig" if size == (rig_cam.width, rig_cam.height) else \
        f"rig scaled to {size[0]}x{size[1]}"


def _frames_size(ingest_dir: Path, stream: str) -> tuple[int, int] | None:
    path = ingest_dir / "frames" / f"{stream}.npy"
    if not path.exists():
        return None
    a = np.load(path, mmap_mode="r")
    return int(a.shape[2]), int(a.shape[1])


def overlay_edges(depth: np.ndarray, rel: float = 0.2) -> np.ndarray:
    """Depth discontinuities for a figure: a relative jump within a 7x7 window, so a band of
    stereo dropouts along the edge (the D435i leaves them) does not hide it."""
    valid = depth > 0
    big = np.where(valid, depth, 0).astype(np.float32)
    small = np.where(valid, depth, 1e6).astype(np.float32)  # holes never the minimum
    k = np.ones((7, 7), np.uint8)
    hi = cv2.dilate(big, k)
    lo = cv2.erode(small, k)
    lo = np.where(lo < 1e6, lo, 0)
    return valid & (lo > 0) & (hi - lo > rel * lo) & (depth <= lo * (1 + rel / 2))


_OVERLAY_WIDTH = 480  # pixels per panel
_RED = (230, 38, 38)


def overlay_panel(obs_grey: np.ndarray, edges: np.ndarray, width: int) -> np.ndarray:
    """The observation in grey with ``edges`` in red, RGB uint8, scaled to ``width``: an
    output pixel is red where any edge pixel falls in it, so thin edges survive shrinking."""
    grey = drawing.resized(obs_grey, width)
    red = drawing.resized(edges.astype(np.uint8) * 255, width) > 0
    rgb = np.repeat(grey[..., None], 3, axis=2)
    rgb[red] = _RED
    return rgb


def _overlay_figure(path: Path, cam: str, entry: dict, geo: Geometry, pairs: list[Pair],
                    T_after: np.ndarray) -> None:  # noqa: N803
    """Depth edges at the prior and at the result over the first pair's observation, a PNG
    (drawn with OpenCV: matplotlib's import alone cost a fifth of a native-resolution fit)."""
    pin = pinhole(geo.cam)
    prepared = entry.get("_prepared") or []
    titles = (("before (prior)", np.asarray(entry["T_cam_ref_prior"]), "before"),
              ("after" if entry["refined"] else "after (refused: prior kept)", T_after, "after"))
    panels = []
    for title, t, key in titles:
        if prepared:
            p, pair = prepared[0], pairs[0]
            d = DepthReprojector(geo.depth_cam, pin, t @ geo.T_ref_depth)(pair.depth_m)
            img = overlay_panel(p.obs_grey, overlay_edges(d), _OVERLAY_WIDTH)
        else:
            img = np.full((round(geo.cam.height * _OVERLAY_WIDTH / geo.cam.width),
                           _OVERLAY_WIDTH, 3), 255, np.uint8)
        vals = entry.get(key) or {}
        panels.append(np.vstack([
            drawing.text_bar(_OVERLAY_WIDTH, f"{cam} {title}"),
            drawing.text_bar(_OVERLAY_WIDTH, "edge alignment "
                             f"{vals.get('edge_alignment', float('nan')):.3f}, edge distance "
                             f"{vals.get('edge_distance_px', float('nan')):.2f} px", 20, 0.4),
            img]))
    body = drawing.side_by_side(panels)
    head = drawing.text_lines(body.shape[1], entry["flag"] or "red: depth edges (D435i depth "
                              "reprojected) over the "
                              f"{'APS frame' if cam == 'davis' else 'event image'}, undistorted",
                              20, 0.4, (176, 0, 0) if entry.get("flag") else drawing.BLACK)
    drawing.write_png(path, np.vstack([head, body]))


def run_calibrate(ingest_dirs: list[Path], sync_jsons: list[Path], rig_path: Path,
                  out_json: Path, figure_dir: Path, options: dict,
                  cameras: list[str]) -> dict:
    """Calibrate one rig session (recordings sharing a mounting) and write calibration.json
    and ``figure_dir/overlay_{cam}.png``. Returns the written document.
    """
    ingest_dirs = [Path(p) for p in ingest_dirs]
    sync_jsons = [Path(p) for p in sync_jsons]
    if len(ingest_dirs) != len(sync_jsons) or not ingest_dirs:
        raise ConfigError("calibrate needs one sync.json per ingest directory (got "
                          f"{len(ingest_dirs)} ingest dirs, {len(sync_jsons)} sync files)")
    opts = {**DEFAULTS, **(options or {})}
    unknown = sorted(set(opts) - set(DEFAULTS))
    if unknown:
        raise ConfigError(f"calibrate options: unknown key(s) {', '.join(unknown)}")
    rig = load_rig(rig_path)
    first = ingest_dirs[0]
    src = opts["intrinsics"]
    color_cam, color_src = _intrinsics(rig.cameras["d435i_color"], ingest_dirs, "d435i_color",
                                       _frames_size(first, "d435i_color"), src)
    depth_cam, depth_src = _intrinsics(rig.cameras["d435i_depth"], ingest_dirs, "d435i_depth",
                                       _frames_size(first, "d435i_depth"), src)
    T_ref_depth = rig.T_a_b("d435i_color", "d435i_depth")  # noqa: N806
    doc: dict = {"rig": rig.name, "reference": "d435i_color",
                 "recordings": [p.parent.name for p in ingest_dirs],
                 "options": {k: opts[k] for k in sorted(opts)}, "cameras": {}}
    doc["cameras"]["d435i_color"] = {**color_cam.to_dict(), "T_cam_ref": np.eye(4).tolist(),
                                     "T_cam_ref_prior": np.eye(4).tolist(), "refined": False,
                                     "flag": "reference frame", "intrinsics_source": color_src,
                                     "before": None, "after": None}
    T_depth_ref = invert_transform(T_ref_depth)  # noqa: N806
    doc["cameras"]["d435i_depth"] = {**depth_cam.to_dict(), "T_cam_ref": T_depth_ref.tolist(),
                                     "T_cam_ref_prior": T_depth_ref.tolist(), "refined": False,
                                     "flag": "factory calibrated, from the rig",
                                     "intrinsics_source": depth_src,
                                     "depth_scale_m": _depth_scale_of(first),
                                     "before": None, "after": None}
    figures = {}
    prog = Progress("calibrate cameras", total=len(cameras), logger=log)
    for cam in cameras:
        if cam not in EVENT_CAMERAS:
            raise ConfigError(f"calibrate: unknown camera {cam!r}")
        model, model_src = _intrinsics(rig.cameras[cam], ingest_dirs, cam,
                                       _camera_size(first, cam), src)
        per_rec = -(-int(opts["pairs"]) // len(ingest_dirs))
        pairs: list[Pair] = []
        r_ref_imu = (rig.T_a_b("d435i_color", "d435i_imu")[:3, :3]
                     if "d435i_imu" in rig.poses else np.eye(3))
        for ing, sj in zip(ingest_dirs, sync_jsons, strict=True):
            pairs += select_pairs(ing, sj, cam, per_rec, opts, r_ref_imu)
        T_prior = rig.T_a_b(cam, "d435i_color")  # noqa: N806
        geo = Geometry(depth_cam, color_cam, model, T_ref_depth)
        log.info("%s: %d frame pairs from %d recording(s)", cam, len(pairs), len(ingest_dirs))
        if pairs:
            entry = calibrate_camera(pairs, geo, T_prior, opts, cam)
        else:
            entry = {"T_cam_ref_prior": T_prior.tolist(), "T_cam_ref": T_prior.tolist(),
                     "refined": False, "pairs": [],
                     "flag": "no usable frame pairs (no RGB frame with a matching "
                             f"{'APS frame' if cam == 'davis' else 'event window'}): prior kept",
                     "before": None, "after": None}
            log.warning("%s: %s", cam, entry["flag"])
        figure = Path(figure_dir) / f"overlay_{cam}.png"
        _overlay_figure(figure, cam, entry, geo, pairs, np.asarray(entry["T_cam_ref"]))
        entry.pop("_prepared", None)
        entry["figure"] = figure.name
        entry["intrinsics_source"] = model_src
        doc["cameras"][cam] = {**model.to_dict(), **entry}
        figures[cam] = str(figure)
        prog.update()
    prog.close()
    write_json(out_json, doc)
    return doc


def add_cli(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("calibrate", help="refine the event cameras' extrinsics")
    p.add_argument("--ingest", type=Path, nargs="+", required=True,
                   help="ingest directories of the rig session's recordings")
    p.add_argument("--sync", type=Path, nargs="+", required=True,
                   help="their sync.json files, in the same order")
    p.add_argument("--rig", type=Path, default=Path("calibration/rig.yaml"))
    p.add_argument("--out", type=Path, required=True, help="calibration.json to write")
    p.add_argument("--figures", type=Path, help="figure directory (default: next to --out)")
    p.add_argument("--cameras", nargs="+", default=list(EVENT_CAMERAS))
    p.add_argument("--options", type=Path, help="JSON file with the calibrate options")

    def _run(args: argparse.Namespace) -> int:
        options = read_json(args.options) if args.options else {}
        doc = run_calibrate(args.ingest, args.sync, args.rig, args.out,
                            args.figures or args.out.parent, options, args.cameras)
        flagged = [c for c in args.cameras if doc["cameras"][c]["flag"]]
        for c in flagged:
            print(f"{c}: prior kept: {doc['cameras'][c]['flag']}")
        return 0

    p.set_defaults(func=_run)
