"""The planner's pure logic: contact detection and the walking session."""

import numpy as np
import pytest

from zmp_lqr_ros.contact_detection import (ContactDetector, MIN_CONTACT_DEBOUNCE,
                                           MIN_CONTACT_HYSTERESIS)
from zmp_lqr_ros.contact_schedule import Footstep, StepTiming
from zmp_lqr_ros.footsteps import build_zmp_reference
from zmp_lqr_ros.lqr import ZmpLqr
from zmp_lqr_ros.plan_files import load_plan
from zmp_lqr_ros.planner_status import first_pose_report
from zmp_lqr_ros.polynomials import segment_derivatives
from zmp_lqr_ros.replanning import PlanLimits, WalkingSession
from zmp_lqr_ros.resources import config_path
from zmp_lqr_ros.sensed_state import DEFAULT_PLACEMENT_TOLERANCE, SENSED_FEET_CAUSE
from zmp_lqr_ros.trajectory_samples import sample_grid

Q = np.array([[1.0, 0.1], [0.1, 1.5]])
R = np.array([[0.1, 0.0], [0.0, 0.2]])


@pytest.fixture(scope='module')
def paper():
    return load_plan(config_path('paper_walk.yaml'))


def _session(plan, **kw):
    kw.setdefault('com_height', 0.9)
    s = WalkingSession(Q=Q, R=R, timing=plan.timing, **kw)
    for foot in (plan.initial_left, plan.initial_right):
        s.update_foot_pose(foot.side, foot.x, foot.y, 0.02, foot.yaw)
    s.contact_changed('left', True, -1.0)
    s.contact_changed('right', True, -1.0)
    return s


# ------------------------------------------------------------- ContactDetector

def test_detector_first_sample_sets_state_without_event():
    d = ContactDetector(threshold=50.0, hysteresis=20.0, debounce=0.01)
    assert d.update(300.0, 0.0) is None
    assert d.in_contact is True


def test_detector_commits_after_debounce_with_crossing_time():
    d = ContactDetector(50.0, 20.0, 0.01)
    d.update(0.0, 0.0)
    assert d.update(80.0, 1.000) is None
    assert d.update(80.0, 1.005) is None
    assert d.update(80.0, 1.011) == (True, 1.000)
    assert d.update(35.0, 1.02) is None  # inside the hysteresis band: still in contact
    assert d.update(29.0, 1.03) is None
    assert d.update(29.0, 1.041) == (False, 1.03)


def test_detector_chatter_causes_no_event():
    d = ContactDetector(50.0, 20.0, 0.01)
    d.update(0.0, 0.0)
    events = 0
    t = 0.0
    for i in range(2000):  # force flickering across both thresholds at 1 kHz
        t += 0.001
        events += d.update(100.0 if i % 2 else 0.0, t) is not None
    assert events == 0
    for i in range(2000):  # and within the hysteresis band, once in contact
        t += 0.001
        events += d.update(100.0, t) is not None
    assert d.in_contact
    for i in range(2000):
        t += 0.001
        events += d.update(31.0 if i % 2 else 60.0, t) is not None
    assert events == 1  # only the initial touchdown


def test_detector_validation():
    with pytest.raises(ValueError, match='threshold'):
        ContactDetector(-1.0)
    with pytest.raises(ValueError, match='hysteresis'):
        ContactDetector(50.0, 60.0)
    with pytest.raises(ValueError, match='debounce'):
        ContactDetector(50.0, 10.0, -0.1)
    with pytest.raises(ValueError, match='normal force'):
        ContactDetector().update(float('nan'), 0.0)


@pytest.mark.parametrize('hysteresis, debounce, match', [
    (0.0, 0.01, 'hysteresis'), (MIN_CONTACT_HYSTERESIS / 2, 0.01, 'hysteresis'),
    (20.0, 0.0, 'debounce'), (20.0, MIN_CONTACT_DEBOUNCE / 2, 'debounce')])
def test_detector_requires_positive_minimums(hysteresis, debounce, match):
    with pytest.raises(ValueError, match=match):
        ContactDetector(50.0, hysteresis, debounce)
    d = ContactDetector(50.0, MIN_CONTACT_HYSTERESIS, MIN_CONTACT_DEBOUNCE)  # the minimums
    d.update(100.0, 0.0)
    assert d.update(0.0, 0.0) is None                            # not held yet
    assert d.update(0.0, 2 * MIN_CONTACT_DEBOUNCE) == (False, 0.0)


def test_detector_commits_at_most_one_change_per_debounce():
    """A force flipping every sample at 10 kHz: no change ever holds, none commits."""
    d = ContactDetector(50.0, 20.0, MIN_CONTACT_DEBOUNCE)
    d.update(800.0, 0.0)
    events = [d.update(0.0 if i % 2 else 800.0, i * 1e-4) for i in range(1, 10001)]
    assert events.count(None) == 10000 and d.in_contact is True


# ------------------------------------------------------------------ grid

def test_sample_grid_hits_every_break_and_spacing():
    breaks = np.array([0.0, 0.13, 1.0, 1.05, 3.0])
    off, seg = sample_grid(breaks, 0.05)
    t = off * 1e-9
    assert np.all(np.diff(t) <= 0.05 + 1e-9)
    for b in breaks:
        assert np.min(np.abs(t - b)) < 1e-9
    assert seg[-1] == 3 and seg[0] == 0
    with pytest.raises(ValueError, match='sample_period'):
        sample_grid(breaks, 0.0)


def test_sample_grid_adds_left_limits_where_derivatives_jump():
    breaks = np.array([0.0, 1.0, 2.0])
    kink = np.array([[[0.0, 0.0], [1.0, 0.0]], [[1.0, 0.0], [-1.0, 0.0]]])
    off, seg = sample_grid(breaks, 0.5, kink)
    assert list(off) == [0, 500_000_000, 999_999_000, 1_000_000_000, 1_500_000_000,
                         2_000_000_000]
    assert list(seg) == [0, 0, 0, 1, 1, 1]
    smooth = np.array([[[0.0, 0.0], [1.0, 0.0]], [[1.0, 0.0], [1.0, 0.0]]])
    off, _ = sample_grid(breaks, 0.5, smooth)
    assert off.size == 5
    off, seg = sample_grid(breaks, 0.5, left_limits=True)  # at every interior break
    assert off.size == 6 and list(seg) == [0, 0, 0, 1, 1, 1]
    p, v, a = segment_derivatives(kink, np.array([0, 1]), np.array([0.5, 0.5]), 2)
    np.testing.assert_allclose(p[:, 0], [0.5, 0.5])
    np.testing.assert_allclose(v[:, 0], [1.0, -1.0])


# --------------------------------------------------------------- session

def test_new_plan_matches_the_core_exactly(paper):
    s = _session(paper)
    s.update_com_state([0.01, 0.02, 0.0, 0.05])
    r = s.set_plan(paper.steps, t0=0.5, now=0.7)
    ref = build_zmp_reference(paper.initial_left, paper.initial_right, paper.steps,
                              paper.timing, t0=0.5).truncated(0.7)
    plan = ZmpLqr(0.9, Q, R).solve(ref.breaks, ref.coefs, [0.01, 0.02, 0.0, 0.05])
    np.testing.assert_allclose(r.reference.breaks, ref.breaks, atol=1e-12)
    t = r.samples.times
    np.testing.assert_allclose(r.samples.com, plan.com(t), atol=1e-12)
    np.testing.assert_allclose(r.samples.com_velocity, plan.com_velocity(t), atol=1e-12)
    np.testing.assert_allclose(r.samples.com_acceleration, plan.com_acceleration(t), atol=1e-10)
    np.testing.assert_allclose(r.samples.k2, plan.k2(t), atol=1e-10)
    np.testing.assert_allclose(r.samples.s2, plan.s2(t), atol=1e-10)
    np.testing.assert_allclose(r.samples.gains[:, 14:30], np.tile(s.lqr.S1.ravel(), (t.size, 1)))
    assert r.samples.com_z == pytest.approx(0.92)
    assert r.x0_source == 'com_state'
    assert r.steps_taken == 0 and r.steps_remaining == 16


def test_sampled_plan_matches_the_public_methods(paper):
    s = _session(paper)
    r = s.set_plan(paper.steps, 0.0, 3.0)
    t = r.samples.times
    fast = r.plan.evaluate(t)
    slow = (r.plan.com(t), r.plan.com_velocity(t), r.plan.com_acceleration(t),
            r.plan.s2(t), r.plan.k2(t))
    for a, b in zip((fast.com, fast.com_velocity, fast.com_acceleration, fast.s2, fast.k2),
                    slow):
        np.testing.assert_allclose(a, b, atol=1e-10)


@pytest.mark.parametrize('interpolation', ['linear', 'cubic'])
@pytest.mark.parametrize('input_weight', [0.1, 1e-9])   # fast path / reference path
def test_lift_off_restart_equals_a_fresh_solve(paper, interpolation, input_weight):
    """A replan on an unchanged reference restarts the last solve; a fresh solve agrees."""
    s = WalkingSession(com_height=0.9, Q=Q, R=input_weight * np.eye(2), timing=paper.timing,
                       interpolation=interpolation, sample_period=0.2)
    assert s.lqr.fast_path_available == (input_weight == 0.1)
    for foot in (paper.initial_left, paper.initial_right):
        s.update_foot_pose(foot.side, foot.x, foot.y, 0.02, foot.yaw)
    s.contact_changed('left', True, -1.0)
    s.contact_changed('right', True, -1.0)
    solved = s.set_plan(paper.steps, 0.5, 0.5)
    liftoff = solved.full_reference.schedule.liftoff_times[0]
    s.update_com_state([0.01, 0.05, 0.02, 0.1])
    s.contact_changed(paper.steps[0].side, False, liftoff)
    first = s.replan(liftoff + 0.01, 'lift-off')
    s.update_com_state([0.03, 0.09, 0.05, -0.1])
    second = s.replan(liftoff + 0.137, 'lift-off again')   # the same reference: a restart
    assert solved._plan is not None and first._plan is None and second._plan is None
    assert second.full_reference is first.full_reference is solved.full_reference
    samples = second.samples
    t = samples.times
    assert samples.offsets_ns[0] == 0 and t[0] == pytest.approx(liftoff + 0.137)
    ref = build_zmp_reference(paper.initial_left, paper.initial_right, paper.steps,
                              paper.timing, t0=0.5, interpolation=interpolation
                              ).truncated(second.start)
    fresh = ZmpLqr(0.9, Q, input_weight * np.eye(2)).solve(ref.breaks, ref.coefs,
                                                           [0.03, 0.09, 0.05, -0.1])
    exact = fresh.evaluate(t)
    np.testing.assert_allclose(samples.com, exact.com, atol=1e-10)
    np.testing.assert_allclose(samples.com_velocity, exact.com_velocity, atol=1e-10)
    np.testing.assert_allclose(samples.com_acceleration, exact.com_acceleration, atol=1e-8)
    np.testing.assert_allclose(samples.s2, exact.s2, atol=1e-8)
    np.testing.assert_allclose(samples.k2, exact.k2, atol=1e-8)
    np.testing.assert_allclose(samples.gains[:, 0:2], exact.k2, atol=1e-8)
    np.testing.assert_allclose(samples.zmp, exact.zmp, atol=1e-12)
    # derivatives jump at breaks, where a point may take either side: compare between them
    between = np.abs(t[:, None] - ref.breaks[None, :]).min(axis=1) > 1e-7
    np.testing.assert_allclose(samples.zmp_velocity[between], fresh.zmp(t[between], 1),
                               atol=1e-10)
    np.testing.assert_allclose(samples.zmp_acceleration[between], fresh.zmp(t[between], 2),
                               atol=1e-8)
    np.testing.assert_allclose(samples.com[0], [0.03, 0.09], atol=1e-12)
    # the grid: the solved plan's points after the new start
    old = solved.samples
    later = old.start_ns + old.offsets_ns[old.start_ns + old.offsets_ns > samples.start_ns]
    np.testing.assert_array_equal(samples.start_ns + samples.offsets_ns[1:], later)
    # the plan built on first use is that same solve
    np.testing.assert_allclose(second.plan.com(t), exact.com, atol=1e-12)
    np.testing.assert_allclose(second.reference.breaks, ref.breaks, atol=0.0)
    # a moved foot (a touchdown) is a new reference: solved again
    s.update_foot_pose(paper.steps[0].side, paper.steps[0].x + 0.01, paper.steps[0].y, 0.02,
                       paper.steps[0].yaw)
    s.contact_changed(paper.steps[0].side, True, liftoff + 0.5)
    third = s.replan(liftoff + 0.6, 'touchdown')
    assert third._plan is not None and third.full_reference is not solved.full_reference


def test_initial_state_and_feet_defaults():
    s = WalkingSession(com_height=0.9)
    steps = [Footstep('left', 0.25, 0.13), Footstep('right', 0.5, -0.13)]
    r = s.set_plan(steps, 0.0, 0.0)
    assert r.x0_source == 'feet midpoint at rest'
    np.testing.assert_allclose(r.x0, [0.0, 0.0, 0.0, 0.0])
    assert s.initial_feet['left'] == Footstep('left', 0.0, 0.13)
    r2 = s.replan(1.5, 'test')
    assert r2.x0_source == 'previous plan'
    np.testing.assert_allclose(r2.x0, r.plan.com_state(1.5), atol=1e-12)


def test_replan_never_resolves_s1_but_parameter_change_does(paper):
    s = _session(paper)
    lqr = s.lqr
    s.set_plan(paper.steps, 0.0, 0.0)
    for now in (1.0, 2.0, 3.0):
        s.replan(now)
    assert s.lqr is lqr and s.lqr_builds == 1
    assert s.configure_lqr(0.9, Q, R) is False
    assert s.configure_lqr(1.0, Q, R) is True
    assert s.lqr is not lqr and s.lqr.com_height == 1.0
    with pytest.raises(ValueError):
        s.configure_lqr(1.0, -np.eye(2), R)
    assert s.lqr.com_height == 1.0  # unchanged by the invalid request


def test_replans_reuse_the_cached_grid_and_match_a_fresh_session(paper):
    s = _session(paper)
    s.set_plan(paper.steps, 0.0, 0.0)
    s.update_com_state([0.3, 0.01, 0.2, 0.0])
    cached = s.replan(3.3)
    fresh = _session(paper)
    fresh.update_com_state([0.3, 0.01, 0.2, 0.0])
    direct = fresh.set_plan(paper.steps, 0.0, 3.3)
    np.testing.assert_array_equal(cached.samples.offsets_ns, direct.samples.offsets_ns)
    np.testing.assert_allclose(cached.samples.zmp, direct.samples.zmp, atol=1e-12)
    np.testing.assert_allclose(cached.samples.com, direct.samples.com, atol=1e-12)
    np.testing.assert_allclose(cached.samples.zmp, cached.plan.zmp(cached.samples.times),
                               atol=1e-9)


def test_steps_taken_drop_out(paper):
    """
    Steps whose planned touchdown has passed drop out, counted from the schedule.

    (The former check, a non-increasing list, also passed when no step ever dropped.)
    """
    s = _session(paper)
    s.set_plan(paper.steps, 0.0, 0.0)
    touchdowns = np.array(_touchdown_phase(paper, 0)[2].schedule.touchdown_times)
    times = (0.5, 2.0, 5.0, 10.0)
    remaining = [s.replan(now).steps_remaining for now in times]
    expected = [16 - int(np.sum(touchdowns <= now)) for now in times]
    assert remaining == expected == [16, 15, 13, 9]  # touchdowns at 1.8 + 1.2 k s
    for now in times:  # and the reference keeps only their segments: 2 per step + settle
        assert s.replan(now).reference.segment_count in (
            2 * s.last.steps_remaining + 1, 2 * s.last.steps_remaining + 2)
    r = s.replan(10.0)
    assert r.reference.breaks[0] == pytest.approx(10.0)
    assert r.samples.times[0] == pytest.approx(10.0)


def _touchdown_phase(plan, index):
    ref = build_zmp_reference(plan.initial_left, plan.initial_right, plan.steps, plan.timing)
    return ref.schedule.liftoff_times[index], ref.schedule.touchdown_times[index], ref


def test_touchdown_away_from_the_plan_moves_the_zmp_onto_the_sensed_foot(paper):
    s = _session(paper)
    s.set_plan(paper.steps, 0.0, 0.0)
    liftoff, touchdown, ref = _touchdown_phase(paper, 0)
    step = paper.steps[0]
    s.contact_changed(step.side, False, liftoff + 0.01)
    s.replan(liftoff + 0.01)
    sensed = (step.x + 0.04, step.y - 0.03, 0.0, step.yaw + 0.05)
    s.update_foot_pose(step.side, *sensed)
    assert s.contact_changed(step.side, True, touchdown - 0.05)  # early touchdown
    r = s.replan(touchdown - 0.05, 'touchdown')
    assert s.steps[0] == Footstep(step.side, sensed[0], sensed[1], sensed[3])
    assert s.sensed_touchdowns and s.sensed_touchdowns[-1][0] == step.side
    # during step 1's single support the stance foot is step 0's foot: the sensed one
    l1, t1 = ref.schedule.liftoff_times[1], ref.schedule.touchdown_times[1]
    zmp = r.plan.zmp(np.linspace(l1, t1, 5))
    np.testing.assert_allclose(zmp, np.tile(sensed[:2], (5, 1)), atol=1e-12)
    planned = s.replan(touchdown + 0.1)
    np.testing.assert_allclose(planned.plan.zmp(l1 + 0.1), sensed[:2], atol=1e-12)


@pytest.mark.parametrize('flicker', [(-0.05, -0.02), (0.01, 0.05)],
                         ids=['before_liftoff', 'early_in_the_swing'])
def test_contact_flicker_of_the_swing_foot_does_not_take_the_step(paper, flicker):
    """
    The force of a foot unloading for its lift-off flickers across the threshold.

    Seen as a lift-off and a touchdown before (or just after) its planned lift-off,
    that used to count as step 0 taken where the foot still stood: the plan then put
    the step's foothold at the foot's start for the whole swing (the 4-step walk
    fell, or switched plans with a 2.5 m/s^2 jump in u, when this happened).
    """
    s = _session(paper)
    s.set_plan(paper.steps, 0.0, 0.0)
    liftoff, touchdown, ref = _touchdown_phase(paper, 0)
    step = paper.steps[0]
    start = paper.initial_left if step.side == 'left' else paper.initial_right
    lifted, landed = liftoff + flicker[0], liftoff + flicker[1]
    s.contact_changed(step.side, False, lifted)
    s.replan(lifted)
    assert s.contact_changed(step.side, True, landed)
    r = s.replan(landed, 'touchdown')
    assert r.steps_taken == 0
    assert s.steps[0] == step
    # the next double support still shifts the ZMP onto the planned foothold
    l1, t1 = ref.schedule.liftoff_times[1], ref.schedule.touchdown_times[1]
    np.testing.assert_allclose(r.plan.zmp(0.5 * (l1 + t1)), step.position, atol=1e-12)
    assert np.linalg.norm(step.position - start.position) > 0.1
    # the real lift-off and a touchdown past half the swing take it
    s.contact_changed(step.side, False, max(landed, liftoff) + 0.01)
    s.update_foot_pose(step.side, step.x + 0.01, step.y, 0.0, step.yaw)
    s.contact_changed(step.side, True, 0.5 * (liftoff + touchdown) + 0.01)
    r = s.replan(0.5 * (liftoff + touchdown) + 0.01, 'touchdown')
    assert r.steps_taken == 1 and s.steps[0].x == pytest.approx(step.x + 0.01)


def test_late_touchdown_and_missed_events_still_use_the_sensed_foot(paper):
    s = _session(paper)
    s.set_plan(paper.steps, 0.0, 0.0)
    ref = build_zmp_reference(paper.initial_left, paper.initial_right, paper.steps,
                              paper.timing)
    td = ref.schedule.touchdown_times
    # steps 0 and 1 happen without any contact event reaching the session
    step = paper.steps[2]
    s.contact_changed(step.side, False, ref.schedule.liftoff_times[2] + 0.01)
    sensed = (step.x - 0.03, step.y + 0.02, 0.0, step.yaw)
    s.update_foot_pose(step.side, *sensed)
    s.contact_changed(step.side, True, td[2] + 0.1)  # late touchdown
    r = s.replan(td[2] + 0.1)
    assert r.steps_taken == 3
    assert s.steps[2] == Footstep(step.side, sensed[0], sensed[1], sensed[3])
    np.testing.assert_allclose(r.plan.zmp(0.5 * (ref.schedule.liftoff_times[3] + td[3])),
                               sensed[:2], atol=1e-12)
    # an early touchdown of step 4 after missing step 3's events
    step4 = paper.steps[4]
    s.contact_changed(step4.side, False, ref.schedule.liftoff_times[4] + 0.01)
    s.update_foot_pose(step4.side, step4.x + 0.02, step4.y, 0.0, step4.yaw)
    s.contact_changed(step4.side, True, td[4] - 0.1)
    r = s.replan(td[4] - 0.1)
    assert r.steps_taken == 5
    assert s.steps[4].x == pytest.approx(step4.x + 0.02) and s.steps[2].x == sensed[0]
    assert [e[0] for e in s.sensed_touchdowns] == [step.side, step4.side]


def test_stance_foot_slip_replaces_its_initial_placement(paper):
    s = _session(paper)
    s.set_plan(paper.steps, 0.0, 0.0)
    stance = 'right' if paper.steps[0].side == 'left' else 'left'
    s.update_foot_pose(stance, 0.03, -0.15 if stance == 'right' else 0.15, 0.0, 0.0)
    r = s.replan(0.5)
    liftoff, touchdown, _ = _touchdown_phase(paper, 0)
    np.testing.assert_allclose(r.plan.zmp(0.5 * (liftoff + touchdown)),
                               s.sensed[stance][:2], atol=1e-12)


def test_touchdown_of_the_wrong_foot_does_not_complete_a_step(paper):
    s = _session(paper)
    s.set_plan(paper.steps, 0.0, 0.0)
    other = 'right' if paper.steps[0].side == 'left' else 'left'
    s.contact_changed(other, False, 1.1)
    s.contact_changed(other, True, 1.2)
    assert s.steps_taken(1.25) == 0


def test_a_new_plan_in_single_support_is_rejected_and_the_last_plan_stays(paper):
    s = _session(paper)
    good = s.set_plan(paper.steps, 0.0, 0.0)
    swing = paper.steps[0].side
    s.contact_changed(swing, False, 2.0)
    with pytest.raises(ValueError, match='%s foot is off the ground' % swing):
        s.set_plan(paper.steps[2:], 2.1, 2.1)
    assert s.last is good and len(s.steps) == 16
    s.contact_changed(swing, True, 2.8)          # both feet down again: accepted
    assert len(s.set_plan(paper.steps[2:], 2.9, 2.9).plan.breaks) > 2 and len(s.steps) == 14
    fresh = _session(paper)                       # no plan yet: a lifted foot does not matter
    fresh.contact_changed(swing, False, 0.5)
    assert len(fresh.set_plan(paper.steps, 1.0, 1.0).plan.breaks) > 2


@pytest.mark.parametrize('steps, match', [
    ([], 'empty'),
    ([Footstep('left', 0.25, 0.13)] * 300, 'max_steps'),
    ([Footstep('left', 3.0, 0.13)], 'max_step_length'),
])
def test_invalid_plans_raise_and_keep_the_last_plan(paper, steps, match):
    s = _session(paper)
    good = s.set_plan(paper.steps, 0.0, 0.0)
    with pytest.raises(ValueError, match=match):
        s.set_plan(steps, 0.0, 0.5)
    assert s.last is good and len(s.steps) == 16


def test_more_invalid_inputs(paper):
    s = _session(paper)
    good = s.set_plan(paper.steps, 0.0, 0.0)
    with pytest.raises(ValueError, match='ended'):
        s.set_plan(paper.steps, 0.0, 1000.0)
    with pytest.raises(ValueError, match='touchdown'):
        s.set_plan(paper.steps[:2], 0.0, 0.0, touchdown_times=[0.5, None])
    with pytest.raises(ValueError, match='entries'):
        s.set_plan(paper.steps[:2], 0.0, 0.0, touchdown_times=[None])
    with pytest.raises(ValueError, match='finite'):
        s.update_foot_pose('left', np.nan, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match='NaN'):
        s.update_com_state([0.0, np.inf, 0.0, 0.0])
    with pytest.raises(ValueError, match='side'):
        s.update_foot_pose('middle', 0.0, 0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match='interpolation'):
        s.set_interpolation('quadratic')
    with pytest.raises(ValueError, match='ended'):
        s.replan(1000.0)
    with pytest.raises(ValueError, match='max_steps'):
        PlanLimits(max_steps=0)
    assert s.last is good


def test_explicit_touchdown_times_are_used(paper):
    s = _session(paper)
    times = [None] * 16
    times[0] = 2.5  # a long first single support (default would be 1.8)
    r = s.set_plan(paper.steps, 0.0, 0.0, touchdown_times=times)
    assert r.reference.schedule.touchdown_times[0] == pytest.approx(2.5)
    assert s.steps_taken(2.4) == 0 and s.steps_taken(2.6) == 1


def test_cubic_interpolation_and_timing():
    s = WalkingSession(com_height=0.9, interpolation='cubic',
                       timing=StepTiming(single_support=0.6, double_support=0.2))
    r = s.set_plan([Footstep('left', 0.2, 0.13)], 0.0, 0.0)
    assert r.reference.degree == 3
    assert r.reference.t_final == pytest.approx(1.0 + 0.6 + 0.2 + 1.0)


# ------------------------------------------- first poses after a plan from the defaults

T0 = 1.0   # plan start of the first-pose tests; the plan arrives at 0 before any pose


def _unsensed_session(paper):
    """Give a new session the paper walk before any pose: planned from the default feet."""
    s = WalkingSession(Q=Q, R=R, com_height=0.9, timing=paper.timing)
    first = s.set_plan(paper.steps, t0=T0, now=0.0)
    assert s.default_placed_feet == {'left', 'right'}
    assert s.initial_feet == {'left': Footstep('left', 0.0, 0.13),
                              'right': Footstep('right', 0.0, -0.13)}
    return s, first


def test_a_first_pose_before_t0_replans_from_the_sensed_foot(paper):
    s, first = _unsensed_session(paper)
    np.testing.assert_allclose(first.samples.zmp[0], [0.0, 0.0], atol=1e-12)
    event = s.update_foot_pose('left', 0.05, 0.13, 0.0, 0.0, stamp=0.2, now=0.2)
    assert event.outcome == 're-planned' and event.side == 'left'
    assert event.offset == pytest.approx(0.05) and event.turn == 0.0 and event.rise == 0.0
    r = event.replan
    assert s.last is r and r.cause == SENSED_FEET_CAUSE and s.t0 == T0
    # the sensed left foot starts the plan, the right one keeps its default placement
    assert s.initial_feet == {'left': Footstep('left', 0.05, 0.13),
                              'right': Footstep('right', 0.0, -0.13)}
    assert s.default_placed_feet == {'right'}
    # at t0 the ZMP is at the midpoint of the initial feet; the COM at rest above it
    assert r.start == T0 and r.samples.times[0] == pytest.approx(T0)
    np.testing.assert_allclose(r.samples.zmp[0], [0.025, 0.0], atol=1e-12)
    np.testing.assert_allclose(r.plan.zmp(T0), [0.025, 0.0], atol=1e-12)
    assert r.x0_source == 'feet midpoint at rest'
    np.testing.assert_allclose(r.x0, [0.025, 0.0, 0.0, 0.0], atol=1e-12)
    # same steps and times: first touchdown at t0 + initial shift + single support
    assert s.steps == paper.steps and r.steps_remaining == 16
    assert r.reference.schedule.touchdown_times[0] == pytest.approx(T0 + 1.0 + 0.8)
    np.testing.assert_allclose(r.reference.schedule.touchdown_times,
                               first.reference.schedule.touchdown_times, atol=1e-12)
    # as if the plan had arrived at 0.2 s after the pose
    later = WalkingSession(Q=Q, R=R, com_height=0.9, timing=paper.timing)
    later.update_foot_pose('left', 0.05, 0.13, 0.0, 0.0, stamp=0.2)
    np.testing.assert_array_equal(later.set_plan(paper.steps, T0, 0.2).samples.com,
                                  r.samples.com)
    # the right foot's first pose, at its default placement: no re-plan
    solved = s.solved_replans
    assert s.update_foot_pose('right', 0.0, -0.13, 0.0, 0.0, stamp=0.3).outcome == 'agrees'
    assert s.last is r and s.solved_replans == solved and not s.default_placed_feet
    assert s.update_foot_pose('left', 0.2, 0.13, 0.0, 0.0, stamp=0.4) is None   # once


def test_the_other_foots_first_pose_replans_again_from_both(paper):
    s, _ = _unsensed_session(paper)
    s.update_foot_pose('left', 0.05, 0.13, 0.0, 0.0, stamp=0.2)
    event = s.update_foot_pose('right', 0.05, -0.18, 0.01, 0.1, stamp=0.25)
    assert event.outcome == 're-planned' and event.offset == pytest.approx(0.05 * 2 ** 0.5)
    assert event.turn == pytest.approx(0.1) and event.rise == pytest.approx(0.01)
    assert s.initial_feet['right'] == Footstep('right', 0.05, -0.18, 0.1)
    np.testing.assert_allclose(event.replan.samples.zmp[0], [0.05, -0.025], atol=1e-12)
    # the ground height is the mean sensed sole height
    assert event.replan.samples.ground_z == pytest.approx(0.005)


@pytest.mark.parametrize('stamp', [T0, T0 + 0.2])
def test_a_first_pose_from_t0_on_keeps_the_plan(paper, stamp):
    s, first = _unsensed_session(paper)
    event = s.update_foot_pose('left', 0.05, 0.13, 0.0, 0.0, stamp=stamp)
    assert event.outcome == 'walk started' and event.replan is None
    assert s.last is first and s.initial_feet['left'] == Footstep('left', 0.0, 0.13)
    assert s.default_placed_feet == {'right'}
    assert s.update_foot_pose('left', 0.05, 0.13, 0.0, 0.0, stamp=stamp) is None  # once
    # the time is now's, not the stamp's: a pose stamped before t0 received after it
    s, first = _unsensed_session(paper)
    assert s.update_foot_pose('left', 0.05, 0.13, 0.0, 0.0, stamp=0.5,
                              now=stamp).outcome == 'walk started'


def test_a_first_pose_within_the_tolerance_does_not_replan(paper):
    s, first = _unsensed_session(paper)
    tol = DEFAULT_PLACEMENT_TOLERANCE
    event = s.update_foot_pose('left', 0.7 * tol, 0.13 + 0.7 * tol, -0.9 * tol, 0.9 * tol,
                               stamp=0.2)
    assert event.outcome == 'agrees' and event.offset == pytest.approx(0.7 * 2 ** 0.5 * tol)
    assert s.last is first and s.initial_feet['left'] == Footstep('left', 0.0, 0.13)
    for pose in ((1.1 * tol, -0.13, 0.0, 0.0), (0.0, -0.13, 1.1 * tol, 0.0),
                 (0.0, -0.13, 0.0, -1.1 * tol)):          # just outside in x, height, yaw
        s, _ = _unsensed_session(paper)
        assert s.update_foot_pose('right', *pose, stamp=0.2).outcome == 're-planned'


def test_a_first_pose_breaking_the_limits_keeps_the_plan_and_says_why(paper):
    s, first = _unsensed_session(paper)
    # the first step (left foot to (0.25, 0.13)) is 1.277 m from a right foot at (-1, -0.13)
    event = s.update_foot_pose('right', -1.0, -0.13, 0.0, 0.0, stamp=0.2)
    assert event.outcome == 'rejected' and event.replan is None
    assert 'is 1.277 m from the stance foot, more than max_step_length' in event.error
    assert s.last is first and s.initial_feet['right'] == Footstep('right', 0.0, -0.13)
    assert s.default_placed_feet == {'left'}
    assert s.replan(0.3).steps_remaining == 16   # the plan goes on


def test_a_first_pose_needs_a_time_and_first_pose_texts(paper):
    s, first = _unsensed_session(paper)
    with pytest.raises(ValueError, match='needs a stamp'):
        s.update_foot_pose('left', 0.05, 0.13, 0.0, 0.0)
    assert s.sensed['left'] is None and s.default_placed_feet == {'left', 'right'}
    replanned = s.update_foot_pose('left', 0.05, 0.13, 0.002, 0.0, stamp=0.2)
    level, text = first_pose_report(replanned, s.unsensed_feet)
    assert level == 'INFO' and text == (
        're-planned the footstep plan from the sensed feet: the left foot\'s first pose, '
        '50.0 mm, 0.0 mrad and +2.0 mm in height from its default placement, arrived after '
        'the plan; the right foot keeps its default placement until its pose arrives')
    agrees = s.update_foot_pose('right', 0.0, -0.13, 0.0, 0.0, stamp=0.3)
    assert first_pose_report(agrees, s.unsensed_feet) == ('INFO', None)
    s, first = _unsensed_session(paper)
    level, text = first_pose_report(s.update_foot_pose('left', 0.0, 0.1, 0.0, 0.0,
                                                       stamp=2.0), ['right'])
    assert level == 'WARN' and 'the walk has started: the left foot\'s first pose, 30.0 mm' in text
    level, text = first_pose_report(s.update_foot_pose('right', -1.0, -0.13, 0.0, 0.0,
                                                       stamp=0.5), [])
    assert level == 'ERROR' and text.startswith('kept the footstep plan from the default')


# -------------------------------------------------------------- stale inputs

def test_a_stale_com_state_replans_from_the_previous_plans_prediction(paper):
    s = _session(paper)
    s.set_max_state_age(0.1)
    s.update_com_state([0.01, 0.0, 0.0, 0.0], stamp=0.0)
    first = s.set_plan(paper.steps, 0.0, 0.0)
    assert first.x0_source == 'com_state' and not first.stale
    measured = np.array([0.02, -0.01, 0.1, 0.0])
    s.update_com_state(measured, stamp=1.95)
    fresh = s.replan(2.0)                          # 0.05 s old: used
    assert fresh.x0_source == 'com_state'
    np.testing.assert_array_equal(fresh.x0, measured)
    stale = s.replan(2.5)                          # 0.55 s old: the plan's own prediction
    assert stale.x0_source == 'previous plan (com_state stale)'
    assert stale.stale == {'com_state': pytest.approx(0.55)}
    np.testing.assert_allclose(stale.x0, fresh.plan.com_state(2.5), atol=1e-12)
    assert not np.allclose(stale.x0[:2], measured[:2], atol=1e-3)
    assert s.stale(2.5) == {'com_state': pytest.approx(0.55)}
    s.update_com_state(measured, stamp=2.5)        # a new measurement is used again
    assert s.replan(2.5).x0_source == 'com_state'


def test_a_stale_foot_pose_keeps_the_planned_placement(paper):
    s = _session(paper)
    s.set_max_state_age(0.1)
    for foot in (paper.initial_left, paper.initial_right):
        s.update_foot_pose(foot.side, foot.x, foot.y, 0.0, foot.yaw, stamp=0.0)
    s.set_plan(paper.steps, 0.0, 0.0)
    liftoff, touchdown, ref = _touchdown_phase(paper, 0)
    l1, t1 = ref.schedule.liftoff_times[1], ref.schedule.touchdown_times[1]
    step = paper.steps[0]
    s.contact_changed(step.side, False, liftoff + 0.01)
    sensed = (step.x + 0.05, step.y + 0.02, 0.0, step.yaw)
    s.update_foot_pose(step.side, *sensed, stamp=touchdown - 0.5)   # 0.5 s before landing
    s.contact_changed(step.side, True, touchdown)
    r = s.replan(touchdown)
    assert step.side in r.stale and r.stale[step.side] == pytest.approx(0.5)
    np.testing.assert_allclose(r.plan.zmp(0.5 * (l1 + t1)), [step.x, step.y], atol=1e-12)
    s.update_foot_pose(step.side, *sensed, stamp=touchdown)        # fresh: the sensed foot
    r = s.replan(touchdown + 0.01)
    assert step.side not in r.stale
    np.testing.assert_allclose(r.plan.zmp(0.5 * (l1 + t1)), sensed[:2], atol=1e-12)


def test_max_state_age_validation(paper):
    s = _session(paper)
    for bad in (0.0, -1.0, float('nan')):
        with pytest.raises(ValueError, match='max_state_age'):
            s.set_max_state_age(bad)
    assert s.max_state_age == float('inf')


@pytest.mark.parametrize('interpolation', ['linear', 'cubic', 'cubic_clamped'])
def test_placement_responses_equal_a_fresh_solve(paper, interpolation):
    """Replans from the placement responses (feet moved, any state) match fresh solves."""
    s = WalkingSession(com_height=0.9, Q=Q, R=0.1 * np.eye(2), timing=paper.timing,
                       interpolation=interpolation, sample_period=0.2)
    for foot in (paper.initial_left, paper.initial_right):
        s.update_foot_pose(foot.side, foot.x, foot.y, 0.02, foot.yaw)
    s.contact_changed('left', True, -1.0)
    s.contact_changed('right', True, -1.0)
    solved = s.set_plan(paper.steps, 0.5, 0.5)
    assert s.prepare_responses()
    schedule = solved.full_reference.schedule
    rng = np.random.default_rng(4)
    lqr = ZmpLqr(0.9, Q, 0.1 * np.eye(2))
    for k in range(4):
        step = paper.steps[k]
        liftoff, touchdown = schedule.liftoff_times[k], schedule.touchdown_times[k]
        for t, in_contact in ((liftoff + 0.002, False), (touchdown + 0.003, True)):
            if in_contact:  # the foot lands off its planned place; the other foot slides
                s.update_foot_pose(step.side, step.x + rng.normal(0, 0.02),
                                   step.y + rng.normal(0, 0.02), 0.02, step.yaw, t)
                other = s.current_feet()['left' if step.side == 'right' else 'right']
                s.update_foot_pose(other.side, other.x + 0.004, other.y - 0.003, 0.02,
                                   other.yaw, t)
            s.contact_changed(step.side, in_contact, t)
            x0 = rng.normal(0, 0.05, 4) + [step.x, step.y, 0.3, 0.0]
            s.update_com_state(x0, stamp=t)
            replan = s.replan(t + 0.001, 'contact')
            assert replan._plan is None     # not solved: superposed
            assert s.prepare_responses()    # as the node does after publishing
            assert len(s._responses[1].responses) <= 4
            ref = build_zmp_reference(s.initial_feet['left'], s.initial_feet['right'],
                                      s.steps, paper.timing, t0=0.5,
                                      interpolation=interpolation).truncated(replan.start)
            fresh = lqr.solve(ref.breaks, ref.coefs, x0)
            samples = replan.samples
            t_s = samples.times
            exact = fresh.evaluate(t_s)
            np.testing.assert_allclose(samples.com, exact.com, atol=1e-10)
            np.testing.assert_allclose(samples.com_velocity, exact.com_velocity, atol=1e-10)
            np.testing.assert_allclose(samples.com_acceleration, exact.com_acceleration,
                                       atol=1e-8)
            np.testing.assert_allclose(samples.s2, exact.s2, atol=1e-8)
            np.testing.assert_allclose(samples.k2, exact.k2, atol=1e-8)
            np.testing.assert_allclose(samples.gains[:, 0:2], exact.k2, atol=1e-8)
            np.testing.assert_allclose(samples.gains[:, 30:32] - fresh.zmp_final, 0.0, atol=1e-12)
            np.testing.assert_allclose(samples.zmp, exact.zmp, atol=1e-12)
            between = np.abs(t_s[:, None] - ref.breaks[None, :]).min(axis=1) > 1e-7
            np.testing.assert_allclose(samples.zmp_velocity[between],
                                       fresh.zmp(t_s[between], 1), atol=1e-10)
            np.testing.assert_allclose(samples.com[0], x0[:2], atol=1e-12)
            # the plan built on first use is that same solve
            np.testing.assert_allclose(replan.plan.com(t_s), exact.com, atol=1e-12)


def test_a_foot_without_a_response_is_solved(paper):
    """A moved foot whose response was not prepared: the replan solves (and stays exact)."""
    s = WalkingSession(com_height=0.9, Q=Q, R=0.1 * np.eye(2), timing=paper.timing,
                       sample_period=0.2)
    solved = s.set_plan(paper.steps, 0.5, 0.5)
    assert s.prepare_responses()
    assert sorted(s._responses[1].responses) == [0, 1, 2, 3]   # the feet in contact, next 2
    k = 3                                       # steps 0-2 taken without a replan
    step = paper.steps[k]
    t = solved.full_reference.schedule.touchdown_times[k] + 0.01
    s.update_foot_pose(step.side, step.x + 0.02, step.y, 0.0, step.yaw, t)
    s.contact_changed(step.side, True, t)
    replan = s.replan(t, 'touchdown')
    assert replan._plan is not None             # solved: foot 5 had no response
    np.testing.assert_allclose(replan.samples.com[0], solved.plan.com(t), atol=1e-12)
    assert s.prepare_responses() and 5 in s._responses[1].responses
    s.update_foot_pose(step.side, step.x + 0.03, step.y, 0.0, step.yaw, t + 0.1)
    again = s.replan(t + 0.1, 'moved')
    assert again._plan is None
    fresh = ZmpLqr(0.9, Q, 0.1 * np.eye(2)).solve(again.reference.breaks,
                                                  again.reference.coefs, again.x0)
    np.testing.assert_allclose(again.samples.com, fresh.com(again.samples.times), atol=1e-10)


def test_placement_responses_need_the_fast_path(paper):
    s = WalkingSession(com_height=0.9, Q=Q, R=1e-9 * np.eye(2), timing=paper.timing)
    s.set_plan(paper.steps, 0.5, 0.5)
    assert not s.lqr.fast_path_available and not s.prepare_responses()
    s.update_foot_pose('left', 0.01, 0.14, 0.0, 0.0, 1.0)   # a moved foot in contact
    s.contact_changed('left', True, 1.0)
    assert s.replan(1.0, 'test')._plan is not None     # solved


def test_placement_responses_follow_the_configuration(paper):
    """A new interpolation, sample period or LQR: the next replan solves, then restarts."""
    s = WalkingSession(com_height=0.9, Q=Q, R=0.1 * np.eye(2), timing=paper.timing,
                       sample_period=0.2)
    for foot in (paper.initial_left, paper.initial_right):
        s.update_foot_pose(foot.side, foot.x, foot.y, 0.0, foot.yaw)
        s.contact_changed(foot.side, True, -1.0)
    s.set_plan(paper.steps, 0.5, 0.5)
    assert s.prepare_responses()
    for change, t in ((lambda: s.set_interpolation('cubic'), 1.0),
                      (lambda: s.set_sample_period(0.1), 1.1),
                      (lambda: s.configure_lqr(1.0, Q, 0.1 * np.eye(2)), 1.2)):
        change()
        solved = s.replan(t, 'changed')
        assert solved._plan is not None
        assert s.prepare_responses()
        s.update_foot_pose('left', 0.001 + t / 100, 0.131, 0.0, 0.0, t)   # moved each time
        restarted = s.replan(t + 0.05, 'moved')
        assert restarted._plan is None
        assert restarted.reference.schedule.feet[0].x == 0.001 + t / 100
        fresh = ZmpLqr(s.lqr.com_height, Q, 0.1 * np.eye(2)).solve(
            restarted.reference.breaks, restarted.reference.coefs, restarted.x0)
        assert restarted.reference.interpolation == 'cubic'
        np.testing.assert_allclose(restarted.samples.com, fresh.com(restarted.samples.times),
                                   atol=1e-10)
        assert np.diff(restarted.samples.times).max() <= s.sample_period + 1e-9
