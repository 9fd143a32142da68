"""Rotations between views, and the pinhole image plane every alignment works in.

A rotation about the camera centre relates two views by H = K2 R K1^-1 whatever the depth;
these turn homographies, image warps and ray pairs into rotations (projected onto SO(3)),
average them robustly, and undistort a camera's image into its pinhole view.
"""

from __future__ import annotations

import cv2
import numpy as np

from mmid.errors import CalibrationInputError
from mmid.rig import CameraModel, rotation_angle_deg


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
        raise CalibrationInputError("degenerate homography: it has no rotation part "
                                    f"(det K2^-1 H K1 = {d:.3g})")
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
        raise CalibrationInputError(f"warp-to-rotation: too few valid pixels ({x.shape[0]} "
                                    f"on a {step}-pixel grid of the overlap)")
    y = x @ wm.T
    kinv = np.linalg.inv(k)
    return rotation_between_rays(x @ kinv.T, (y / y[:, 2:3]) @ kinv.T)


def rotation_vector(r: np.ndarray) -> np.ndarray:
    v, _ = cv2.Rodrigues(np.asarray(r, dtype=np.float64))
    return v.ravel()


def rotation_from_vector(v: np.ndarray) -> np.ndarray:
    r, _ = cv2.Rodrigues(np.asarray(v, dtype=np.float64).reshape(3, 1))
    return r


def robust_rotation_mean(rots: list[np.ndarray],
                         tol_deg: float = 0.5) -> tuple[np.ndarray, list[bool]]:
    """The chordal mean of the rotations within ``tol_deg`` of their median (rotation vector
    by component), and which those were; the median itself where none is."""
    vecs = np.array([rotation_vector(r) for r in rots])
    med = np.median(vecs, axis=0)
    keep = [rotation_angle_deg(rotation_from_vector(v).T @ rotation_from_vector(med)) <= tol_deg
            for v in vecs]
    if not any(keep):
        return rotation_from_vector(med), keep
    m = sum(rotation_from_vector(v) for v, k in zip(vecs, keep, strict=True) if k)
    return project_to_so3(m), keep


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
