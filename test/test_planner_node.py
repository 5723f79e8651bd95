"""
The zmp_planner node over real rclpy / DDS: in-process and as a subprocess.

A fake robot publishes /clock (the planner runs on simulated time), the foot
poses and forces and the COM state; the published COM samples are checked
against the core's exact plan and against Drake on the published ZMP.
"""

import math
import os
import shutil
import signal
import subprocess
import sys

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter

import ros_fixtures as rf
from zmp_lqr_ros.contact_schedule import Footstep, StepTiming
from zmp_lqr_ros.footsteps import build_zmp_reference
from zmp_lqr_ros.latency_bench_results import KEYS as LATENCY_BENCH_KEYS
from zmp_lqr_ros.lqr import ZmpLqr
from zmp_lqr_ros.nodes.footstep_path_messages import path_to_steps
from zmp_lqr_ros.nodes.footstep_publisher import FootstepPublisherNode, plan_to_path
from zmp_lqr_ros.nodes.latency_bench_walk import latency_benchmark
from zmp_lqr_ros.nodes.plan_messages import com_reference_from_msg, lqr_gains_from_msg
from zmp_lqr_ros.nodes.stamps_and_quaternions import ns_to_time, time_to_ns
from zmp_lqr_ros.nodes.zmp_planner import ZmpPlannerNode
from zmp_lqr_ros.plan_files import load_plan
from zmp_lqr_ros.planner_parameters import PARAMETERS
from zmp_lqr_ros.contact_detection import MIN_CONTACT_DEBOUNCE
from zmp_lqr_ros.resources import config_path
from zmp_lqr_ros.sensed_state import SENSED_FEET_CAUSE
from zmp_lqr_ros.trajectory_interpolation import QuinticHermite

ros_context = rf.ros_context
NS = rf.NS
T_START = 100 * NS
Q = np.eye(2)
R = 1e-3 * np.eye(2)
X0 = np.array([0.02, -0.01, 0.05, 0.0])
SAMPLE_PERIOD = PARAMETERS['sample_period'][0]


@pytest.fixture(scope='module')
def paper():
    return load_plan(config_path('paper_walk.yaml'))


def _planner(context, **params):
    overrides = [Parameter('use_sim_time', value=True), Parameter('com_height', value=0.9)]
    overrides += [Parameter(k, value=v) for k, v in params.items()]
    return ZmpPlannerNode(context=context, parameter_overrides=overrides)


@pytest.fixture
def harness(ros_context, paper):
    h = rf.Harness(ros_context, _planner(ros_context))
    h.set_time(T_START)
    _stand(h, paper, X0)
    yield h
    h.close()


def _stand(h, paper, x0, stamp=T_START):
    """Publish both feet in contact and the COM state; wait until the planner has them."""
    p, r = h.planner, h.robot
    feet = {'left': paper.initial_left, 'right': paper.initial_right}

    def publish():
        for side, f in feet.items():
            r.pose[side].publish(rf.pose_msg(f.x, f.y, f.yaw, stamp_ns=stamp))
            r.wrench[side].publish(rf.wrench_msg(800.0, stamp))
        r.com.publish(rf.odom_msg(x0, stamp_ns=stamp))

    def ready():
        s = p.session
        return (all(s.sensed[k] is not None and s.sensed[k][:2] == (f.x, f.y)
                    for k, f in feet.items())
                and all(p.detectors[k].in_contact for k in feet)
                and s.com_state is not None and np.array_equal(s.com_state, x0))

    h.spin_until(ready, repeat=publish)


def _send_plan(h, path, expect_replan=True):
    before = h.planner.replans
    n_refs = len(h.robot.com_refs)
    h.robot.footsteps.publish(path)
    if expect_replan:
        h.spin_until(lambda: h.planner.replans > before and len(h.robot.com_refs) > n_refs
                     and len(h.robot.gains) == len(h.robot.com_refs))


def _core_plan(paper, t0_ns, stamp_ns, path, x0, com_height=0.9, feet=None):
    """Compute the exact plan with the core alone (times relative to t0_ns)."""
    steps = path_to_steps(path, 'world', 'l_foot', 'r_foot', 1000)
    touchdown = [(ns - t0_ns) * 1e-9 if ns else None for ns in steps.touchdown_ns]
    left, right = feet or (paper.initial_left, paper.initial_right)
    ref = build_zmp_reference(left, right, paper.steps, StepTiming(), t0=0.0,
                              touchdown_times=touchdown)
    start = (stamp_ns - t0_ns) * 1e-9
    if start > 0.0:
        ref = ref.truncated(start)
    return ZmpLqr(com_height, Q, R).solve(ref.breaks, ref.coefs, x0)


def _check_against_core(msg_com, msg_gains, plan, t0_ns, com_z):
    com = com_reference_from_msg(msg_com)
    gains = lqr_gains_from_msg(msg_gains)
    assert com['stamp_ns'] == gains['stamp_ns']
    np.testing.assert_array_equal(com['offsets_ns'], gains['offsets_ns'])
    t = (com['stamp_ns'] - t0_ns + com['offsets_ns']) * 1e-9
    assert np.abs(com['com'][:, :2] - plan.com(t)).max() <= 1e-9
    assert np.abs(com['com_velocity'][:, :2] - plan.com_velocity(t)).max() <= 1e-9
    assert np.abs(com['com_acceleration'][:, :2] - plan.com_acceleration(t)).max() <= 1e-8
    assert np.abs(com['zmp'][:, :2] - plan.zmp(t)).max() <= 1e-9
    # ZMP derivatives jump at breaks: compare off them (1 us left-limit points included)
    off = np.abs(t[:, None] - plan.breaks[None, :]).min(axis=1) > 1e-7
    assert np.abs(com['zmp_velocity'][off, :2] - plan.zmp(t[off], 1)).max() <= 1e-9
    assert np.abs(com['zmp_acceleration'][off, :2] - plan.zmp(t[off], 2)).max() <= 1e-8
    np.testing.assert_allclose(com['com'][:, 2], com_z)
    assert np.abs(gains['k2'] - plan.k2(t)).max() <= 1e-8
    assert np.abs(gains['s2'] - plan.s2(t)).max() <= 1e-8
    np.testing.assert_allclose(gains['zmp_final'], plan.zmp_final, atol=1e-12)
    return com, gains, t


def _drake_com(com, height):
    from pydrake.planning import ZmpPlanner
    from pydrake.trajectories import PiecewisePolynomial
    t = com['offsets_ns'] * 1e-9
    right = np.concatenate([np.diff(com['offsets_ns']) > 1000, [True]])  # skip left limits
    zmp = PiecewisePolynomial.FirstOrderHold(t[right], com['zmp'][right, :2].T)
    x0 = np.concatenate([com['com'][0, :2], com['com_velocity'][0, :2]])
    planner = ZmpPlanner()
    planner.Plan(zmp, x0, height, 9.81, Q, R)
    nominal = planner.get_nominal_com()
    return np.array([nominal.value(ti).ravel() for ti in t[right]]), right


# ------------------------------------------------------------------ tests

def test_new_plan_matches_the_core_and_drake(harness, paper):
    t0 = T_START + NS // 2
    path = plan_to_path(paper, t0)
    _send_plan(harness, path)
    com_msg, gains_msg = harness.robot.com_refs[-1], harness.robot.gains[-1]
    assert com_msg.header.frame_id == 'world'
    assert time_to_ns(com_msg.header.stamp) == t0  # t0 after now: starts at t0
    plan = _core_plan(paper, t0, t0, path, X0)
    com, gains, t = _check_against_core(com_msg, gains_msg, plan, t0, 0.9)
    assert np.all(np.diff(t) <= SAMPLE_PERIOD + 1e-9) and t[-1] == pytest.approx(plan.t_final)
    breaks = harness.planner.session.last.reference.breaks  # a point at every ZMP break
    t_session = (com['stamp_ns'] - harness.planner._epoch_ns + com['offsets_ns']) * 1e-9
    assert np.abs(t_session[None, :] - breaks[:, None]).min(axis=1).max() < 1e-9
    np.testing.assert_allclose(gains['K1'], ZmpLqr(0.9, Q, R).K1, atol=1e-12)
    np.testing.assert_allclose(gains['S1'], ZmpLqr(0.9, Q, R).S1, atol=1e-12)
    drake, right = _drake_com(com, 0.9)
    assert np.abs(drake - com['com'][right, :2]).max() <= 1e-8
    # markers follow (on the simulated-time timer), diagnostics name the cause
    harness.set_time(T_START + 2 * NS)
    harness.spin_until(lambda: harness.robot.markers and any(
        st.values and any(kv.key == 'last_replan_cause' and kv.value == 'new plan'
                          for kv in st.values)
        for d in harness.robot.diagnostics for st in d.status))
    names = {m.ns for m in harness.robot.markers[-1].markers}
    assert {'planned_footsteps', 'zmp', 'com'} <= names


def test_published_points_reconstruct_the_exact_plan_at_1khz(harness, paper):
    """Quintic Hermite through the received points stays within 0.1 mm of the exact plan."""
    t0 = T_START - 2_345_000_000  # started 2.345 s ago: the plan is cut at now, mid-walk
    path = plan_to_path(paper, t0)
    _send_plan(harness, path)
    com = com_reference_from_msg(harness.robot.com_refs[-1])
    assert com['stamp_ns'] == T_START
    plan = harness.planner.session.last.plan  # exact (step 0, taken, is at its sensed foot)
    times = com['offsets_ns'] * 1e-9
    t = np.arange(0.0, times[-1], 1e-3)
    exact = (T_START - harness.planner._epoch_ns) * 1e-9 + t
    for name, truth in (('com', plan.com(exact)), ('zmp', plan.zmp(exact))):
        interp = QuinticHermite(times, com[name][:, :2], com[name + '_velocity'][:, :2],
                                com[name + '_acceleration'][:, :2])
        assert np.abs(interp(t) - truth).max() <= 1e-4, name


def test_zero_stamp_means_now_and_steps_taken_drop_out(harness, paper):
    path = plan_to_path(paper, 0, stamp_touchdowns=False)
    _send_plan(harness, path)
    com = com_reference_from_msg(harness.robot.com_refs[-1])
    assert com['stamp_ns'] == T_START
    segments = harness.planner.session.last.reference.segment_count
    harness.set_time(T_START + 7 * NS)
    harness.planner.session.update_com_state(X0)
    harness.planner.set_parameters([Parameter('sample_period', value=0.04)])  # forces a replan
    harness.spin_until(lambda: len(harness.robot.com_refs) >= 2)
    later = com_reference_from_msg(harness.robot.com_refs[-1])
    assert later['stamp_ns'] == T_START + 7 * NS
    assert np.diff(later['offsets_ns']).max() <= 40_000_000
    assert harness.planner.session.last.steps_taken == 5  # touchdowns 1.8, 3.0, ..., 6.6 s
    # the initial shift and 5 steps of 2 segments (single support, transfer) are gone: now
    # (7.0 s) is the 6th step's lift-off, a break
    assert harness.planner.session.last.reference.segment_count == segments - 1 - 2 * 5


def _force_change(h, side, force, start_ns):
    """Hold a force for 20 ms of stamps (longer than the debounce) until it commits."""
    before = h.planner.replans
    received = len(h.robot.com_refs)
    seq = iter(range(10 ** 6))

    def publish():
        k = next(seq)
        h.robot.wrench[side].publish(rf.wrench_msg(force, start_ns + k * 5_000_000))

    h.spin_until(lambda: h.planner.replans > before, repeat=publish, every=0.01)
    h.spin_until(lambda: len(h.robot.com_refs) > received and len(h.robot.gains) > received)


def test_touchdown_away_from_the_plan_moves_the_zmp_onto_the_sensed_foot(harness, paper):
    t0 = T_START
    path = plan_to_path(paper, t0)
    _send_plan(harness, path)
    ref = paper.zmp_reference()
    liftoff, touchdown = ref.schedule.liftoff_times[0], ref.schedule.touchdown_times[0]
    step = paper.steps[0]
    lift_ns = t0 + int((liftoff + 0.05) * 1e9)
    harness.set_time(lift_ns)
    _force_change(harness, step.side, 0.0, lift_ns)
    assert harness.planner.last_cause == '%s lift-off' % step.side
    land_ns = t0 + int((touchdown - 0.03) * 1e9)
    harness.set_time(land_ns)
    sensed = (step.x + 0.05, step.y + 0.02, step.yaw + 0.1)
    harness.spin_until(lambda: harness.planner.session.sensed[step.side][0] == sensed[0],
                       repeat=lambda: harness.robot.pose[step.side].publish(
                           rf.pose_msg(*sensed, stamp_ns=land_ns)))
    _force_change(harness, step.side, 800.0, land_ns)
    assert harness.planner.last_cause == '%s touchdown' % step.side
    com = com_reference_from_msg(harness.robot.com_refs[-1])
    t = (com['stamp_ns'] - t0 + com['offsets_ns']) * 1e-9
    l1, t1 = ref.schedule.liftoff_times[1], ref.schedule.touchdown_times[1]
    # step 1's single support, on step 0's foot, rebuilt from the points as the bridge does
    zmp = QuinticHermite(t, com['zmp'][:, :2], com['zmp_velocity'][:, :2],
                         com['zmp_acceleration'][:, :2])
    single = zmp(np.linspace(l1 + 1e-6, t1 - 1e-6, 500))
    np.testing.assert_allclose(single, np.tile(sensed[:2], (500, 1)), atol=1e-9)
    planned = np.array([step.x, step.y])
    assert np.abs(single - planned).max() > 0.04


def test_replan_latency_reports_the_cpu_time_within_the_wall_time(harness, paper):
    _send_plan(harness, plan_to_path(paper, T_START))
    liftoff = paper.zmp_reference().schedule.liftoff_times[0]
    lift_ns = T_START + int((liftoff + 0.05) * 1e9)
    harness.set_time(lift_ns)
    _force_change(harness, paper.steps[0].side, 0.0, lift_ns)
    latency = harness.planner.last_latency
    # the same thread from the same wrench: its CPU time cannot exceed the wall time
    assert 0.0 < latency['cpu'] <= latency['total'] + 1e-6
    values = harness.planner.diagnostics.status()[2]
    assert 0.0 < float(values['cpu_ms']) <= float(values['total_ms']) + 1e-3
    assert float(values['cpu_ms_median']) > 0.0


def test_contact_chatter_does_not_storm(harness, paper):
    _send_plan(harness, plan_to_path(paper, T_START))
    base = T_START + NS
    harness.set_time(base)
    replans, msgs = harness.planner.replans, harness.planner.wrench_count
    for i in range(120):  # flicker across both thresholds every 2 ms (debounce 10 ms)
        harness.robot.wrench['left'].publish(
            rf.wrench_msg(0.0 if i % 2 == 0 else 900.0, base + i * 2_000_000))
        harness.spin_until(lambda: harness.planner.wrench_count > msgs + i)
    assert harness.planner.replans == replans
    assert harness.planner.detectors['left'].in_contact is True


def test_contact_storm_is_rate_limited_and_ends_in_the_final_state(harness, paper):
    """
    301 contact changes of the left foot, 1 ms apart, each held 0.8 ms (they all commit).

    At most one replan per min_replan_interval (0.02 s): 0.3 s of changes give at most
    16 replans plus the deferred one of the last change, not 301; and the node ends with
    the final change (a lift-off) replanned.  Counts only, on simulated time.
    """
    h, p = harness, harness.planner
    assert p.set_parameters([Parameter('contact_debounce', value=MIN_CONTACT_DEBOUNCE)])[0] \
        .successful
    _send_plan(h, plan_to_path(paper, T_START))
    base = T_START + 5 * NS                      # mid-walk: every change asks for a replan
    h.set_time(base)
    interval = p.cfg['min_replan_interval']
    replans, changes, coalesced = p.replans, p.contact_changes, p.coalesced_replans
    n = 301
    for i in range(n):
        stamp = base + i * 1_000_000
        h.set_time(stamp)
        force = 0.0 if i % 2 == 0 else 800.0    # i = 0: lift-off; the last (i = 300) too
        count = p.wrench_count
        h.robot.wrench['left'].publish(rf.wrench_msg(force, stamp))
        h.robot.wrench['left'].publish(rf.wrench_msg(force, stamp + 800_000))
        h.spin_until(lambda: p.wrench_count >= count + 2)
    assert p.contact_changes - changes == n      # every change committed ...
    during = p.replans - replans
    bound = math.floor((n - 1) * 1e-3 / interval) + 1
    assert bound // 2 <= during <= bound         # ... and replans stay at the rate limit
    assert p.coalesced_replans > coalesced
    for k in range(1, 4):                        # the lift-off holds: the deferred replan
        h.set_time(base + n * 1_000_000 + k * int(interval * 1e9))
    h.spin_until(lambda: p.contact_replans.idle)
    assert p.replans - replans <= bound + 1
    assert p.detectors['left'].in_contact is False and p.session.contact['left'] is False
    assert p.last_cause.startswith('left lift-off')
    last_change = base + (n - 1) * 1_000_000
    assert p._ns(p.session.last.start) >= last_change   # replanned after the last change
    h.spin_until(lambda: time_to_ns(h.robot.com_refs[-1].header.stamp) >= last_change)


def test_stale_com_state_and_feet_replan_from_the_plan_and_warn(harness, paper):
    h, p = harness, harness.planner
    _send_plan(h, plan_to_path(paper, T_START))
    assert p.session.last.x0_source == 'com_state'       # stamped T_START: fresh
    assert p.diagnostics.status()[0] == 'OK'
    previous = p.session.last.plan
    ref = paper.zmp_reference()
    liftoff, touchdown = ref.schedule.liftoff_times[0], ref.schedule.touchdown_times[0]
    step = paper.steps[0]
    lift_ns = T_START + int((liftoff + 0.05) * 1e9)       # 1.05 s after the last com_state
    h.set_time(lift_ns)
    _force_change(h, step.side, 0.0, lift_ns)
    last = p.session.last
    assert last.x0_source == 'previous plan (com_state stale)'
    np.testing.assert_allclose(last.x0, previous.com_state(last.start), atol=1e-12)
    level, message, values = p.diagnostics.status()
    assert level == 'WARN' and 'stale input' in message and 'com_state 1.050 s old' in message
    assert float(values['com_state_age_s']) == pytest.approx(1.05)
    h.set_time(T_START + 2 * NS)                          # the diagnostics timer says so too
    h.spin_until(lambda: any('com_state 2.000 s old' in w for w in h.robot.warnings()))
    # a touchdown pose stamped 0.5 s before landing: the planned placement stays
    land_ns = T_START + int((touchdown - 0.03) * 1e9)
    h.set_time(land_ns)
    sensed = (step.x + 0.05, step.y + 0.02, step.yaw)
    h.spin_until(lambda: p.session.sensed[step.side][0] == sensed[0],
                 repeat=lambda: h.robot.pose[step.side].publish(
                     rf.pose_msg(*sensed, stamp_ns=land_ns - NS // 2)))
    _force_change(h, step.side, 800.0, land_ns)
    assert p.session.last.stale[step.side] == pytest.approx(0.5)
    l1, t1 = ref.schedule.liftoff_times[1], ref.schedule.touchdown_times[1]
    t_mid = (T_START - p._epoch_ns) * 1e-9 + 0.5 * (l1 + t1)
    np.testing.assert_allclose(p.session.last.plan.zmp(t_mid), [step.x, step.y], atol=1e-12)
    assert '%s foot pose 0.500 s old' % step.side in p.diagnostics.status()[1]
    # fresh measurements: used again, and the warning goes
    x_now = np.array([0.03, 0.0, 0.1, 0.0])
    feet = {'left': paper.initial_left, 'right': paper.initial_right}
    for side, foot in feet.items():
        xyyaw = sensed if side == step.side else (foot.x, foot.y, foot.yaw)
        h.robot.pose[side].publish(rf.pose_msg(*xyyaw, stamp_ns=land_ns))
    h.spin_until(lambda: all(p.session.sensed_time[k] == pytest.approx(
        (land_ns - p._epoch_ns) * 1e-9) for k in ('left', 'right')),
        repeat=lambda: h.robot.com.publish(rf.odom_msg(x_now, stamp_ns=land_ns)))
    h.spin_until(lambda: np.array_equal(p.session.com_state, x_now),
                 repeat=lambda: h.robot.com.publish(rf.odom_msg(x_now, stamp_ns=land_ns)))
    assert p.diagnostics.status()[0] == 'OK'
    p.set_parameters([Parameter('sample_period', value=0.1)])      # forces a replan
    assert p.session.last.x0_source == 'com_state' and not p.session.last.stale
    np.testing.assert_array_equal(p.session.last.x0, x_now)


def test_reference_paths_are_the_plan(harness, paper):
    """com_reference_path and zmp_reference_path: the plan's points, latched, in world."""
    h, p = harness, harness.planner
    _send_plan(h, plan_to_path(paper, T_START + NS // 2))
    stamp = time_to_ns(h.robot.com_refs[-1].header.stamp)
    h.spin_until(lambda: h.robot.com_paths and h.robot.zmp_paths
                 and time_to_ns(h.robot.zmp_paths[-1].header.stamp) == stamp)
    last = p.session.last
    breaks = last.reference.breaks
    for path, name, z in ((h.robot.com_paths[-1], 'com', last.samples.com_z),
                          (h.robot.zmp_paths[-1], 'zmp', last.samples.ground_z)):
        assert path.header.frame_id == 'world'
        assert time_to_ns(path.header.stamp) == stamp
        assert {ps.header.frame_id for ps in path.poses} == {'world'}
        t = np.array([(time_to_ns(ps.header.stamp) - p._epoch_ns) * 1e-9
                      for ps in path.poses])
        xyz = np.array([[ps.pose.position.x, ps.pose.position.y, ps.pose.position.z]
                        for ps in path.poses])
        exact = getattr(last.plan, name)(t)
        assert np.abs(xyz[:, :2] - exact).max() <= 1e-9, name
        np.testing.assert_allclose(xyz[:, 2], z)
        assert all(ps.pose.orientation.w == 1.0 for ps in path.poses)
        assert np.all(np.diff(t) > 1e-6) and t[0] == pytest.approx(breaks[0])
        assert t[-1] == pytest.approx(breaks[-1])
        # every break is a vertex: the ZMP polyline is the exact (linear) reference
        assert np.abs(t[None, :] - breaks[:, None]).min(axis=1).max() < 1e-9
    # the ZMP path between its vertices is the linear reference
    zmp = np.array([[ps.pose.position.x, ps.pose.position.y]
                    for ps in h.robot.zmp_paths[-1].poses])
    tz = np.array([(time_to_ns(ps.header.stamp) - p._epoch_ns) * 1e-9
                   for ps in h.robot.zmp_paths[-1].poses])
    tq = np.linspace(tz[0], tz[-1], 3000)
    polyline = np.column_stack([np.interp(tq, tz, zmp[:, j]) for j in range(2)])
    assert np.abs(polyline - last.plan.zmp(tq)).max() <= 1e-9


def test_replan_on_contact_false_only_tracks_contacts(harness, paper):
    _send_plan(harness, plan_to_path(paper, T_START))
    assert harness.planner.set_parameters([Parameter('replan_on_contact', value=False)])[0] \
        .successful
    base = T_START + NS
    harness.set_time(base)
    replans = harness.planner.replans
    seq = iter(range(10 ** 6))
    harness.spin_until(lambda: harness.planner.detectors['left'].in_contact is False,
                       repeat=lambda: harness.robot.wrench['left'].publish(
                           rf.wrench_msg(0.0, base + next(seq) * 5_000_000)), every=0.01)
    assert harness.planner.replans == replans
    assert harness.planner.session.contact['left'] is False


def test_invalid_params_file_stops_the_console_script(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('zmp_planner:\n  ros__parameters:\n    zmp_weight: [1.0, 2.0, 2.0, 1.0]\n')
    out = subprocess.run([_script('zmp_planner'), '--ros-args', '--params-file', str(bad)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1
    assert 'positive definite' in out.stderr + out.stdout


@pytest.mark.parametrize('args, reason', [
    (['-p', 'step_length:=-1.0'], 'step_length'),
    (['-p', 'plan_file:=/nonexistent/plan.yaml'], 'No such file'),
])
def test_footstep_publisher_stops_on_bad_parameters_with_the_reason(args, reason):
    out = subprocess.run([_script('footstep_publisher'), '--ros-args'] + args,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1
    text = out.stderr + out.stdout
    assert 'cannot publish a plan' in text and reason in text and 'Traceback' not in text


def test_bad_inputs_are_rejected_and_the_last_plan_stays_latched(harness, paper, ros_context):
    h, p, r = harness, harness.planner, harness.robot
    good = plan_to_path(paper, T_START + NS)
    _send_plan(h, good)
    good_stamp = time_to_ns(r.com_refs[-1].header.stamp)
    last = p.session.last

    def bad_plan(mutate):
        msg = plan_to_path(paper, T_START + NS)
        mutate(msg)
        return msg

    def set_stamp(msg, i, ns):
        msg.poses[i].header.stamp = ns_to_time(ns)

    far = plan_to_path(paper, T_START + NS)
    far.poses[3].pose.position.x = 9.0
    many = plan_to_path(paper, T_START + NS)
    many.poses = [many.poses[i % 2] for i in range(201)]
    cases = [
        ('empty', bad_plan(lambda m: setattr(m, 'poses', []))),
        ('NaN', bad_plan(lambda m: setattr(m.poses[2].pose.position, 'y', math.nan))),
        ('NaN or inf', bad_plan(lambda m: setattr(m.poses[5].pose.orientation, 'w', math.inf))),
        ('unknown foot frame', bad_plan(lambda m: setattr(m.poses[1].header, 'frame_id',
                                                          'left_hand'))),
        ('world frame', bad_plan(lambda m: setattr(m.header, 'frame_id', 'map'))),
        ('not after', bad_plan(lambda m: set_stamp(m, 4, T_START + 2 * NS))),
        ('max_step_length', far),
        ('max_steps', many),
        ('ended', plan_to_path(paper, T_START - 50 * NS)),
    ]
    bad = p.diagnostics.bad_inputs
    for needle, msg in cases:
        errors = bad.count
        r.footsteps.publish(msg)
        h.spin_until(lambda: bad.count > errors, timeout=3)
        assert needle in bad.last
        h.spin_until(lambda: any(needle in e for e in r.errors()))
        assert needle in bad.last
        assert p.session.last is last
    huge = plan_to_path(paper, T_START + NS)
    huge.poses = [huge.poses[0]] * 100_000
    errors = bad.count
    r.footsteps.publish(huge)
    h.spin_until(lambda: bad.count > errors, timeout=60.0)
    assert '100000 poses' in bad.last and p.session.last is last
    h.spin_until(lambda: any('100000 poses' in e for e in r.errors()))
    sensors = [
        ('left foot pose', 'NaN', lambda: r.pose['left'].publish(rf.pose_msg(math.nan, 0.1))),
        ('left foot pose', "frame 'map'",
         lambda: r.pose['left'].publish(rf.pose_msg(0.0, 0.13, frame='map'))),
        ('right foot wrench', 'NaN', lambda: r.wrench['right'].publish(rf.wrench_msg(math.nan))),
        ('com_state', 'NaN', lambda: r.com.publish(rf.odom_msg([0.0, math.inf, 0.0, 0.0]))),
        ('com_state', "frame 'odom'",
         lambda: r.com.publish(rf.odom_msg([0.5, 0.0, 0.0, 0.0], frame='odom'))),
    ]
    for needle, detail, publish in sensors:
        errors = bad.count
        h.spin_until(lambda: bad.count > errors and needle in bad.last and detail in bad.last,
                     repeat=publish)
        h.spin_until(lambda: any(needle in e and detail in e for e in r.errors()),
                     repeat=publish)
    assert p.session.sensed['left'][:2] == (paper.initial_left.x, paper.initial_left.y)
    np.testing.assert_array_equal(p.session.com_state, X0)
    assert p.session.last is last
    # a subscriber joining now still gets the last valid plan (latched)
    late = rf.FakeRobot(ros_context, 'late_joiner')
    h.executor.add_node(late)
    h.spin_until(lambda: late.com_refs and late.gains)
    assert time_to_ns(late.com_refs[-1].header.stamp) == good_stamp
    h.executor.remove_node(late)
    late.destroy_node()
    # and the next valid input is accepted
    _send_plan(h, plan_to_path(paper, T_START + 2 * NS))
    assert time_to_ns(r.com_refs[-1].header.stamp) == T_START + 2 * NS


def test_parameter_updates(harness, paper):
    h, p = harness, harness.planner
    _send_plan(h, plan_to_path(paper, T_START + NS))
    builds, replans = p.session.lqr_builds, p.replans
    n = len(h.robot.gains)
    result = p.set_parameters_atomically([Parameter('com_height', value=0.85),
                                          Parameter('zmp_weight', value=[2.0, 0.1, 0.1, 1.0])])
    assert result.successful
    assert p.session.lqr_builds == builds + 1 and p.replans == replans + 1  # S1 once, replan
    h.spin_until(lambda: len(h.robot.gains) > n)
    gains = lqr_gains_from_msg(h.robot.gains[-1])
    expected = ZmpLqr(0.85, [[2.0, 0.1], [0.1, 1.0]], R)
    np.testing.assert_allclose(gains['S1'], expected.S1, atol=1e-12)
    np.testing.assert_allclose(gains['K1'], expected.K1, atol=1e-12)
    com = com_reference_from_msg(h.robot.com_refs[-1])
    np.testing.assert_allclose(com['com'][:, 2], 0.85)
    bad = [
        (Parameter('zmp_weight', value=[1.0, 2.0, 2.0, 1.0]), 'positive definite'),
        (Parameter('input_weight', value=[1.0, 0.0, 0.0]), '4 entries'),
        (Parameter('input_weight', value=[0.1, 0.05, 0.0, 0.1]), 'symmetric'),
        (Parameter('interpolation', value='quadratic'), 'interpolation'),
        (Parameter('contact_force_hysteresis', value=60.0), 'hysteresis'),
        (Parameter('left_foot_frame', value='r_foot'), 'differ'),
        (Parameter('com_height', value=-1.0), ''),  # outside the descriptor's range
        (Parameter('max_steps', value=0), ''),
        (Parameter('contact_debounce', value=0.0), ''),          # positive minimums
        (Parameter('contact_force_hysteresis', value=0.0), ''),
        (Parameter('min_replan_interval', value=0.0), ''),
        (Parameter('max_state_age', value=0.0), ''),
    ]
    for param, reason in bad:
        result = p.set_parameters([param])[0]
        assert not result.successful, param.name
        assert reason in result.reason
    assert p.get_parameter('com_height').value == 0.85
    described = p.describe_parameter('interpolation')
    assert "'linear' or 'cubic'" in described.additional_constraints and described.description
    assert p.describe_parameter('com_height').floating_point_range[0].from_value == 0.05
    assert p.get_parameter('interpolation').value == 'linear'
    assert p.session.lqr_builds == builds + 1 and p.replans == replans + 1
    h.spin_until(lambda: any('positive definite' in e for e in h.robot.errors()))
    warnings = p.diagnostics.warnings
    assert warnings.get('zmp_support') is None          # the linear reference stays in the soles
    assert p.set_parameters([Parameter('interpolation', value='cubic')])[0].successful
    assert p.session.last.reference.degree == 3 and warnings.get('zmp_support') is None
    assert p.set_parameters([Parameter('interpolation', value='cubic_clamped')])[0].successful
    assert p.session.last.reference.degree == 3 and p.session.lqr_builds == builds + 1
    assert 'leaves the support polygon' in warnings.get('zmp_support')   # clamped overshoot
    assert p.diagnostics.status()[0] == 'WARN'
    # R alone: one more S1, one more replan; an unchanged value rebuilds nothing
    n = len(h.robot.gains)
    assert p.set_parameters([Parameter('input_weight', value=[2e-3, 0.0, 0.0, 1e-3])])[0] \
        .successful
    assert p.session.lqr_builds == builds + 2 and p.replans == replans + 4
    h.spin_until(lambda: len(h.robot.gains) > n)
    expected = ZmpLqr(0.85, [[2.0, 0.1], [0.1, 1.0]], np.diag([2e-3, 1e-3]))
    np.testing.assert_allclose(lqr_gains_from_msg(h.robot.gains[-1])['S1'], expected.S1,
                               atol=1e-12)
    assert p.set_parameters([Parameter('com_height', value=0.85)])[0].successful
    assert p.session.lqr_builds == builds + 2 and p.replans == replans + 4


def test_default_feet_and_rest_state_without_sensors(ros_context, paper):
    h = rf.Harness(ros_context, _planner(ros_context, default_left_foot=[0.0, 0.15, 0.0],
                                         default_right_foot=[0.0, -0.15, 0.0]))
    try:
        h.set_time(T_START)
        _send_plan(h, plan_to_path(paper, T_START))
        last = h.planner.session.last
        assert last.x0_source == 'feet midpoint at rest'
        assert h.planner.session.initial_feet['left'].y == 0.15
        level, message, _ = h.planner.diagnostics.status()
        assert level == 'WARN' and 'no pose received' in message
    finally:
        h.close()


def _first_feet(h, feet, stamp_ns, condition):
    """Publish foot poses (the bridge's first sensing, after the plan) until condition()."""
    def publish():
        for side, (x, y, yaw) in feet.items():
            h.robot.pose[side].publish(rf.pose_msg(x, y, yaw, stamp_ns=stamp_ns))
    h.spin_until(condition, repeat=publish)
    h.spin_for(0.2)   # the poses repeated meanwhile re-plan nothing more


def test_feet_sensed_after_the_plan_replan_it_before_t0(ros_context, paper):
    """The start-up race: the plan arrives before the first foot poses, 5 cm off the defaults."""
    h = rf.Harness(ros_context, _planner(ros_context))
    try:
        h.set_time(T_START)
        t0 = T_START + 2 * NS
        path = plan_to_path(paper, t0)
        _send_plan(h, path)
        first = com_reference_from_msg(h.robot.com_refs[-1])
        np.testing.assert_allclose(first['zmp'][0, :2], [0.0, 0.0], atol=1e-12)  # defaults
        assert 'if they arrive before t0' in h.planner.diagnostics.warnings.get('feet')
        feet = {'left': (0.05, 0.13, 0.0), 'right': (0.03, -0.17, 0.0)}   # 5 cm off each

        def both_feet_replanned():   # latched depth 1: the left foot's re-plan may be skipped
            return (h.planner.replans >= 3 and len(h.robot.gains) == len(h.robot.com_refs) > 1
                    and com_reference_from_msg(h.robot.com_refs[-1])['zmp'][0, 0] > 0.039)
        _first_feet(h, feet, T_START, both_feet_replanned)
        assert h.planner.replans == 3   # the plan, then one re-plan per foot
        com_msg, gains_msg = h.robot.com_refs[-1], h.robot.gains[-1]
        assert time_to_ns(com_msg.header.stamp) == t0
        com = com_reference_from_msg(com_msg)
        np.testing.assert_allclose(com['zmp'][0, :2], [0.04, -0.02], atol=1e-12)  # midpoint
        np.testing.assert_allclose(com['com'][0, :2], [0.04, -0.02], atol=1e-12)  # at rest
        left, right = (Footstep(side, *pose) for side, pose in feet.items())
        assert h.planner.session.initial_feet == {'left': left, 'right': right}
        plan = _core_plan(paper, t0, t0, path, [0.04, -0.02, 0.0, 0.0], feet=(left, right))
        _check_against_core(com_msg, gains_msg, plan, t0, 0.9)
        assert h.planner.last_cause == SENSED_FEET_CAUSE
        assert h.planner.diagnostics.warnings.get('feet') is None   # both feet sensed now
    finally:
        h.close()


def test_feet_sensed_after_t0_or_at_the_defaults_keep_the_plan(ros_context, paper):
    h = rf.Harness(ros_context, _planner(ros_context))
    try:
        h.set_time(T_START)
        _send_plan(h, plan_to_path(paper, T_START))   # t0 = now: the walk starts at once
        planned = h.planner.session.last
        feet = {'left': (0.0, 0.13, 0.0), 'right': (0.02, -0.17, 0.0)}   # default, 5 cm off
        _first_feet(h, feet, T_START, lambda: not h.planner.session.default_placed_feet)
        assert len(h.robot.com_refs) == 1 and h.planner.replans == 1
        assert h.planner.session.last is planned
        assert h.planner.session.initial_feet['right'] == Footstep('right', 0.0, -0.13)
        assert h.planner.diagnostics.warnings.get('feet') is None   # both feet sensed now
    finally:
        h.close()


def test_topic_names_are_relative(ros_context):
    node = ZmpPlannerNode(context=ros_context, namespace='robot1')
    try:
        published = {pub.topic_name for pub in node.publishers}
        subscribed = {sub.topic_name for sub in node.subscriptions}
    finally:
        node.destroy_node()
    assert {'/robot1/com_reference', '/robot1/lqr_gains', '/robot1/footstep_markers',
            '/robot1/diagnostics'} <= published
    assert subscribed >= {'/robot1/footsteps', '/robot1/com_state', '/robot1/left_foot/pose',
                          '/robot1/right_foot/pose', '/robot1/left_foot/wrench',
                          '/robot1/right_foot/wrench'}


def test_footstep_publisher_node_stamps_the_plan(ros_context, paper):
    pub = FootstepPublisherNode(context=ros_context, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('start_delay', value=2.0)])
    h = rf.Harness(ros_context)
    got = []
    h.robot.create_subscription(type(plan_to_path(paper, 1)), 'footsteps', got.append,
                                rf.LATCHED_QOS)
    h.executor.add_node(pub)
    try:
        h.spin_until(lambda: got, repeat=lambda: h.robot.publish_clock(T_START))
        msg = got[-1]
        assert time_to_ns(msg.header.stamp) == T_START + 2 * NS
        steps = path_to_steps(msg, 'world', 'l_foot', 'r_foot', 100)
        assert steps.touchdown_ns[0] == T_START + 2 * NS + int(1.8e9)
        assert len(steps.sides) == 16
    finally:
        h.executor.remove_node(pub)
        pub.destroy_node()
        h.close()
    gen = FootstepPublisherNode(context=ros_context, parameter_overrides=[
        Parameter('generate', value=True), Parameter('distance', value=1.0),
        Parameter('turn_angle_deg', value=0.0), Parameter('first_foot', value='right')])
    try:
        assert gen.published is not None and gen.plan.steps[0].side == 'right'
        assert len(gen.plan.steps) == 5
    finally:
        gen.destroy_node()


def test_footstep_publisher_publishes_while_the_sim_clock_is_held(ros_context, paper):
    """A /clock held at one value (a bridge waiting for the plan) still lets the plan out."""
    held = 1_000_000  # one 1 ms physics step in, then held: below the 50 ms retry period
    h = rf.Harness(ros_context)
    got = []
    h.robot.create_subscription(type(plan_to_path(paper, 1)), 'footsteps', got.append,
                                rf.LATCHED_QOS)
    pub = FootstepPublisherNode(context=ros_context, parameter_overrides=[
        Parameter('use_sim_time', value=True), Parameter('start_delay', value=0.5)])
    h.executor.add_node(pub)
    try:
        assert pub.published is None  # no /clock yet: nothing stamped at time zero
        h.spin_until(lambda: pub.get_clock().now().nanoseconds == held,
                     repeat=lambda: h.robot.publish_clock(held))
        h.spin_until(lambda: got, repeat=lambda: h.robot.publish_clock(held))
        # stamped on the held clock (the node then drops /clock: test_footstep_publisher)
        assert time_to_ns(got[-1].header.stamp) == held + NS // 2
    finally:
        h.executor.remove_node(pub)
        pub.destroy_node()
        h.close()


def _script(name):
    path = os.path.join(os.path.dirname(sys.executable), name)
    return path if os.path.exists(path) else shutil.which(name)


def test_console_script_subprocess_and_echo(ros_context, paper):
    exe = _script('zmp_planner')
    assert exe, 'zmp_planner console script not installed'
    proc = subprocess.Popen(
        [exe, '--ros-args', '--params-file', str(config_path('planner.yaml')),
         '-p', 'use_sim_time:=true', '-p', 'com_height:=0.9'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    h = rf.Harness(ros_context)
    try:
        r = h.robot
        h.spin_until(lambda: r.footsteps.get_subscription_count() > 0
                     and r.clock_pub.get_subscription_count() > 0, timeout=30.0)
        x0 = np.array([0.01, 0.02, 0.03, -0.01])
        t0 = T_START + NS
        path = plan_to_path(paper, t0)

        def publish():
            r.publish_clock(T_START)
            r.com.publish(rf.odom_msg(x0))
            for side, f in (('left', paper.initial_left), ('right', paper.initial_right)):
                r.pose[side].publish(rf.pose_msg(f.x, f.y, f.yaw))

        def planned_from_x0():
            if not r.com_refs:
                return False
            first = com_reference_from_msg(r.com_refs[-1])
            return bool(np.allclose(first['com'][0, :2], x0[:2], atol=1e-12))

        def publish_all():
            publish()
            if not planned_from_x0():
                r.footsteps.publish(path)  # sensors were not there yet: plan again

        h.spin_for(0.3)
        for _ in range(10):
            publish()
            h.spin_for(0.02)
        r.footsteps.publish(path)
        h.spin_until(planned_from_x0, repeat=publish_all, every=0.3, timeout=30.0)
        h.spin_until(lambda: r.gains and time_to_ns(r.gains[-1].header.stamp) == t0)
        plan = _core_plan(paper, t0, t0, path, x0)
        com, _, _ = _check_against_core(r.com_refs[-1], r.gains[-1], plan, t0, 0.9)
        drake, right = _drake_com(com, 0.9)
        assert np.abs(drake - com['com'][right, :2]).max() <= 1e-8
        echo = subprocess.run([_script('zmp-lqr-echo'), '--once', '--topic', 'com_reference',
                               '--topic', 'lqr_gains', '--timeout', '30'],
                              capture_output=True, text=True, timeout=60)
        assert echo.returncode == 0, echo.stderr
        assert 'com_reference:' in echo.stdout and 'K1 =' in echo.stdout
    finally:
        h.close()
        proc.send_signal(signal.SIGINT)
        try:
            out, _ = proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, _ = proc.communicate()
    assert proc.returncode == 0, out
    assert 'zmp_planner ready' in out


def test_latency_bench_runs_one_walk():
    """zmp-lqr-node-bench part 1 on one walk: every contact change replans (no timing checks)."""
    rclpy.init()
    try:
        result = latency_benchmark(repeats=1)
    finally:
        rclpy.try_shutdown()
    assert result['contact_changes'] == 32  # a lift-off and a touchdown per step
    assert result['points_max'] > result['points_median'] > 0
    for key in LATENCY_BENCH_KEYS:
        assert result['%s_ms_median' % key] >= 0.0
    # Drake's Plan() timed beside it solves the same problem (same COM)
    assert result['drake_com_difference_m'] < 1e-9
    assert result['ratio_median'] == pytest.approx(
        result['total_ms_median'] / result['drake_plan_ms_median'])


def test_shipped_config_holds_the_declared_defaults():
    """config/planner.yaml (what the demo and launch file load) = the declared defaults."""
    import yaml
    with open(config_path('planner.yaml')) as f:
        shipped = yaml.safe_load(f)['zmp_planner']['ros__parameters']
    assert set(shipped) == set(PARAMETERS)
    for name, (default, _, _) in PARAMETERS.items():
        assert shipped[name] == default, name


def test_sensor_callbacks_have_their_own_group(ros_context):
    """Sensors in one mutually exclusive group, everything else in the default group."""
    from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
    node = ZmpPlannerNode(context=ros_context)
    try:
        groups = {sub.topic_name.lstrip('/'): sub.callback_group for sub in node.subscriptions}
        sensors = {groups[t] for t in ('left_foot/pose', 'right_foot/pose', 'left_foot/wrench',
                                       'right_foot/wrench', 'com_state')}
        assert len(sensors) == 1
        sensor_group = sensors.pop()
        assert isinstance(sensor_group, MutuallyExclusiveCallbackGroup)
        assert sensor_group is not node.default_callback_group
        assert groups['footsteps'] is node.default_callback_group
        assert all(t.callback_group is node.default_callback_group for t in node.timers)
    finally:
        node.destroy_node()
