"""Teleoperated motion: drives, stops, turns in place and quick pans, any duration, any room."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mmid.rig import load_rig
from mmid.synth import make_arrays
from mmid.synth.scene import make_scene
from mmid.synth.spec import DEFAULTS
from mmid.synth.teleop import DRIVE, STOP, TURN, make_teleop
from mmid.synth.trajectory import check_path, start_xz

ROOT = Path(__file__).resolve().parents[2]


def _teleop(env: str, seed: int, duration: float):
    scene = make_scene(np.random.default_rng(seed + 100), env, 1.0, 0.7)
    traj = make_teleop(np.random.default_rng(seed), scene, start_xz(env), duration,
                       DEFAULTS["trajectory"], f"row {env}")
    return scene, traj


@pytest.mark.parametrize("env", ["office", "corridor", "classroom"])
@pytest.mark.parametrize("duration", [60.0, 300.0])
def test_any_duration_fits_every_room(env, duration):
    for seed in (1, 2):
        scene, traj = _teleop(env, seed, duration)
        check_path(traj, scene, duration, f"row {env}")  # raises if it leaves open floor
        assert traj.plan.t[-2] >= duration  # the plan covers the recording


def test_the_operator_drives_stops_turns_in_place_and_pans():
    _, traj = _teleop("classroom", 4, 60.0)
    kinds = set(traj.plan.kind.tolist())
    assert {DRIVE, STOP, TURN} <= kinds
    tau = np.linspace(0.0, 60.0, 60_001)
    p = traj.position(tau)
    v = np.linalg.norm(np.diff(p[:, [0, 2]], axis=0), axis=1) / 1e-3
    assert v.max() > 0.3 and (v < 0.01).mean() > 0.2  # it drives and it stands
    turn = np.flatnonzero(traj.plan.kind == TURN)
    k = turn[np.argmax(np.abs(traj.plan.turn[turn]))]
    mid = 0.5 * (traj.plan.t[k] + traj.plan.t[k + 1])
    assert np.allclose(traj.position(np.array([traj.plan.t[k] + 1e-3]))[0, [0, 2]],
                       traj.position(np.array([mid]))[0, [0, 2]], atol=1e-6)  # in place
    w = traj.angular_velocity(tau[::5])
    assert np.abs(w[:, 1]).max() > 2.0  # a quick pan (yaw about the rig's y)
    # continuous: no step in the angular velocity or the acceleration the IMUs see
    assert np.abs(np.diff(w, axis=0)).max() < 0.2
    a = traj.sensor_acceleration(tau[::10], np.eye(4))
    assert np.linalg.norm(a, axis=1).max() < 4.0


def test_a_teleoperated_recording_at_the_papers_length_in_the_office():
    rig = load_rig(ROOT / "calibration" / "rig.yaml")
    spec = {"id": "row_teleop", "seed": 8, "environment": "office", "duration_s": 10.7,
            "render_rate_hz": 60, "trajectory": {"mode": "teleop"},
            "scale": {"d435i_color": 0.05, "d435i_depth": 0.05, "davis": 0.1, "evk4": 0.05}}
    rec = make_arrays(spec, rig)
    assert rec.frames["d435i_depth"].t.size == pytest.approx(10.7 * 30, abs=2)
    assert rec.events["davis"].t.size > 1000
    gyro = rec.imu["davis_imu"].samples.gyro
    assert np.abs(gyro).max() > 1.0  # the body's turns and the pans reach the IMU
