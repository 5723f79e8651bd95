"""Unit tests of the walking controller, apart from PyBullet (synthetic robot states)."""

import math

import numpy as np
import pytest

from zmp_lqr_ros.footstep_generator import generate_plan
from zmp_lqr_ros.lqr import ZmpLqr
from zmp_lqr_ros.robot.leg_ik import BodyKinematics
from zmp_lqr_ros.robot.model import LEG_SLICE, load_model, nominal_joint_positions
from zmp_lqr_ros.robot.reference_sample import PlanSampler, ReferenceSample, sample_plan
from zmp_lqr_ros.robot.rotations import rot_z
from zmp_lqr_ros.robot.simulator import FootContact, RobotState
from zmp_lqr_ros.robot.swing_foot import minimum_jerk, SwingTracker
from zmp_lqr_ros.robot.walking_controller import WalkingController

COM_HEIGHT = 1.14


@pytest.fixture(scope='module')
def plan_and_reference():
    plan = generate_plan(0.75)
    reference = plan.zmp_reference(t0=0.0)
    lqr = ZmpLqr(COM_HEIGHT, np.eye(2), 1e-3 * np.eye(2))
    return plan, reference, lqr.solve(reference.breaks, reference.coefs, np.zeros(4))


def synthetic_state(feet=((0.0, 0.13, 0.0), (0.0, -0.13, 0.0)), pelvis_xy=(0.0, 0.0),
                    com_velocity=(0.0, 0.0), time=0.0, loads=(0.5, 0.5)):
    """Return a standing RobotState built from the model's kinematics (no PyBullet)."""
    body = BodyKinematics()
    pelvis = np.array([pelvis_xy[0], pelvis_xy[1], 0.84])
    q = nominal_joint_positions()
    soles_p, soles_r, contacts = {}, {}, {}
    for (x, y, yaw), side, load in zip(feet, ('left', 'right'), loads):
        q_leg, exact = body.legs[side].ik(pelvis, np.eye(3), np.array([x, y, 0.0]), rot_z(yaw))
        assert exact
        q[LEG_SLICE[side]] = q_leg
        soles_p[side] = np.array([x, y, 0.0])
        soles_r[side] = rot_z(yaw)
        force = np.array([0.0, 0.0, load * body.total_mass * 9.81])
        contacts[side] = FootContact(force, np.zeros(3), np.array([x, y, 0.0]), 4)
    com = pelvis + body.com_in_pelvis(q[LEG_SLICE['left']], q[LEG_SLICE['right']])
    return RobotState(time=time, q=q, qd=np.zeros(16), pelvis_position=pelvis,
                      pelvis_rotation=np.eye(3), pelvis_velocity=np.zeros(3),
                      pelvis_angular_velocity=np.zeros(3), com_position=com,
                      com_velocity=np.array([com_velocity[0], com_velocity[1], 0.0]),
                      sole_positions=soles_p, sole_rotations=soles_r, contacts=contacts)


def test_reference_sample_validates_and_computes_eq20(plan_and_reference):
    _, _, zmp_plan = plan_and_reference
    sample = sample_plan(zmp_plan, 1.3)
    x = np.array([0.05, -0.02, 0.1, 0.2])
    np.testing.assert_allclose(sample.control(x), zmp_plan.control(1.3, x), atol=1e-12)
    fields = dict(t=0.0, com=np.zeros(2), com_velocity=np.zeros(2),
                  com_acceleration=np.zeros(2), zmp=np.zeros(2), k2=np.zeros(2),
                  s2=np.zeros(4), K1=np.zeros((2, 4)), S1=np.eye(4), zmp_final=np.zeros(2))
    ReferenceSample(**fields)
    with pytest.raises(ValueError, match='K1'):
        ReferenceSample(**{**fields, 'K1': np.zeros((4, 2))})
    with pytest.raises(ValueError, match='s2'):
        ReferenceSample(**{**fields, 's2': np.array([0.0, np.nan, 0.0, 0.0])})
    with pytest.raises(ValueError, match='time'):
        ReferenceSample(**{**fields, 't': math.inf})


def test_plan_sampler_interpolates_the_plan(plan_and_reference):
    _, _, zmp_plan = plan_and_reference
    sampler = PlanSampler(zmp_plan, dt=0.002)
    for t in (0.0, 0.731, 1.9995, 4.2, zmp_plan.t_final + 0.5):
        exact, table = sample_plan(zmp_plan, t), sampler(t)
        np.testing.assert_allclose(table.com, exact.com, atol=1e-5)
        np.testing.assert_allclose(table.k2, exact.k2, atol=2e-3)
        np.testing.assert_allclose(table.s2, exact.s2, rtol=1e-3, atol=2e-3)
        np.testing.assert_allclose(table.K1, zmp_plan.lqr.K1)
    with pytest.raises(ValueError):
        PlanSampler(zmp_plan, dt=0.0)


def test_feedback_uses_the_measured_com_and_scale_zero_replays_nominal(plan_and_reference):
    plan, reference, zmp_plan = plan_and_reference
    t = 1.0
    sample = sample_plan(zmp_plan, t)
    state = synthetic_state(pelvis_xy=(0.02, -0.05), com_velocity=(0.05, -0.1), time=t)
    x = np.concatenate([state.com_position[:2], state.com_velocity[:2]])
    full = WalkingController(control_period=0.002)
    full.update(state, sample, reference.schedule)
    np.testing.assert_allclose(full.output.u, zmp_plan.control(t, x), atol=1e-9)
    off = WalkingController(control_period=0.002, feedback_gain_scale=0.0)
    off.update(state, sample, reference.schedule)
    np.testing.assert_allclose(off.output.u, zmp_plan.com_acceleration(t), atol=1e-9)
    # the desired COP is the LIPM inversion x - z/g u of the measured COM (eq. 2)
    np.testing.assert_allclose(full.output.zmp_desired,
                               x[:2] - COM_HEIGHT / 9.81 * full.output.u, atol=1e-12)


def test_cop_command_stays_inside_the_support(plan_and_reference):
    _, reference, zmp_plan = plan_and_reference
    controller = WalkingController(control_period=0.002)
    state = synthetic_state(pelvis_xy=(0.0, -0.09), com_velocity=(0.0, -0.6), time=1.5)
    controller.update(state, sample_plan(zmp_plan, 1.5), reference.schedule)
    assert controller.output.support == ('right',)
    zmp = controller.output.zmp_command
    # the right sole: centre (0, -0.13), 0.2604 x 0.1286, minus the margin
    assert abs(zmp[0]) <= 0.1302 - 0.015 + 1e-9
    assert abs(zmp[1] + 0.13) <= 0.0643 - 0.015 + 1e-9
    assert np.linalg.norm(controller.output.zmp_desired - zmp) > 0.01   # it was clipped
    # the ground force passes from the COP through the COM
    force = controller.output.ground_force
    lever = state.com_position - np.array([zmp[0], zmp[1], 0.0])
    np.testing.assert_allclose(np.cross(lever, force), 0.0, atol=1e-6 * force[2])


def test_standing_torques_hold_the_weight():
    """Stance torques are -J^T w: they balance the weight, within the effort limits."""
    plan = generate_plan(0.0)
    reference = plan.zmp_reference(t0=0.0)
    zmp_plan = ZmpLqr(COM_HEIGHT, np.eye(2), 1e-3 * np.eye(2)).solve(
        reference.breaks, reference.coefs, np.zeros(4))
    state = synthetic_state()
    controller = WalkingController(control_period=0.002)
    tau = controller.update(state, sample_plan(zmp_plan, 0.5), reference.schedule)
    model = load_model()
    assert np.all(np.abs(tau) <= model.efforts() + 1e-9)
    force = controller.output.ground_force
    assert force[2] == pytest.approx(model.total_mass * 9.81, rel=1e-6)
    # symmetric stance: mirrored torques on hip roll, knees carry the load
    left, right = tau[LEG_SLICE['left']], tau[LEG_SLICE['right']]
    assert left[3] == pytest.approx(right[3], rel=0.05)
    assert abs(left[3]) > 50.0
    assert left[1] == pytest.approx(-right[1], abs=5.0)


def test_swing_tracker_gain_scale_degrades_placement():
    def land(scale, distance=0.5, duration=0.8, dt=0.002):
        tracker = SwingTracker([0.0, 0.0], scale * 400.0, scale * 40.0)
        for k in range(int(round(duration / dt))):
            s = ((k + 1) * dt / duration - 0.1) / 0.8
            h, dh = minimum_jerk(s)
            rate = dh / (0.8 * duration) if 0.0 < s < 1.0 else 0.0
            tracker.update([distance * h, 0.0], [distance * rate, 0.0], dt)
        return abs(tracker.position[0] - distance)

    assert land(1.0) < 0.01
    assert land(0.1) > 0.08


def test_swing_and_touchdown_bookkeeping(plan_and_reference):
    plan, reference, zmp_plan = plan_and_reference
    controller = WalkingController(control_period=0.002)
    first = plan.steps[0]
    # double support, then the first swing (left foot), then touchdown
    controller.update(synthetic_state(time=0.5), sample_plan(zmp_plan, 0.5),
                      reference.schedule)
    swing_t = 1.4
    controller.update(synthetic_state(time=swing_t, loads=(0.0, 1.0)),
                      sample_plan(zmp_plan, swing_t), reference.schedule)
    target = controller.output.foot_targets['left']
    assert controller.output.support == ('right',)
    assert 0.05 < target[2] <= 0.07 + 1e-9          # the swing foot is lifted
    landed = ((first.x + 0.03, first.y - 0.01, 0.02), (0.0, -0.13, 0.0))
    controller.update(synthetic_state(feet=landed, time=1.81), sample_plan(zmp_plan, 1.81),
                      reference.schedule)
    assert len(controller.touchdowns) == 1
    touchdown = controller.touchdowns[0]
    assert touchdown.step_index == 0 and touchdown.side == 'left'
    np.testing.assert_allclose(touchdown.planned, [first.x, first.y, first.yaw])
    assert touchdown.position_error == pytest.approx(math.hypot(0.03, 0.01), abs=1e-9)
    np.testing.assert_allclose(controller.foot_holds['left'], [first.x + 0.03,
                                                               first.y - 0.01, 0.0, 0.02])


def test_bad_parameters_raise():
    with pytest.raises(ValueError, match='control_period'):
        WalkingController(control_period=0.0)
    with pytest.raises(ValueError, match='feedback_gain_scale'):
        WalkingController(feedback_gain_scale=-1.0)
    with pytest.raises(ValueError, match='foot_tracking_gain_scale'):
        WalkingController(foot_tracking_gain_scale=math.nan)


def test_hold_reference_stands_still():
    sample = ReferenceSample.hold(3.0, [0.2, -0.1])
    x = np.array([0.25, -0.1, 0.0, 0.0])
    u = sample.control(x)
    assert u[0] < 0.0 and u[1] == pytest.approx(0.0)
    np.testing.assert_allclose(sample.control(np.array([0.2, -0.1, 0.0, 0.0])), 0.0)
