"""The synthetic recording's settings: defaults, merging with a sequence row, checks.

The defaults here are the single source the schema (mmid/schemas/config/synth.schema.yaml)
mirrors; a test keeps the two equal.
"""

from __future__ import annotations

import copy

from mmid.errors import ConfigError

ENVIRONMENTS = ("corridor", "classroom", "office")
LIGHTINGS = ("bright", "dim")
# What moves in the scene besides the rig (the sheet's ``activity`` column): nothing, or
# people walking through the room (``people.count`` of them, mmid.synth.people).
ACTIVITIES = ("static", "people")
BAG_FORMATS = ("ros1", "mcap", "db3")
# walk: straight down the room with head turns (its length bounded by the room);
# teleop: joystick drives, stops and turns in place, any duration (mmid.synth.teleop)
TRAJECTORY_MODES = ("walk", "teleop")
EVK4_DRIVERS = ("auto", "prophesee", "metavision_evt3")

# Demo scales: D435i RGB 480x270, depth 320x180, DAVIS 346x260 (full), EVK4 320x180.
DEFAULTS: dict = {
    "duration_s": 5.0,
    "t0_us": 14_000_000,
    "render_rate_hz": 400.0,
    "scale": {"d435i_color": 0.25, "d435i_depth": 0.25, "davis": 1.0, "evk4": 0.25},
    "rates": {"d435i_frames_hz": 30.0, "d435i_imu_hz": 200.0, "davis_frames_hz": 20.0,
              "davis_imu_hz": 1000.0},
    "trajectory": {"mode": "walk", "speed_mps": 0.4, "yaw_rate_peak": 1.5,
                   "pitch_rate_peak": 0.6},
    "events": {"contrast_threshold": 0.3, "threshold_sigma": 0.03, "refractory_us": 100,
               "texture_contrast": 0.7,
               # a camera's own mean threshold (its bias setting), else contrast_threshold
               "camera_thresholds": {"davis": None, "evk4": None}},
    "lighting_presets": {
        "bright": {"illumination": 1.0, "log_noise_sigma": 0.005, "background_rate_hz": 0.05,
                   "image_noise_sigma": 1.5, "exposure_ms": 4.0},
        "dim": {"illumination": 0.15, "log_noise_sigma": 0.02, "background_rate_hz": 0.5,
                "image_noise_sigma": 5.0, "exposure_ms": 16.0},
    },
    "imu": {"gyro_noise_density": 0.0003, "gyro_bias_max": 0.01,
            "accel_noise_density": 0.004, "accel_bias_max": 0.1},
    "depth": {"hole_fraction": 0.01, "edge_dropout_px": 2, "edge_jump_m": 0.15,
              "noise_rel": 0.001},
    "clocks": {"davis_offset_us": None, "davis_drift_ppm": None,
               "evk4_offset_us": None, "evk4_drift_ppm": None,
               "max_offset_us": 500_000, "max_drift_ppm": 100.0,
               "session_drift_wander_ppm": 0.2, "session_clock": "restart",
               "session_span_s": 600.0,
               "host_offset_us": 1_700_000_000_000_000},
    "latency_us": {"d435i_image": 12_000, "d435i_imu": 1_500, "davis": 2_500, "evk4": 1_500,
                   "jitter": 800},
    "perturbation": {"max_rotation_deg": 2.0, "max_translation_m": 0.01},
    "people": {"count": 2},
    # mmid.synth.lights: mains flicker and lights switched mid-recording (none by default)
    "lights": {"mains_hz": 50.0, "flicker": 0.0, "switch_s": [], "off_level": 0.2,
               "ramp_ms": 5.0},
    "packets": {"davis_us": 1000, "prophesee_us": 100, "evt3_us": 1000},
    "evk4_driver": "auto",
}

ROW_FIELDS = ("id", "seed", "environment", "lighting", "activity", "bag_format")

# How the recording was recorded: which layout realsense2_camera and image_transport wrote,
# how the recorder stored it, and what went wrong (faults). A row gives only what differs
# (the sheet's ``recorder`` column, ``key=value`` pairs separated by ``;``); a row without it
# is recorded as before (and its resolved spec has no ``recorder``).
RECORDER: dict = {
    "color": "rgb8",  # rgb8, bgr8, yuyv (sensor_msgs/Image); jpeg, png (compressed)
    "depth": "16UC1",  # 16UC1, 32FC1 (Image); png, rvl, png_ros1 (compressedDepth)
    "aligned_depth": False,  # also /camera/aligned_depth_to_color/image_raw + camera_info
    "imu": "unified",  # unified (/camera/imu) or split (/camera/gyro/sample + accel/sample)
    "accel_every": 3,  # split: one accel sample per this many gyro samples
    "jpeg_quality": 95,
    # the container (mmid.synth.bags.Container)
    "chunks": "default", "chunked": True, "indexed": True, "schemas": "ros2msg",
    "metadata": "full", "metadata_version": 8, "split_s": 0.0,
    # faults, each at a fixed place of the recording (0: none)
    "drop_frames": 0,  # this many consecutive colour frames (and their camera_info) lost, mid-way
    "duplicate_stamps": 0,  # colour frames stamped with the frame before's stamp
    "corrupt_frames": 0,  # colour frames whose image data is cut short (a JPEG or PNG without its end)
    "late_imu_us": 0,  # the recorder stalls the D435i IMU once, mid-way, by this much
    "clock_jump_us": 0,  # the DAVIS IMU's clock steps forward by this much mid-way
}
COLOR_LAYOUTS = ("rgb8", "bgr8", "yuyv", "jpeg", "png")
DEPTH_LAYOUTS = ("16UC1", "32FC1", "png", "rvl", "png_ros1")
IMU_LAYOUTS = ("unified", "split")


def _typed(key: str, text: str, like: object, where: str, label: str) -> object:
    try:
        if isinstance(like, bool):
            if text.lower() not in ("true", "false", "1", "0", "yes", "no"):
                raise ValueError(text)
            return text.lower() in ("true", "1", "yes")
        if isinstance(like, int):
            return int(text)
        if isinstance(like, float):
            return float(text)
        if isinstance(like, list):
            return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        kind = "list of numbers" if isinstance(like, list) else type(like).__name__
        raise ConfigError(f"{where}: {label} {key}={text!r} is not a {kind}") from None
    return text


def key_values(value: str, known: dict, where: str, label: str) -> dict:
    """A sheet cell of ``key=value`` pairs separated by ``;`` (lists: comma-separated), each
    typed like its entry of ``known``; unknown keys and bad values name the key."""
    pairs = {}
    for part in filter(None, (p.strip() for p in value.split(";"))):
        key, eq, text = part.partition("=")
        if not eq:
            raise ConfigError(f"{where}: {label} {part!r} is not key=value")
        key = key.strip()
        if key not in known:
            raise ConfigError(f"{where}: unknown {label} key {key!r} (known: {', '.join(known)})")
        pairs[key] = _typed(key, text.strip(), known[key], where, label)
    return pairs


def resolve_recorder(value: str | dict, where: str) -> dict:
    """The recorder settings of a row (``"color=jpeg;depth=png"`` or a mapping) over
    RECORDER; unknown keys and values name the key."""
    if isinstance(value, str):
        value = key_values(value, RECORDER, where, "recorder")
    out = _merge(RECORDER, dict(value), "recorder.")
    for key, allowed in (("color", COLOR_LAYOUTS), ("depth", DEPTH_LAYOUTS), ("imu", IMU_LAYOUTS)):
        if out[key] not in allowed:
            raise ConfigError(f"{where}: recorder {key} {out[key]!r} not in {list(allowed)}")
    if out["accel_every"] < 1 or out["split_s"] < 0 or not 1 <= out["jpeg_quality"] <= 100:
        raise ConfigError(f"{where}: recorder accel_every >= 1, split_s >= 0 and jpeg_quality "
                          "1-100")
    for key in ("drop_frames", "duplicate_stamps", "corrupt_frames", "late_imu_us",
                "clock_jump_us"):
        if out[key] < 0:
            raise ConfigError(f"{where}: recorder {key} must be >= 0")
    return out


def _merge(base: dict, over: dict, where: str) -> dict:
    out = copy.deepcopy(base)
    for key, value in over.items():
        if key not in base:
            raise ConfigError(f"synth spec: unknown key {where}{key!r}")
        if isinstance(base[key], dict):
            if not isinstance(value, dict):
                raise ConfigError(f"synth spec: {where}{key!r} must be a mapping")
            out[key] = _merge(base[key], value, f"{where}{key}.")
        else:
            out[key] = value
    return out


# The sequence-sheet columns that shape a synthetic recording.
ROW_COLUMNS = ("seed", "environment", "lighting", "activity", "source", "evk4_driver",
               "rig_session", "recorder", "lights")


def row_spec(section: dict, row: dict, rec: str) -> dict:
    """A synthetic row's spec: the config's ``synth`` section, the row's own columns over it
    (its ``lights`` cell over the section's ``lights``)."""
    spec = {**section, **{k: v for k, v in row.items() if k in ROW_COLUMNS and k != "lights"},
            "id": rec}
    cell = row.get("lights")
    if cell not in (None, ""):
        spec["lights"] = {**section.get("lights", {}),
                          **key_values(str(cell), DEFAULTS["lights"], f"row {rec!r}", "lights")}
    return spec


def resolve_spec(spec: dict) -> dict:
    """Fill defaults into ``spec`` (config["synth"] merged with the row) and check the row fields.

    Unknown keys and values outside the documented sets raise ConfigError naming the key.
    """
    spec = dict(spec)
    row = {k: spec.pop(k) for k in ROW_FIELDS if k in spec}
    source = spec.pop("source", None)
    if "bag_format" not in row and isinstance(source, str) and source.startswith("synth:"):
        row["bag_format"] = source.split(":", 1)[1]
    # Other sheet columns may travel with the row; the row's manual sync offsets are the sync
    # stage's business, not the truth clocks'.
    session = spec.pop("rig_session", None)
    for k in ("notes", "split", "davis_offset_us", "evk4_offset_us"):
        spec.pop(k, None)
    if spec.get("evk4_driver") in (None, ""):
        spec.pop("evk4_driver", None)
    recorder = spec.pop("recorder", None)
    out = _merge(DEFAULTS, spec, "")
    out["id"] = str(row.get("id", "synthetic"))
    if recorder not in (None, "", {}):
        out["recorder"] = resolve_recorder(recorder, f"synth spec {out['id']!r}")
    # Recordings of one rig session share one mounting, hence one true perturbation.
    out["rig_session"] = str(session) if session not in (None, "") else None
    try:
        out["seed"] = int(row.get("seed", 0))
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"synth spec {out['id']!r}: seed {row.get('seed')!r} is no integer") from exc
    for key, allowed, default in (("environment", ENVIRONMENTS, "corridor"),
                                  ("lighting", LIGHTINGS, "bright"),
                                  ("activity", ACTIVITIES, "static"),
                                  ("bag_format", BAG_FORMATS, "ros1")):
        value = row.get(key) or default
        if value not in allowed:
            raise ConfigError(f"synth spec {out['id']!r}: {key} {value!r} not in {list(allowed)}")
        out[key] = value
    if out["activity"] == "people" and int(out["people"]["count"]) < 1:
        raise ConfigError(f"synth spec {out['id']!r}: activity people needs people.count >= 1")
    if out["evk4_driver"] not in EVK4_DRIVERS:
        raise ConfigError(f"synth spec {out['id']!r}: evk4_driver {out['evk4_driver']!r} "
                          f"not in {list(EVK4_DRIVERS)}")
    if out["evk4_driver"] == "auto":
        out["evk4_driver"] = "prophesee" if out["bag_format"] == "ros1" else "metavision_evt3"
    if not out["duration_s"] > 0 or not out["render_rate_hz"] > 0:
        raise ConfigError(f"synth spec {out['id']!r}: duration_s and render_rate_hz must be > 0")
    if out["t0_us"] <= out["clocks"]["max_offset_us"] or any(
            abs(out["clocks"][f"{c}_offset_us"] or 0) >= out["t0_us"] for c in ("davis", "evk4")):
        raise ConfigError(f"synth spec {out['id']!r}: t0_us must exceed every clock offset, "
                          "or sensor stamps would be negative")
    if out["clocks"]["session_clock"] not in ("restart", "continuous"):
        raise ConfigError(f"synth spec {out['id']!r}: clocks.session_clock "
                          f"{out['clocks']['session_clock']!r} not in ['restart', 'continuous']")
    if out["trajectory"]["mode"] not in TRAJECTORY_MODES:
        raise ConfigError(f"synth spec {out['id']!r}: trajectory.mode "
                          f"{out['trajectory']['mode']!r} not in {list(TRAJECTORY_MODES)}")
    lt = out["lights"]
    if (not 0 <= float(lt["flicker"]) <= 1 or not float(lt["mains_hz"]) > 0
            or not 0 <= float(lt["off_level"]) < 1 or not float(lt["ramp_ms"]) > 0
            or any(not 0 <= float(t) <= out["duration_s"] for t in lt["switch_s"])):
        raise ConfigError(f"synth spec {out['id']!r}: lights: flicker in [0, 1], mains_hz > 0, "
                          "off_level in [0, 1), ramp_ms > 0 and every switch_s within the "
                          f"recording (0-{out['duration_s']:g} s); got {lt}")
    for name, s in out["scale"].items():
        if not 0 < float(s) <= 1:
            raise ConfigError(f"synth spec {out['id']!r}: scale.{name} = {s} not in (0, 1]")
    return out
