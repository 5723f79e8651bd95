"""
Pinocchio's model of the URDF (robot.dynamics) against PyBullet's, on random states.

PyBullet's floating-base generalized velocity is [w; v_com; qd] in the base
(pelvis inertial) frame, Pinocchio's is [v_o; w; qd] at the pelvis origin in
the pelvis frame: ``_bullet_to_pinocchio`` is that change of coordinates,
written from the two conventions (not from robot.dynamics).
"""

import numpy as np
import pinocchio as pin
import pybullet
import pytest

from zmp_lqr_ros.robot.dynamics import WholeBodyDynamics
from zmp_lqr_ros.robot.model import SIDES
from zmp_lqr_ros.robot.simulator import Simulator

pytestmark = pytest.mark.sim

TOL = 1e-6


@pytest.fixture(scope='module')
def sim():
    # no self-collision: random configurations put the legs into each other, and the
    # one-step forward dynamics test compares free-fall accelerations without contacts
    simulator = Simulator(self_collision=False)
    yield simulator
    simulator.close()


@pytest.fixture(scope='module')
def dyn():
    return WholeBodyDynamics()


def _skew(r):
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def _bullet_to_pinocchio(offset):
    """Return T with v_pinocchio = T v_bullet (offset: base COM in the pelvis frame)."""
    T = np.eye(22)
    T[:3, :3] = _skew(offset)       # v_o = v_com - w x c = v_com + c x w  (pelvis frame)
    T[:3, 3:6] = np.eye(3)
    T[3:6, :3] = np.eye(3)
    T[3:6, 3:6] = 0.0
    return T


def _random_state(sim, rng, height=3.0, speed=1.0):
    """Put the robot at a random pose, twist and joint state (in the air); return it sensed."""
    lower, upper = sim.model.lower_limits(), sim.model.upper_limits()
    q = lower + (upper - lower) * rng.uniform(0.2, 0.8, 16)
    qd = speed * rng.normal(size=16)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    c, body = sim.client, sim.robot
    pybullet.resetBasePositionAndOrientation(body, [rng.normal(), rng.normal(), height],
                                             quat.tolist(), physicsClientId=c)
    pybullet.resetBaseVelocity(body, rng.normal(size=3).tolist(), rng.normal(size=3).tolist(),
                               physicsClientId=c)
    for joint, value, rate in zip(sim.joint_ids, q, qd):
        pybullet.resetJointState(body, joint, float(value), float(rate), physicsClientId=c)
    sim._state = None
    return sim.state()


def test_total_mass(sim, dyn):
    assert abs(dyn.total_mass - sim.total_mass) < TOL
    assert abs(dyn.total_mass - 174.053) < 1e-3


@pytest.mark.parametrize('seed', range(4))
def test_com_mass_matrix_and_foot_jacobians_match_pybullet(sim, dyn, seed):
    state = _random_state(sim, np.random.default_rng(seed))
    dyn.update(state)
    np.testing.assert_allclose(dyn.com, state.com_position, atol=TOL)
    # the velocity conversion: J_com v is PyBullet's whole-body COM velocity
    np.testing.assert_allclose(dyn.J_com @ dyn.v, state.com_velocity, atol=TOL)
    np.testing.assert_allclose(dyn.com_velocity, state.com_velocity, atol=TOL)
    T = _bullet_to_pinocchio(dyn.base_com_offset)
    mass_bullet = np.array(pybullet.calculateMassMatrix(sim.robot, state.q.tolist(),
                                                        physicsClientId=sim.client))
    np.testing.assert_allclose(T.T @ dyn.M @ T, mass_bullet, atol=TOL)
    rot = state.pelvis_rotation
    for side in SIDES:
        link = sim.sole_link_ids[side]
        linear, angular = pybullet.calculateJacobian(
            sim.robot, link, [0.0, 0.0, 0.0], state.q.tolist(), [0.0] * 16, [0.0] * 16,
            physicsClientId=sim.client)
        # PyBullet's rows are in the base frame; ours world-aligned at the sole
        J = dyn.sole_jacobian[side] @ T
        np.testing.assert_allclose(rot.T @ J[:3], np.array(linear), atol=TOL)
        np.testing.assert_allclose(rot.T @ J[3:], np.array(angular), atol=TOL)
        np.testing.assert_allclose(dyn.sole_position[side], state.sole_positions[side],
                                   atol=TOL)
        np.testing.assert_allclose(dyn.sole_rotation[side], state.sole_rotations[side],
                                   atol=TOL)


@pytest.mark.parametrize('seed', range(3))
def test_forward_dynamics_match_one_pybullet_step(sim, dyn, seed):
    """M and h: the joint accelerations of M vd + h = S^T tau over one free-fall step."""
    rng = np.random.default_rng(10 + seed)
    # moderate rates (PyBullet's joint-limit constraints stay inactive), torques within
    # the effort limits (the simulator clips them)
    state = _random_state(sim, rng, speed=0.5)
    dyn.update(state)
    tau = 0.5 * dyn.effort_limits * rng.uniform(-1.0, 1.0, 16)
    generalized = np.zeros(22)
    generalized[dyn.joint_v] = tau
    vd = np.linalg.solve(dyn.M, generalized - dyn.h)
    sim.set_torques(tau)
    sim.step()
    measured = (sim.state().qd - state.qd) / sim.time_step
    np.testing.assert_allclose(measured, vd[dyn.joint_v], atol=1e-6 * np.abs(vd).max())
    # and the torques of the actuated rows give back tau (no contact force)
    np.testing.assert_allclose(dyn.joint_torques(vd, np.zeros(22)), tau, atol=1e-8)


@pytest.mark.parametrize('seed', range(2))
def test_drifts_are_the_derivative_of_jacobian_times_velocity(sim, dyn, seed):
    """Jdot v: d/dt (J(q(t)) v) along q(t) = q (+) v t, by central differences."""
    state = _random_state(sim, np.random.default_rng(20 + seed))
    dyn.update(state)
    q0, v = dyn.q.copy(), dyn.v.copy()
    drifts = {side: dyn.sole_drift[side].copy() for side in SIDES}
    com_drift = dyn.com_drift.copy()
    eps = 1e-6
    values = []
    for sign in (1.0, -1.0):
        dyn.q[:] = pin.integrate(dyn.model, q0, sign * eps * v)
        dyn.compute()
        values.append(({side: dyn.sole_jacobian[side] @ v for side in SIDES},
                       dyn.J_com @ v))
    for side in SIDES:
        fd = (values[0][0][side] - values[1][0][side]) / (2 * eps)
        np.testing.assert_allclose(drifts[side], fd, atol=1e-5 * max(1.0, np.abs(fd).max()))
    fd = (values[0][1] - values[1][1]) / (2 * eps)
    np.testing.assert_allclose(com_drift, fd, atol=1e-5 * max(1.0, np.abs(fd).max()))
