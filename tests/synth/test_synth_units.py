"""mmid.synth pieces on their own: spec, messages, evt3, the event model, trajectory and IMU."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from mmid import cli
from mmid.errors import ConfigError
from mmid.formats.rosmsgs import typestore
from mmid.rig import load_rig
from mmid.synth import events as ev
from mmid.synth import messages as msgs
from mmid.synth import scene as sc
from mmid.synth.clocks import Clock, draw_clocks
from mmid.synth.imu import ideal_imu
from mmid.synth.scene import box_rects, make_scene, render
from mmid.synth.spec import DEFAULTS, resolve_spec
from mmid.synth.trajectory import Angle, Trajectory, make_trajectory

ROOT = Path(__file__).resolve().parents[2]


def _schema_defaults(s: dict) -> object:
    if s.get("type") == "object" and "properties" in s:
        return {k: _schema_defaults(v) for k, v in s["properties"].items()}
    return s["default"]


def test_schema_defaults_are_the_code_defaults():
    schema = yaml.safe_load((ROOT / "src/mmid/schemas/config/synth.schema.yaml").read_text())
    assert _schema_defaults(schema) == DEFAULTS


def test_spec_from_a_sheet_row():
    row = {"id": "r1", "source": "synth:mcap", "environment": "office", "lighting": "dim",
           "seed": 7, "notes": "x", "davis_offset_us": 5}
    spec = resolve_spec({"duration_s": 1.0, **row})
    assert spec["bag_format"] == "mcap" and spec["evk4_driver"] == "metavision_evt3"
    assert spec["clocks"]["davis_offset_us"] is None  # the row's manual sync offset is not truth
    assert resolve_spec({"id": "r", "bag_format": "ros1"})["evk4_driver"] == "prophesee"


@pytest.mark.parametrize("bad, key", [({"durations": 1}, "durations"),
                                      ({"environment": "garden"}, "environment"),
                                      ({"events": {"C": 1}}, "events.'C'"),
                                      ({"scale": {"evk4": 2.0}}, "scale.evk4")])
def test_spec_errors_name_the_key(bad, key):
    with pytest.raises(ConfigError, match=key.split(".")[-1].strip("'")):
        resolve_spec({"id": "r", **bad})


@pytest.mark.parametrize("ros2", [False, True])
@pytest.mark.parametrize("frame_id", ["", "dvs", "abcd"])
@pytest.mark.parametrize("n", [0, 1, 2, 7])
def test_event_array_bytes_equal_the_typestore(ros2, frame_id, n):
    rng = np.random.default_rng(n)
    t = np.sort(rng.integers(99_000_000, 101_000_000, n))
    x, y, p = rng.integers(0, 346, n), rng.integers(0, 260, n), rng.integers(0, 2, n)
    raw = msgs.event_array(ros2, 100_000_001, frame_id, 3, 260, 346, t, x, y, p)
    store = typestore(ros2)
    time, event = store.types["builtin_interfaces/msg/Time"], store.types["dvs_msgs/msg/Event"]
    events = [event(x=int(a), y=int(b), ts=time(sec=int(c) // 10**6, nanosec=int(c) % 10**6 * 1000),
                    polarity=bool(d)) for a, b, c, d in zip(x, y, t, p, strict=True)]
    ref = store.types["dvs_msgs/msg/EventArray"](
        header=msgs._header(ros2, 100_000_001, frame_id, 3), height=260, width=346, events=events)
    assert raw == msgs.serialize(ros2, ref, "dvs_msgs/msg/EventArray")
    back = (store.deserialize_cdr(raw, "prophesee_event_msgs/msg/EventArray") if ros2
            else store.deserialize_ros1(raw, "prophesee_event_msgs/msg/EventArray"))
    assert [e.x for e in back.events] == x.tolist()


def test_evt3_encoding_round_trips_across_wraps():
    rng = np.random.default_rng(0)
    t = np.sort(rng.integers(2**24 - 50_000, 2**24 + 50_000, 3000))
    x, y, p = rng.integers(0, 1280, 3000), rng.integers(0, 720, 3000), rng.integers(0, 2, 3000)
    y[100:200] = 5  # runs on one row need no ADDR_Y
    words = msgs.evt3_encode(t, x, y, p)
    dt, dx, dy, dp = msgs.evt3_decode_reference(words)
    assert np.array_equal(dt, t % 2**24) and np.array_equal(dx, x)
    assert np.array_equal(dy, y) and np.array_equal(dp, p)
    w = words.view("<u2")
    assert w[0] >> 12 == msgs.EVT_TIME_HIGH and w[1] >> 12 == msgs.EVT_TIME_LOW
    assert w[2] >> 12 == msgs.EVT_ADDR_Y and w[3] >> 12 == msgs.EVT_ADDR_X
    assert (w >> 12 == msgs.EVT_ADDR_X).sum() == 3000


def test_contrast_threshold_model_one_pixel():
    # log intensity rises by 1.0 over one step with C = 0.3: three ON events at the
    # interpolated crossing times (reference now 0.9), then falls to 0.25: OFF at 0.6 and 0.3.
    ref = np.array([0.0])
    t_last = np.array([-np.inf])
    c = np.array([0.3])
    t, i, p = ev.step_events(np.array([0.0]), np.array([1.0]), ref, t_last, c, c, 0.0, 1000.0, 0.0)
    assert np.allclose(t, [300, 600, 900]) and p.tolist() == [1, 1, 1] and i.tolist() == [0] * 3
    assert ref[0] == pytest.approx(0.9)
    t, _, p = ev.step_events(np.array([1.0]), np.array([0.25]), ref, t_last, c, c, 1000.0, 2000.0, 0.0)
    assert p.tolist() == [0, 0] and np.allclose(t, 1000 + 1000 * np.array([0.4, 0.7]) / 0.75)
    # A refractory period longer than the spacing loses every other crossing.
    ref[0], t_last[0] = 0.0, -np.inf
    t, _, _ = ev.step_events(np.array([0.0]), np.array([1.0]), ref, t_last, c, c, 0.0, 1000.0, 400.0)
    assert np.allclose(t, [300, 900])


def test_clocks_drawn_within_bounds_and_independent():
    spec = DEFAULTS["clocks"]
    offs = []
    for seed in range(20):
        cl = draw_clocks(np.random.default_rng(seed), spec)
        assert cl["d435i"] == Clock(0.0, 0.0)
        for name in ("davis", "evk4"):
            assert abs(cl[name].offset_us) <= 500_000 and abs(cl[name].drift) <= 100e-6
        offs.append((cl["davis"].offset_us, cl["evk4"].offset_us))
    offs = np.array(offs)
    assert abs(np.corrcoef(offs.T)[0, 1]) < 0.6
    fixed = draw_clocks(np.random.default_rng(0), {**spec, "evk4_offset_us": -1234.5,
                                                   "evk4_drift_ppm": 40})
    c = fixed["evk4"]
    assert c.offset_us == -1234.5 and c.drift == pytest.approx(40e-6)
    assert np.allclose(c.to_ref(c.to_sensor(np.array([1e8, 1.05e8]))), [1e8, 1.05e8])


def _still(yaw: float = 0.0) -> Trajectory:
    zero = Angle(np.zeros(1), np.ones(1), np.zeros(1), np.zeros(1), np.zeros(1), np.ones(1))
    yaw_a = Angle(np.zeros(1), np.ones(1), np.zeros(1), np.array([yaw]), np.zeros(1), np.ones(1))
    return Trajectory(np.zeros(3), 0.0, yaw_a, zero, zero, 0.0, 1.0, 0.0, 1.0)


def test_imu_at_rest_reads_gravity_in_its_frame():
    rig = load_rig(ROOT / "calibration/rig.yaml")
    tau = np.array([0.5, 1.0])
    g, a = ideal_imu(_still(), tau, rig.T_rig_sensor("d435i_imu"))
    assert np.allclose(g, 0, atol=1e-9) and np.allclose(a, [0, -9.80665, 0], atol=1e-4)
    # The DAVIS IMU is mounted rotated 180 degrees about z: gravity reads +y there.
    _, a = ideal_imu(_still(), tau, rig.T_rig_sensor("davis_imu"))
    assert np.allclose(a, [0, 9.80665, 0], atol=1e-4)


def test_gyro_matches_the_trajectory_rotation():
    rig = load_rig(ROOT / "calibration/rig.yaml")
    traj = make_trajectory(np.random.default_rng(3), "corridor", 4.0, DEFAULTS["trajectory"])
    tau = np.linspace(0.2, 3.8, 50)
    t_ri = rig.T_rig_sensor("davis_imu")
    gyro, _ = ideal_imu(traj, tau, t_ri)
    # Integrate over a short step: R_imu(t + h) ~ R_imu(t) @ exp(h [w]x).
    h = 1e-3
    r0 = traj.rotation(tau) @ t_ri[:3, :3]
    r1 = traj.rotation(tau + h) @ t_ri[:3, :3]
    d = np.swapaxes(r0, 1, 2) @ r1
    w = np.stack([d[:, 2, 1] - d[:, 1, 2], d[:, 0, 2] - d[:, 2, 0], d[:, 1, 0] - d[:, 0, 1]], 1) / (2 * h)
    omega_mid = ideal_imu(traj, tau + h / 2, t_ri)[0]
    assert np.allclose(w, omega_mid, atol=2e-3)
    peak = np.abs(traj.angular_velocity(np.linspace(0, 4, 400))).max()
    assert 1.0 < peak < 2.0 and np.abs(gyro).max() > 0.5


def _parts_ahead(pose: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n oriented boxes 1.5-3 m ahead of ``pose``, turned at random (stand-ins for people)."""
    rng = np.random.default_rng(7)
    rot = np.empty((n, 3, 3))
    for k in range(n):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        rot[k] = q * np.sign(np.linalg.det(q))
    ahead = rng.uniform([-0.6, -0.4, 1.5], [0.6, 0.4, 3.0], (n, 3))
    centre = ahead @ pose[:3, :3].T + pose[:3, 3]
    return rot, centre, rng.uniform(0.05, 0.25, (n, 3))


def _with_part_surfaces(scene: sc.Scene, n: int) -> sc.Scene:
    """``scene`` with surfaces for ``n`` parts (as ``people.dress`` adds them): the last box's."""
    def more(a: np.ndarray) -> np.ndarray:
        return np.concatenate([a, np.repeat(a[-1:], n, axis=0)])

    return dataclasses.replace(scene, surf_tex=more(scene.surf_tex),
                               surf_texel=more(scene.surf_texel),
                               surf_offset=more(scene.surf_offset),
                               surf_tint=more(scene.surf_tint),
                               surf_albedo=more(scene.surf_albedo))


def test_box_bounds_do_not_change_the_render():
    """Rays skip the boxes (and people's parts) whose image rectangle misses them, one by one
    and a chunk of neighbouring rays at once: the same depth, shade and ids as testing all."""
    rig = load_rig(ROOT / "calibration/rig.yaml")
    cam = rig.cameras["davis"].scaled(87, 65)
    rays = np.ascontiguousarray(cam.rays().reshape(-1, 3))
    scene = _with_part_surfaces(make_scene(np.random.default_rng(1), "classroom", 1.0, 1.0), 12)
    traj = make_trajectory(np.random.default_rng(1), "classroom", 3.0, DEFAULTS["trajectory"])
    for tau in (0.0, 1.3, 2.9):
        pose = traj.pose(np.array(tau))
        parts = _parts_ahead(pose, 12)
        d, g, s = render(scene, pose, rays, cam.K[0, 0], parts=parts)
        unbounded = np.tile([-np.inf, np.inf, -np.inf, np.inf], (len(scene.boxes), 1))
        rects = box_rects(scene, pose)
        assert rects.shape == unbounded.shape
        d2 = np.empty_like(d)
        g2 = np.empty_like(g)
        s2 = np.empty_like(s)
        sc._cast(pose[:3, 3].copy(), pose[:3, :3].copy(), rays, float(cam.K[0, 0]), scene.room,
                 scene.boxes, unbounded, scene.surf_tex, scene.surf_texel, scene.surf_offset,
                 scene.surf_albedo, scene.textures, scene.level_offset, scene.illumination,
                 True, *parts, np.tile([-np.inf, np.inf, -np.inf, np.inf], (12, 1)), d2, g2, s2)
        assert np.array_equal(d, d2) and np.array_equal(g, g2) and np.array_equal(s, s2)
        assert (d > 0).all() and (s >= 6).any()  # closed room, some furniture in view
        assert (s >= scene.n_surfaces).any()  # and some parts


_THREADS_SCRIPT = """
import hashlib, sys
import numba, numpy as np
from mmid.rig import load_rig
from mmid.synth import events as ev
from mmid.synth.scene import make_scene, render
from mmid.synth.spec import DEFAULTS
from mmid.synth.trajectory import make_trajectory
cam = load_rig(sys.argv[1]).cameras["evk4"].scaled(161, 91)
rays = np.ascontiguousarray(cam.rays().reshape(-1, 3))
scene = make_scene(np.random.default_rng(2), "office", 1.0, 1.0)
traj = make_trajectory(np.random.default_rng(2), "office", 3.0, DEFAULTS["trajectory"])
rng = np.random.default_rng(5)
l0, l1 = rng.normal(0, 0.5, (2, 3 * 4096 + 77))
for n in range(1, numba.config.NUMBA_NUM_THREADS + 1):
    numba.set_num_threads(n)
    h = hashlib.sha256()
    for tau in (0.0, 1.1, 2.7):
        for a in render(scene, traj.pose(np.array(tau)), rays, cam.K[0, 0]):
            h.update(a.tobytes())
    state = ev.init_state(np.random.default_rng(6), l0, 0.3, 0.03)
    for a in ev.step_events(l0, l1, state.ref, state.t_last, state.c_on, state.c_off, 0.0,
                            2500.0, 100.0) + (state.ref, state.t_last):
        h.update(a.tobytes())
    print(n, h.hexdigest())
"""


def test_the_render_and_the_events_are_the_same_on_any_number_of_threads():
    """The ray caster's and the event model's loops run on numba's threads: one to four give
    the same bytes."""
    r = subprocess.run([sys.executable, "-c", _THREADS_SCRIPT, str(ROOT / "calibration/rig.yaml")],
                       capture_output=True, text=True, check=True,
                       env={**os.environ, "NUMBA_NUM_THREADS": "4"})
    lines = r.stdout.split("\n")
    counts = [line.split()[0] for line in lines if line]
    digests = {line.split()[1] for line in lines if line}
    assert counts == ["1", "2", "3", "4"] and len(digests) == 1


def test_cli_refuses_a_bad_config_key(tmp_path, capsys):
    cfg = tmp_path / "config.yaml"
    cfg.write_text(yaml.safe_dump({"synth": {"events": {"contrast": 0.2}}}))
    rc = cli.main(["synth", "--id", "x", "--seed", "1", "--config", str(cfg), "--rig",
                   str(ROOT / "calibration/rig.yaml"), str(tmp_path / "out")])
    assert rc == 1
    assert "events.'contrast'" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_cli_takes_a_rows_activity_lights_and_trajectory(tmp_path):
    cfg = tmp_path / "config.yaml"
    cfg.write_text(yaml.safe_dump({"synth": {
        "duration_s": 1.0, "render_rate_hz": 60, "lights": {"mains_hz": 60.0},
        "scale": {"d435i_color": 0.05, "d435i_depth": 0.05, "davis": 0.1, "evk4": 0.05}}}))
    rc = cli.main(["synth", "--id", "row_cli", "--seed", "3", "--environment", "office",
                   "--config", str(cfg), "--activity", "people", "--lights", "flicker=0.1",
                   "--trajectory", "teleop", "--rig", str(ROOT / "calibration/rig.yaml"),
                   str(tmp_path / "out")])
    assert rc == 0
    truth = json.loads((tmp_path / "out" / "truth.json").read_text())
    assert len(truth["people"]) == 2 and truth["lights"]["amplitude"] == 0.1
    assert truth["lights"]["flicker_hz"] == 120.0  # the cell over the config's lights
    assert truth["spec"]["trajectory"]["mode"] == "teleop"
    # a bad cell names the row and its key
    rc = cli.main(["synth", "--id", "row_cli", "--seed", "3", "--config", str(cfg),
                   "--lights", "glow=1", "--rig", str(ROOT / "calibration/rig.yaml"),
                   str(tmp_path / "bad")])
    assert rc == 1
