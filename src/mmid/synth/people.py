"""People walking through the synthetic rooms: articulated figures as pure functions of time.

A person is ten oriented boxes (torso, head, upper arms, forearms, thighs, shins) hung on a
skeleton that walks a path of waypoints at its own pace: it speeds up and slows down along each
leg of the path, stops at each waypoint, turns in place to the next heading, waits (raising an
arm to wave now and then) and walks on; at the path's end it walks it back. Where a room
leaves no walk (a small office with the robot in it), the person stands, turns and waves. The gait swings the
legs and arms with the distance walked and the pelvis rides on the stance leg, so the figure
bobs as people do. Everything is a function of ``tau`` (seconds since the recording's start in
the reference clock): every sensor sees the same person at its own times.

Paths are drawn from the recording's own generator and kept where a person can walk: clear of
the walls and of every piece of furniture, never nearer the robot than ``ROBOT_CLEARANCE_M``
and in sight of the rig's colour camera for part of the recording. A room with no such path
for a row is refused (``SynthUnsupported`` naming the row), never filled with a person walking
through a desk.

World frame as in scene.py: x right, y down, z forward; the floor at y = FLOOR_Y.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from mmid.errors import SynthUnsupported
from mmid.synth.scene import FLOOR_Y, TEX_SIZE, Scene, build_pyramids, octave_noise

# Parts, in the order their boxes (and surface ids) come. Sizes are for a 1.75 m person:
# (width x, length along the limb y, depth z) in metres.
PARTS = ("torso", "head", "upper_arm_l", "upper_arm_r", "forearm_l", "forearm_r",
         "thigh_l", "thigh_r", "shin_l", "shin_r")
_SIZE = {"torso": (0.36, 0.56, 0.22), "head": (0.16, 0.23, 0.19),
         "upper_arm": (0.09, 0.30, 0.09), "forearm": (0.08, 0.42, 0.08),
         "thigh": (0.15, 0.44, 0.15), "shin": (0.12, 0.48, 0.12)}
N_PARTS = len(PARTS)
REF_HEIGHT_M = 1.75
# What each part is dressed in: 0 shirt, 1 skin, 2 trousers (person.tints rows).
PART_CLOTH = (0, 1, 0, 0, 1, 1, 2, 2, 2, 2)

PERSON_RADIUS_M = 0.3  # seen from above, arms swinging included
ROBOT_CLEARANCE_M = 1.5  # person to the rig's (x, z), at every time
WALL_CLEARANCE_M = 0.35
NEAR_M = 7.0  # waypoints at most this far ahead of the robot's farthest point
VISIBLE_FRACTION = 0.3  # of the recording, the person inside the colour camera's view
_CHECK_RATE_HZ = 20.0
_TRIES = 400


@dataclass(frozen=True)
class Leg:
    """One piece of a person's timeline: walking from ``a`` to ``b``, or standing at ``a``
    (turning from heading ``h0`` to ``h1``, waving when ``wave``)."""

    t0: float
    t1: float
    a: tuple[float, float]
    b: tuple[float, float]
    h0: float
    h1: float
    walk: bool
    wave: bool
    s0: float  # distance walked before this leg (the gait's phase)


@dataclass(frozen=True)
class Person:
    height: float
    speed: float  # peak walking speed, m/s
    stride: float  # metres per gait cycle
    tints: np.ndarray  # (3, 3) RGB of shirt, skin, trousers
    legs: tuple[Leg, ...]

    def _leg(self, tau: float) -> Leg:
        for leg in self.legs:
            if tau < leg.t1:
                return leg
        return self.legs[-1]

    def state(self, tau: float) -> tuple[float, float, float, float, float, bool]:
        """(x, z, heading, distance walked, walking speed, waving) at ``tau``."""
        leg = self._leg(tau)
        u = min(max(tau - leg.t0, 0.0), leg.t1 - leg.t0)
        ax, az = leg.a
        if not leg.walk:
            w = _smooth(u / max(leg.t1 - leg.t0, 1e-9))
            turn = leg.h0 + _wrap(leg.h1 - leg.h0) * min(1.0, 2.0 * w)
            return ax, az, turn, leg.s0, 0.0, leg.wave
        length = float(np.hypot(leg.b[0] - ax, leg.b[1] - az))
        s, v = _trapezoid(u, leg.t1 - leg.t0, length)
        f = s / length if length > 0 else 0.0
        return (ax + f * (leg.b[0] - ax), az + f * (leg.b[1] - az), leg.h0, leg.s0 + s, v,
                False)

    def parts(self, tau: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The boxes at ``tau``: rotations R_w_part (P, 3, 3), centres (P, 3), half sizes (P, 3)."""
        x, z, heading, dist, v, wave = self.state(tau)
        k = self.height / REF_HEIGHT_M
        # Gait: legs swing with the distance walked, their amplitude with the speed.
        amp = 0.42 * min(v / 1.1, 1.0)
        psi = 2 * np.pi * dist / self.stride
        swing = (amp * np.sin(psi), -amp * np.sin(psi))
        knee = (0.9 * amp * max(0.0, np.sin(psi + 1.3)) ** 2,
                0.9 * amp * max(0.0, np.sin(psi + 1.3 + np.pi)) ** 2)
        thigh_len, shin_len = _SIZE["thigh"][1] * k, _SIZE["shin"][1] * k
        # The pelvis rides on the longer (stance) leg: the lower foot touches the floor.
        reach = max(thigh_len * np.cos(swing[j]) + shin_len * np.cos(swing[j] - knee[j])
                    for j in (0, 1))
        hip_y = FLOOR_Y - reach
        r_h = _ry(heading)
        origin = np.array([x, 0.0, z])
        rots, centres, halves = [], [], []

        def put(name: str, rot_local: np.ndarray, top_local: np.ndarray) -> np.ndarray:
            """A limb box hanging from ``top_local`` (person frame); returns its far end."""
            size = np.array(_SIZE[name.rsplit("_", 1)[0] if name[-2:] in ("_l", "_r") else name])
            size = size * k
            down = rot_local @ np.array([0.0, size[1], 0.0])
            centre = top_local + 0.5 * down
            rots.append(r_h @ rot_local)
            centres.append(origin + r_h @ centre)
            halves.append(0.5 * size)
            return top_local + down

        torso_len = _SIZE["torso"][1] * k
        shoulder_y = hip_y - torso_len
        lean = 0.06 * min(v / 1.1, 1.0)  # walking people lean a little forward
        put("torso", _rx(np.pi - lean), np.array([0.0, hip_y, 0.0]))
        head_top = shoulder_y - 0.03 * k - _SIZE["head"][1] * k
        put("head", np.eye(3), np.array([0.0, head_top, 0.02 * k]))
        elbows = []
        for j, side in enumerate((-1.0, 1.0)):
            shoulder = np.array([side * (0.18 + 0.05) * k, shoulder_y + 0.03 * k, 0.0])
            if wave and side > 0:
                # Arm raised to the side, forearm waving at about 1.5 Hz.
                elbow = put("upper_arm_r", _rz(-2.3), shoulder)
                elbows.append((elbow, _rz(-2.9 + 0.35 * np.sin(2 * np.pi * 1.5 * tau))))
            else:
                arm = -0.7 * swing[j]
                elbows.append((put(f"upper_arm_{'lr'[j]}", _rx(arm), shoulder),
                               _rx(arm + 0.25 + 0.3 * amp)))
        for j in (0, 1):
            elbow, rot = elbows[j]
            put(f"forearm_{'lr'[j]}", rot, elbow)
        knees = []
        for j, side in enumerate((-1.0, 1.0)):
            hip = np.array([side * 0.09 * k, hip_y, 0.0])
            knees.append(put(f"thigh_{'lr'[j]}", _rx(swing[j]), hip))
        for j in (0, 1):
            put(f"shin_{'lr'[j]}", _rx(swing[j] - knee[j]), knees[j])
        return np.array(rots), np.array(centres), np.array(halves)


def _smooth(u: float) -> float:
    u = min(max(u, 0.0), 1.0)
    return u * u * (3 - 2 * u)


def _wrap(a: float) -> float:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _trapezoid(u: float, duration: float, length: float) -> tuple[float, float]:
    """Distance and speed after ``u`` s of a ``duration``-s walk of ``length`` m that speeds up
    and slows down over ramps of up to 0.7 s."""
    ramp = min(0.7, 0.5 * duration)
    vmax = length / max(duration - ramp, 1e-9)
    if u < ramp:
        return 0.5 * vmax * u * u / ramp, vmax * u / ramp
    if u > duration - ramp:
        w = duration - u
        return length - 0.5 * vmax * w * w / ramp, vmax * w / ramp
    return vmax * (u - 0.5 * ramp), vmax


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _heading(a: tuple[float, float], b: tuple[float, float]) -> float:
    """The heading whose forward (+z of the person) points from ``a`` to ``b``."""
    return float(np.arctan2(b[0] - a[0], b[1] - a[1]))


def schedule(rng: np.random.Generator, waypoints: np.ndarray, speed: float, duration: float
             ) -> tuple[Leg, ...]:
    """Walk the waypoints back and forth until ``duration``, stopping and turning at each."""
    # Start somewhere along the way: the recording opens on people already moving.
    legs: list[Leg] = []
    path = [tuple(map(float, p)) for p in waypoints]
    t = -rng.uniform(0.0, 3.0)
    s = 0.0
    i, step = 0, 1
    heading = _heading(path[0], path[1])
    while t < duration:
        a, b = path[i], path[i + step]
        h = _heading(a, b)
        turn_s = abs(_wrap(h - heading)) / 1.6 + rng.uniform(0.3, 1.5)
        wave = bool(rng.random() < 0.35)
        if wave:
            turn_s += 1.5
        legs.append(Leg(t, t + turn_s, a, a, heading, h, False, wave, s))
        t += turn_s
        length = float(np.hypot(b[0] - a[0], b[1] - a[1]))
        walk_s = length / speed + 0.7
        legs.append(Leg(t, t + walk_s, a, b, h, h, True, False, s))
        t += walk_s
        s += length
        heading = h
        i += step
        if i + step < 0 or i + step >= len(path):
            step = -step
    return tuple(legs)


def standing(rng: np.random.Generator, spot: tuple[float, float], duration: float
             ) -> tuple[Leg, ...]:
    """Someone standing at ``spot``: turning now and then to face another way, waving."""
    legs: list[Leg] = []
    t = -rng.uniform(0.0, 2.0)
    heading = float(rng.uniform(-np.pi, np.pi))
    while t < duration:
        h = heading + float(rng.uniform(-1.5, 1.5))
        stay = float(rng.uniform(1.5, 4.0))
        legs.append(Leg(t, t + stay, spot, spot, heading, h, False, bool(rng.random() < 0.5),
                        0.0))
        t += stay
        heading = h
    return tuple(legs)


def _clear_of_boxes(x: np.ndarray, z: np.ndarray, boxes: np.ndarray, r: float) -> bool:
    for bx0, bx1, _, by1, bz0, bz1 in boxes[:, :6]:
        if by1 < FLOOR_Y - 1.9:  # hangs above anyone's head
            continue
        dx = np.maximum(np.maximum(bx0 - x, x - bx1), 0.0)
        dz = np.maximum(np.maximum(bz0 - z, z - bz1), 0.0)
        if (dx * dx + dz * dz < r * r).any():
            return False
    return True


def draw_people(rng: np.random.Generator, count: int, room: np.ndarray, boxes: np.ndarray,
                rig_xz, rig_forward, half_fov: float, duration: float, where: str
                ) -> tuple[Person, ...]:
    """``count`` people whose paths fit the room, the furniture and the robot's walk.

    ``rig_xz(tau)`` gives the rig's (x, z) positions (n, 2) at times ``tau``, ``rig_forward``
    its viewing directions (n, 2) on the floor; ``half_fov`` the colour camera's half angle.
    """
    tau = np.linspace(0.0, duration, int(np.ceil(duration * _CHECK_RATE_HZ)) + 1)
    rig = rig_xz(tau)
    fwd = rig_forward(tau)
    # Within NEAR_M of the robot's walk: a long corridor's far end would hide them in a pixel.
    x0, x1, z0, z1 = (room[0] + WALL_CLEARANCE_M, room[1] - WALL_CLEARANCE_M,
                      room[4] + WALL_CLEARANCE_M,
                      min(room[5] - WALL_CLEARANCE_M, float(rig[:, 1].max()) + NEAR_M))
    people: list[Person] = []
    tracks: list[np.ndarray] = []
    for n in range(count):
        for attempt in range(_TRIES):
            # A walk if one fits; where the room is too tight for one (a small office with
            # the robot in it), someone standing, turning and waving where they are.
            walking = attempt < _TRIES // 2
            k = int(rng.integers(2, 4)) if walking else 1
            pts = np.stack([rng.uniform(x0, x1, k), rng.uniform(z0, z1, k)], axis=1)
            seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
            if walking and seg.min() < 1.0:
                continue
            dense = (np.concatenate([np.linspace(pts[j], pts[j + 1], int(seg[j] / 0.05) + 2)
                                     for j in range(k - 1)]) if walking else pts)
            if not _clear_of_boxes(dense[:, 0], dense[:, 1], boxes, PERSON_RADIUS_M):
                continue
            speed = float(rng.uniform(0.8, 1.3))
            height = float(rng.uniform(1.58, 1.9))
            tints = np.stack([rng.uniform(0.15, 0.95, 3),
                              np.array([0.95, 0.75, 0.62]) * rng.uniform(0.45, 1.0),
                              rng.uniform(0.1, 0.6, 3)])
            legs = (schedule(rng, pts, speed, duration) if walking
                    else standing(rng, tuple(map(float, pts[0])), duration))
            person = Person(height, speed, 1.45 * height / REF_HEIGHT_M, tints, legs)
            xz = np.array([person.state(float(t))[:2] for t in tau])
            rel = xz - rig
            dist = np.linalg.norm(rel, axis=1)
            if dist.min() < ROBOT_CLEARANCE_M:
                continue
            cosang = (rel * fwd).sum(axis=1) / np.maximum(dist, 1e-9)
            if (cosang > np.cos(half_fov)).mean() < VISIBLE_FRACTION:
                continue
            if any(np.linalg.norm(xz - other, axis=1).min() < 2 * PERSON_RADIUS_M
                   for other in tracks):
                continue
            people.append(person)
            tracks.append(xz)
            break
        else:
            raise SynthUnsupported(
                f"{where}: no path for person {n + 1} of {count} in this room: none of "
                f"{_TRIES} drawn paths or places stays {WALL_CLEARANCE_M} m from the walls, clear "
                f"of the furniture, {ROBOT_CLEARANCE_M} m from the robot and in its view for "
                f"{VISIBLE_FRACTION:.0%} of the {duration:g} s; lower synth.people.count")
    return tuple(people)


def parts_at(people: tuple[Person, ...], tau: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """All people's boxes at ``tau``, person by person in PARTS order (empty arrays if none)."""
    if not people:
        return np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3))
    got = [p.parts(tau) for p in people]
    return (np.ascontiguousarray(np.concatenate([g[0] for g in got])),
            np.ascontiguousarray(np.concatenate([g[1] for g in got])),
            np.ascontiguousarray(np.concatenate([g[2] for g in got])))


def dress(rng: np.random.Generator, scene: Scene, people: tuple[Person, ...]) -> Scene:
    """``scene`` with a surface for every part of ``people`` (ids from ``scene.n_surfaces``
    on, as ``parts_at`` orders them): woven cloth for shirts and trousers, skin for faces
    and hands, each person in their own colours. Textures join the scene's after its own,
    so a scene without people is the same array it was."""
    if not people:
        return scene
    s = TEX_SIZE
    cloth = 0.08 * octave_noise(rng, s, (0.7, 2, 6)) + 0.05 * np.sin(np.arange(s) * 0.8)[None, :]
    skin = 0.04 * octave_noise(rng, s, (1, 4, 12))
    pyr, _ = build_pyramids(np.stack([cloth, skin]))
    cloth_id, skin_id = scene.textures.shape[0], scene.textures.shape[0] + 1
    tex, texel, albedo, tint = [], [], [], []
    for person in people:
        for part in range(N_PARTS):
            c = PART_CLOTH[part]
            tex.append(skin_id if c == 1 else cloth_id)
            texel.append(0.004 if c == 1 else 0.003)
            albedo.append(0.55 if c == 1 else float(rng.uniform(0.35, 0.7)))
            tint.append(person.tints[c])
    n = len(tex)
    return dataclasses.replace(
        scene,
        textures=np.concatenate([scene.textures, pyr]),
        surf_tex=np.concatenate([scene.surf_tex, np.array(tex, dtype=np.int32)]),
        surf_texel=np.concatenate([scene.surf_texel, np.array(texel)]),
        surf_offset=np.concatenate([scene.surf_offset, rng.uniform(0, 5.0, (n, 2))]),
        surf_tint=np.concatenate([scene.surf_tint, np.array(tint)]),
        surf_albedo=np.concatenate([scene.surf_albedo, np.array(albedo)]))
