"""Sensor models: noise statistics, biases, quantization, delay, ideal = exact."""

import math

import numpy as np
import pytest

from zmp_lqr_ros.robot.model import nominal_joint_positions, SIDES
from zmp_lqr_ros.robot.rotations import rot_x, rot_z, yaw_of
from zmp_lqr_ros.robot.sensors import GRAVITY_VECTOR, RobotSensors, SensorParameters
from zmp_lqr_ros.robot.simulator import FootContact, RobotState

DT = 0.002
SAMPLES = 4000


def true_state(t, q=None, rotation=None, velocity=(0.0, 0.0, 0.0), omega=(0.0, 0.0, 0.0)):
    """Return a RobotState at time t (standing, 800 N on each foot by default)."""
    q = nominal_joint_positions() if q is None else np.asarray(q, float)
    contacts = {s: FootContact(np.array([5.0, -2.0, 800.0]), np.array([1.0, -3.0, 0.5]))
                for s in SIDES}
    return RobotState(time=t, q=q, qd=np.zeros(len(q)), pelvis_position=np.array([0, 0, .84]),
                      pelvis_rotation=np.eye(3) if rotation is None else rotation,
                      pelvis_velocity=np.array(velocity, float),
                      pelvis_angular_velocity=np.array(omega, float),
                      com_position=np.zeros(3), com_velocity=np.zeros(3),
                      sole_positions={s: np.zeros(3) for s in SIDES},
                      sole_rotations={s: np.eye(3) for s in SIDES}, contacts=contacts)


def run(params, states, torques=None):
    sensors = RobotSensors(params, DT)
    torques = np.zeros(16) if torques is None else torques
    return sensors, [sensors.sample(s, torques) for s in states]


def within(samples, mean, std, what):
    """Assert the sample mean and std match (mean within 5 standard errors, std within 10 %)."""
    samples = np.asarray(samples, float)
    n = samples.shape[0]
    assert abs(samples.mean(axis=0) - mean).max() < 5 * std / math.sqrt(n) + 1e-12, what
    assert np.allclose(samples.std(axis=0), std, rtol=0.1), what


def test_noise_statistics_at_rest():
    params = SensorParameters(joint_position_resolution=0.0, seed=3)
    states = [true_state(i * DT) for i in range(SAMPLES)]
    sensors, readings = run(params, states, torques=np.full(16, 10.0))
    q0 = nominal_joint_positions()
    within([r.q - q0 for r in readings], 0.0, params.joint_position_noise, 'encoder')
    within([r.effort - 10.0 for r in readings], 0.0, params.joint_effort_noise, 'effort')
    within([r.imu_angular_velocity for r in readings], sensors.gyro_bias, params.gyro_noise,
           'gyro')
    within([r.imu_linear_acceleration for r in readings[1:]],
           -GRAVITY_VECTOR + sensors.accelerometer_bias, params.accelerometer_noise, 'accel')
    for side in SIDES:
        within([r.forces[side] for r in readings], [5.0, -2.0, 800.0], params.force_noise,
               'force')
        within([r.torques[side] for r in readings], [1.0, -3.0, 0.5], params.torque_noise,
               'torque')
    # roll/pitch noise of the IMU's attitude filter (pelvis upright)
    tilts = np.array([[r.imu_orientation[2, 1], -r.imu_orientation[2, 0]] for r in readings])
    within(tilts, 0.0, params.imu_orientation_noise, 'tilt')


def test_biases_are_drawn_once_with_the_configured_size_and_reproducible():
    params = SensorParameters(seed=11)
    biases = []
    for seed in range(300):
        sensors = RobotSensors(params.with_values(seed=seed), DT)
        biases.append(np.concatenate([sensors.gyro_bias, sensors.accelerometer_bias]))
    biases = np.array(biases)
    assert np.allclose(biases[:, :3].std(), params.gyro_bias, rtol=0.1)
    assert np.allclose(biases[:, 3:].std(), params.accelerometer_bias, rtol=0.1)
    a = RobotSensors(params, DT).sample(true_state(0.0), np.zeros(16))
    b = RobotSensors(params, DT).sample(true_state(0.0), np.zeros(16))
    assert np.array_equal(a.q, b.q) and np.array_equal(a.imu_angular_velocity,
                                                       b.imu_angular_velocity)


def test_filtered_velocity_statistics_and_tracking():
    """At rest: zero mean, the variance of a first-order filter of differenced noise."""
    params = SensorParameters(joint_position_resolution=0.0, seed=5)
    sensors, readings = run(params, [true_state(i * DT) for i in range(SAMPLES)])
    alpha = 1.0 - math.exp(-2 * math.pi * params.joint_velocity_cutoff_hz * DT)
    # y_k = (1 - a) y_{k-1} + a (n_k - n_{k-1}) / dt has the variance 2 a^2 sigma^2 /
    # ((2 - a) dt^2) (sum the impulse response a (1 - a)^k over the differenced noise)
    std = params.joint_position_noise / DT * alpha * math.sqrt(2.0 / (2.0 - alpha))
    within([r.qd for r in readings[200:]], 0.0, std, 'velocity')
    # a joint moving at 1 rad/s reads 1 rad/s once the filter has settled
    q0 = nominal_joint_positions()
    ramp = [true_state(i * DT, q0 + i * DT) for i in range(400)]
    _, readings = run(params.with_values(seed=6), ramp)
    assert abs(np.mean([r.qd for r in readings[100:]]) - 1.0) < 0.01


def test_quantization_without_noise():
    params = SensorParameters.ideal().with_values(joint_position_resolution=1e-3)
    q = nominal_joint_positions() + 0.00037
    _, (reading,) = run(params, [true_state(0.0, q)])
    assert np.all(np.abs(reading.q - q) <= 0.5e-3 + 1e-12)
    assert np.allclose(np.round(reading.q / 1e-3) * 1e-3, reading.q, atol=1e-12)
    assert not np.allclose(reading.q, q)


def test_delay_returns_the_sample_taken_delay_ago():
    params = SensorParameters(joint_delay=0.004, imu_delay=0.006, force_torque_delay=0.0)
    states = [true_state(i * DT, nominal_joint_positions() + i) for i in range(10)]
    for i, state in enumerate(states):
        state.contacts['left'].force = np.array([0.0, 0.0, 100.0 * i])
    sensors, readings = run(params, states)
    assert sensors.delay_samples == {'joint': 2, 'imu': 3, 'force_torque': 0}
    expected = [0.0] * 4 + [i * DT for i in range(1, 7)]
    assert [r.time for r in readings] == pytest.approx(expected)   # the IMU's sample time
    assert np.allclose(readings[-1].q, states[7].q, atol=0.01)
    assert np.allclose(readings[2].q, states[0].q, atol=0.01)
    assert [round(r.forces['left'][2] / 100.0) for r in readings] == list(range(10))


def test_default_delays_read_the_true_state_one_control_period_ago():
    """Exact sensors with the default delays: reading k is exactly the true state k - 1."""
    defaults = SensorParameters()
    params = SensorParameters.ideal().with_values(
        joint_delay=defaults.joint_delay, imu_delay=defaults.imu_delay,
        force_torque_delay=defaults.force_torque_delay)
    assert (defaults.joint_delay, defaults.imu_delay, defaults.force_torque_delay) == \
        (0.002, 0.002, 0.002)
    states = []
    for i in range(6):
        state = true_state(i * DT, nominal_joint_positions() + 0.01 * i, rotation=rot_z(0.1 * i),
                           omega=(0.0, 0.0, 0.3 * i))
        state.qd = np.full(16, 0.5 * i)
        state.contacts['right'].force = np.array([0.0, 0.0, 100.0 * i])
        states.append(state)
    sensors, readings = run(params, states)
    assert sensors.delay_samples == {'joint': 1, 'imu': 1, 'force_torque': 1}
    for k in range(1, len(states)):
        truth, reading = states[k - 1], readings[k]
        np.testing.assert_array_equal(reading.q, truth.q)
        np.testing.assert_array_equal(reading.qd, truth.qd)
        np.testing.assert_array_equal(reading.imu_orientation, truth.pelvis_rotation)
        np.testing.assert_allclose(reading.imu_angular_velocity, truth.pelvis_angular_velocity,
                                   atol=1e-12)
        np.testing.assert_array_equal(reading.forces['right'], truth.contacts['right'].force)
        assert reading.time == reading.joint_time == reading.wrench_time == truth.time
        assert reading.control_time == states[k].time       # used one period later
    # the first sample has no history: it is used at once
    assert readings[0].control_time == readings[0].joint_time == 0.0


def test_imu_yaw_drifts_at_the_configured_rate():
    params = SensorParameters.ideal().with_values(imu_yaw_drift_rate=1e-3)
    states = [true_state(i * DT, rotation=rot_z(0.3)) for i in range(1001)]
    _, readings = run(params, states)
    assert yaw_of(readings[-1].imu_orientation) - 0.3 == pytest.approx(2e-3, abs=1e-9)


def test_accelerometer_measures_specific_force_in_the_imu_frame():
    """Free fall reads zero; a tilted IMU accelerating along world x reads R^T (a - g)."""
    params = SensorParameters.ideal()
    rot = rot_x(0.2)
    fall = [true_state(i * DT, rotation=rot, velocity=(0, 0, -9.81 * i * DT)) for i in range(5)]
    _, readings = run(params, fall)
    assert np.allclose(readings[-1].imu_linear_acceleration, 0.0, atol=1e-9)
    push = [true_state(i * DT, rotation=rot, velocity=(2.0 * i * DT, 0, 0)) for i in range(5)]
    _, readings = run(params, push)
    expected = rot.T @ np.array([2.0, 0.0, 9.81])
    assert np.allclose(readings[-1].imu_linear_acceleration, expected, atol=1e-9)


def test_ideal_sensing_is_exact_and_immediate():
    rot = rot_z(0.4) @ rot_x(0.05)
    omega = np.array([0.1, -0.2, 0.3])
    states = [true_state(i * DT, nominal_joint_positions() + 0.01 * i, rot, omega=omega)
              for i in range(5)]
    for s in states:
        s.qd = np.full(16, 0.5)
    torques = np.arange(16.0)
    _, readings = run(SensorParameters.ideal(), states, torques)
    for s, r in zip(states, readings):
        assert r.time == s.time
        assert np.array_equal(r.q, s.q) and np.array_equal(r.qd, s.qd)
        assert np.array_equal(r.effort, torques)
        assert np.allclose(r.imu_orientation, rot, atol=1e-15)
        assert np.allclose(r.imu_angular_velocity, rot.T @ omega, atol=1e-15)
        for side in SIDES:
            assert np.array_equal(r.forces[side], s.contacts[side].force)
            assert np.array_equal(r.torques[side], s.contacts[side].torque)


@pytest.mark.parametrize('field, value', [('gyro_noise', -1.0), ('imu_delay', float('nan')),
                                          ('seed', -2), ('force_noise', float('inf'))])
def test_invalid_parameters_are_rejected(field, value):
    with pytest.raises(ValueError, match=field):
        SensorParameters().with_values(**{field: value})
