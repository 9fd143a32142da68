"""IMU simulation: gyro and accelerometer of a sensor rigidly mounted on the rig."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mmid.synth.trajectory import GRAVITY_W, Motion


@dataclass(frozen=True)
class ImuSamples:
    """IMU readings in the IMU's own frame; ``t_ref_us`` is when each was physically taken."""

    t_ref_us: np.ndarray  # float64, reference clock
    gyro: np.ndarray  # (N, 3) rad/s
    accel: np.ndarray  # (N, 3) m/s^2, specific force (includes gravity: +9.81 up at rest)
    gyro_bias: np.ndarray
    accel_bias: np.ndarray


def ideal_imu(traj: Motion, tau: np.ndarray, t_rig_imu: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free gyro (rad/s) and specific force (m/s^2) in the IMU frame at times ``tau``."""
    r_rig_imu = t_rig_imu[:3, :3]
    omega_rig = traj.angular_velocity(tau)
    gyro = omega_rig @ r_rig_imu  # = (R_rig_imu^T @ omega)^T row-wise
    a_w = traj.sensor_acceleration(tau, t_rig_imu)
    r_w_imu = traj.rotation(tau) @ r_rig_imu
    f_w = a_w - GRAVITY_W
    accel = np.einsum("nji,nj->ni", r_w_imu, f_w)
    return gyro, accel


def simulate_imu(rng: np.random.Generator, traj: Motion, t_ref_us: np.ndarray, t0_us: float,
                 t_rig_imu: np.ndarray, rate_hz: float, imu_spec: dict) -> ImuSamples:
    """Readings with a constant bias (drawn per run) and white noise of the given densities."""
    tau = (np.asarray(t_ref_us, dtype=np.float64) - t0_us) * 1e-6
    gyro, accel = ideal_imu(traj, tau, t_rig_imu)
    gb = rng.uniform(-1, 1, 3) * float(imu_spec["gyro_bias_max"])
    ab = rng.uniform(-1, 1, 3) * float(imu_spec["accel_bias_max"])
    # Discrete white noise: sigma = density * sqrt(rate).
    gs = float(imu_spec["gyro_noise_density"]) * np.sqrt(rate_hz)
    as_ = float(imu_spec["accel_noise_density"]) * np.sqrt(rate_hz)
    gyro = gyro + gb + rng.normal(0, gs, gyro.shape)
    accel = accel + ab + rng.normal(0, as_, accel.shape)
    return ImuSamples(np.asarray(t_ref_us, dtype=np.float64), gyro, accel, gb, ab)
