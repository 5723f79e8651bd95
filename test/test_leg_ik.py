"""Analytic leg IK/FK: round trips and agreement with PyBullet's kinematics."""

import math

import numpy as np
import pybullet
import pytest

from zmp_lqr_ros.resources import urdf_path
from zmp_lqr_ros.robot.leg_ik import LegKinematics
from zmp_lqr_ros.robot.model import SOLE_LINKS
from zmp_lqr_ros.robot import tuple_math
from zmp_lqr_ros.robot.rotations import (
    matrix_to_quat, quat_to_matrix, rot_x, rot_y, rot_z, rpy_matrix)


@pytest.fixture(scope='module')
def sim():
    client = pybullet.connect(pybullet.DIRECT)
    body = pybullet.loadURDF(str(urdf_path()), [0.3, -0.2, 1.1],
                             pybullet.getQuaternionFromEuler([0.1, -0.2, 0.7]),
                             flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
                             physicsClientId=client)
    joints, links = {}, {}
    for i in range(pybullet.getNumJoints(body, physicsClientId=client)):
        info = pybullet.getJointInfo(body, i, physicsClientId=client)
        joints[info[1].decode()] = i
        links[info[12].decode()] = i
    yield client, body, joints, links
    pybullet.disconnect(client)


def _pelvis_pose(client, body):
    pos, orn = pybullet.getBasePositionAndOrientation(body, physicsClientId=client)
    local = pybullet.getDynamicsInfo(body, -1, physicsClientId=client)[3]
    rot = quat_to_matrix(orn)
    return np.array(pos) - rot @ np.array(local), rot


def _random_leg_q(leg, rng):
    q = rng.uniform(0.8 * leg.lower, 0.8 * leg.upper)
    q[3] = rng.uniform(0.15, 2.0)     # a bent knee (the IK's branch)
    return q


@pytest.mark.parametrize('side', ['left', 'right'])
def test_fk_matches_pybullet_and_ik_round_trips(sim, side):
    client, body, joints, links = sim
    leg = LegKinematics(side)
    rng = np.random.default_rng(1 if side == 'left' else 2)
    pelvis_pos, pelvis_rot = _pelvis_pose(client, body)
    for _ in range(60):
        q = _random_leg_q(leg, rng)
        for name, value in zip(leg.names, q):
            pybullet.resetJointState(body, joints[name], value, physicsClientId=client)
        state = pybullet.getLinkState(body, links[SOLE_LINKS[side]],
                                      computeForwardKinematics=1, physicsClientId=client)
        sole_pos, sole_rot = np.array(state[4]), quat_to_matrix(state[5])
        fk_pos, fk_rot = leg.fk(q, pelvis_pos, pelvis_rot)
        np.testing.assert_allclose(fk_pos, sole_pos, atol=2e-6)
        np.testing.assert_allclose(fk_rot, sole_rot, atol=2e-6)
        # IK on PyBullet's sole pose gives back the joint angles
        q_ik, exact = leg.ik(pelvis_pos, pelvis_rot, sole_pos, sole_rot)
        assert exact
        np.testing.assert_allclose(q_ik, q, atol=5e-5)
        # and FK of the IK solution is the commanded pose
        back_pos, back_rot = leg.fk(q_ik, pelvis_pos, pelvis_rot)
        np.testing.assert_allclose(back_pos, sole_pos, atol=2e-6)


def test_ik_walking_poses_within_limits():
    leg = LegKinematics('left')
    for dx, dy, dz, yaw in [(0.0, 0.13, -0.84, 0.0), (0.25, 0.13, -0.80, 0.3),
                            (-0.25, 0.10, -0.82, -0.1), (0.1, 0.2, -0.75, 0.2)]:
        q, exact = leg.ik_local(np.array([dx, dy, dz]), rot_z(yaw))
        assert exact
        assert np.all(q >= leg.lower - 1e-9) and np.all(q <= leg.upper + 1e-9), q
        pos, rot = leg.fk(q)
        np.testing.assert_allclose(pos, [dx, dy, dz], atol=1e-9)
        np.testing.assert_allclose(rot, rot_z(yaw), atol=1e-9)


def test_ik_out_of_reach_stretches_the_leg():
    leg = LegKinematics('right')
    q, exact = leg.ik_local(np.array([0.0, -0.11, -1.5]), np.eye(3))
    assert not exact
    assert q[3] == pytest.approx(leg._delta)   # straightest knee
    with pytest.raises(ValueError, match='parallel'):
        leg.ik_local(np.array([0.0, -0.11, -0.8]), rot_z(math.pi / 2))


def test_rotation_helpers():
    rot = rpy_matrix(0.3, -0.2, 1.0)
    np.testing.assert_allclose(rot, rot_z(1.0) @ rot_y(-0.2) @ rot_x(0.3))
    np.testing.assert_allclose(quat_to_matrix(matrix_to_quat(rot)), rot, atol=1e-12)
    quat = pybullet.getQuaternionFromEuler([0.3, -0.2, 1.0])
    np.testing.assert_allclose(quat_to_matrix(quat), rot, atol=1e-7)
    flip = rot_z(math.pi) @ rot_x(math.pi / 2)
    np.testing.assert_allclose(quat_to_matrix(matrix_to_quat(flip)), flip, atol=1e-12)


def test_tuple_rotations_agree_with_scipy():
    # the plain-float 9-tuple arithmetic of the per-tick kinematics against scipy / numpy
    from scipy.spatial.transform import Rotation
    rng = np.random.default_rng(4)
    for _ in range(20):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(-math.pi, math.pi)
        a = tuple_math.axis_rotation(tuple(axis), angle)
        expected = Rotation.from_rotvec(angle * axis).as_matrix()
        np.testing.assert_allclose(np.reshape(a, (3, 3)), expected, atol=1e-12)
        b = tuple(Rotation.random(random_state=rng.integers(1 << 30)).as_matrix().ravel())
        v, w = rng.normal(size=3), rng.normal(size=3)
        np.testing.assert_allclose(np.reshape(tuple_math.rotation_product(a, b), (3, 3)),
                                   expected @ np.reshape(b, (3, 3)), atol=1e-12)
        np.testing.assert_allclose(tuple_math.rotate(a, tuple(v)), expected @ v, atol=1e-12)
        np.testing.assert_allclose(tuple_math.vector_sum(tuple(v), tuple(w)), v + w)
        np.testing.assert_allclose(tuple_math.vector_scaled(2.5, tuple(v)), 2.5 * v)
    np.testing.assert_array_equal(np.reshape(tuple_math.ROTATION_IDENTITY, (3, 3)), np.eye(3))
