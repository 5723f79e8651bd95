"""
The state estimator: its kinematics, the filter on exact data, and a 20 s walk in PyBullet.

The walk drives the PyBullet robot with the walking controller on the
ESTIMATED state (robot.sim_backend, default sensor noise) along the paper's
plan (16 steps with a 90 degree turn, about 21 s) and compares the estimate
with the simulator's truth. A second, deliberately wrong estimator (no leg
odometry: IMU dead reckoning) runs on the same sensor readings beside it and
must fail the same bounds.
"""

import math

import numpy as np
import pytest

from sim_plans import SampledPlan
from zmp_lqr_ros.estimation.kinematics import EstimatorKinematics, PinocchioKinematics
from zmp_lqr_ros.estimation.state_estimator import EstimatorParameters, StateEstimator
from zmp_lqr_ros.lqr import ZmpLqr
from zmp_lqr_ros.plan_files import load_plan
from zmp_lqr_ros.resources import config_path
from zmp_lqr_ros.robot.leg_ik import BodyKinematics
from zmp_lqr_ros.robot.model import LEG_SLICE, nominal_joint_positions, SIDES, WALK_COM_HEIGHT
from zmp_lqr_ros.robot.rotations import rot_x, rot_z, yaw_of
from zmp_lqr_ros.robot.sensors import SensorParameters, SensorReadings

#: Bounds over the paper walk (measured on this branch: pelvis drift 4 mm, yaw 3 mrad,
#: COM 2.5 mm rms, touchdown 5 mm; the bounds leave room for other seeds and machines,
#: and are well under the errors that matter to the walk, a few cm of foothold)
DRIFT_BOUND_M = 0.03
YAW_BOUND_RAD = 0.01
COM_RMS_BOUND_M = 0.01
FOOT_BOUND_M = 0.02
#: The URDF's l_sole / r_sole links: 1 g each, at the sole centre
SOLE_FRAME_MASS = 0.001


def test_kinematics_match_the_leg_fk_and_the_com_derivative():
    rng = np.random.default_rng(0)
    kinematics = EstimatorKinematics()
    body = BodyKinematics()
    q = nominal_joint_positions() + rng.normal(0.0, 0.1, 16)
    q[:4] = 0.0
    qd = rng.normal(0.0, 1.0, 16)
    qd[:4] = 0.0
    result = kinematics.evaluate(q, qd)
    for side in SIDES:
        position, rotation = body.legs[side].fk(q[LEG_SLICE[side]])
        assert np.allclose(result.sole_positions[side], position, atol=1e-12)
        assert np.allclose(result.sole_rotations[side], rotation, atol=1e-12)

    def com(qq):
        return body.com_in_pelvis(qq[LEG_SLICE['left']], qq[LEG_SLICE['right']])
    h = 1e-6
    numeric = (com(q + h * qd) - com(q - h * qd)) / (2 * h)
    assert np.allclose(result.com, com(q), atol=1e-12)
    assert np.allclose(result.com_rate, numeric, atol=1e-8)


def test_kinematics_with_the_trunk_moved_match_pinocchio():
    """The QP tilts the trunk (up to 0.2 rad): the COM and its rate must follow (Pinocchio)."""
    pytest.importorskip('pinocchio')
    from types import SimpleNamespace

    from zmp_lqr_ros.robot.dynamics import WholeBodyDynamics
    rng = np.random.default_rng(1)
    kinematics = EstimatorKinematics()
    dynamics = WholeBodyDynamics()
    for _ in range(3):
        q = nominal_joint_positions() + rng.normal(0.0, 0.2, 16)
        qd = rng.normal(0.0, 1.0, 16)
        result = kinematics.evaluate(q, qd)
        # the pelvis at the origin, still: the COM and its velocity are the pelvis-frame ones
        dynamics.update(SimpleNamespace(
            pelvis_position=np.zeros(3), pelvis_rotation=np.eye(3), pelvis_velocity=np.zeros(3),
            pelvis_angular_velocity=np.zeros(3), q=q, qd=qd))
        # 2e-5 m: Pinocchio also counts the 1 g sole frames
        assert np.allclose(result.com, dynamics.com, atol=2e-5)
        assert np.allclose(result.com_rate, dynamics.com_velocity, atol=2e-5)
        trunk_still = q.copy()
        trunk_still[:4] = 0.0
        # not a check that cannot fail: the trunk angles move the COM by cm here
        assert np.linalg.norm(kinematics.evaluate(trunk_still, qd).com - result.com) > 0.005


def test_pinocchio_kinematics_match_the_analytic_chains():
    """The estimator's default (Pinocchio FK) against the analytic chains, trunk moved too."""
    pytest.importorskip('pinocchio')
    rng = np.random.default_rng(2)
    analytic, fast = EstimatorKinematics(), PinocchioKinematics()
    total = sum(inertia.mass for inertia in fast.model.inertias)
    h = 1e-6
    for _ in range(5):
        q = nominal_joint_positions() + rng.normal(0.0, 0.2, 16)
        qd = rng.normal(0.0, 1.0, 16)
        reference, result = analytic.evaluate(q, qd), fast.evaluate(q, qd)
        for side in SIDES:
            np.testing.assert_allclose(result.sole_positions[side],
                                       reference.sole_positions[side], atol=1e-12)
            np.testing.assert_allclose(result.sole_rotations[side],
                                       reference.sole_rotations[side], atol=1e-12)
        # Pinocchio also counts the two 1 g sole frames (at the sole centres), as PyBullet
        # does: with them added to the analytic sums the COMs agree to rounding
        moment = analytic.total_mass * reference.com + sum(
            SOLE_FRAME_MASS * result.sole_positions[side] for side in SIDES)
        np.testing.assert_allclose(total, analytic.total_mass + 2 * SOLE_FRAME_MASS,
                                   atol=1e-12)
        np.testing.assert_allclose(result.com, moment / total, atol=1e-12)
        assert np.linalg.norm(result.com - reference.com) < 2e-5
        np.testing.assert_allclose(result.com_rate, reference.com_rate, atol=2e-5)
        # and the rate is the derivative of the COM along qd
        numeric = (fast.evaluate(q + h * qd, qd).com - fast.evaluate(q - h * qd, qd).com) / (2 * h)
        np.testing.assert_allclose(result.com_rate, numeric, atol=1e-8)


def _readings(t, q, rot, accel=(0.0, 0.0, 9.81), fz=(800.0, 800.0)):
    return SensorReadings(time=t, q=q, qd=np.zeros(16), effort=np.zeros(16),
                          imu_orientation=rot, imu_angular_velocity=np.zeros(3),
                          imu_linear_acceleration=rot.T @ np.array(accel),
                          forces={s: np.array([0.0, 0.0, f]) for s, f in zip(SIDES, fz)},
                          torques={s: np.zeros(3) for s in SIDES})


def test_standing_on_exact_data_the_estimate_is_the_kinematic_pose():
    """Pelvis placed by the kinematics of the feet; it stays there, at rest."""
    rot = rot_z(0.3) @ rot_x(0.02)
    q = nominal_joint_positions()
    body = BodyKinematics()
    pelvis = np.array([0.4, -0.2, 0.84])
    feet = {}
    for side in SIDES:
        sole = pelvis + rot @ body.legs[side].fk(q[LEG_SLICE[side]])[0]
        feet[side] = (sole[0], sole[1], 0.3)
    # put the feet on the ground: the pelvis is above them by the kinematics
    pelvis[2] -= np.mean([(pelvis + rot @ body.legs[s].fk(q[LEG_SLICE[s]])[0])[2]
                          for s in SIDES])
    estimator = StateEstimator(dt=0.002)
    estimator.reset(_readings(0.0, q, rot), feet)
    for i in range(1, 500):
        state = estimator.update(_readings(i * 0.002, q, rot))
    assert np.allclose(state.pelvis_position, pelvis, atol=1e-6)
    assert np.allclose(state.pelvis_velocity, 0.0, atol=1e-6)
    assert np.allclose(state.pelvis_rotation, rot)
    for side in SIDES:
        assert np.allclose(state.sole_positions[side][:2], feet[side][:2], atol=1e-6)
        assert state.contacts[side].normal_force == 800.0
    # the COM of the estimator's kinematics (Pinocchio's, which counts the 1 g sole frames
    # that com_in_pelvis leaves out: test_pinocchio_kinematics_match_the_analytic_chains)
    local = estimator.kinematics.evaluate(q, np.zeros(16)).com
    assert np.allclose(state.com_position, pelvis + rot @ local, atol=1e-6)
    assert np.allclose(local, body.com_in_pelvis(q[LEG_SLICE['left']], q[LEG_SLICE['right']]),
                       atol=2e-5)


def test_leg_odometry_rejects_a_biased_accelerometer_dead_reckoning_does_not():
    """A 0.05 m/s^2 accelerometer error: leg odometry holds, dead reckoning drifts."""
    q = nominal_joint_positions()
    rot = np.eye(3)
    feet = {'left': (0.0, 0.13, 0.0), 'right': (0.0, -0.13, 0.0)}
    drift = {}
    for odometry in (True, False):
        estimator = StateEstimator(EstimatorParameters(leg_odometry=odometry), dt=0.002)
        start = estimator.reset(_readings(0.0, q, rot), feet).pelvis_position
        for i in range(1, 1000):
            state = estimator.update(_readings(i * 0.002, q, rot, accel=(0.05, 0.0, 9.81)))
        drift[odometry] = np.linalg.norm(state.pelvis_position - start)
    assert drift[True] < 1e-3
    assert drift[False] > 0.05       # 1/2 0.05 t^2 = 0.1 m at 2 s


def test_the_kalman_correction_is_the_textbook_one():
    """The gain by Cholesky (LAPACK posv) against K = P H^T (H P H^T + R)^-1 by LU."""
    rot = rot_z(0.2) @ rot_x(0.03)
    q = nominal_joint_positions() + np.random.default_rng(3).normal(0.0, 0.05, 16)
    feet = {side: (0.0, 0.13 if side == 'left' else -0.13, 0.0) for side in SIDES}
    estimator = StateEstimator(dt=0.002)
    estimator.reset(_readings(0.0, q, rot), feet)
    for i in range(1, 20):                 # a covariance with off-diagonal terms
        estimator.update(_readings(i * 0.002, q, rot, accel=(0.1, -0.05, 9.9)))
    local = estimator.kinematics.evaluate(q, np.zeros(16))
    key = (True, True)
    H, R = estimator._H[key], estimator._R[key]
    x, P = estimator.x.copy(), estimator.covariance.copy()
    z = np.concatenate([rot @ local.sole_positions['left'], rot @ local.sole_positions['right'],
                        np.zeros(H.shape[0] - 6)])
    gain = P @ H.T @ np.linalg.inv(H @ P @ H.T + R)
    identity = np.eye(len(x))
    expected_x = x + gain @ (z - H @ x)
    expected_P = ((identity - gain @ H) @ P @ (identity - gain @ H).T + gain @ R @ gain.T)
    estimator._correct(rot, local)
    np.testing.assert_allclose(estimator.x, expected_x, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(estimator.covariance, expected_P, rtol=0.0, atol=1e-15)
    assert np.abs(expected_x - x).max() > 1e-6      # the correction did move the state


def test_a_non_finite_sample_is_refused_and_the_last_estimate_kept():
    q = nominal_joint_positions()
    feet = {'left': (0.0, 0.13, 0.0), 'right': (0.0, -0.13, 0.0)}
    estimator = StateEstimator(dt=0.002)
    estimator.reset(_readings(0.0, q, np.eye(3)), feet)
    good = estimator.update(_readings(0.002, q, np.eye(3)))
    broken = q.copy()
    broken[5] = math.nan
    assert estimator.update(_readings(0.004, broken, np.eye(3))) is good
    assert estimator.rejected == 1 and 'non-finite q' in estimator.last_error
    after = estimator.update(_readings(0.006, q, np.eye(3)))
    assert after is not good and np.all(np.isfinite(after.pelvis_position))


@pytest.mark.parametrize('field, value', [('kinematics_noise', 0.0),
                                          ('acceleration_noise', float('nan'))])
def test_invalid_estimator_parameters_are_rejected(field, value):
    with pytest.raises(ValueError, match=field):
        EstimatorParameters(**{field: value})


@pytest.fixture(scope='module')
def paper_walk():
    """Walk the paper plan on the estimated state; log estimate, truth and a bad estimator."""
    from zmp_lqr_ros.robot.sim_backend import PyBulletBackend
    plan = load_plan(config_path('paper_walk.yaml'))
    left, right = plan.initial_left, plan.initial_right
    midline = (0.5 * (left.x + right.x), 0.5 * (left.y + right.y), left.yaw)
    backend = PyBulletBackend(initial_pose=midline, sensor_parameters=SensorParameters(seed=1),
                              controller='jacobian_transpose')
    try:
        dead_reckoning = StateEstimator(EstimatorParameters(leg_odometry=False),
                                        backend.estimator.dt)
        dead_reckoning.reset(backend.readings, backend._initial_feet)
        state = backend.sense()
        lqr = ZmpLqr(WALK_COM_HEIGHT, np.eye(2), 1e-3 * np.eye(2))
        reference = plan.zmp_reference(t0=0.0)
        x0 = np.concatenate([state.com_position[:2], state.com_velocity[:2]])
        sampled = SampledPlan(lqr.solve(reference.breaks, reference.coefs, x0))
        log = {'t': [], 'pelvis': [], 'yaw': [], 'com': [], 'bad_pelvis': [],
               'stance_foot': [], 'velocity': [], 'origin_velocity': [], 'true_velocity': [],
               'true_origin_velocity': [], 'fell': None}
        t, readings = 0.0, None
        while t < reference.t_final + 1.0:
            backend.step(t, sampled, reference.schedule)
            t += backend.dt
            if backend.readings is not readings:         # a control tick: a new sample
                readings = backend.readings
                bad = dead_reckoning.update(readings)
                estimate, truth = backend.sense(), backend.ground_truth()
                log['t'].append(t)
                log['pelvis'].append(estimate.pelvis_position - truth.pelvis_position)
                log['yaw'].append(yaw_of(estimate.pelvis_rotation.T @ truth.pelvis_rotation))
                log['com'].append(estimate.com_position - truth.com_position)
                log['velocity'].append(estimate.pelvis_velocity)
                log['origin_velocity'].append(backend.estimator.x[3:6].copy())
                log['true_velocity'].append(truth.pelvis_velocity)
                log['true_origin_velocity'].append(backend.sensors.imu_velocity(truth))
                log['bad_pelvis'].append(bad.pelvis_position - truth.pelvis_position)
                log['stance_foot'].append(max(
                    np.hypot(*(estimate.sole_positions[s] - truth.sole_positions[s])[:2])
                    for s in SIDES if backend.estimator.in_contact[s]) if any(
                        backend.estimator.in_contact.values()) else 0.0)
            if backend.fall_reason():
                log['fell'] = backend.fall_reason()
                break
        log['touchdowns'] = len(backend.controller.touchdowns)
        log['steps'] = len(plan.steps)
        log['duration'] = t
        return {k: np.array(v) if isinstance(v, list) else v for k, v in log.items()}
    finally:
        backend.close()


@pytest.mark.sim
def test_paper_walk_on_the_estimate_completes_with_bounded_drift(paper_walk):
    log = paper_walk
    assert log['fell'] is None
    assert log['touchdowns'] == log['steps']
    assert log['duration'] > 20.0
    drift = np.hypot(log['pelvis'][:, 0], log['pelvis'][:, 1])
    assert drift.max() < DRIFT_BOUND_M, drift.max()
    assert np.abs(log['pelvis'][:, 2]).max() < DRIFT_BOUND_M
    assert np.abs(log['yaw']).max() < YAW_BOUND_RAD
    com_rms = math.sqrt(np.mean(np.sum(log['com'][:, :2] ** 2, axis=1)))
    assert com_rms < COM_RMS_BOUND_M, com_rms
    assert log['stance_foot'].max() < FOOT_BOUND_M


@pytest.mark.sim
def test_dead_reckoning_on_the_same_readings_fails_the_bound(paper_walk):
    drift = np.hypot(paper_walk['bad_pelvis'][:, 0], paper_walk['bad_pelvis'][:, 1])
    assert drift[-1] > 10 * DRIFT_BOUND_M, drift[-1]


def _window_means(values, samples=100):
    """Return the means of consecutive windows of ``samples`` control ticks (200 ms)."""
    count = len(values) // samples * samples
    return values[:count].reshape(-1, samples, values.shape[1]).mean(axis=1)


@pytest.mark.sim
def test_pelvis_velocity_is_the_pelvis_com_velocity_of_the_simulator(paper_walk):
    """
    RobotState.pelvis_velocity: the world velocity of the pelvis link's COM (PyBullet's base).

    Against the simulator's over the paper walk: unbiased, 3 cm/s rms tick by tick
    (the truth's contact vibration, which the filter smooths, and the 2 ms delay),
    2 mm/s rms over 200 ms windows, 0.2 mm/s vertically. The velocity of the
    pelvis frame origin (the IMU point, the filter's own v), which differs by
    w x R c, misses the vertical bound by 8x: the test tells the two apart.
    """
    estimate, truth = paper_walk['velocity'], paper_walk['true_velocity']
    error = estimate - truth
    assert np.all(np.abs(error.mean(axis=0)) < 0.002), error.mean(axis=0)
    assert math.sqrt(np.mean(np.sum(error ** 2, axis=1))) < 0.05
    windows = _window_means(estimate) - _window_means(truth)
    horizontal = math.sqrt(np.mean(np.sum(windows[:, :2] ** 2, axis=1)))
    vertical = math.sqrt(np.mean(windows[:, 2] ** 2))
    assert horizontal < 0.005, horizontal
    assert vertical < 0.0008, vertical
    origin = _window_means(estimate) - _window_means(paper_walk['true_origin_velocity'])
    assert math.sqrt(np.mean(origin[:, 2] ** 2)) > 0.001
