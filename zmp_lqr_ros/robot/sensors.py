"""
Sensor models of the Atlas-like robot, applied to the simulator's true state.

Pure (numpy only): :class:`RobotSensors` turns a true
:class:`zmp_lqr_ros.robot.simulator.RobotState` (plus the applied joint
torques) into what the robot's sensors would read, one sample per call:

- joint encoders: position quantized to ``joint_position_resolution`` plus
  white noise; velocity differentiated from those positions and low-pass
  filtered (first order, ``joint_velocity_cutoff_hz``); effort = applied
  torque plus white noise;
- a pelvis IMU (at the pelvis frame origin, axes of the pelvis frame): the
  orientation of its own attitude filter (roll/pitch white noise, yaw
  drifting at ``imu_yaw_drift_rate`` plus a random walk), gyro = true body
  rate + bias + white noise, accelerometer = specific force
  ``R^T (a - g)`` of the IMU point + bias + white noise, with ``a``
  differentiated from successive true velocities;
- foot force/torque sensors: the true contact wrench (world axes, torque
  about the sole centre, the convention of the simulator) plus white noise;
- delays (``joint_delay``, ``imu_delay``, ``force_torque_delay``) in
  seconds, rounded to whole samples (a ring buffer of samples).

Default figures (Atlas-class hydraulic humanoid, see doc/state_estimation.md):
joint position 1e-4 rad noise and 2e-4 rad resolution (the 1e-4..1e-3 rad
range of encoders on such robots), IMU figures of a fibre-optic-gyro unit
like Atlas's KVH 1750 (datasheet: gyro angle random walk 0.012 deg/sqrt(h),
bias instability 0.05 deg/h; accelerometer velocity random walk
0.12 mg/sqrt(Hz)), here rounded up to gyro 1e-3 rad/s and accelerometer
3e-2 m/s^2 per sample with biases 1e-4 rad/s and 1e-2 m/s^2; F/T noise 3 N
and 0.3 N m; 2 ms from every sensor to the controller (sensing-to-torque
delays of 1-3 ms on such robots; one control period at 500 Hz, the
resolution of the ring buffer). ``SensorParameters.ideal()`` switches every
imperfection off: the readings are then exactly the true state, with no
delay. Each reading carries the time its sample was taken per group
(``time`` for the IMU, ``joint_time``, ``wrench_time``) and the time it is
used at (``control_time``), so a consumer knows how old it is.
"""

from collections import deque
from dataclasses import dataclass, replace
import math
from typing import Dict, Optional

import numpy as np

from zmp_lqr_ros.robot.model import GRAVITY, load_model, SIDES
from zmp_lqr_ros.robot.rotations import rot_x, rot_y, rot_z

GRAVITY_VECTOR = np.array([0.0, 0.0, -GRAVITY])


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return a x b of two 3-vectors (np.cross costs more than the rest of a sample)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


@dataclass(frozen=True)
class SensorParameters:
    """Noise, bias, resolution and delay of every sensor (SI units, std per sample)."""

    joint_position_resolution: float = 2e-4     # rad (encoder quantization step)
    joint_position_noise: float = 1e-4          # rad
    joint_velocity_cutoff_hz: float = 50.0      # first-order filter on the differentiated q
    joint_effort_noise: float = 2.0             # N m
    imu_orientation_noise: float = 1e-3         # rad, roll and pitch of the IMU's filter
    imu_yaw_drift_rate: float = 1e-4            # rad/s, constant yaw drift of that filter
    imu_yaw_random_walk: float = 1e-4           # rad/sqrt(s)
    gyro_noise: float = 1e-3                    # rad/s
    gyro_bias: float = 1e-4                     # rad/s (per axis, drawn once)
    accelerometer_noise: float = 3e-2           # m/s^2
    accelerometer_bias: float = 1e-2            # m/s^2 (per axis, drawn once)
    force_noise: float = 3.0                    # N (per axis)
    torque_noise: float = 0.3                   # N m (per axis)
    joint_delay: float = 0.002                  # s, encoders to control
    imu_delay: float = 0.002                    # s, IMU to control
    force_torque_delay: float = 0.002           # s, foot F/T to control
    seed: int = 0

    def __post_init__(self):
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if name == 'seed':
                if int(value) != value or value < 0:
                    raise ValueError(f'seed must be a non-negative integer, got {value}')
                continue
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'sensor parameter {name} must be finite and >= 0, '
                                 f'got {value}')

    @classmethod
    def ideal(cls) -> 'SensorParameters':
        """Return parameters with no noise, bias, quantization, filtering or delay."""
        zeros = {name: 0.0 for name in cls.__dataclass_fields__ if name != 'seed'}
        return cls(**zeros)

    def with_values(self, **values) -> 'SensorParameters':
        """Return a copy with some fields changed (validated)."""
        return replace(self, **values)


@dataclass
class SensorReadings:
    """One sample of every sensor (what the estimator and the bridge's topics see)."""

    time: float                      # true time the IMU sample was taken (s)
    q: np.ndarray                    # (16,) joint positions (rad)
    qd: np.ndarray                   # (16,) joint velocities (rad/s)
    effort: np.ndarray               # (16,) joint torques (N m)
    imu_orientation: np.ndarray      # (3, 3) IMU (= pelvis) frame in the world
    imu_angular_velocity: np.ndarray     # (3,) in the IMU frame (rad/s)
    imu_linear_acceleration: np.ndarray  # (3,) specific force in the IMU frame (m/s^2)
    forces: Dict[str, np.ndarray]    # (3,) per foot, world axes (N)
    torques: Dict[str, np.ndarray]   # (3,) per foot, about the sole centre (N m)
    joint_time: Optional[float] = None    # true time the encoder sample was taken (s)
    wrench_time: Optional[float] = None   # true time the F/T sample was taken (s)
    control_time: Optional[float] = None  # the time the readings are used at (the newest sample)

    def __post_init__(self):
        for name in ('joint_time', 'wrench_time', 'control_time'):
            if getattr(self, name) is None:
                setattr(self, name, self.time)      # undelayed: all taken at ``time``


class RobotSensors:
    """Sample the robot's sensors from the true state (seeded, reproducible)."""

    def __init__(self, params: Optional[SensorParameters] = None, sample_period: float = 0.002):
        """Set the parameters and the period between samples (s)."""
        if not (math.isfinite(sample_period) and sample_period > 0.0):
            raise ValueError(f'sample_period must be positive, got {sample_period}')
        self.params = params or SensorParameters()
        self.sample_period = float(sample_period)
        # the IMU sits at the pelvis frame origin; the simulator reports the velocity of
        # the pelvis link's centre of mass, this far from it (pelvis frame)
        self._pelvis_com = np.array(load_model().links['pelvis'].com)
        self.delay_samples = {
            group: int(round(getattr(self.params, f'{group}_delay') / self.sample_period))
            for group in ('joint', 'imu', 'force_torque')}
        n = 16
        p = self.params
        # standard deviations of one draw of every white noise, in _measure's order
        self._stds = np.concatenate([
            np.full(n, p.joint_position_noise), np.full(n, p.joint_effort_noise),
            np.full(2, p.imu_orientation_noise), np.full(3, p.gyro_noise),
            np.full(3, p.accelerometer_noise), np.full(3, p.force_noise),
            np.full(3, p.torque_noise), np.full(3, p.force_noise), np.full(3, p.torque_noise),
            [p.imu_yaw_random_walk * math.sqrt(self.sample_period)]])
        self._noisy = bool(np.any(self._stds > 0.0))
        self.reset()

    def reset(self) -> None:
        """Forget the history and draw new biases from the seed."""
        p = self.params
        self.rng = np.random.default_rng(p.seed)
        self.gyro_bias = self.rng.normal(0.0, 1.0, 3) * p.gyro_bias
        self.accelerometer_bias = self.rng.normal(0.0, 1.0, 3) * p.accelerometer_bias
        self._yaw_walk = 0.0
        self._last_q: Optional[np.ndarray] = None
        self._qd_filtered: Optional[np.ndarray] = None
        self._last_velocity: Optional[np.ndarray] = None
        self._last_time: Optional[float] = None
        self._buffer = deque(maxlen=max(self.delay_samples.values()) + 1)

    def imu_velocity(self, state) -> np.ndarray:
        """Return the true world velocity of the IMU point (pelvis frame origin)."""
        offset = state.pelvis_rotation @ self._pelvis_com
        return state.pelvis_velocity - cross(state.pelvis_angular_velocity, offset)

    def sample(self, state, applied_torques) -> SensorReadings:
        """Take one sample of the true state; return the reading due now (delayed)."""
        reading = self._measure(state, np.asarray(applied_torques, dtype=float))
        buffer = self._buffer
        buffer.append(reading)
        last = len(buffer) - 1
        joints = buffer[max(last - self.delay_samples['joint'], 0)]
        imu = buffer[max(last - self.delay_samples['imu'], 0)]
        wrenches = buffer[max(last - self.delay_samples['force_torque'], 0)]
        if joints is imu is wrenches is reading:
            return reading
        return SensorReadings(time=imu.time, q=joints.q, qd=joints.qd, effort=joints.effort,
                              imu_orientation=imu.imu_orientation,
                              imu_angular_velocity=imu.imu_angular_velocity,
                              imu_linear_acceleration=imu.imu_linear_acceleration,
                              forces=wrenches.forces, torques=wrenches.torques,
                              joint_time=joints.time, wrench_time=wrenches.time,
                              control_time=reading.time)

    def _measure(self, state, applied_torques) -> SensorReadings:
        p = self.params
        n = len(state.q)
        dt = self.sample_period
        if self._last_time is not None and state.time > self._last_time:
            dt = state.time - self._last_time
        noise = self.rng.standard_normal(len(self._stds)) * self._stds if self._noisy \
            else np.zeros(len(self._stds))
        # joint encoders: quantize, add noise, differentiate and low-pass
        q = np.array(state.q, dtype=float)
        if p.joint_position_resolution > 0.0:
            q = np.round(q / p.joint_position_resolution) * p.joint_position_resolution
        q = q + noise[:n]
        if p.joint_velocity_cutoff_hz <= 0.0 and p.joint_position_noise == 0.0 \
                and p.joint_position_resolution == 0.0:
            qd = np.array(state.qd, dtype=float)      # ideal encoders: exact velocity
        elif self._last_q is None:
            qd = np.array(state.qd, dtype=float)      # the first sample: no history yet
        else:
            raw = (q - self._last_q) / dt
            if p.joint_velocity_cutoff_hz > 0.0:
                alpha = 1.0 - math.exp(-2.0 * math.pi * p.joint_velocity_cutoff_hz * dt)
                qd = self._qd_filtered + alpha * (raw - self._qd_filtered)
            else:
                qd = raw
        self._last_q, self._qd_filtered = q, qd
        effort = applied_torques + noise[n:2 * n]
        i = 2 * n
        # IMU: the attitude filter's output, gyro, accelerometer (specific force)
        rot = state.pelvis_rotation
        self._yaw_walk += noise[-1]
        yaw_error = p.imu_yaw_drift_rate * state.time + self._yaw_walk
        imu_rot = rot
        if yaw_error != 0.0:
            imu_rot = rot_z(yaw_error) @ imu_rot
        if p.imu_orientation_noise > 0.0:
            imu_rot = imu_rot @ rot_x(noise[i]) @ rot_y(noise[i + 1])
        gyro = rot.T @ state.pelvis_angular_velocity + self.gyro_bias + noise[i + 2:i + 5]
        velocity = self.imu_velocity(state)
        if self._last_velocity is None:
            acceleration = np.zeros(3)
        else:
            acceleration = (velocity - self._last_velocity) / dt
        self._last_velocity, self._last_time = velocity, state.time
        accel = rot.T @ (acceleration - GRAVITY_VECTOR) + self.accelerometer_bias \
            + noise[i + 5:i + 8]
        i += 8
        forces, torques = {}, {}
        for side in SIDES:
            forces[side] = state.contacts[side].force + noise[i:i + 3]
            torques[side] = state.contacts[side].torque + noise[i + 3:i + 6]
            i += 6
        return SensorReadings(time=state.time, q=q, qd=qd, effort=effort,
                              imu_orientation=imu_rot, imu_angular_velocity=gyro,
                              imu_linear_acceleration=accel, forces=forces, torques=torques)
