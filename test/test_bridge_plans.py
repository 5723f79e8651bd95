"""The bridge's incoming plans and its loop's timing decisions, without ROS."""

import math
from types import SimpleNamespace

import numpy as np
import pytest

from zmp_lqr_ros.bridge_parameters import backend_arguments, PARAMETERS
from zmp_lqr_ros.bridge_plans import footstep_schedule, lifted_feet_refusal, PlanInbox
from zmp_lqr_ros.bridge_statistics import ReplanStatistics
from zmp_lqr_ros.bridge_timing import Lockstep, Push, RealTimePace
from zmp_lqr_ros.contact_detection import ContactDetector
from zmp_lqr_ros.contact_schedule import StepTiming

NS = 1_000_000_000


def _plan(stamp_s, t_final=None):
    return SimpleNamespace(stamp_ns=int(stamp_s * NS), t_final=t_final)


def _steps(t0_ns=0, touchdown_ns=None):
    poses = np.array([[0.3, 0.13, 0.0, 0.0], [0.6, -0.13, 0.0, 0.0]])
    return SimpleNamespace(t0_ns=t0_ns, sides=['left', 'right'], poses=poses,
                           touchdown_ns=touchdown_ns or [0, 0])


def test_a_plan_is_a_reference_and_gains_of_one_stamp():
    inbox = PlanInbox()
    ref_a, gains_b, gains_a = {'stamp_ns': 5}, {'stamp_ns': 6}, {'stamp_ns': 5}
    assert inbox.add_reference(ref_a) is None
    assert inbox.add_gains(gains_b) is None          # another stamp: waits
    assert inbox.add_gains(gains_a) == (ref_a, gains_a)
    assert inbox.add_gains(gains_a) is None          # the pair was used up


def test_an_older_plan_is_refused_and_a_new_one_taken_once():
    inbox = PlanInbox()
    first, newer, older = _plan(2.0), _plan(3.0), _plan(2.5)
    assert inbox.accept(first) is None and inbox.take_plan() is first
    assert inbox.take_plan() is None                 # taken already
    assert inbox.accept(newer) is None
    assert inbox.accept(older) is newer              # the newer stays in force
    assert (inbox.received, inbox.stale, inbox.plan) == (2, 1, newer)
    assert inbox.answered(int(3.0 * NS)) and inbox.answered(int(3.0 * NS) + 1)
    assert not inbox.answered(int(3.0 * NS) + 2)     # stamped before the contact change
    assert inbox.take_plan() is newer and not inbox.answered(0)


def test_a_footstep_list_starts_at_its_stamp_or_at_its_first_plan():
    inbox = PlanInbox()
    unstamped = _steps()
    inbox.add_steps(unstamped, 10 * NS)
    assert inbox.take_steps(_plan(8.9)) is None      # the plan is older than the list
    assert inbox.steps is unstamped
    assert inbox.take_steps(_plan(9.0)) == (unstamped, 9 * NS)   # within 1 s before it
    assert inbox.steps is None and inbox.take_steps(_plan(9.0)) is None
    stamped = _steps(t0_ns=12 * NS)
    inbox.add_steps(stamped, 10 * NS)
    assert inbox.take_steps(_plan(1.0)) == (stamped, 12 * NS)


def test_a_footstep_list_is_refused_while_walking_with_a_foot_lifted():
    contacts = {side: ContactDetector() for side in ('left', 'right')}
    for side, force in (('left', 10.0), ('right', 800.0)):
        contacts[side].update(force, 0.0)
    walking = _plan(1.0, t_final=9.0)
    assert 'left foot is off the ground' in lifted_feet_refusal(contacts, walking, 5.0)
    assert lifted_feet_refusal(contacts, walking, 9.0) is None    # the plan has ended
    assert lifted_feet_refusal(contacts, None, 5.0) is None       # no plan yet
    contacts['left'].reset()                                      # not sensed yet: not lifted
    assert lifted_feet_refusal(contacts, walking, 5.0) is None


def test_the_schedule_starts_from_the_sensed_soles_with_the_default_timing():
    yaw = math.radians(30.0)
    rotation = np.array([[math.cos(yaw), -math.sin(yaw), 0.0],
                         [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    sensing = SimpleNamespace(
        sole_positions={'left': np.array([0.01, 0.14, 0.0]),
                        'right': np.array([0.02, -0.12, 0.0])},
        sole_rotations={'left': rotation, 'right': np.eye(3)})
    timing = StepTiming(single_support=0.8, double_support=0.4, initial_shift=1.0,
                        final_settle=1.0)
    schedule = footstep_schedule(_steps(), 2 * NS, sensing, timing).schedule
    left = schedule.initial_left
    assert (left.x, left.y) == (0.01, 0.14) and math.isclose(left.yaw, yaw)
    assert schedule.t_start == 2.0
    # shift 1.0, then per step 0.8 single + 0.4 double support, then the 1.0 settle
    assert np.allclose(schedule.touchdown_times, [3.8, 5.0])
    assert math.isclose(schedule.t_final, 2.0 + 1.0 + 2 * 1.2 + 1.0)
    stamped = footstep_schedule(_steps(touchdown_ns=[int(4.0 * NS), int(6.0 * NS)]), 2 * NS,
                                sensing, timing).schedule
    assert np.allclose(stamped.touchdown_times, [4.0, 6.0])


def test_lockstep_ends_at_the_replan_or_the_timeout():
    wall = [100.0]
    statistics = ReplanStatistics()
    lockstep = Lockstep(statistics, wall_clock=lambda: wall[0])
    lockstep.start(7 * NS)
    assert lockstep.waiting and lockstep.contact_ns == 7 * NS
    wall[0] = 100.2
    assert not lockstep.done(False, timeout=0.5) and lockstep.waiting
    wall[0] = 100.3
    assert lockstep.done(True, timeout=0.5) and not lockstep.waiting
    assert statistics.wait_wall_ms == pytest.approx([300.0])
    lockstep.start(8 * NS)
    wall[0] = 100.81
    assert lockstep.done(False, timeout=0.5) and statistics.wait_timeouts == 1
    lockstep.start(9 * NS)
    lockstep.cancel()
    assert not lockstep.waiting and len(statistics.wait_wall_ms) == 1


def test_the_pace_sleeps_what_the_simulation_is_ahead_of_real_time():
    wall = [50.0]
    pace = RealTimePace(0, wall_clock=lambda: wall[0])
    wall[0] = 50.002
    assert pace.sleep_s(10_000_000, 1.0, step=10) == pytest.approx(0.008)
    assert pace.sleep_s(10_000_000, 0.5, step=20) == pytest.approx(0.018)
    assert pace.sleep_s(10_000_000, 1.0, step=11) == 0.0      # checked every 10 steps
    assert pace.sleep_s(2_300_000, 1.0, step=30) == 0.0       # 0.3 ms ahead: not worth it
    wall[0] = 50.003
    assert pace.sleep_s(100_000_000, 0.0, step=40) == 0.0     # unlimited: restarts the pace
    wall[0] = 50.004
    assert pace.sleep_s(110_000_000, 1.0, step=50) == pytest.approx(0.009)


def test_the_push_starts_once_at_its_time_after_the_plan_start():
    push = Push()
    assert not push.due(5.0, None, 1.0, 150.0, 0.1)           # no schedule yet
    assert not push.due(2.9, 2.0, 1.0, 150.0, 0.1)
    assert push.due(3.0, 2.0, 1.0, 150.0, 0.1) and push.start == 3.0
    assert not push.due(3.1, 2.0, 1.0, 150.0, 0.1)            # once
    for no_push in ((-1.0, 150.0, 0.1), (1.0, 0.0, 0.1), (1.0, 150.0, 0.0)):
        assert not Push().due(9.0, 2.0, *no_push)


def test_backend_arguments_in_si_units():
    values = {name: row[0] for name, row in PARAMETERS.items()}
    values.update(fall_tilt_deg=90.0, control_rate=400)
    arguments = backend_arguments(values.__getitem__)
    assert math.isclose(arguments['fall_tilt'], math.pi / 2)
    assert math.isclose(arguments['control_period'], 0.0025)
    assert arguments['rate'] == 1000 and arguments['sensor_parameters'].seed == 0
    with pytest.raises(ValueError, match='sensing must be one of'):
        backend_arguments(dict(values, sensing='perfect').__getitem__)
