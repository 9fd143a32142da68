"""The fine stage's samples: per pair, the depth-lifted points of the predicted view and the
observed image (with its gradients) at one blur level, and the sampling both the fine stage and
the alignment score share."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from mmid.calibrate.geometry import rotation_from_vector
from mmid.calibrate.images import depth_edges, masked_blur
from mmid.calibrate.pairs import Prepared
from mmid.rig import CameraModel


def bilinear(img: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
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



def pinhole_project(k: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of camera-frame points ``p`` (N, 3) in the pinhole camera ``k``."""
    z = p[:, 2]
    return k[0, 0] * p[:, 0] / z + k[0, 2], k[1, 1] * p[:, 1] / z + k[1, 2]


def inside_observed(s: PairSamples, u: np.ndarray, v: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Which projected points (u, v) of camera-frame points q land on valid observed pixels."""
    h, w = s.obs.shape
    ok = (q[:, 2] > 1e-3) & (u >= 0) & (v >= 0) & (u <= w - 1) & (v <= h - 1)
    ui = np.clip(np.rint(u).astype(np.int64), 0, w - 1)
    vi = np.clip(np.rint(v).astype(np.int64), 0, h - 1)
    return ok & s.obs_valid[vi, ui]


@dataclass
class PairSamples:
    """One pair at one blur level, as the fine stage and the alignment score sample it."""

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

