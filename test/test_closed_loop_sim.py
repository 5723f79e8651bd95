"""
Pure-Python closed loop (no ROS): Simulator + WalkingController + ZMP-LQR plan.

The plan is sampled the way the ROS bridge samples the published messages (a
table of COM reference and gains, interpolated at each control tick), and
the replanning variant rebuilds the ZMP reference and s2 from the sensed
feet at every touchdown, as the planner node does.
"""

import math

import numpy as np
import pytest

from zmp_lqr_ros.footstep_plans import generate_plan
from zmp_lqr_ros.footsteps import (
    build_zmp_reference, distance_outside_polygon, Footstep, SoleGeometry)
from zmp_lqr_ros.lqr import ZmpLqr
from zmp_lqr_ros.robot.leg_ik import yaw_of
from zmp_lqr_ros.robot.model import WALK_COM_HEIGHT
from zmp_lqr_ros.robot.simulator import Simulator
from zmp_lqr_ros.robot.walking_controller import PlanSampler, WalkingController

pytestmark = pytest.mark.sim

PHYSICS_STEPS_PER_TICK = 2      # 500 Hz control on 1 kHz physics
LQR_R = 1e-3                    # see /work/notes/walking_defaults.md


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
        return dict(fell=fell, touchdowns=controller.touchdowns, times=np.array(times),
                    com_errors=np.array(errors), final_pelvis=final.pelvis_position,
                    final_yaw=yaw_of(final.pelvis_rotation))
    finally:
        sim.close()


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
    assert not_replanned['fell'] is not None
    # why: the planned ZMP (the planned sole centre) is off the sole that actually landed
    outside = []
    for touchdown in not_replanned['touchdowns']:
        sensed = Footstep(touchdown.side, *touchdown.sensed)
        planned = touchdown.planned[:2][None]
        outside.append(distance_outside_polygon(planned, sensed.corners(SoleGeometry()))[0])
    assert max(outside) > 0.0


def test_fall_detection_zero_torques():
    with Simulator() as sim:
        sim.reset_standing()
        assert sim.fall_reason() is None
        sim.set_torques(np.zeros(16))
        for _ in range(3000):
            sim.step()
            if sim.fallen():
                break
        assert sim.fallen()
        assert sim.time < 3.0
        assert sim.fall_reason()


def test_standing_sensing_and_push_impulse():
    """Contact wrenches carry the weight, the COP is under the COM, a push moves the COM."""
    plan = generate_plan(0.0)
    with Simulator() as sim:
        state = sim.reset_standing()
        lqr = ZmpLqr(WALK_COM_HEIGHT, np.eye(2), LQR_R * np.eye(2))
        reference = plan.zmp_reference(t0=0.0)
        sampler = PlanSampler(lqr.solve(reference.breaks, reference.coefs, _com_state(state)))
        controller = WalkingController(control_period=PHYSICS_STEPS_PER_TICK * sim.time_step)

        def run(duration):
            end = sim.time + duration
            while sim.time < end - 1e-9:
                sim.set_torques(controller.update(sim.state(), sampler(sim.time),
                                                  reference.schedule))
                sim.step(PHYSICS_STEPS_PER_TICK)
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
        before = state.com_velocity[1]
        sim.push([0.0, 200.0, 0.0], 0.05)
        state = run(0.05)
        # impulse 10 N s on 174 kg (the feet's friction also acts, so allow a margin)
        assert state.com_velocity[1] - before == pytest.approx(10.0 / sim.total_mass, rel=0.5)
        state = run(2.0)
        assert sim.fall_reason() is None
        assert abs(state.com_position[1]) < 0.01
        with pytest.raises(ValueError):
            sim.push([0.0, 1.0, 0.0], 0.0)
        with pytest.raises(ValueError):
            sim.set_torques(np.zeros(3))
