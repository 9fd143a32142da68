"""A smooth robot-head trajectory with head turns, as pure functions of time.

World frame: x right, y down (gravity is +y), z forward along the room at the start, so the
rig (= the D435i colour optical frame) starts looking down +z. Time ``tau`` is seconds since the
recording's start in the reference clock. The rig's orientation is
``R_w_rig = Ry(yaw) @ Rx(pitch) @ Rz(roll)``; each angle is a sum of incommensurate sines plus a
few smooth head-turn pulses, scaled so the peak rates reach the configured values, so the
gyroscopes carry a strong, non-periodic signal (what clock sync cross-correlates).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from mmid.errors import ConfigError
from mmid.synth.scene import FLOOR_Y, Scene

GRAVITY_W = np.array([0.0, 9.80665, 0.0])


def _rx(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1),
                     np.stack([z, s, c], -1)], -2)


def _ry(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1),
                     np.stack([-s, z, c], -1)], -2)


def _rz(a: np.ndarray) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1),
                     np.stack([z, z, o], -1)], -2)


@dataclass(frozen=True)
class Angle:
    """sum_k a_k sin(2 pi f_k tau + phi_k) + sum_j b_j * erf-like pulse centred at c_j."""

    amp: np.ndarray
    freq: np.ndarray
    phase: np.ndarray
    turn_amp: np.ndarray
    turn_centre: np.ndarray
    turn_width: np.ndarray

    def __call__(self, tau: np.ndarray) -> np.ndarray:
        tau = np.asarray(tau, dtype=np.float64)[..., None]
        waves = self.amp * np.sin(2 * np.pi * self.freq * tau + self.phase)
        # tanh pulses: a head turn to a new heading and, later, partly back.
        turns = self.turn_amp * np.tanh((tau - self.turn_centre) / self.turn_width)
        return waves.sum(-1) + turns.sum(-1)

    def rate(self, tau: np.ndarray) -> np.ndarray:
        tau = np.asarray(tau, dtype=np.float64)[..., None]
        waves = self.amp * 2 * np.pi * self.freq * np.cos(2 * np.pi * self.freq * tau + self.phase)
        # far from a pulse cosh overflows to inf, and its term is then the 0 it tends to
        with np.errstate(over="ignore"):
            turns = (self.turn_amp / self.turn_width
                     / np.cosh((tau - self.turn_centre) / self.turn_width) ** 2)
        return waves.sum(-1) + turns.sum(-1)


def _draw_angle(rng: np.random.Generator, duration: float, peak_rate: float, n_turns: int,
                max_angle: float, samples: int = 2001) -> Angle:
    freq = rng.uniform(0.15, 0.9, size=3) * np.array([1.0, 1.618, 2.414]) ** 0.5
    amp = rng.uniform(0.5, 1.0, size=3) / freq
    # Drive vibration and servo jitter: small, fast wobbles (4-20 Hz) that real heads have and
    # that give the gyro (and the event rate) the sharp features clock sync locks onto.
    vib_f = rng.uniform(4.0, 20.0, size=6)
    vib_a = rng.uniform(0.3, 0.6, size=6) / (2 * np.pi * vib_f)
    freq = np.concatenate([freq, vib_f])
    amp = np.concatenate([amp, vib_a])
    phase = rng.uniform(0, 2 * np.pi, size=freq.size)
    centre = np.sort(rng.uniform(0.15, 0.85, size=n_turns)) * duration
    width = rng.uniform(0.12, 0.3, size=n_turns)
    turn = rng.choice([-1.0, 1.0], size=n_turns) * rng.uniform(0.5, 1.0, size=n_turns)
    a = Angle(amp, freq, phase, turn * width, centre, width)
    # Scale so the peak rate over the recording is the configured one, then keep the heading
    # within reach of the room's walls by capping the angle itself.
    tau = np.linspace(0, duration, samples)
    k = peak_rate / max(np.abs(a.rate(tau)).max(), 1e-9)
    span = np.abs(a(tau) * k).max()
    if span > max_angle:
        k *= max_angle / span
    return Angle(amp * k, freq, phase, a.turn_amp * k, centre, width)


class Motion(ABC):
    """What every trajectory derives from its ``position`` and ``rotation`` (R_w_rig) at
    ``tau`` (s since the start): poses, the body-frame angular velocity, accelerations."""

    speed: float  # the drive's speed (m/s), for messages

    @abstractmethod
    def position(self, tau: np.ndarray) -> np.ndarray:
        """The rig's position in the world, (..., 3)."""

    @abstractmethod
    def rotation(self, tau: np.ndarray) -> np.ndarray:
        """R_w_rig, (..., 3, 3)."""

    def pose(self, tau: np.ndarray) -> np.ndarray:
        """T_w_rig, shape (..., 4, 4)."""
        tau = np.asarray(tau, dtype=np.float64)
        t = np.zeros(tau.shape + (4, 4))
        t[..., :3, :3] = self.rotation(tau)
        t[..., :3, 3] = self.position(tau)
        t[..., 3, 3] = 1.0
        return t

    def sensor_pose(self, tau: np.ndarray, t_rig_sensor: np.ndarray) -> np.ndarray:
        """T_w_sensor for a sensor rigidly mounted at ``t_rig_sensor``."""
        return self.pose(tau) @ t_rig_sensor

    def angular_velocity(self, tau: np.ndarray, h: float = 1e-4) -> np.ndarray:
        """Body-frame angular velocity of the rig (rad/s), (..., 3), by central differences."""
        tau = np.asarray(tau, dtype=np.float64)
        r0 = self.rotation(tau - h)
        r1 = self.rotation(tau + h)
        d = np.swapaxes(r0, -1, -2) @ r1
        w = np.stack([d[..., 2, 1] - d[..., 1, 2], d[..., 0, 2] - d[..., 2, 0],
                      d[..., 1, 0] - d[..., 0, 1]], axis=-1) / 2.0
        s = np.linalg.norm(w, axis=-1, keepdims=True)
        c = (np.trace(d, axis1=-2, axis2=-1)[..., None] - 1.0) / 2.0
        ang = np.arctan2(s, c)
        with np.errstate(invalid="ignore", divide="ignore"):
            axis = np.where(s > 1e-15, w / s, 0.0)
        return axis * ang / (2 * h)

    def sensor_acceleration(self, tau: np.ndarray, t_rig_sensor: np.ndarray,
                            h: float = 1e-3) -> np.ndarray:
        """World-frame acceleration (m/s^2) of the sensor's origin, (..., 3)."""
        tau = np.asarray(tau, dtype=np.float64)
        p = [self.sensor_pose(tau + k * h, t_rig_sensor)[..., :3, 3] for k in (-1, 0, 1)]
        return (p[0] - 2 * p[1] + p[2]) / (h * h)


@dataclass(frozen=True)
class Trajectory(Motion):
    """A straight walk down the room with head turns (``trajectory.mode: walk``)."""

    start: np.ndarray
    speed: float
    yaw: Angle
    pitch: Angle
    roll: Angle
    sway_amp: float
    sway_freq: float
    bob_amp: float
    bob_freq: float

    def position(self, tau: np.ndarray) -> np.ndarray:
        tau = np.asarray(tau, dtype=np.float64)
        x = self.sway_amp * np.sin(2 * np.pi * self.sway_freq * tau)
        y = self.bob_amp * np.sin(2 * np.pi * self.bob_freq * tau)
        # Smooth start: speed ramps up over the first half second.
        z = self.speed * (tau - 0.25 * (1 - np.exp(-tau / 0.25)))
        return self.start + np.stack([x, y, z], axis=-1)

    def rotation(self, tau: np.ndarray) -> np.ndarray:
        """R_w_rig, shape (..., 3, 3)."""
        return _ry(self.yaw(tau)) @ _rx(self.pitch(tau)) @ _rz(self.roll(tau))


# Where the robot starts and which way it drives, per environment (room layout in scene.py).
_START = {"corridor": (0.0, 0.0, 0.5), "classroom": (0.4, 0.0, 0.8), "office": (-0.2, 0.0, 0.5)}


def start_xz(environment: str) -> tuple[float, float]:
    """Where the robot starts in ``environment``'s room, on the floor (x, z)."""
    x, _, z = _START[environment]
    return float(x), float(z)


def make_trajectory(rng: np.random.Generator, environment: str, duration_s: float,
                    traj_spec: dict) -> Trajectory:
    """Draw a trajectory from ``rng`` (deterministic per seed); :func:`check_path` says
    whether it fits the room."""
    peak_yaw = float(traj_spec["yaw_rate_peak"])
    peak_pitch = float(traj_spec["pitch_rate_peak"])
    yaw = _draw_angle(rng, duration_s, peak_yaw, 2, 0.7)
    pitch = _draw_angle(rng, duration_s, peak_pitch, 1, 0.25)
    roll = _draw_angle(rng, duration_s, 0.15 * peak_pitch, 1, 0.05)
    return Trajectory(
        start=np.array(_START[environment], dtype=np.float64),
        speed=float(traj_spec["speed_mps"]) * rng.uniform(0.8, 1.2),
        yaw=yaw, pitch=pitch, roll=roll,
        sway_amp=rng.uniform(0.02, 0.06), sway_freq=rng.uniform(0.2, 0.5),
        bob_amp=rng.uniform(0.003, 0.01), bob_freq=rng.uniform(1.2, 2.0),
    )


# How close to the far wall the rig may come (m): the walk looks at it, and nearer than this
# the depth camera's view is mostly wall (or, past it, the room seen from outside).
WALL_CLEARANCE_M = 1.0
# The robot's body seen from above: a disc of this radius under the rig (a humanoid's
# shoulders), from the floor to the head; no wall or piece of furniture may reach into it.
BODY_RADIUS_M = 0.3
# Footprint samples per second: at walking speed (<= 1 m/s) the 0.6 m wide body moves at most
# 2 cm between samples, so no box can slip between two of them.
PATH_RATE_HZ = 50.0


def check_path(traj: Trajectory, scene: Scene, duration_s: float, where: str) -> None:
    """Refuse a walk that leaves the room or passes through furniture (ConfigError naming
    ``where``, the sequence-sheet row, and the first time it does), over the whole recording.

    The footprint is the rig's (x, z) at every sample, widened by BODY_RADIUS_M: against the
    side and back walls by that radius, against the far wall by WALL_CLEARANCE_M, and against
    every box (furniture, doors, posters) whose height reaches the body, the disc must not
    touch the box's floor rectangle.
    """
    tau = np.linspace(0.0, duration_s, int(np.ceil(duration_s * PATH_RATE_HZ)) + 1)
    p = traj.position(tau)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    r = BODY_RADIUS_M
    x0, x1, _, _, z0, z1 = scene.room
    outside = ((x < x0 + r) | (x > x1 - r) | (z < z0 + r) | (z > z1 - WALL_CLEARANCE_M))
    # y is down: a box reaches the body when its bottom is below the head and its top above
    # the floor. Per box, the first sample whose disc touches its floor rectangle.
    hits = []
    for b in np.flatnonzero((scene.boxes[:, 3] > y.min()) & (scene.boxes[:, 2] < FLOOR_Y)):
        bx0, bx1, _, _, bz0, bz1 = scene.boxes[b]
        dx = np.maximum(np.maximum(bx0 - x, x - bx1), 0.0)
        dz = np.maximum(np.maximum(bz0 - z, z - bz1), 0.0)
        hit = dx * dx + dz * dz < r * r
        if hit.any():
            hits.append((int(np.argmax(hit)), int(b)))
    k_out = int(np.argmax(outside)) if outside.any() else tau.size
    # Whichever the walk meets first is what the row is told.
    if hits and min(hits)[0] < k_out:
        k, b = min(hits)
        bx0, bx1, _, _, bz0, bz1 = scene.boxes[b]
        raise ConfigError(
            f"{where}: the {duration_s:g} s walk in the {scene.environment} passes through "
            f"furniture at t={tau[k]:.2f} s: the robot (body radius {r} m) at x={x[k]:.2f}, "
            f"z={z[k]:.2f} m overlaps box {b} (x {bx0:.2f}..{bx1:.2f}, z {bz0:.2f}..{bz1:.2f} m)")
    if k_out < tau.size:
        k = k_out
        raise ConfigError(
            f"{where}: the {duration_s:g} s walk in the {scene.environment} leaves the room at "
            f"t={tau[k]:.2f} s (rig at x={x[k]:.2f}, z={z[k]:.2f} m; the room spans x "
            f"{x0:.2f}..{x1:.2f}, z {z0:.2f}..{z1:.2f} m, and the robot keeps {r} m from the "
            f"walls and {WALL_CLEARANCE_M} m from the far wall); lower trajectory.speed_mps "
            f"(now {traj.speed:.2f} m/s for this seed) or duration_s")
