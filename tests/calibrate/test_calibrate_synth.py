"""Alignment on a tiny synthetic recording (mmid.synth): calibration and reprojection against
the recording's ground truth (true extrinsics, depth rendered directly in each event camera).

One recording is made once for the module (about 0.6 s of a corridor), written in the ingest
layout, and calibrated and reprojected with the pipeline's own entry points."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers.calibration_truth import (
    FAST,
    RIG_PATH,
    SPEC,
    _edge_error_px,
    _rotation_only_floor_deg,
    synth,
    write_ingest,
)
from scipy import ndimage

from mmid.calibrate import run_calibrate
from mmid.calibrate.images import depth_edges
from mmid.reproject import run_reproject
from mmid.rig import load_rig, rotation_angle_deg


@pytest.fixture(scope="module")
def aligned(tmp_path_factory):
    root = tmp_path_factory.mktemp("synrec")
    rec = synth.make_arrays(dict(SPEC), load_rig(RIG_PATH))
    ing, sync_json = write_ingest(rec, root)
    calib = root / "calib" / "calibration.json"
    doc = run_calibrate([ing], [sync_json], RIG_PATH, calib, calib.parent, FAST,
                        ["davis", "evk4"])
    out = root / "aligned"
    run_reproject(ing, sync_json, calib, out, root / "qa" / "valid_density.png", {},
                  ["davis", "evk4"])
    return rec, doc, root


# Issue 4's targets: rotation error <= 0.1 deg, depth-edge reprojection error <= 0.5 px (DAVIS)
# and <= 1 px (EVK4). The rotation-only estimate cannot see the few millimetres by which the
# synth also perturbs the translation, and this clip's EVK4 (5.9 mm, scene at ~2 m) leaves
# 0.133 deg even for the best rotation there is, so the bound is the figure or that
# floor plus 0.02 deg, whichever is larger (EVK4 here: 0.131 deg; with no translation
# perturbation the figure holds, see the next test).
@pytest.mark.parametrize(("cam", "max_deg", "max_px"), [("davis", 0.1, 0.5), ("evk4", 0.1, 1.0)])
def test_calibration_meets_the_accuracy_targets(aligned, cam, max_deg, max_px):
    rec, doc, root = aligned
    c = doc["cameras"][cam]
    prior, est, truth = (np.asarray(c["T_cam_ref_prior"]), np.asarray(c["T_cam_ref"]),
                         rec.T_cam_ref(cam))
    assert rec.perturbation[cam]["rotation_deg"] > 0.4  # there was something to find
    assert c["refined"] and c["flag"] is None
    floor = _rotation_only_floor_deg(rec, cam, prior)
    assert rotation_angle_deg(est[:3, :3] @ truth[:3, :3].T) <= max(max_deg, floor + 0.02)
    assert _edge_error_px(rec, cam, est) <= max_px
    assert _edge_error_px(rec, cam, prior) > 2 * max_px
    assert c["after"]["edge_alignment"] > c["before"]["edge_alignment"]
    assert (root / "calib" / f"overlay_{cam}.png").exists()


def test_evk4_rotation_within_a_tenth_of_a_degree_when_only_the_rotation_is_off(tmp_path):
    """The same clip with the mounting's translation as measured (no translation perturbation):
    what is left is the event-image model, and the issue's 0.1 deg holds."""
    spec = {**SPEC, "perturbation": {"max_rotation_deg": 2.0, "max_translation_m": 0.0}}
    rec = synth.make_arrays(spec, load_rig(RIG_PATH))
    ing, sync_json = write_ingest(rec, tmp_path)
    doc = run_calibrate([ing], [sync_json], RIG_PATH, tmp_path / "c.json", tmp_path, FAST,
                        ["evk4"])
    c = doc["cameras"]["evk4"]
    est, truth = np.asarray(c["T_cam_ref"]), rec.T_cam_ref("evk4")
    assert rec.perturbation["evk4"]["rotation_deg"] > 1.0
    assert c["refined"] and c["flag"] is None
    assert rotation_angle_deg(est[:3, :3] @ truth[:3, :3].T) <= 0.1
    assert _edge_error_px(rec, "evk4", est) <= 0.5
    # events trail their edges by a fraction of a pixel (the contrast threshold is crossed
    # past an edge's middle); the estimate finds that, not a lag of the wrong sign or size
    assert 0.1 < c["event_lag_px"] < 1.5


def test_evk4_at_its_native_resolution_meets_the_targets_with_the_translation_perturbed(
        tmp_path):
    """The EVK4 at 1280x720, the mounting perturbed in rotation and translation as in the
    module's clip, 5 s (a 1.5 s clip gives too few distinct turns to find the translation).
    The default `auto` estimates the pose here (f = 1000 px), and the issue's 0.1 deg holds
    where no rotation-only estimate could reach it (its floor is the best rotation there is)."""
    spec = {**SPEC, "duration_s": 5.0, "scale": {"evk4": 1.0, "davis": 0.25}}
    rec = synth.make_arrays(spec, load_rig(RIG_PATH))
    assert rec.cameras["evk4"].width == 1280
    ing, sync_json = write_ingest(rec, tmp_path)
    doc = run_calibrate([ing], [sync_json], RIG_PATH, tmp_path / "c.json", tmp_path, FAST,
                        ["evk4"])
    c = doc["cameras"]["evk4"]
    assert c["estimate"] == "pose" and c["refined"] and c["flag"] is None
    prior, est, truth = (np.asarray(c["T_cam_ref_prior"]), np.asarray(c["T_cam_ref"]),
                         rec.T_cam_ref("evk4"))
    assert rec.perturbation["evk4"]["rotation_deg"] > 1.0
    assert rec.perturbation["evk4"]["translation_m"] > 0.004
    assert _rotation_only_floor_deg(rec, "evk4", prior) > 0.1
    assert rotation_angle_deg(est[:3, :3] @ truth[:3, :3].T) <= 0.1
    assert _edge_error_px(rec, "evk4", est) <= 1.0
    # the translation is found, not just absorbed: closer to the truth than the prior
    assert (np.linalg.norm(est[:3, 3] - truth[:3, 3])
            < 0.6 * np.linalg.norm(prior[:3, 3] - truth[:3, 3]))


def test_calibration_json_layout(aligned):
    rec, doc, root = aligned
    on_disk = json.loads((root / "calib" / "calibration.json").read_text())
    assert on_disk["cameras"].keys() == {"d435i_color", "d435i_depth", "davis", "evk4"}
    for cam in ("davis", "evk4", "d435i_depth"):
        c = on_disk["cameras"][cam]
        m = rec.cameras[cam]
        assert (c["width"], c["height"]) == (m.width, m.height)
        np.testing.assert_allclose(c["K"], m.K)
        for key in ("D", "T_cam_ref", "T_cam_ref_prior", "refined", "flag", "before", "after"):
            assert key in c


@pytest.mark.parametrize("cam", ["davis", "evk4"])
def test_reprojected_depth_matches_depth_rendered_in_the_event_camera(aligned, cam):
    rec, _, root = aligned
    depth = np.load(root / "aligned" / cam / "depth.npy", mmap_mode="r")
    samples = pq.read_table(root / "aligned" / cam / "samples.parquet").to_pydict()
    truth = rec.truth_depth[cam]
    assert depth.shape == truth.shape
    dcam, m = rec.cameras["d435i_depth"], rec.cameras[cam]
    t_ref_depth = rec.T_rig_sensor["d435i_depth"]
    t_depth_cam = np.linalg.inv(t_ref_depth) @ np.linalg.inv(rec.T_cam_ref(cam))
    rays = m.rays()
    for k in (0, len(truth) // 2, len(truth) - 1):
        got, want = np.asarray(depth[k]), truth[k]
        both = (got > 0) & (want > 0)
        assert np.median(np.abs(got[both] - want[both]) / want[both]) <= 0.01
        # Truth pixels away from occlusion boundaries whose surface the depth camera saw
        # (inside its image, not hidden, not a hole or out of range in the raw depth):
        p = rays * want[..., None]
        q = p.reshape(-1, 3) @ t_depth_cam[:3, :3].T + t_depth_cam[:3, 3]
        uv, _ = dcam.project(q)
        iu = np.floor(uv[:, 0] + 0.5).astype(np.int64)
        iv = np.floor(uv[:, 1] + 0.5).astype(np.int64)
        inside = (iu >= 0) & (iv >= 0) & (iu < dcam.width) & (iv < dcam.height)
        raw = np.zeros(q.shape[0])
        src = rec.frames["d435i_depth"].images[samples["depth_frame"][k]] * 0.001
        raw[inside] = src[iv[inside], iu[inside]]
        seen = (raw > 0) & (np.abs(raw - q[:, 2]) < 0.03 * q[:, 2])
        jump = depth_edges(want, rel=0.03)
        away = ~ndimage.binary_dilation(jump, iterations=3)
        denom = seen.reshape(want.shape) & away & (want > 0)
        assert denom.mean() > 0.2
        assert (got[denom] > 0).mean() >= 0.95
    assert np.all(np.asarray(samples["valid_fraction"]) > 0.2)

