"""Sanity of the Atlas-like URDF and the constants read from it."""

import numpy as np
import pybullet
import pytest

from zmp_lqr_ros.resources import urdf_path
from zmp_lqr_ros.robot.leg_ik import BodyKinematics
from zmp_lqr_ros.robot.model import (
    check_side, ACTUATED_JOINTS, load_model, nominal_joint_positions, parse_urdf, SOLE_LENGTH,
    sole_corners, SOLE_WIDTH, WALK_COM_HEIGHT, WALK_PELVIS_HEIGHT)


@pytest.fixture(scope='module')
def sim():
    client = pybullet.connect(pybullet.DIRECT)
    body = pybullet.loadURDF(str(urdf_path()), [0, 0, 0],
                             flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
                             physicsClientId=client)
    yield client, body
    pybullet.disconnect(client)


def _pybullet_com_and_soles(client, body, positions=None):
    positions = positions or {}
    count = pybullet.getNumJoints(body, physicsClientId=client)
    masses = [pybullet.getDynamicsInfo(body, -1, physicsClientId=client)[0]]
    coms = [np.array(pybullet.getBasePositionAndOrientation(body, physicsClientId=client)[0])]
    soles = {}
    for i in range(count):
        info = pybullet.getJointInfo(body, i, physicsClientId=client)
        if info[2] != pybullet.JOINT_FIXED:
            pybullet.resetJointState(body, i, positions.get(info[1].decode(), 0.0),
                                     physicsClientId=client)
    for i in range(count):
        info = pybullet.getJointInfo(body, i, physicsClientId=client)
        state = pybullet.getLinkState(body, i, computeForwardKinematics=1,
                                      physicsClientId=client)
        masses.append(pybullet.getDynamicsInfo(body, i, physicsClientId=client)[0])
        coms.append(np.array(state[0]))
        if info[12].decode() in ('l_sole', 'r_sole'):
            soles[info[12].decode()] = np.array(state[4])
    masses = np.array(masses)
    com = masses @ np.array(coms) / masses.sum()
    return masses.sum(), com, soles


def test_total_mass_about_175_kg(sim):
    model = load_model()
    assert model.total_mass == pytest.approx(175.1, abs=1.5)
    total, _, _ = _pybullet_com_and_soles(*sim)
    assert total == pytest.approx(model.total_mass, abs=1e-6)
    # each leg 18.111 kg, each arm 19.711 kg (ATLAS_FACTS)
    legs = BodyKinematics(model).legs
    assert legs['left'].mass == pytest.approx(18.111, abs=1e-6)
    arm = model.links['l_uarm'].mass + model.links['l_farm'].mass
    assert arm == pytest.approx(19.711, abs=1e-6)


def test_standing_com_height_and_sole_positions(sim):
    _, com, soles = _pybullet_com_and_soles(*sim)
    sole_z = soles['l_sole'][2]
    assert -sole_z == pytest.approx(0.938, abs=0.005)       # pelvis above the soles
    assert com[2] - sole_z == pytest.approx(1.229, abs=0.01)
    assert soles['l_sole'][1] == pytest.approx(0.113, abs=0.002)
    assert soles['r_sole'][1] == pytest.approx(-0.113, abs=0.002)


def test_walking_posture_com_matches_constants(sim):
    q = dict(zip(ACTUATED_JOINTS, nominal_joint_positions()))
    _, com, soles = _pybullet_com_and_soles(*sim, q)
    mid = 0.5 * (soles['l_sole'] + soles['r_sole'])
    assert -mid[2] == pytest.approx(WALK_PELVIS_HEIGHT, abs=0.005)
    assert com[2] - mid[2] == pytest.approx(WALK_COM_HEIGHT, abs=0.01)
    assert com[0] - mid[0] == pytest.approx(-0.012, abs=0.005)   # COM behind sole centre
    assert soles['l_sole'][1] == pytest.approx(0.155, abs=0.003)
    body = BodyKinematics()
    qa = nominal_joint_positions()
    np.testing.assert_allclose(body.com_in_pelvis(qa[4:10], qa[10:16]), com, atol=1e-4)


def test_sole_size_and_corners():
    assert SOLE_LENGTH == pytest.approx(0.2604)
    assert SOLE_WIDTH == pytest.approx(0.1286)
    corners = sole_corners('left')
    assert np.ptp(corners[:, 0]) == pytest.approx(SOLE_LENGTH)
    assert np.ptp(corners[:, 1]) == pytest.approx(SOLE_WIDTH)
    np.testing.assert_allclose(corners[:, 2], -0.07645)
    assert sole_corners('right')[:, 1].min() == pytest.approx(-0.066)


def test_foot_collision_box_is_the_sole(sim):
    client, body = sim
    for i in range(pybullet.getNumJoints(body, physicsClientId=client)):
        if pybullet.getJointInfo(body, i, physicsClientId=client)[12] == b'l_foot':
            shape = pybullet.getCollisionShapeData(body, i, physicsClientId=client)[0]
            dims = shape[3]
            assert dims[0] == pytest.approx(SOLE_LENGTH, abs=1e-6)
            assert dims[1] == pytest.approx(SOLE_WIDTH, abs=1e-6)
            friction = pybullet.getDynamicsInfo(body, i, physicsClientId=client)[1]
            assert friction == pytest.approx(1.0)
            break
    else:
        pytest.fail('no l_foot link')


def test_joint_limits_efforts_velocities():
    model = load_model()
    expected = {
        'back_bkz': (-0.663225, 0.663225, 106, 12),
        'back_bky': (-0.219388, 0.538783, 445, 9),
        'neck_ay': (-0.602139, 1.14319, 25, 6.28),
        'l_leg_hpz': (-0.174358, 0.786794, 275, 12),
        'r_leg_hpz': (-0.786794, 0.174358, 275, 12),
        'l_leg_hpy': (-1.61234, 0.65764, 840, 12),
        'r_leg_kny': (0.0, 2.35637, 890, 12),
        'l_leg_aky': (-1.0, 0.7, 740, 12),
        'r_leg_akx': (-0.8, 0.8, 360, 12),
    }
    for name, (lower, upper, effort, velocity) in expected.items():
        joint = model.joint(name)
        assert (joint.lower, joint.upper, joint.effort, joint.velocity) == pytest.approx(
            (lower, upper, effort, velocity)), name
    assert len(ACTUATED_JOINTS) == 16
    assert model.joint('r_leg_hpy').origin == pytest.approx((0.05, -0.0225, -0.066))
    lower, upper = model.lower_limits(), model.upper_limits()
    q = nominal_joint_positions()
    assert np.all(q >= lower) and np.all(q <= upper)


def test_bad_urdf_raises(tmp_path):
    bad = tmp_path / 'bad.urdf'
    bad.write_text('<robot><link name="a"/></robot>')
    with pytest.raises(ValueError, match='inertial'):
        parse_urdf(bad)
    with pytest.raises(ValueError, match='cannot read'):
        parse_urdf(tmp_path / 'missing.urdf')
    with pytest.raises(ValueError, match='no joint'):
        load_model().joint('l_arm_elx')


@pytest.mark.parametrize('bad', ['up', 'Left', '', None, 1, ('left',)])
def test_check_side_rejects_anything_but_the_two_sides(bad):
    with pytest.raises(ValueError, match=r"footstep side must be 'left' or 'right', got "):
        check_side(bad, 'footstep side')


def test_check_side_returns_a_valid_side():
    assert [check_side(side) for side in ('left', 'right')] == ['left', 'right']
