"""The options of the sync stage: the config section ``sync`` and the sequence sheet's manual
offsets."""

from __future__ import annotations

from pathlib import Path

# The defaults of the config section "sync"; workflow/schemas/config/sync.schema.yaml mirrors
# them (a test keeps the two equal).
DEFAULT_OPTIONS: dict = {
    "rate_hz": 1000.0,
    "gyro_smooth_ms": 10.0,
    "max_imu_gap_ms": 20.0,
    "lag_range_s": 1.0,
    "lag_center": "zero",
    "min_overlap": 0.5,
    "window_s": 0.5,
    "window_search_ms": 20.0,
    "min_windows": 4,
    "min_window_fraction": 0.75,
    "min_motion_rad_s": 0.1,
    "min_gyro_peak": 0.7,
    "min_window_peak": 0.5,
    "min_peak_ratio": 1.1,
    "max_peak_width_ms": 1000.0,
    "max_residual_us": 10000.0,
    "max_offset_stderr_us": 1000.0,
    "max_drift_ppm": 200.0,
    "max_error_stderr_us": 2000.0,
    "drift_prior_ppm": 100.0,
    "record_time_drift": True,
    "event_bin_us": 1000,
    "event_smooth_ms": 5.0,
    "event_highpass_ms": 100.0,
    "event_rate_view": "shared",
    "session_drift": "pooled",
    "session_clock": "auto",
    "event_transform": "log",
    "min_event_peak": 0.5,
    "min_event_window_peak": 0.3,
    "min_gyro_event_peak": 0.3,
    "max_loop_closure_us": 30000.0,
}

# The sequence sheet's column of a manual offset (µs) per clock; empty means: estimate.
MANUAL_COLUMNS = {"davis": "davis_offset_us", "evk4": "evk4_offset_us"}


def manual_offsets(row: dict) -> dict:
    """A sequence-sheet row's manual offsets, clock -> value as the sheet gives it."""
    return {clock: row.get(column) for clock, column in MANUAL_COLUMNS.items()}


def load_options(config_path: str | Path | None) -> dict:
    """The validated ``sync`` section of a config file (defaults when none is given)."""
    from mmid.config import load_config

    return load_config(config_path)["sync"]
