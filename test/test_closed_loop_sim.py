"""
Pure-Python closed loop (no ROS): Simulator + WalkingController + ZMP-LQR plan.

The plan is sampled the way the ROS bridge samples the published messages (a
table of COM reference and gains, interpolated at each control tick), and
the replanning variant rebuilds the ZMP reference and s2 from the sensed
feet at every touchdown, as the planner node does.
"""

import math

import numpy as np
import pybullet
import pytest

from zmp_lqr_ros.contact_schedule import Footstep, SoleGeometry
from zmp_lqr_ros.footstep_generator import generate_plan
from zmp_lqr_ros.footsteps import build_zmp_reference
from zmp_lqr_ros.lqr import ZmpLqr
from zmp_lqr_ros.robot.model import GRAVITY, WALK_COM_HEIGHT
from zmp_lqr_ros.robot.reference_sample import PlanSampler
from zmp_lqr_ros.robot.rotations import yaw_of
from zmp_lqr_ros.robot.simulator import Simulator
from zmp_lqr_ros.robot.walking_controller import WalkingController
from zmp_lqr_ros.support_violations import distance_outside_polygon

pytestmark = pytest.mark.sim

PHYSICS_STEPS_PER_TICK = 2      # 500 Hz control on 1 kHz physics
LQR_R = 1e-3                    # the planner default (config/planner.yaml input_weight)


def _com_state(state):
    return np.concatenate([state.com_position[:2], state.com_velocity[:2]])


def walk(plan, feedback_gain_scale=1.0, foot_tracking_gain_scale=1.0, replan=False,
         push=None, settle=1.0):
    """Walk a plan; return a dict of outcomes (fell, touchdowns, COM errors, ...)."""
    sim = Simulator()
    try:
        left, right = plan.initial_left, plan.initial_right
        state = sim.reset_standing((left.x, left.y, left.yaw), (right.x, right.y, right.yaw))
        lqr = ZmpLqr(WALK_COM_HEIGHT, np.eye(2), LQR_R * np.eye(2))
        reference = plan.zmp_reference(t0=0.0)
        sampler = PlanSampler(lqr.solve(reference.breaks, reference.coefs, _com_state(state)))
        controller = WalkingController(control_period=PHYSICS_STEPS_PER_TICK * sim.time_step,
                                       feedback_gain_scale=feedback_gain_scale,
                                       foot_tracking_gain_scale=foot_tracking_gain_scale)
        errors, times, landed = [], [], 0
        pushed = False
        fell = None
        while sim.time < reference.t_final + settle:
            state = sim.state()
            if push is not None and not pushed and sim.time >= push[0]:
                sim.push([0.0, push[1], 0.0], push[2])
                pushed = True
            sample = sampler(sim.time)
            torques = controller.update(state, sample, reference.schedule)
            if replan and len(controller.touchdowns) > landed:
                landed = len(controller.touchdowns)
                steps = list(plan.steps)
                for touchdown in controller.touchdowns:
                    old = steps[touchdown.step_index]
                    steps[touchdown.step_index] = Footstep(old.side, *touchdown.sensed)
                rebuilt = build_zmp_reference(plan.initial_left, plan.initial_right, steps,
                                              plan.timing, t0=0.0)
                if sim.time < rebuilt.t_final:
                    now = rebuilt.truncated(sim.time)
                    sampler = PlanSampler(lqr.solve(now.breaks, now.coefs, _com_state(state)))
            sim.set_torques(torques)
            sim.step(PHYSICS_STEPS_PER_TICK)
            errors.append(float(np.hypot(*(state.com_position[:2] - sample.com))))
            times.append(state.time)
            fell = sim.fall_reason()
            if fell:
                break
        final = sim.state()
        # links touching the ground now, from PyBullet directly (not through fall_reason)
        touching = {point[3] for point in pybullet.getContactPoints(
            bodyA=sim.robot, bodyB=sim.ground, physicsClientId=sim.client) if point[9] > 1e-6}
        return dict(fell=fell, touchdowns=controller.touchdowns, times=np.array(times),
                    com_errors=np.array(errors), final_pelvis=final.pelvis_position,
                    final_yaw=yaw_of(final.pelvis_rotation),
                    final_tilt=math.acos(min(1.0, final.pelvis_rotation[2, 2])),
                    fall_limits=(sim.fall_pelvis_height, sim.fall_tilt),
                    non_foot_contact=bool(touching - set(sim.foot_link_ids.values())))
    finally:
        sim.close()


def _assert_fallen(result):
    """
    Check that the fall reason names a limit the final pelvis state really crosses.

    A detector that fired on anything else (or never) fails: the reason and
    the state are checked against the limits independently.
    """
    height_limit, tilt_limit = result['fall_limits']
    reason = result['fell']
    assert isinstance(reason, str), reason
    if reason.startswith('pelvis height'):
        assert result['final_pelvis'][2] < height_limit
    elif reason.startswith('trunk tilt'):
        assert result['final_tilt'] > tilt_limit
    else:
        assert reason == 'a link other than the feet touched the ground', reason
        assert result['non_foot_contact']


@pytest.fixture(scope='module')
def four_steps():
    return generate_plan(0.75)


@pytest.fixture(scope='module')
def nominal(four_steps):
    return walk(four_steps)


def test_four_step_walk_completes(four_steps, nominal):
    assert len(four_steps.steps) == 4
    assert nominal['fell'] is None
    assert len(nominal['touchdowns']) == 4
    placement = [td.position_error for td in nominal['touchdowns']]
    assert max(placement) < 0.02
    mid, heading = four_steps.final_midpoint, four_steps.final_heading
    assert np.hypot(*(nominal['final_pelvis'][:2] - mid)) < 0.05
    assert abs(math.degrees(nominal['final_yaw'] - heading)) < 3.0
    assert nominal['com_errors'].max() < 0.03


def _window(result, start, length=1.0):
    times, errors = result['times'], result['com_errors']
    return errors[(times >= start) & (times < start + length)]


def test_push_recovered_with_feedback_and_not_without(four_steps, nominal):
    # 150 N for 0.1 s to the left at 1.2 s: single support on the right foot
    push = (1.2, 150.0, 0.1)
    with_feedback = walk(four_steps, push=push)
    assert with_feedback['fell'] is None
    assert len(with_feedback['touchdowns']) == 4
    after = _window(with_feedback, push[0])
    assert after.max() > 2.0 * _window(nominal, push[0]).max()     # the push is felt
    assert after[-1] < 0.6 * after.max()                             # and decays
    assert with_feedback['com_errors'][-1] < 0.005
    # K1 replaced by zero: the same push leaves a COM error at least twice as large
    without = walk(four_steps, feedback_gain_scale=0.0, push=push)
    assert _window(without, push[0]).max() >= 2.0 * after.max()


def test_poor_foot_tracking_needs_replanning(four_steps):
    replanned = walk(four_steps, foot_tracking_gain_scale=0.1, replan=True)
    assert replanned['fell'] is None
    assert len(replanned['touchdowns']) == 4
    assert np.mean([td.position_error for td in replanned['touchdowns']]) >= 0.05
    not_replanned = walk(four_steps, foot_tracking_gain_scale=0.1, replan=False)
    _assert_fallen(not_replanned)
    assert len(not_replanned['touchdowns']) < 4
    # why: the planned ZMP (the planned sole centre) is off the sole that actually landed.
    # Reference: the distance outside a rectangle in the sole's own frame, by hand.
    sole = SoleGeometry()
    outside = []
    for touchdown in not_replanned['touchdowns']:
        sensed = Footstep(touchdown.side, *touchdown.sensed)
        planned = touchdown.planned[:2]
        distance = distance_outside_polygon(planned[None], sensed.corners(sole))[0]
        c, s = math.cos(sensed.yaw), math.sin(sensed.yaw)
        dx, dy = planned - sensed.position[:2]
        along = max(abs(c * dx + s * dy) - sole.length / 2, 0.0)
        across = max(abs(-s * dx + c * dy) - sole.width / 2, 0.0)
        assert distance == pytest.approx(math.hypot(along, across), abs=1e-9)
        outside.append(distance)
    assert max(outside) > 0.01


def test_fall_detection_zero_torques():
    with Simulator() as sim:
        sim.reset_standing()
        assert sim.fall_reason() is None
        sim.set_torques(np.zeros(16))
        heights = []
        for _ in range(3000):
            sim.step()
            heights.append(sim.state().pelvis_position[2])
            if sim.fallen():
                break
        assert sim.time < 3.0
        # limp, the robot sinks: detected at the first step below the height limit
        # (a detector one step late or early, or on another cause, fails here)
        assert sim.fall_reason().startswith('pelvis height')
        assert heights[-1] < sim.fall_pelvis_height <= min(heights[:-1])


def test_standing_sensing_and_push_impulse():
    """
    Contact wrenches carry the weight, the COP is under the COM, a push moves the COM.

    The push against an independent reference, Newton's second law for the whole
    body: the change of momentum m * v_com (from the links' velocities) equals
    the push impulse plus the ground forces summed over every physics step (from
    the contact points) plus gravity, to 5e-3 N s of a 10 N s push. A push
    applied twice as long, at another force, or not at all breaks it by >= 5 N s.
    """
    plan = generate_plan(0.0)
    with Simulator() as sim:
        state = sim.reset_standing()
        lqr = ZmpLqr(WALK_COM_HEIGHT, np.eye(2), LQR_R * np.eye(2))
        reference = plan.zmp_reference(t0=0.0)
        sampler = PlanSampler(lqr.solve(reference.breaks, reference.coefs, _com_state(state)))
        controller = WalkingController(control_period=PHYSICS_STEPS_PER_TICK * sim.time_step)

        def run(duration, ground_forces=None):
            end = sim.time + duration
            while sim.time < end - 1e-9:
                sim.set_torques(controller.update(sim.state(), sampler(sim.time),
                                                  reference.schedule))
                for _ in range(PHYSICS_STEPS_PER_TICK):
                    sim.step()
                    if ground_forces is not None:     # the force of each physics step
                        contacts = sim.state().contacts
                        ground_forces.append(contacts['left'].force + contacts['right'].force)
            return sim.state()

        state = run(1.0)
        weight = sim.total_mass * 9.81
        total = state.contacts['left'].force + state.contacts['right'].force
        assert total[2] == pytest.approx(weight, rel=0.03)
        assert np.hypot(*total[:2]) < 0.02 * weight
        np.testing.assert_allclose(state.zmp(), state.com_position[:2], atol=0.01)
        for side in ('left', 'right'):
            assert abs(state.sole_positions[side][2]) < 0.003
            assert state.contacts[side].points >= 3
            assert state.contacts[side].normal_force == pytest.approx(weight / 2, rel=0.1)
        assert sim.total_mass == pytest.approx(174.05, abs=0.01)
        momentum_before = sim.total_mass * state.com_velocity
        ground = []
        push = np.array([0.0, 200.0, 0.0])
        sim.push(push, 0.05)
        state = run(0.05, ground)
        momentum_change = sim.total_mass * state.com_velocity - momentum_before
        duration = len(ground) * sim.time_step
        assert duration == pytest.approx(0.05)
        impulses = (push * 0.05 + np.sum(ground, axis=0) * sim.time_step
                    + np.array([0.0, 0.0, -GRAVITY * sim.total_mass * duration]))
        np.testing.assert_allclose(momentum_change, impulses, atol=5e-3)
        assert momentum_change[1] > 5.0          # the push dominates the ground's friction
        state = run(2.0)
        assert sim.fall_reason() is None
        assert abs(state.com_position[1]) < 0.01
        with pytest.raises(ValueError):
            sim.push([0.0, 1.0, 0.0], 0.0)
        with pytest.raises(ValueError):
            sim.set_torques(np.zeros(3))


#: ControllerGains before they were sized for the sensor delay (walking_controller docstring).
UNDELAYED_GAINS = dict(
    tilt_kd=200.0, yaw_kd=100.0, trunk_kd=np.array([30., 120., 120., 1.]),
    swing_kp=np.array([800., 1500., 1500., 1500., 300., 200.]),
    swing_kd=np.array([10., 25., 25., 20., 2., 1.5]))


def _stand_on_the_estimate(gains=None, duration=2.0):
    """Stand with jacobian_transpose on the default (delayed, noisy) sensors; COM speed rms."""
    from zmp_lqr_ros.robot.sensors import SensorParameters
    from zmp_lqr_ros.robot.sim_backend import PyBulletBackend
    from zmp_lqr_ros.robot.walking_controller import ControllerGains
    backend = PyBulletBackend(controller='jacobian_transpose',
                              sensor_parameters=SensorParameters(seed=1))
    try:
        assert backend.sensors.delay_samples == {'joint': 1, 'imu': 1, 'force_torque': 1}
        if gains is not None:
            backend.controller.gains = ControllerGains(**gains)
            backend.controller._set_gain_lists()
        speeds = []
        for tick in range(int(round(duration / backend.dt))):
            backend.step(tick * backend.dt, None, None)
            speeds.append(np.linalg.norm(backend.ground_truth().com_velocity))
            if backend.fall_reason():
                break
        return math.sqrt(np.mean(np.square(speeds))), backend.fall_reason()
    finally:
        backend.close()


def test_jacobian_transpose_stands_with_the_default_sensor_delays():
    """
    2 ms on the encoders, the IMU and the F/T: the gains sized for it stand still.

    The former gains, whose damping of the light pelvis and feet ignored the
    loop's lag, shake into a fall within 2 s on the same readings.
    """
    rms, fell = _stand_on_the_estimate()
    assert fell is None
    assert rms < 0.01, rms
    rms_old, fell_old = _stand_on_the_estimate(UNDELAYED_GAINS)
    assert fell_old is not None
    assert rms_old > 0.1, rms_old
