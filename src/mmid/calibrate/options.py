"""The calibrate options (config.yaml's ``calibrate`` section) and the cameras it refines."""

from __future__ import annotations

from collections.abc import Mapping

from mmid.errors import ConfigError

# workflow/schemas/config/calibrate.schema.yaml mirrors these defaults
DEFAULTS: dict = {
    "intrinsics": "rig",
    "pairs": 8,
    "estimate": None,  # every camera its own default (CAMERA_ESTIMATE)
    "estimate_by_camera": {},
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

# Each camera's estimate where the config names none. The DAVIS's grey frames show edges in
# every direction, so its pose is observable; the EVK4's event images show only the edges across
# the motion, so its pose is, above a focal length (``auto``; the schema's descriptions have
# the figures).
CAMERA_ESTIMATE = {"davis": "pose", "evk4": "auto"}
FALLBACK_ESTIMATE = "rotation"


def estimate_of(options: Mapping, camera: str) -> str:
    """The camera's estimate: its ``estimate_by_camera`` entry, else ``estimate`` where the
    config sets one (for every camera), else the camera's own default."""
    by_camera = options.get("estimate_by_camera") or {}
    return (by_camera.get(camera) or options.get("estimate")
            or CAMERA_ESTIMATE.get(camera, FALLBACK_ESTIMATE))


def resolve_options(options: Mapping | None) -> dict:
    """``options`` over the defaults; a key the defaults lack is a config error."""
    opts = {**DEFAULTS, **(options or {})}
    unknown = sorted(set(opts) - set(DEFAULTS))
    if unknown:
        raise ConfigError(f"calibrate options: unknown key(s) {', '.join(unknown)}")
    return opts
