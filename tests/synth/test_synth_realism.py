"""In-memory synthetic recordings behave like the rig: events follow texture and motion."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mmid.rig import invert_transform, load_rig, rotation_angle_deg
from mmid.synth import make_arrays
from mmid.synth.recording import true_extrinsics
from mmid.synth.scene import render
from mmid.synth.spec import DEFAULTS

ROOT = Path(__file__).resolve().parents[2]
SCALE = {"d435i_color": 0.05, "d435i_depth": 0.05, "davis": 0.25, "evk4": 0.05}


@pytest.fixture(scope="module")
def rig():
    return load_rig(ROOT / "calibration" / "rig.yaml")


def _spec(**over):
    return {"id": "real", "seed": 5, "environment": "corridor", "lighting": "bright",
            "duration_s": 1.5, "scale": SCALE, **over}


@pytest.fixture(scope="module")
def textured(rig):
    return make_arrays(_spec(), rig)


def _rate(rec, cam: str) -> float:
    e = rec.events[cam]
    return e.t.size / (e.width * e.height) / rec.spec["duration_s"]


def test_event_density_follows_texture(rig, textured):
    flat = make_arrays(_spec(events={"texture_contrast": 0.0}), rig)
    for cam in ("davis", "evk4"):
        assert _rate(textured, cam) > 1.5 * _rate(flat, cam), cam
        assert 0.5 < _rate(textured, cam) < 60  # events per pixel per second


def test_a_camera_threshold_sets_that_cameras_rate_only(rig, textured):
    # the scale benchmark sets the EVK4's bias this way to reach the rig's real event rate
    high = make_arrays(_spec(events={"camera_thresholds": {"evk4": 0.6}}), rig)
    assert _rate(high, "evk4") < 0.7 * _rate(textured, "evk4")
    d0, d1 = textured.events["davis"], high.events["davis"]
    assert np.array_equal(d0.t, d1.t) and np.array_equal(d0.x, d1.x)


def test_event_rate_follows_head_turns(textured):
    rec = textured
    for cam in ("davis", "evk4"):
        e = rec.events[cam]
        t_ref = rec.clocks[cam].to_ref(e.t)
        edges = np.arange(rec.t0_us + 100_000, rec.t1_us, 20_000)
        counts, _ = np.histogram(t_ref, edges)
        mid = 0.5 * (edges[1:] + edges[:-1])
        omega = np.linalg.norm(rec.trajectory.angular_velocity((mid - rec.t0_us) * 1e-6), axis=1)
        assert np.corrcoef(counts, omega)[0, 1] > 0.6, cam
        on = e.p.mean()
        assert 0.35 < on < 0.65, cam


def test_aps_frames_are_the_rendered_scene(textured):
    rec = textured
    fs = rec.frames["davis"]
    cam = rec.cameras["davis"]
    rays = np.ascontiguousarray(cam.rays().reshape(-1, 3))
    for k in (0, len(fs.t) // 2, len(fs.t) - 1):
        pose = rec.trajectory.sensor_pose((fs.t_ref[k] - rec.t0_us) * 1e-6, rec.T_rig_sensor["davis"])
        _, grey, _ = render(rec.scene, pose, rays, cam.K[0, 0])
        img = fs.images[k].ravel().astype(np.float64)
        assert np.corrcoef(img, grey)[0, 1] > 0.95
    assert np.allclose(np.diff(fs.t), 1e6 / 20, atol=1)


def test_dim_light_gives_darker_noisier_frames(rig, textured):
    dim = make_arrays(_spec(lighting="dim", duration_s=0.3), rig)
    b, d = textured.frames["davis"].images, dim.frames["davis"].images
    assert d.mean() < 0.8 * b.mean()
    # Read noise: the difference to a 3x3 blur is larger in the dim frames relative to signal.
    def hf(x):
        x = x.astype(np.float64)
        return np.abs(x[:, 1:-1, 1:-1] - 0.25 * (x[:, :-2, 1:-1] + x[:, 2:, 1:-1]
                                                 + x[:, 1:-1, :-2] + x[:, 1:-1, 2:])).mean()
    assert hf(d) / d.mean() > hf(b) / b.mean()


def test_true_extrinsics_are_perturbed_within_bounds(rig):
    for seed in range(5):
        poses, info = true_extrinsics(np.random.default_rng(seed), rig, DEFAULTS["perturbation"])
        for cam in ("davis", "evk4"):
            delta = invert_transform(rig.T_rig_sensor(cam)) @ poses[cam]
            ang = rotation_angle_deg(delta[:3, :3])
            assert 0.5 - 1e-9 <= ang <= 2.0 + 1e-9 and ang == pytest.approx(info[cam]["rotation_deg"])
            assert 0.0025 - 1e-12 <= np.linalg.norm(delta[:3, 3]) <= 0.01 + 1e-12
        for name in ("d435i_color", "d435i_depth", "d435i_imu"):
            assert np.array_equal(poses[name], rig.T_rig_sensor(name))
        # The DAVIS IMU moves with the DAVIS.
        assert np.allclose(invert_transform(poses["davis"]) @ poses["davis_imu"],
                           rig.T_a_b("davis", "davis_imu"))


def test_truth_depth_is_rendered_in_the_event_cameras(textured):
    rec = textured
    t = rec.frames["d435i_depth"].t_ref
    for cam in ("davis", "evk4"):
        depth = rec.truth_depth[cam]
        assert depth.shape == (len(t), rec.cameras[cam].height, rec.cameras[cam].width)
        assert depth.dtype == np.float32 and (depth > 0).all() and depth.max() < 30


def test_a_rig_session_shares_its_true_extrinsics(rig):
    quick = {"duration_s": 0.05, "scale": {**SCALE, "davis": 0.1}}
    a = make_arrays(_spec(seed=1, rig_session="mount1", **quick), rig)
    b = make_arrays(_spec(seed=2, rig_session="mount1", **quick), rig)
    c = make_arrays(_spec(seed=2, **quick), rig)
    for cam in ("davis", "evk4", "davis_imu"):
        assert np.array_equal(a.T_rig_sensor[cam], b.T_rig_sensor[cam])
        assert not np.array_equal(b.T_rig_sensor[cam], c.T_rig_sensor[cam])
    # the drivers restart between bags: offsets per recording, the drift the session's (within
    # its wander), c's (no session) its own, and its offsets as they were without one
    for cam in ("davis", "evk4"):
        assert a.clocks[cam].offset_us != b.clocks[cam].offset_us
        assert abs(a.clocks[cam].drift - b.clocks[cam].drift) < 2e-6
        assert b.clocks[cam].offset_us == c.clocks[cam].offset_us
        assert abs(b.clocks[cam].drift - c.clocks[cam].drift) > 2e-6
    assert a.t0_us == b.t0_us == c.t0_us


def test_a_continuous_rig_session_is_one_clock_and_places_its_recordings_in_time(rig):
    quick = {"duration_s": 0.05, "scale": {**SCALE, "davis": 0.1},
             "clocks": {"session_clock": "continuous"}}
    a = make_arrays(_spec(seed=1, rig_session="mount1", **quick), rig)
    b = make_arrays(_spec(seed=2, rig_session="mount1", **quick), rig)
    assert a.clocks == b.clocks
    assert a.t0_us != b.t0_us and max(a.t0_us, b.t0_us) < 14_000_000 + 600_000_000
    assert b.events["davis"].t.min() > b.clocks["davis"].to_sensor(b.t0_us) - 1000
