"""The quality gates as values, and calibration.json's builders and reader."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mmid.calibrate import DEFAULTS, Refusal
from mmid.calibrate.acceptance import ACCEPTED, judge_refinement, no_pairs, too_few_pairs
from mmid.calibrate.scores import measured
from mmid.errors import ConfigError
from mmid.formats import calibration_result as cr
from mmid.rig import CameraModel

OPTS = {**DEFAULTS, "max_rotation_deg": 3.0, "max_translation_m": 0.03}


@pytest.mark.parametrize(("args", "refusal", "flag"), [
    ((3.5, 0.0, 0.2, 0.9), Refusal.ROTATION_BEYOND_BOUND,
     "refinement rotates 3.50 deg from the prior, beyond max_rotation_deg 3.0"),
    ((1.0, 0.0312, 0.2, 0.9), Refusal.TRANSLATION_BEYOND_BOUND,
     "refinement moves 31.2 mm from the prior, beyond max_translation_m 0.03"),
    ((1.0, 0.01, 0.05, 0.1), Refusal.NO_MATCH,
     "the observations do not match the prediction: edge alignment 0.1000 after refinement, "
     "below min_alignment 0.15"),
    ((1.0, 0.01, 0.5, math.nan), Refusal.NO_MATCH, None),
    ((1.0, 0.01, 0.5, 0.502), Refusal.NO_IMPROVEMENT,
     "refinement does not improve the edge alignment (0.5000 -> 0.5020, min_improvement 0.005)"),
    ((1.0, 0.01, math.nan, 0.9), Refusal.NO_IMPROVEMENT, None),
    ((1.0, 0.01, 0.5, 0.6), None, None),
])
def test_the_first_failing_gate_decides(args, refusal, flag):
    v = judge_refinement(*args, OPTS)
    assert v.refusal is refusal and v.refined == (refusal is None)
    if refusal is None:
        assert v is ACCEPTED and v.flag is None
    else:
        assert v.flag
    if flag is not None:
        assert v.flag == flag


def test_too_few_and_no_pairs():
    assert too_few_pairs(2, {"min_pairs": 2}) is None
    v = too_few_pairs(1, {"min_pairs": 2})
    assert v.refusal is Refusal.TOO_FEW_PAIRS
    assert v.flag == "only 1 usable frame pairs (min_pairs 2): prior kept"
    assert no_pairs("davis").flag == ("no usable frame pairs (no RGB frame with a matching APS "
                                      "frame): prior kept")
    assert no_pairs("evk4").refusal is Refusal.NO_PAIRS


def _model(w: int = 64) -> CameraModel:
    return CameraModel(w, 48, np.array([[50.0, 0, 32], [0, 50, 24], [0, 0, 1]]), np.zeros(5))


def test_calibration_result_round_trip(tmp_path):
    t = np.eye(4)
    t[:3, 3] = [0.01, 0.02, 0.03]
    cams = {cr.REFERENCE: cr.reference_entry(_model(), "rig"),
            cr.DEPTH: cr.depth_entry(_model(32), t, "rig", 0.001),
            "davis": cr.camera_entry(_model(), {"T_cam_ref_prior": t.tolist(),
                                                "refined": True, "flag": None,
                                                "estimate": "pose", "T_cam_ref": t.tolist()})}
    doc = cr.calibration_document("rig", ["r1"], {"b": 1, "a": 2}, cams)
    assert list(doc) == ["rig", "reference", "recordings", "options", "cameras"]
    assert list(doc["options"]) == ["a", "b"]
    assert list(doc["cameras"][cr.DEPTH])[-4:] == ["intrinsics_source", "depth_scale_m",
                                                   "before", "after"]
    path = tmp_path / "calibration.json"
    cr.write_calibration(path, doc)
    got = cr.read_calibration(path)
    assert list(got) == [cr.REFERENCE, cr.DEPTH, "davis"]
    assert got[cr.REFERENCE].flag == cr.REFERENCE_FLAG and not got[cr.REFERENCE].refined
    np.testing.assert_array_equal(got[cr.DEPTH].T_cam_ref, t)
    assert got[cr.DEPTH].depth_scale_m == 0.001 and got["davis"].depth_scale_m is None
    assert got["davis"].refined and got["davis"].estimate == "pose"
    assert got["davis"].model.width == 64 and got["davis"].entry["flag"] is None


def test_a_score_that_could_not_be_measured_is_stored_as_null(tmp_path):
    """edge_distance_px is NaN where no reprojected depth edge meets an observed one (an
    EVK4 at its prior in a 10.7-s office recording): stored as null, so the document writes
    (JSON has no NaN) and QA reads no number from it."""
    scores = measured({"edge_alignment": 0.4355, "edge_distance_px": math.nan})
    assert scores == {"edge_alignment": 0.4355, "edge_distance_px": None}
    t = np.eye(4)
    cams = {cr.REFERENCE: cr.reference_entry(_model(), "rig"),
            "evk4": cr.camera_entry(_model(), {"T_cam_ref_prior": t.tolist(), "refined": True,
                                               "flag": None, "estimate": "rotation",
                                               "T_cam_ref": t.tolist(), "before": scores,
                                               "after": measured({"edge_alignment": 0.72,
                                                                  "edge_distance_px": 1.0})})}
    path = tmp_path / "calibration.json"
    cr.write_calibration(path, cr.calibration_document("rig", ["r1"], {}, cams))
    got = cr.read_calibration(path)
    assert got["evk4"].entry["before"]["edge_distance_px"] is None


def test_reading_a_broken_calibration_names_file_and_camera(tmp_path):
    path = tmp_path / "calibration.json"
    path.write_text(json.dumps({"rig": "x"}))
    with pytest.raises(ConfigError, match="no 'cameras' object"):
        cr.read_calibration(path)
    path.write_text(json.dumps({"cameras": {"davis": {"width": 4}}}))
    with pytest.raises(ConfigError, match=r"calibration\.json: camera 'davis' is incomplete"):
        cr.read_calibration(path)
