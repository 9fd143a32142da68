"""A teleoperated humanoid's head: joystick drives, stops, turns in place, quick pans.

``trajectory.mode: teleop``. The operator drives the robot forward for a stretch (speeding up
and slowing down smoothly), stops, sometimes pans the head quickly to one side and back,
turns the body in place towards open floor, and drives on, for as long as the recording
lasts: the plan is made against the room (walls and furniture, each kept at a distance), so
any duration fits every environment. The head sways sideways and bobs with the gait while the
robot walks, and carries the small non-periodic turns and fast drive vibrations of the walk
mode (``trajectory._draw_angle``) that clock sync locks onto.

Every profile is a minimum-jerk polynomial, so positions have continuous accelerations (the
IMU's) and the whole path is an analytic function of ``tau``: nothing is sampled or held per
frame, and a 300-s plan is a few hundred segments.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mmid.errors import ConfigError
from mmid.synth.scene import FLOOR_Y, Scene
from mmid.synth.trajectory import (
    BODY_RADIUS_M,
    WALL_CLEARANCE_M,
    Angle,
    Motion,
    _draw_angle,
    _rx,
    _ry,
    _rz,
)

# Open floor the plan keeps to: the robot's body radius plus this from every wall and every
# piece of furniture, and WALL_CLEARANCE_M from any wall it drives towards.
SIDE_MARGIN_M = 0.25
STEP_M = 0.35  # one step of the gait: the head sways once per two steps, bobs once per step
RAMP_S = 0.8  # speeding up and slowing down
_PROBE_M = 0.05


def _mj(u: np.ndarray) -> np.ndarray:
    """Minimum-jerk position profile on [0, 1]: 0 -> 1 with zero speed and acceleration at
    both ends."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * u * (10 - 15 * u + 6 * u * u)


def _mj_speed(u: np.ndarray) -> np.ndarray:
    return _mj(u)


def _mj_area(u: np.ndarray) -> np.ndarray:
    """The integral of ``_mj`` from 0 to u (0.5 at u = 1)."""
    u = np.clip(u, 0.0, 1.0)
    return u ** 4 * (2.5 - 3 * u + u * u)


@dataclass(frozen=True)
class Plan:
    """The body's timeline: segment k runs from ``t[k]`` to ``t[k + 1]`` starting at
    ``x[k], z[k]`` with heading ``heading[k]``; a drive covers ``dist[k]`` at peak ``speed[k]``,
    a turn changes the heading by ``turn[k]``, a stop holds still."""

    t: np.ndarray  # (K + 1,)
    kind: np.ndarray  # (K,) 0 stop, 1 drive, 2 turn
    x: np.ndarray
    z: np.ndarray
    heading: np.ndarray
    dist: np.ndarray
    speed: np.ndarray
    turn: np.ndarray
    walked: np.ndarray  # distance walked before each segment (the gait's phase)


STOP, DRIVE, TURN = 0, 1, 2


@dataclass(frozen=True)
class TeleopTrajectory(Motion):
    plan: Plan
    speed: float  # the drives' mean peak speed (m/s)
    head_yaw: Angle
    pitch: Angle
    roll: Angle
    pans: np.ndarray  # (P, 3): start s, signed amplitude rad, duration s
    sway_amp: float
    bob_amp: float

    def _body(self, tau: np.ndarray) -> tuple[np.ndarray, ...]:
        """(x, z, heading, speed, walked) of the body at ``tau``."""
        p = self.plan
        shape = np.shape(tau)
        tau = np.asarray(tau, dtype=np.float64).reshape(-1)
        k = np.clip(np.searchsorted(p.t, tau, side="right") - 1, 0, p.kind.size - 1)
        dt = np.clip(tau - p.t[k], 0.0, None)
        length = p.t[k + 1] - p.t[k]
        heading = p.heading[k].copy()
        turning = p.kind[k] == TURN
        heading[turning] += p.turn[k][turning] * _mj(dt[turning] / length[turning])
        s = np.zeros_like(tau)
        v = np.zeros_like(tau)
        driving = p.kind[k] == DRIVE
        if driving.any():
            kd, td, ld = k[driving], dt[driving], length[driving]
            vmax = p.speed[kd]
            ramp = np.minimum(RAMP_S, 0.5 * ld)
            up = td < ramp
            down = td > ld - ramp
            sd = vmax * (0.5 * ramp + (td - ramp))
            vd = vmax.copy()
            sd[up] = (vmax * ramp * _mj_area(td / ramp))[up]
            vd[up] = (vmax * _mj_speed(td / ramp))[up]
            w = (ld - td) / ramp
            sd[down] = (p.dist[kd] - vmax * ramp * _mj_area(w))[down]
            vd[down] = (vmax * _mj_speed(w))[down]
            s[driving], v[driving] = sd, vd
        hx, hz = np.sin(p.heading[k]), np.cos(p.heading[k])
        out = (p.x[k] + s * hx, p.z[k] + s * hz, heading, v, p.walked[k] + s)
        return tuple(o.reshape(shape) for o in out)

    def position(self, tau: np.ndarray) -> np.ndarray:
        tau = np.asarray(tau, dtype=np.float64)
        x, z, heading, v, walked = self._body(tau)
        gait = np.tanh(v / 0.35)  # smooth in the speed: the IMU sees no kink
        sway = self.sway_amp * gait * np.sin(np.pi * walked / STEP_M)
        bob = self.bob_amp * gait * np.sin(2 * np.pi * walked / STEP_M)
        # sideways is the heading turned a quarter to the right: (cos h, -sin h) in (x, z)
        pos = np.stack([x + sway * np.cos(heading), bob, z - sway * np.sin(heading)], axis=-1)
        return pos

    def _pan(self, tau: np.ndarray) -> np.ndarray:
        out = np.zeros_like(tau)
        for start, amp, dur in self.pans:
            u = (tau - start) / dur
            # out over the first 40 %, held, back over the last 40 %
            out += amp * (_mj(u / 0.4) - _mj((u - 0.6) / 0.4))
        return out

    def rotation(self, tau: np.ndarray) -> np.ndarray:
        tau = np.asarray(tau, dtype=np.float64)
        heading = self._body(tau)[2]
        yaw = heading + self.head_yaw(tau) + self._pan(tau)
        return _ry(yaw) @ _rx(self.pitch(tau)) @ _rz(self.roll(tau))


class _Floor:
    """Where the robot's centre may be: the room shrunk by the margins, less the furniture
    that reaches the body, each box widened by the body's radius and the margin."""

    def __init__(self, scene: Scene) -> None:
        r = BODY_RADIUS_M + SIDE_MARGIN_M
        x0, x1, _, _, z0, z1 = scene.room
        # the far wall, which the walk mode looks at, keeps WALL_CLEARANCE_M (check_path)
        self.bounds = (x0 + r, x1 - r, z0 + r, z1 - max(r, WALL_CLEARANCE_M))
        b = scene.boxes
        low = b[(b[:, 3] > FLOOR_Y - 1.9) & (b[:, 2] < FLOOR_Y)] if len(b) else b.reshape(0, 6)
        self.boxes = np.stack([low[:, 0] - r, low[:, 1] + r, low[:, 4] - r, low[:, 5] + r],
                              axis=1) if len(low) else np.zeros((0, 4))

    def free(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        x0, x1, z0, z1 = self.bounds
        ok = (x >= x0) & (x <= x1) & (z >= z0) & (z <= z1)
        for bx0, bx1, bz0, bz1 in self.boxes:
            ok &= ~((x > bx0) & (x < bx1) & (z > bz0) & (z < bz1))
        return ok

    def reach(self, x: float, z: float, heading: float, limit: float = 12.0) -> float:
        """How far the robot can drive along ``heading`` and still stop
        WALL_CLEARANCE_M short of whatever it faces (m, >= 0)."""
        d = np.arange(0.0, limit + WALL_CLEARANCE_M, _PROBE_M)
        ok = self.free(x + d * np.sin(heading), z + d * np.cos(heading))
        blocked = np.flatnonzero(~ok)
        first = d[blocked[0]] if blocked.size else d[-1]
        return max(0.0, float(first) - WALL_CLEARANCE_M + SIDE_MARGIN_M)


def plan_drive(rng: np.random.Generator, scene: Scene, start: tuple[float, float],
               duration_s: float, speed: float, where: str) -> Plan:
    """Drives, stops and turns in place that fill ``duration_s`` without leaving open floor."""
    floor = _Floor(scene)
    x, z = start
    if not floor.free(np.array([x]), np.array([z]))[0]:
        raise ConfigError(f"{where}: the teleoperated robot's start ({x:.2f}, {z:.2f}) m is not "
                          f"on open floor in the {scene.environment}")
    heading = 0.0
    walked = 0.0
    rows: list[tuple] = []
    t = 0.0
    while t < duration_s:
        reach = floor.reach(x, z, heading)
        if reach >= 0.6:
            dist = float(min(rng.uniform(1.0, 4.5), reach))
            v = float(speed * rng.uniform(0.7, 1.3))
            v = min(v, dist / RAMP_S)  # a short drive does not reach full speed
            length = dist / v + RAMP_S  # two ramps of RAMP_S cover v * RAMP_S
            rows.append((t, DRIVE, x, z, heading, dist, v, 0.0, walked))
            t += length
            x, z = x + dist * np.sin(heading), z + dist * np.cos(heading)
            walked += dist
        pause = float(rng.uniform(0.3, 1.6))
        rows.append((t, STOP, x, z, heading, 0.0, 0.0, 0.0, walked))
        t += pause
        # Turn towards open floor: of a dozen headings drawn, one of the farther-reaching.
        cand = heading + rng.uniform(-np.pi, np.pi, 12)
        reach_c = np.array([floor.reach(x, z, h) for h in cand])
        good = np.flatnonzero(reach_c >= max(1.0, 0.5 * reach_c.max()))
        pick = cand[good[rng.integers(good.size)]] if good.size else cand[np.argmax(reach_c)]
        turn = float((pick - heading + np.pi) % (2 * np.pi) - np.pi)
        turn_s = abs(turn) / float(rng.uniform(0.6, 1.0)) * 1.875 + 0.2
        rows.append((t, TURN, x, z, heading, 0.0, 0.0, turn, walked))
        t += turn_s
        heading += turn
    rows.append((t, STOP, x, z, heading, 0.0, 0.0, 0.0, walked))
    cols = list(zip(*rows, strict=True))
    times = np.array(list(cols[0]) + [t + 1e6])
    return Plan(times, np.array(cols[1], dtype=np.int8), *(np.array(c, dtype=np.float64)
                                                            for c in cols[2:]))


def make_teleop(rng: np.random.Generator, scene: Scene, start: tuple[float, float],
                duration_s: float, traj_spec: dict, where: str) -> TeleopTrajectory:
    """A teleoperated walk of ``duration_s`` in ``scene`` from ``start`` (x, z), from ``rng``."""
    speed = float(traj_spec["speed_mps"])
    plan = plan_drive(rng, scene, start, duration_s, speed, where)
    # The head's own small turns and the drive's vibrations; the big turns are the body's.
    # (sampled finely enough that the drive's vibrations are seen over any duration)
    samples = max(2001, int(duration_s * 200))
    head_yaw = _draw_angle(rng, duration_s, 0.3 * float(traj_spec["yaw_rate_peak"]),
                           max(1, int(duration_s / 8)), 0.25, samples)
    pitch = _draw_angle(rng, duration_s, float(traj_spec["pitch_rate_peak"]),
                        max(1, int(duration_s / 10)), 0.2, samples)
    roll = _draw_angle(rng, duration_s, 0.15 * float(traj_spec["pitch_rate_peak"]), 1, 0.05,
                       samples)
    n_pans = rng.poisson(duration_s / 6.0)
    pans = np.stack([rng.uniform(0.0, duration_s, n_pans),
                     rng.choice([-1.0, 1.0], n_pans) * rng.uniform(0.35, 0.7, n_pans),
                     rng.uniform(0.8, 1.4, n_pans)], axis=1) if n_pans else np.zeros((0, 3))
    return TeleopTrajectory(plan=plan, speed=speed, head_yaw=head_yaw, pitch=pitch, roll=roll,
                            pans=pans, sway_amp=float(rng.uniform(0.01, 0.03)),
                            bob_amp=float(rng.uniform(0.004, 0.01)))
