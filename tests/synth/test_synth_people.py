"""People in the synthetic world: walking figures every sensor sees, with their truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mmid.errors import SynthUnsupported
from mmid.rig import load_rig, rotation_from_rpy_deg
from mmid.synth import make_arrays
from mmid.synth import scene as sc
from mmid.synth.people import PARTS, ROBOT_CLEARANCE_M, WALL_CLEARANCE_M, draw_people, parts_at
from mmid.synth.recording import CAMERAS
from mmid.synth.scene import FLOOR_Y

ROOT = Path(__file__).resolve().parents[2]
SCALE = {"d435i_color": 0.05, "d435i_depth": 0.05, "davis": 0.25, "evk4": 0.05}


@pytest.fixture(scope="module")
def rig():
    return load_rig(ROOT / "calibration" / "rig.yaml")


@pytest.fixture(scope="module")
def crowd(rig):
    spec = {"id": "row_people", "seed": 3, "environment": "office", "lighting": "bright",
            "activity": "people", "duration_s": 2.0, "render_rate_hz": 150, "scale": SCALE}
    return make_arrays(spec, rig)


def _corners(rot, centre, half):
    signs = np.array([[a, b, c] for a in (-1, 1) for b in (-1, 1) for c in (-1, 1)], float)
    return centre[:, None, :] + np.einsum("pij,pkj->pki", rot, signs[None] * half[:, None])


def test_every_camera_sees_the_people_and_truth_marks_their_pixels(crowd):
    assert len(crowd.people) == 2
    n_depth = crowd.frames["d435i_depth"].t.size
    for cam in CAMERAS:
        mask = crowd.dynamic[cam]
        assert mask.shape == (n_depth, crowd.cameras[cam].height, crowd.cameras[cam].width)
        assert 0.005 < mask.mean() < 0.5, cam
    for cam in ("davis", "evk4"):
        depth, mask = crowd.truth_depth[cam], crowd.dynamic[cam]
        # a person's depth is where they stand, nearer than the walls behind them
        assert (depth[mask] > ROBOT_CLEARANCE_M - 0.6).all()
        assert np.median(depth[mask]) < np.median(depth[~mask & (depth > 0)]) + 1.0


def test_people_move_and_bring_events_where_they_are(rig):
    # A rig standing still (no drive, no head turns): what fires is mostly the people.
    spec = {"id": "row_still", "seed": 5, "environment": "office", "activity": "people",
            "duration_s": 1.5, "render_rate_hz": 200, "scale": SCALE,
            "trajectory": {"speed_mps": 0.0, "yaw_rate_peak": 0.0, "pitch_rate_peak": 0.0}}
    rec = make_arrays(spec, rig)
    for cam in ("davis", "evk4"):
        e = rec.events[cam]
        t_ref = rec.clocks[cam].to_ref(e.t)
        depth_t = rec.frames["d435i_depth"].t_ref
        k = np.clip(np.searchsorted(depth_t, t_ref), 0, depth_t.size - 1)
        on_person = rec.dynamic[cam][k, e.y, e.x].mean()
        area = rec.dynamic[cam].mean()
        # events per pixel on the people against the room's (the rig still sways a little)
        assert (on_person / area) / ((1 - on_person) / (1 - area)) > 3, cam
        assert not np.array_equal(rec.dynamic[cam][0], rec.dynamic[cam][-1])


def test_a_static_row_has_no_people_and_empty_masks(rig):
    spec = {"id": "row_static", "seed": 3, "environment": "office", "duration_s": 0.5,
            "render_rate_hz": 100, "scale": SCALE}
    rec = make_arrays(spec, rig)
    assert rec.people == () and all(not m.any() for m in rec.dynamic.values())


def test_figures_stand_on_the_floor_clear_of_furniture_walls_and_robot(crowd):
    scene, traj = crowd.scene, crowd.trajectory
    room = scene.room
    for tau in np.linspace(0.0, 2.0, 41):
        rot, centre, half = parts_at(crowd.people, float(tau))
        assert rot.shape == (2 * len(PARTS), 3, 3)
        assert np.allclose(np.einsum("pji,pjk->pik", rot, rot), np.eye(3), atol=1e-9)
        corners = _corners(rot, centre, half)
        for person in range(2):
            c = corners[person * len(PARTS):(person + 1) * len(PARTS)].reshape(-1, 3)
            # the lowest point of the body is a foot on the floor (y is down)
            assert abs(c[:, 1].max() - FLOOR_Y) < 0.03
            assert (c[:, 0] > room[0]).all() and (c[:, 0] < room[1]).all()
            assert (c[:, 2] > room[4]).all() and (c[:, 2] < room[5]).all()
            x, z, *_ = crowd.people[person].state(float(tau))
            assert room[0] + WALL_CLEARANCE_M <= x <= room[1] - WALL_CLEARANCE_M
            rig_xz = traj.position(np.array([tau]))[0, [0, 2]]
            assert np.hypot(x - rig_xz[0], z - rig_xz[1]) >= ROBOT_CLEARANCE_M
            for b in scene.boxes:
                inside = ((b[0] < x < b[1]) and (b[4] < z < b[5]))
                assert not inside


def test_a_person_walks_stops_turns_and_waves():
    rng = np.random.default_rng(0)
    room = np.array([-3.0, 3.0, -1.5, FLOOR_Y, -1.0, 8.0])

    def far_away(tau):
        return np.tile([[-2.9, -0.9]], (np.size(tau), 1))

    def looking(tau):
        return np.tile([[0.0, 1.0]], (np.size(tau), 1))

    people = draw_people(rng, 1, room, np.zeros((0, 6)), far_away, looking, np.pi / 2, 40.0,
                         "row_x")
    p = people[0]
    actions = {(leg.walk, leg.wave) for leg in p.legs if leg.t1 > 0 and leg.t0 < 40}
    assert (True, False) in actions and (False, False) in actions | {(False, True)}
    speeds = [p.state(t)[4] for t in np.linspace(0, 40, 801)]
    assert max(speeds) > 0.7 and min(speeds) == 0.0
    stand = next(leg for leg in p.legs if not leg.walk and leg.t0 > 0 and
                 abs(leg.h1 - leg.h0) > 0.3)
    mid = 0.5 * (stand.t0 + stand.t1)
    assert p.state(stand.t0 + 1e-6)[:2] == p.state(mid)[:2]  # turning in place
    assert p.state(stand.t0 + 1e-6)[2] != p.state(mid)[2]


def test_oriented_boxes_render_where_they_are(rig):
    cam = rig.cameras["davis"].scaled(87, 65)
    rays = np.ascontiguousarray(cam.rays().reshape(-1, 3))
    scene = sc.make_scene(np.random.default_rng(1), "office", 1.0, 1.0)
    scene = scene.__class__(**{**scene.__dict__, "boxes": np.zeros((0, 6))})
    pose = np.eye(4)  # turned a hair, so that no ray runs exactly along an axis
    pose[:3, :3] = rotation_from_rpy_deg([0.05, 0.05, 0.05])
    a = 0.6  # a 0.4 m cube turned 0.6 rad about y, its centre 2 m ahead
    rot = np.array([[[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]]])
    parts = (rot, np.array([[0.0, 0.0, 2.0]]), np.array([[0.2, 0.2, 0.2]]))
    depth, _, sid = sc.render(scene, pose, rays, cam.K[0, 0], parts=parts)
    centre = (cam.height // 2) * cam.width + cam.width // 2
    assert sid[centre] == scene.n_surfaces
    # the turned cube's nearest edge faces the camera: nearer than its centre, beyond its face
    edge = 2.0 - 0.2 * (np.cos(a) + np.sin(a))
    assert edge - 0.01 < depth[centre] < 2.0 - 0.2 * np.cos(a) + 0.05
    # the room is unchanged where the cube is not
    d0, _, s0 = sc.render(scene, pose, rays, cam.K[0, 0])
    off = sid != scene.n_surfaces
    assert np.array_equal(d0[off], depth[off]) and np.array_equal(s0[off], sid[off])


def test_a_room_without_a_path_refuses_the_row():
    tiny = np.array([-0.6, 0.6, -1.5, FLOOR_Y, -0.6, 0.6])

    def rig_at(tau):
        return np.zeros((np.size(tau), 2))

    def forward(tau):
        return np.tile([[0.0, 1.0]], (np.size(tau), 1))

    with pytest.raises(SynthUnsupported, match="row_tiny"):
        draw_people(np.random.default_rng(0), 1, tiny, np.zeros((0, 6)), rig_at, forward,
                    0.7, 3.0, "row_tiny")


def test_a_room_too_tight_to_walk_has_someone_standing_turning_and_waving():
    snug = np.array([-0.7, 0.7, -1.5, FLOOR_Y, -0.7, 0.7])  # no 1 m walk fits inside

    def rig_back(tau):
        return np.tile([[0.0, -3.0]], (np.size(tau), 1))

    def forward(tau):
        return np.tile([[0.0, 1.0]], (np.size(tau), 1))

    (person,) = draw_people(np.random.default_rng(0), 1, snug, np.zeros((0, 6)), rig_back,
                            forward, 0.7, 6.0, "row_snug")
    assert not any(leg.walk for leg in person.legs)
    spots = {leg.a for leg in person.legs}
    headings = [person.state(t)[2] for t in np.linspace(0, 6, 61)]
    assert len(spots) == 1 and np.ptp(headings) > 0.1
