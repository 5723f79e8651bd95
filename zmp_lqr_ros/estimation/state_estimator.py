"""
Pelvis state estimation from the IMU and leg odometry (a linear Kalman filter).

Follows Bloesch et al., "State Estimation for Legged Robots: Consistent
Fusion of Leg Kinematics and IMU" (RSS 2012), simplified the common way: the
orientation comes from the IMU's own attitude filter (not estimated here),
which makes the filter linear. State (world frame, 15):

    x = [p, v, b, f_left, f_right]

pelvis position p, pelvis velocity v, accelerometer bias b (IMU frame) and
the two sole positions f. Prediction over dt with the IMU orientation R and
specific force s (world acceleration a = R (s - b) + g):

    p+ = p + v dt + a dt^2 / 2,   v+ = v + a dt,   b+ = b,   f+ = f

process noise: white acceleration (``acceleration_noise``) on p, v, a bias
random walk, and a foot random walk, small in contact (``foot_slip``: a
foot in contact is assumed still) and large in the air (``swing_foot``).
Measurements, every tick: the leg kinematics f_side - p = R fk_side(q) for
both feet (noise ``kinematics_noise``; a swing foot's large process noise
makes it follow the kinematics without moving p), and, with ``flat_ground``,
f_side,z = 0 for a foot in contact (the demo's ground is the plane z = 0).
Contact comes from the foot F/T normal force (ContactDetector). Yaw and
horizontal position are unobservable and drift slowly; pitch and roll come
from the IMU.

Outputs a :class:`RobotState` like the simulator's: pelvis from the filter
(orientation and rate from the IMU; pelvis_velocity is, as in the
simulator's state, the pelvis link COM's: v + w x R c_link), soles by
forward kinematics of the measured joints (trunk included) from the
estimated pelvis, the COM from the same kinematics (c = p + R c_pelvis(q),
dc/dt = v + w x R c_pelvis + R J_c qd) and the foot contacts from the
measured wrenches.
"""

from dataclasses import dataclass
import math
from typing import Dict, Optional

import numpy as np
from scipy.linalg.lapack import dposv

from zmp_lqr_ros.contact_detection import ContactDetector, MIN_CONTACT_DEBOUNCE
from zmp_lqr_ros.estimation.kinematics import PinocchioKinematics
from zmp_lqr_ros.robot.robot_state import cop_from_wrench, FootContact, RobotState
from zmp_lqr_ros.robot.model import load_model, SIDES
from zmp_lqr_ros.robot.sensors import cross, GRAVITY_VECTOR, SensorReadings

P, V, B = slice(0, 3), slice(3, 6), slice(6, 9)
FOOT = {'left': slice(9, 12), 'right': slice(12, 15)}
STATE_SIZE = 15


@dataclass(frozen=True)
class EstimatorParameters:
    """Noise figures of the filter (std, SI units) and the contact thresholds."""

    acceleration_noise: float = 1.0         # m/s^2/sqrt(Hz): IMU noise plus unmodelled jerks
    accelerometer_bias_walk: float = 1e-3   # m/s^2/sqrt(s)
    foot_slip: float = 2e-3                 # m/sqrt(s), a foot in contact
    swing_foot: float = 3.0                 # m/sqrt(s), a foot in the air
    kinematics_noise: float = 3e-3          # m, per axis of the leg kinematics
    ground_height_noise: float = 1e-3       # m, the flat-ground measurement
    initial_velocity_std: float = 0.01      # m/s
    initial_bias_std: float = 0.05          # m/s^2
    initial_foot_std: float = 1e-3          # m
    flat_ground: bool = True
    leg_odometry: bool = True               # False: IMU dead reckoning (a deliberately bad
    #                                         estimator, for the tests)
    contact_force_threshold: float = 50.0   # N
    contact_force_hysteresis: float = 20.0  # N

    def __post_init__(self):
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, bool):
                continue
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'estimator parameter {name} must be positive, got {value}')


class StateEstimator:
    """The linear Kalman filter on pelvis position, velocity, accelerometer bias and feet."""

    def __init__(self, params: Optional[EstimatorParameters] = None, dt: float = 0.002,
                 kinematics=None):
        """
        Set the filter parameters and the update period dt (s).

        ``kinematics``: anything with ``evaluate(q, qd)`` returning the
        pelvis-frame kinematics (estimation.kinematics; default
        PinocchioKinematics).
        """
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be positive, got {dt}')
        self.params = params or EstimatorParameters()
        self.dt = float(dt)
        self.kinematics = kinematics or PinocchioKinematics()
        model = load_model()
        # RobotState.pelvis_velocity is that of the pelvis link's COM (the filter's v is the
        # frame origin's, where the IMU sits)
        self._pelvis_com = np.array(model.links[model.root].com, dtype=float)
        self.x = np.zeros(STATE_SIZE)
        self.covariance = np.eye(STATE_SIZE)
        self.in_contact = {side: True for side in SIDES}
        self.state: Optional[RobotState] = None
        self.rejected = 0               # sensor samples refused (non-finite values)
        self.last_error = ''
        p = self.params
        # the shortest debounce: a change is taken at the sample after it is first seen
        self._contacts = {side: ContactDetector(p.contact_force_threshold,
                                                p.contact_force_hysteresis,
                                                MIN_CONTACT_DEBOUNCE)
                          for side in SIDES}
        self._tables()

    def _tables(self) -> None:
        """Precompute F, Q, H and R for each combination of feet in contact."""
        p, dt = self.params, self.dt
        eye = np.eye(3)
        self._F = np.eye(STATE_SIZE)
        self._identity = np.eye(STATE_SIZE)
        self._F[P, V] = dt * eye
        q_a = p.acceleration_noise ** 2
        self._Q, self._H, self._R = {}, {}, {}
        for left in (False, True):
            for right in (False, True):
                key = (left, right)
                Q = np.zeros((STATE_SIZE, STATE_SIZE))
                Q[P, P] = q_a * dt ** 3 / 3.0 * eye
                Q[P, V] = Q[V, P] = q_a * dt * dt / 2.0 * eye
                Q[V, V] = q_a * dt * eye
                Q[B, B] = p.accelerometer_bias_walk ** 2 * dt * eye
                rows, noise = [], []
                for side, contact in zip(SIDES, key):
                    walk = p.foot_slip if contact else p.swing_foot
                    Q[FOOT[side], FOOT[side]] = walk * walk * dt * eye
                    H = np.zeros((3, STATE_SIZE))
                    H[:, P] = -eye
                    H[:, FOOT[side]] = eye
                    rows.append(H)
                    noise.append(np.full(3, p.kinematics_noise ** 2))
                for side, contact in zip(SIDES, key):
                    if p.flat_ground and contact:
                        H = np.zeros((1, STATE_SIZE))
                        H[0, FOOT[side].start + 2] = 1.0
                        rows.append(H)
                        noise.append(np.full(1, p.ground_height_noise ** 2))
                self._Q[key] = Q
                self._H[key] = np.vstack(rows)
                self._R[key] = np.diag(np.concatenate(noise))

    def reset(self, readings: SensorReadings, feet: Dict[str, tuple]) -> RobotState:
        """
        Start at rest with the soles on known footholds ``feet`` ((x, y, yaw) per side).

        The pelvis position follows from the kinematics of the measured joints
        (the mean over both feet); its orientation is the IMU's, which is
        taken to be initialised with the world's heading.
        """
        p = self.params
        rot = readings.imu_orientation
        local = self.kinematics.evaluate(readings.q, readings.qd)
        self.x = np.zeros(STATE_SIZE)
        pelvis = np.zeros(3)
        for side in SIDES:
            x, y, _ = feet[side]
            foot = np.array([x, y, 0.0])
            self.x[FOOT[side]] = foot
            pelvis += 0.5 * (foot - rot @ local.sole_positions[side])
        self.x[P] = pelvis
        kin = p.kinematics_noise
        variances = np.concatenate([np.full(3, kin * kin), np.full(3, p.initial_velocity_std ** 2),
                                    np.full(3, p.initial_bias_std ** 2),
                                    np.full(6, p.initial_foot_std ** 2)])
        self.covariance = np.diag(variances)
        for detector in self._contacts.values():
            detector.reset()
        self.in_contact = {side: True for side in SIDES}
        self.state = self._output(readings, rot, local)
        return self.state

    # ---- the filter --------------------------------------------------------------
    def update(self, readings: SensorReadings) -> RobotState:
        """Run one prediction and correction on a sensor sample; return the estimate."""
        if self.state is None:
            raise RuntimeError('StateEstimator.update before reset')
        bad = _non_finite(readings)
        if bad:
            # keep the last valid estimate rather than fuse garbage into the filter
            self.rejected += 1
            self.last_error = f'sensor sample at t = {readings.time:.3f} s has non-finite {bad}'
            return self.state
        for side in SIDES:
            detector = self._contacts[side]
            detector.update(float(readings.forces[side][2]), readings.time)
            self.in_contact[side] = bool(detector.in_contact)
        rot = readings.imu_orientation
        self._predict(rot, readings.imu_linear_acceleration)
        local = self.kinematics.evaluate(readings.q, readings.qd)
        if self.params.leg_odometry:
            self._correct(rot, local)
        self.state = self._output(readings, rot, local)
        return self.state

    def _contact_key(self):
        return (self.in_contact['left'], self.in_contact['right'])

    def _predict(self, rot: np.ndarray, specific_force: np.ndarray) -> None:
        """Propagate x and P over dt through the IMU's acceleration."""
        dt = self.dt
        x = self.x
        acceleration = rot @ (specific_force - x[B]) + GRAVITY_VECTOR
        x[P] += x[V] * dt + 0.5 * dt * dt * acceleration
        x[V] += acceleration * dt
        F = self._F
        F[P, B] = -0.5 * dt * dt * rot
        F[V, B] = -dt * rot
        self.covariance = F @ self.covariance @ F.T + self._Q[self._contact_key()]

    def _correct(self, rot: np.ndarray, local) -> None:
        """Correct with the leg kinematics of both feet and, if flat, the ground height."""
        key = self._contact_key()
        H, R = self._H[key], self._R[key]
        z = np.zeros(H.shape[0])
        z[0:3] = rot @ local.sole_positions['left']
        z[3:6] = rot @ local.sole_positions['right']
        innovation = z - H @ self.x
        PHt = self.covariance @ H.T
        # H P H^T + R is symmetric positive definite: Cholesky (LAPACK's posv), a third of
        # np.linalg.solve's cost at this size; solve only if posv fails (then it raises)
        innovation_covariance = H @ PHt + R
        _, gain_t, info = dposv(innovation_covariance, PHt.T)
        if info != 0:
            gain_t = np.linalg.solve(innovation_covariance, PHt.T)
        gain = gain_t.T
        self.x = self.x + gain @ innovation
        # Joseph form: keeps P symmetric positive definite
        IKH = self._identity - gain @ H
        self.covariance = IKH @ self.covariance @ IKH.T + gain @ R @ gain.T

    # ---- output ------------------------------------------------------------------
    def _output(self, readings: SensorReadings, rot: np.ndarray, local) -> RobotState:
        """Return the estimated RobotState (kinematics from the estimated pelvis)."""
        pelvis, velocity = self.x[P].copy(), self.x[V].copy()
        omega = rot @ readings.imu_angular_velocity
        com_offset = rot @ local.com
        pelvis_com_velocity = velocity + cross(omega, rot @ self._pelvis_com)
        soles = {s: pelvis + rot @ local.sole_positions[s] for s in SIDES}
        sole_rotations = {s: rot @ local.sole_rotations[s] for s in SIDES}
        contacts = {}
        for side in SIDES:
            force, torque = readings.forces[side], readings.torques[side]
            contacts[side] = FootContact(force, torque,
                                         cop_from_wrench(force, torque, soles[side]),
                                         4 if self.in_contact[side] else 0)
        return RobotState(
            time=readings.time, q=readings.q, qd=readings.qd, pelvis_position=pelvis,
            pelvis_rotation=rot, pelvis_velocity=pelvis_com_velocity,
            pelvis_angular_velocity=omega,
            com_position=pelvis + com_offset,
            com_velocity=velocity + cross(omega, com_offset) + rot @ local.com_rate,
            sole_positions=soles, sole_rotations=sole_rotations, contacts=contacts)


#: The readings the filter takes, checked for NaN and inf (the feet's wrenches besides).
_READING_FIELDS = ('q', 'qd', 'imu_orientation', 'imu_angular_velocity',
                   'imu_linear_acceleration')


def _non_finite(readings: SensorReadings) -> str:
    """Return the names of the readings that hold NaN or inf ('' if none)."""
    fields = {name: getattr(readings, name) for name in _READING_FIELDS}
    for side in SIDES:
        fields[f'{side} force'] = readings.forces[side]
        fields[f'{side} torque'] = readings.torques[side]
    # one sum first (NaN or inf anywhere makes it non-finite): the check runs every tick
    if math.isfinite(sum(np.add.reduce(value, axis=None) for value in fields.values())):
        return ''
    return ', '.join(name for name, value in fields.items()
                     if not math.isfinite(float(np.sum(value))))
