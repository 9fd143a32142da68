"""The images the alignment compares: event counts, grey, log-intensity edges, the events a
rotation predicts, and depth discontinuities."""

from __future__ import annotations

import cv2
import numpy as np

from mmid.rig import CameraModel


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
