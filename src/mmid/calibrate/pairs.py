"""A synchronized frame pair, and its rendering at a pose: the predicted view of the camera
(the D435i RGB reprojected with its depth) beside the undistorted observation."""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from mmid.calibrate.geometry import pinhole, rotation_from_vector, undistort_image
from mmid.calibrate.images import grey, log_edges, observed_feature, predicted_events
from mmid.reproject import DepthReprojector, RgbReprojector
from mmid.rig import CameraModel, invert_transform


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
