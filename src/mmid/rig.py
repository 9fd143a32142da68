"""The rig: sensor intrinsics and physical offsets from ``calibration/rig.yaml``.

Conventions (docs/ARCHITECTURE.md): OpenCV optical frames, ``T_a_b`` maps points in frame ``b``
into frame ``a``, pixel (0, 0) is the centre of the top-left pixel, plumb_bob distortion.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

import cv2
import numpy as np
import yaml

from mmid.errors import ConfigError

T = TypeVar("T")


def rotation_from_rpy_deg(rpy_deg: list[float] | np.ndarray) -> np.ndarray:
    """R = Rz(yaw) @ Ry(pitch) @ Rx(roll), angles in degrees."""
    r, p, y = np.deg2rad(np.asarray(rpy_deg, dtype=np.float64))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def make_transform(rotation: np.ndarray, translation: np.ndarray | list[float]) -> np.ndarray:
    """4x4 rigid transform from a 3x3 rotation and a translation."""
    t = np.eye(4)
    t[:3, :3] = rotation
    t[:3, 3] = np.asarray(translation, dtype=np.float64)
    return t


def invert_transform(t: np.ndarray) -> np.ndarray:
    """Inverse of a rigid 4x4 transform."""
    r = t[:3, :3]
    out = np.eye(4)
    out[:3, :3] = r.T
    out[:3, 3] = -r.T @ t[:3, 3]
    return out


def rotation_angle_deg(r: np.ndarray) -> float:
    """Angle of a rotation matrix, in degrees."""
    c = (np.trace(r[:3, :3]) - 1.0) / 2.0
    return float(np.rad2deg(np.arccos(np.clip(c, -1.0, 1.0))))


@dataclass(frozen=True)
class CameraModel:
    """Pinhole camera with OpenCV plumb_bob distortion."""

    width: int
    height: int
    K: np.ndarray
    D: np.ndarray = field(default_factory=lambda: np.zeros(5))

    def __post_init__(self) -> None:
        object.__setattr__(self, "K", np.asarray(self.K, dtype=np.float64).reshape(3, 3))
        d = np.zeros(5)
        dd = np.asarray(self.D, dtype=np.float64).ravel()
        d[: min(5, dd.size)] = dd[:5]
        object.__setattr__(self, "D", d)

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self.D != 0))

    def scaled(self, width: int, height: int) -> CameraModel:
        """The same camera resampled to ``width`` x ``height`` (uniform scale).

        Pixel centres map as u' = (u + 0.5) * s - 0.5, so cx' = (cx + 0.5) * s - 0.5.
        """
        if (width, height) == (self.width, self.height):
            return self
        sx, sy = width / self.width, height / self.height
        if abs(sx - sy) > 0.02 * max(sx, sy):
            raise ConfigError(
                f"cannot rescale a {self.width}x{self.height} camera to {width}x{height}: "
                "the aspect ratio differs"
            )
        k = self.K.copy()
        k[0, 0] *= sx
        k[1, 1] *= sy
        k[0, 2] = (k[0, 2] + 0.5) * sx - 0.5
        k[1, 2] = (k[1, 2] + 0.5) * sy - 0.5
        return CameraModel(width, height, k, self.D.copy())

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project (N, 3) points in the camera frame to distorted pixels.

        Returns ``(uv, z)``: uv (N, 2) float64 and the depth z; points with z <= 0 get NaN uv.
        """
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        z = p[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xn = p[:, 0] / z
            yn = p[:, 1] / z
        xd, yd = self.distort_normalized(xn, yn)
        uv = np.empty((p.shape[0], 2))
        uv[:, 0] = self.K[0, 0] * xd + self.K[0, 1] * yd + self.K[0, 2]
        uv[:, 1] = self.K[1, 1] * yd + self.K[1, 2]
        uv[z <= 0] = np.nan
        return uv, z

    def distort_normalized(self, xn: np.ndarray, yn: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Apply plumb_bob distortion to normalized image coordinates."""
        k1, k2, p1, p2, k3 = self.D
        if not self.has_distortion:
            return xn, yn
        r2 = xn * xn + yn * yn
        radial = 1 + k1 * r2 + k2 * r2 * r2 + k3 * r2 * r2 * r2
        xd = xn * radial + 2 * p1 * xn * yn + p2 * (r2 + 2 * xn * xn)
        yd = yn * radial + p1 * (r2 + 2 * yn * yn) + 2 * p2 * xn * yn
        return xd, yd

    def undistort_points(self, uv: np.ndarray) -> np.ndarray:
        """Distorted pixels (N, 2) to normalized undistorted coordinates (N, 2)."""
        pts = np.asarray(uv, dtype=np.float64).reshape(-1, 1, 2)
        if not self.has_distortion:
            kinv = np.linalg.inv(self.K)
            h = np.concatenate([pts.reshape(-1, 2), np.ones((pts.shape[0], 1))], axis=1)
            n = h @ kinv.T
            return n[:, :2] / n[:, 2:3]
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
        out = cv2.undistortPoints(pts, self.K, self.D, None, None, None, crit)
        return out.reshape(-1, 2)

    def cached(self, key: str, make: Callable[[], T]) -> T:
        """``make()``, computed once per camera object and kept on it (a cache, not a
        field: eq and hash ignore it): per-pixel maps are asked for again and again."""
        if key not in self.__dict__:
            object.__setattr__(self, key, make())
        return self.__dict__[key]

    def border_radius2(self) -> float:
        """The largest squared normalized radius (undistorted) of a ray through the image
        border, taken one pixel outside it; inf without distortion. Beyond it a polynomial
        distortion model no longer holds and can fold rays far outside the field of view back
        into the image. Computed once per camera object."""
        return self.cached("_border_radius2", self._make_border_radius2)

    def _make_border_radius2(self) -> float:
        if not self.has_distortion:
            return float("inf")
        w, h = self.width, self.height
        xs = np.arange(-1.0, w + 1.0)
        ys = np.arange(-1.0, h + 1.0)
        border = np.concatenate([
            np.stack([xs, np.full_like(xs, -1.0)], 1), np.stack([xs, np.full_like(xs, h)], 1),
            np.stack([np.full_like(ys, -1.0), ys], 1), np.stack([np.full_like(ys, w), ys], 1)])
        n = self.undistort_points(border)
        return float(np.max(np.sum(n * n, axis=1)))

    def rays(self) -> np.ndarray:
        """(H, W, 3) unit-z rays (x, y, 1) through every pixel centre, distortion removed.

        Computed once per camera object and returned read-only: undistorting every pixel of
        a 1280x720 camera takes tens of ms, and calibration asks for the same rays ~100 times.
        """
        return self.cached("_rays", self._make_rays)

    def _make_rays(self) -> np.ndarray:
        u, v = np.meshgrid(np.arange(self.width, dtype=np.float64),
                           np.arange(self.height, dtype=np.float64))
        n = self.undistort_points(np.stack([u.ravel(), v.ravel()], axis=1))
        rays = np.ones((self.height * self.width, 3))
        rays[:, :2] = n
        rays = rays.reshape(self.height, self.width, 3)
        rays.flags.writeable = False
        return rays

    def to_dict(self) -> dict:
        return {"width": self.width, "height": self.height,
                "K": self.K.tolist(), "D": self.D.tolist(), "distortion_model": "plumb_bob"}

    @classmethod
    def from_dict(cls, d: dict) -> CameraModel:
        return cls(int(d["width"]), int(d["height"]), np.asarray(d["K"]), np.asarray(d["D"]))


@dataclass(frozen=True)
class Rig:
    """All sensors of the rig: camera models and poses in the rig (= d435i_color) frame."""

    name: str
    cameras: dict[str, CameraModel]
    poses: dict[str, np.ndarray]  # T_rig_sensor per sensor
    extras: dict[str, dict]

    def T_rig_sensor(self, name: str) -> np.ndarray:  # noqa: N802 - the transform's name
        if name not in self.poses:
            raise ConfigError(f"rig {self.name!r} has no sensor {name!r}")
        return self.poses[name].copy()

    def T_a_b(self, a: str, b: str) -> np.ndarray:  # noqa: N802
        """Transform mapping points in sensor ``b``'s frame into sensor ``a``'s frame."""
        return invert_transform(self.T_rig_sensor(a)) @ self.T_rig_sensor(b)


_REQUIRED_CAMERA_KEYS = ("width", "height", "K", "D", "translation_m", "rotation_rpy_deg")


def load_rig(path: str | Path) -> Rig:
    """Load ``rig.yaml`` (or the ``rig.yaml`` inside a calibration directory)."""
    path = Path(path)
    if path.is_dir():
        path = path / "rig.yaml"
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"{path}: cannot read the rig description: {exc}") from exc
    cameras: dict[str, CameraModel] = {}
    poses: dict[str, np.ndarray] = {}
    extras: dict[str, dict] = {}
    for name, s in (doc.get("sensors") or {}).items():
        kind = s.get("kind")
        keys = _REQUIRED_CAMERA_KEYS if kind == "camera" else ("translation_m", "rotation_rpy_deg")
        missing = [k for k in keys if k not in s]
        if missing:
            raise ConfigError(f"{path}: sensor {name!r} lacks {', '.join(missing)}")
        poses[name] = make_transform(rotation_from_rpy_deg(s["rotation_rpy_deg"]),
                                     s["translation_m"])
        if kind == "camera":
            cameras[name] = CameraModel(int(s["width"]), int(s["height"]),
                                        np.asarray(s["K"]), np.asarray(s["D"]))
        extras[name] = {k: v for k, v in s.items() if k not in _REQUIRED_CAMERA_KEYS}
    if "d435i_color" not in poses:
        raise ConfigError(f"{path}: the rig needs the reference sensor 'd435i_color'")
    return Rig(str(doc.get("rig", path.stem)), cameras, poses, extras)
