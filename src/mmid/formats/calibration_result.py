"""calibration.json: the calibration of one rig session, which calibrate writes and reproject,
export and release read.

The document: ``rig`` (the rig file's name), ``reference`` (``d435i_color``, the frame every
``T_cam_ref`` maps into), ``recordings``, ``options`` (calibrate's, keys sorted) and
``cameras``: per camera its intrinsics (``CameraModel.to_dict()``: width, height, K, D,
distortion_model) followed by

- ``T_cam_ref``: 4x4, reference-frame points to camera-frame points, the transform to use;
- ``T_cam_ref_prior``: 4x4, the rig's physical mounting it was refined from;
- ``refined``: whether ``T_cam_ref`` is the refinement (else it is the prior);
- ``flag``: null, or why the prior was kept (or that the camera is the reference / factory
  calibrated), for a person to read: code decides on ``refined``, never on this text;
- ``intrinsics_source``, ``before`` and ``after`` (the error figures at the prior and at the
  result, null for the D435i; a figure nothing could measure is null); the D435i depth has
  ``depth_scale_m``;
- for the event cameras also ``estimate`` (pose or rotation), ``pairs``, ``method``, the fit's
  levels and coarse figures, ``candidate``, the correction, ``figure`` (the overlay's name);
  where ``held_out`` chose, ``estimate_held_out`` (each estimate's alignment on the pairs it
  was not fitted on; null where there were too few to hold out).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mmid.errors import ConfigError
from mmid.formats.files import read_json, write_json
from mmid.rig import CameraModel

REFERENCE = "d435i_color"
DEPTH = "d435i_depth"

# the document's field names
CAMERAS = "cameras"
T_CAM_REF = "T_cam_ref"
T_CAM_REF_PRIOR = "T_cam_ref_prior"
REFINED = "refined"
FLAG = "flag"
ESTIMATE = "estimate"
BEFORE = "before"
AFTER = "after"
INTRINSICS_SOURCE = "intrinsics_source"
DEPTH_SCALE_M = "depth_scale_m"
FIGURE = "figure"

# the flags of the D435i's cameras, which calibrate does not refine
REFERENCE_FLAG = "reference frame"
FACTORY_FLAG = "factory calibrated, from the rig"


def calibration_document(rig: str, recordings: list[str], options: Mapping,
                         cameras: Mapping[str, dict]) -> dict:
    """The whole document, in its field order; ``cameras`` as ``camera_entry`` and the two
    D435i entries make them, in the order they are to be written."""
    return {"rig": rig, "reference": REFERENCE, "recordings": list(recordings),
            "options": {k: options[k] for k in sorted(options)}, CAMERAS: dict(cameras)}


def reference_entry(model: CameraModel, intrinsics_source: str) -> dict:
    """The reference camera (d435i_color): the identity, by definition."""
    eye = np.eye(4).tolist()
    return {**model.to_dict(), T_CAM_REF: eye, T_CAM_REF_PRIOR: eye, REFINED: False,
            FLAG: REFERENCE_FLAG, INTRINSICS_SOURCE: intrinsics_source, BEFORE: None,
            AFTER: None}


def depth_entry(model: CameraModel, T_cam_ref: np.ndarray, intrinsics_source: str,  # noqa: N803
                depth_scale_m: float) -> dict:
    """The D435i depth camera: the rig's factory transform to the reference."""
    t = np.asarray(T_cam_ref).tolist()
    return {**model.to_dict(), T_CAM_REF: t, T_CAM_REF_PRIOR: t, REFINED: False,
            FLAG: FACTORY_FLAG, INTRINSICS_SOURCE: intrinsics_source,
            DEPTH_SCALE_M: depth_scale_m, BEFORE: None, AFTER: None}


def camera_entry(model: CameraModel, fields: Mapping) -> dict:
    """An event camera's entry: its intrinsics, then the calibration's ``fields`` in order."""
    return {**model.to_dict(), **fields}


def write_calibration(path: Path, doc: Mapping) -> None:
    """Write the document (deterministic JSON, atomically)."""
    write_json(path, doc)


@dataclass(frozen=True)
class CalibratedCamera:
    """One camera of calibration.json as its readers use it."""

    name: str
    model: CameraModel
    T_cam_ref: np.ndarray  # noqa: N815 - the transform's name
    T_cam_ref_prior: np.ndarray | None = None  # noqa: N815
    refined: bool = False
    flag: str | None = None
    estimate: str | None = None
    depth_scale_m: float | None = None
    entry: Mapping = field(default_factory=dict)  # every field as written (before, after, ...)


def read_calibration(path: Path) -> dict[str, CalibratedCamera]:
    """calibration.json's cameras by name, in the document's order.

    Only the intrinsics and ``T_cam_ref`` are required; a missing or malformed one is a
    ``ConfigError`` naming the file and the camera.
    """
    doc = read_json(path)
    cams = doc.get(CAMERAS) if isinstance(doc, dict) else None
    if not isinstance(cams, dict):
        raise ConfigError(f"{path}: no '{CAMERAS}' object")
    out: dict[str, CalibratedCamera] = {}
    for name, c in cams.items():
        try:
            prior = c.get(T_CAM_REF_PRIOR)
            scale = c.get(DEPTH_SCALE_M)
            out[name] = CalibratedCamera(
                name, CameraModel.from_dict(c), np.asarray(c[T_CAM_REF], dtype=np.float64),
                None if prior is None else np.asarray(prior, dtype=np.float64),
                bool(c.get(REFINED, False)), c.get(FLAG), c.get(ESTIMATE),
                None if scale is None else float(scale), c)
        except (AttributeError, KeyError, TypeError, ValueError) as exc:
            raise ConfigError(f"{path}: camera {name!r} is incomplete: {exc}") from exc
    return out
