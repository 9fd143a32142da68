"""The release settings (``release:`` of config.yaml) over their defaults."""

from __future__ import annotations

DEFAULT_OPTIONS: dict = {
    "name": "mmid",
    "pretty_name": "Multi-Modal Indoor Dataset for Event-based Monocular Depth Estimation",
    "description": ("Indoor recordings of a social robot (Bender) with an Intel RealSense D435i "
                    "(RGB, depth, IMU), an iniVation DAVIS346 (events, grey frames, IMU) and a "
                    "Prophesee EVK4 (events), time-synchronised and spatially aligned."),
    "url": "https://example.org/mmid",
    "license": "cc-by-4.0",
    "license_url": "https://creativecommons.org/licenses/by/4.0/",
    "citation": ("@misc{mmid, title={Multi-Modal Indoor Dataset for Event-based Monocular "
                 "Depth Estimation by Mobile Robots}}"),
    "date_published": "",
    "split_seed": "mmid-splits-v1",
    "fractions": {"train": 0.7, "val": 0.15, "test": 0.15},
    "fractions_by_environment": {},
    "exclude": [],
    "qa": {"min_sync_confidence": 0.5,
           "max_clock_error_us": {"davis": 200.0, "evk4": 1000.0},
           "max_alignment_px": {"davis": 3.0, "evk4": 2.5},
           "min_valid_density": 0.3},
}


def release_options(options: dict | None) -> dict:
    """``options`` over the defaults; the QA bounds merged key by key."""
    opts = {**DEFAULT_OPTIONS, **(options or {})}
    given = (options or {}).get("qa", {})
    opts["qa"] = {**DEFAULT_OPTIONS["qa"], **given}
    for key in ("max_clock_error_us", "max_alignment_px"):  # per camera, merged per camera
        opts["qa"][key] = {**DEFAULT_OPTIONS["qa"][key], **given.get(key, {})}
    return opts
