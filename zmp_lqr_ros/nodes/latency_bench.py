"""
``zmp-lqr-node-bench``: replan latency and throughput of the zmp_planner node.

Part 1 (latency, in-process): a zmp_planner node (use_sim_time, its
default parameters but the smallest contact debounce) and a driver node in
one process, over DDS.  The driver publishes /clock, the paper's
16-footstep plan, the foot poses and, at every planned lift-off and
touchdown, the two wrenches (0.8 ms apart) that change that foot's
contact.  For each contact change the node measures from the entry of the
wrench callback that commits the change to both com_reference and
lqr_gains published, with the breakdown: spline (ZMP reference rebuild and
truncation), solve (ZmpLqr.solve), sample (evaluating the plan on its
points), message (CDR bytes from the arrays), publish, and other (the rest
of the total: decoding the wrench, contact detection, Python overhead);
``paths`` (com_reference_path and zmp_reference_path, published after the
two plan messages) is reported beside, outside the total.  After each
replan the same process times one call of Drake's ``ZmpPlanner.Plan`` on
the whole paper plan (35 segments, same Q, R, height; its COM checked
against ours once), so both see the same load and caches, and the ratios
node / Drake are printed.

Part 2 (storm): a separate process publishes /clock and floods
``left_foot/wrench`` with contact changes that each hold for 0.8 ms
(1,000 changes per simulated second, simulated time running at wall speed)
and ends with a lift-off; reported: messages sent / received (the sensor QoS
keeps only the last few, so nothing queues without bound), contact changes
committed, replans (bounded by ``min_replan_interval``: the rest are
coalesced), the final contact state, and the lag from send to the callback
in the first and last second (not growing = not falling behind).
"""

import argparse
import json
import math
import os
import subprocess
import sys
import time
from typing import Dict, List, Optional

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from zmp_lqr_ros.nodes.footstep_publisher import plan_to_path
from zmp_lqr_ros.nodes.sensing_messages import COM_FRAME, normal_force_from_cdr
from zmp_lqr_ros.nodes.stamps_and_quaternions import NS_PER_S, ns_to_time, quaternion_from_yaw
from zmp_lqr_ros.nodes.zmp_planner import LATCHED_QOS, ZmpPlannerNode
from zmp_lqr_ros.plan_files import load_plan
from zmp_lqr_ros.planner_parameters import PARAMETERS
from zmp_lqr_ros.contact_detection import MIN_CONTACT_DEBOUNCE
from zmp_lqr_ros.resources import config_path

SIM_START_NS = 1000 * NS_PER_S
# a change is held this long (stamps) so that it commits with the smallest debounce
HOLD_NS = int(round(1.6 * MIN_CONTACT_DEBOUNCE * 1e9))
PARTS = ('spline', 'solve', 'sample', 'message', 'publish')
KEYS = PARTS + ('other', 'total')  # other: decode, contact detection, callback overhead


def _default(name: str):
    return PARAMETERS[name][0]


class DrakePlan:
    """Drake's ZmpPlanner.Plan on a plan's whole ZMP reference, with the node's parameters."""

    def __init__(self, reference, x0: np.ndarray):
        try:
            from pydrake.planning import ZmpPlanner
            from pydrake.trajectories import PiecewisePolynomial
        except ImportError as err:
            raise RuntimeError('zmp-lqr-node-bench compares with Drake: pip install drake '
                               '(%s)' % err) from None
        if reference.degree != 1:
            raise ValueError('the Drake comparison needs the linear ZMP reference')
        knots = np.vstack([reference.coefs[:, 0], reference.value(reference.breaks[-1])])
        self.zmp = PiecewisePolynomial.FirstOrderHold(reference.breaks, knots.T)
        self.x0 = np.asarray(x0, dtype=float)
        self.height, self.gravity = _default('com_height'), _default('gravity')
        self.Q = np.reshape(_default('zmp_weight'), (2, 2))
        self.R = np.reshape(_default('input_weight'), (2, 2))
        self.planner = ZmpPlanner()
        self.reference = reference

    def plan(self) -> float:
        """Run Plan() once; return its wall time (s)."""
        start = time.perf_counter()
        self.planner.Plan(self.zmp, self.x0, self.height, self.gravity, self.Q, self.R)
        return time.perf_counter() - start

    def com_difference(self) -> float:
        """Largest COM distance between Drake's plan and ZmpLqr's on 200 times (m)."""
        from zmp_lqr_ros.lqr import ZmpLqr
        ours = ZmpLqr(self.height, self.Q, self.R, self.gravity).solve(
            self.reference.breaks, self.reference.coefs, self.x0)
        self.plan()
        t = np.linspace(self.reference.breaks[0], self.reference.breaks[-1], 200)
        nominal = self.planner.get_nominal_com()
        theirs = np.array([nominal.value(ti).ravel() for ti in t])
        return float(np.abs(theirs - ours.com(t)).max())


class _BenchPlanner(ZmpPlannerNode):
    """Planner that also records the send-to-callback lag of flood messages."""

    def __init__(self, **kw):
        super().__init__(**kw)
        self.wrench_lags: List[tuple] = []

    def _on_wrench(self, side, data):
        sent = normal_force_from_cdr(data)[2]   # the flood's send time
        if sent > 0.0:
            now = time.monotonic()
            if len(self.wrench_lags) < 1_000_000:
                self.wrench_lags.append((now, now - sent))
        super()._on_wrench(side, data)


def _pose(x: float, y: float, yaw: float, stamp_ns: int) -> PoseStamped:
    ps = PoseStamped()
    ps.header.frame_id = 'world'
    ps.header.stamp = ns_to_time(stamp_ns)
    ps.pose.position.x, ps.pose.position.y = float(x), float(y)
    ps.pose.orientation = quaternion_from_yaw(float(yaw))
    return ps


def _wrench(force: float, stamp_ns: int, sent: float = 0.0) -> WrenchStamped:
    w = WrenchStamped()
    w.header.frame_id = 'world'
    w.header.stamp = ns_to_time(stamp_ns)
    w.wrench.force.z = float(force)
    w.wrench.torque.x = float(sent)
    return w


class Driver:
    """Publishes clock, plan, feet and wrenches; spins until the planner reacts."""

    def __init__(self, planner: ZmpPlannerNode, executor: SingleThreadedExecutor, node):
        self.planner, self.executor, self.node = planner, executor, node
        self.clock = node.create_publisher(Clock, '/clock', 10)
        self.path = node.create_publisher(Path, 'footsteps', LATCHED_QOS)
        self.poses = {s: node.create_publisher(PoseStamped, '%s_foot/pose' % s, 10)
                      for s in ('left', 'right')}
        self.wrenches = {s: node.create_publisher(WrenchStamped, '%s_foot/wrench' % s, 10)
                         for s in ('left', 'right')}
        self.com = node.create_publisher(Odometry, 'com_state', 10)

    def publish_com(self, x0, stamp_ns: int) -> None:
        """Publish a COM state [x, y, xd, yd] and wait until the planner has it."""
        odom = Odometry()
        odom.header.frame_id = 'world'
        odom.child_frame_id = COM_FRAME
        odom.header.stamp = ns_to_time(stamp_ns)
        odom.pose.pose.position.x, odom.pose.pose.position.y = float(x0[0]), float(x0[1])
        odom.pose.pose.position.z = 1.0
        odom.twist.twist.linear.x, odom.twist.twist.linear.y = float(x0[2]), float(x0[3])
        self.com.publish(odom)
        target = np.asarray(x0, dtype=float)
        self.spin_until(lambda: self.planner.session.com_state is not None
                        and np.array_equal(self.planner.session.com_state, target))

    def spin_until(self, condition, timeout: float = 5.0) -> None:
        end = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > end:
                raise RuntimeError('timed out waiting for the planner')
            self.executor.spin_once(timeout_sec=0.01)

    def set_time(self, ns: int) -> None:
        self.clock.publish(Clock(clock=Time(sec=ns // NS_PER_S,
                                            nanosec=ns % NS_PER_S)))
        self.spin_until(lambda: self.planner.now_ns() == ns)


def latency_benchmark(repeats: int = 3, sample_period: Optional[float] = None
                      ) -> Dict[str, object]:
    """Run part 1; return per-component medians (ms), Drake's Plan() times and the ratios."""
    import rclpy
    plan = load_plan(config_path('paper_walk.yaml'))
    sample_period = _default('sample_period') if sample_period is None else sample_period
    drake = DrakePlan(plan.zmp_reference(t0=0.0), np.array([
        0.5 * (plan.initial_left.x + plan.initial_right.x),
        0.5 * (plan.initial_left.y + plan.initial_right.y), 0.0, 0.0]))
    drake_error = drake.com_difference()
    drake_times: List[float] = []
    paths: List[float] = []
    planner = ZmpPlannerNode(parameter_overrides=[
        Parameter('use_sim_time', value=True),
        Parameter('contact_debounce', value=MIN_CONTACT_DEBOUNCE),
        Parameter('sample_period', value=sample_period)])
    node = rclpy.create_node('zmp_lqr_bench_driver')
    ex = SingleThreadedExecutor()
    ex.add_node(planner)
    ex.add_node(node)
    d = Driver(planner, ex, node)
    samples: List[Dict[str, float]] = []
    points: List[int] = []
    touchdowns: List[bool] = []
    solved = 0      # the replans among the measured ones that solved their reference
    try:
        for r in range(repeats):
            t_ns = SIM_START_NS + r * 100 * NS_PER_S
            d.set_time(t_ns)
            feet = {'left': plan.initial_left, 'right': plan.initial_right}
            for side, f in feet.items():
                d.poses[side].publish(_pose(f.x, f.y, f.yaw, t_ns))
                d.wrenches[side].publish(_wrench(800.0, t_ns))
            d.spin_until(lambda: all(planner.session.sensed[s] is not None
                                     and planner.session.sensed[s][:2] == (f.x, f.y)
                                     and planner.detectors[s].in_contact
                                     for s, f in feet.items()))
            t0 = t_ns + NS_PER_S // 2
            before = planner.replans
            d.path.publish(plan_to_path(plan, t0))
            d.spin_until(lambda: planner.replans > before)
            ref = plan.zmp_reference(t0=0.0)
            events = []
            for i, step in enumerate(plan.steps):
                events.append((ref.schedule.liftoff_times[i], step, False))
                events.append((ref.schedule.touchdown_times[i], step, True))
            for t_event, step, touchdown in events:
                ns = t0 + int(round(t_event * 1e9)) + 1_000_000
                d.set_time(ns)
                nominal = planner.session.last.plan.com_state((ns - planner._epoch_ns) * 1e-9)
                d.publish_com(nominal + np.array([0.002, -0.001, 0.0, 0.0]), ns)
                if touchdown:
                    d.poses[step.side].publish(_pose(step.x + 0.01, step.y, step.yaw, ns))
                    d.spin_until(lambda: planner.session.sensed[step.side][0]
                                 == step.x + 0.01)
                before, solved_before = planner.replans, planner.session.solved_replans
                force = 800.0 if touchdown else 0.0
                d.wrenches[step.side].publish(_wrench(force, ns - HOLD_NS))
                d.wrenches[step.side].publish(_wrench(force, ns))  # held one debounce: commits
                d.spin_until(lambda: planner.replans > before)
                solved += planner.session.solved_replans - solved_before
                sample = dict(planner.last_latency)
                sample['other'] = sample['total'] - sum(sample[k] for k in PARTS)
                samples.append(sample)
                touchdowns.append(touchdown)
                paths.append(planner.path_seconds)
                points.append(int(planner.session.last.samples.offsets_ns.size))
                drake_times.append(drake.plan())  # interleaved: the same load and caches
    finally:
        ex.shutdown()
        planner.destroy_node()
        node.destroy_node()
    out = {'contact_changes': len(samples), 'points_median': float(np.median(points)),
           'points_max': int(max(points)), 'sample_period': sample_period,
           'solved_replans': solved}
    for key in KEYS:
        vals = np.array([s[key] for s in samples]) * 1e3
        out['%s_ms_median' % key] = float(np.median(vals))
    tot = np.array([s['total'] for s in samples]) * 1e3
    landed = np.array(touchdowns)
    for key in KEYS:  # touchdowns move a placement (a new reference); lift-offs do not
        vals = np.array([s[key] for s in samples]) * 1e3
        out['%s_ms_median_touchdown' % key] = float(np.median(vals[landed]))
        out['%s_ms_median_liftoff' % key] = float(np.median(vals[~landed]))
    out['total_ms_p90'] = float(np.percentile(tot, 90))
    out['total_ms_p99'] = float(np.percentile(tot, 99))
    out['total_ms_max'] = float(tot.max())
    out['paths_ms_median'] = float(np.median(paths) * 1e3)
    dr = np.array(drake_times) * 1e3
    out['drake_plan_ms_median'] = float(np.median(dr))
    out['drake_plan_ms_p99'] = float(np.percentile(dr, 99))
    out['drake_com_difference_m'] = drake_error
    out['ratio_median'] = out['total_ms_median'] / out['drake_plan_ms_median']
    out['ratio_p99'] = out['total_ms_p99'] / out['drake_plan_ms_median']
    return out


def _flood(rate: float, seconds: float, start_ns: int) -> None:
    """
    Child process of part 2: contact changes of the left foot, each held one debounce.

    Change i: /clock at start + i / rate, then the new force stamped there and
    again HOLD_NS later (so that it commits; below 1 / rate); simulated time
    runs at wall speed.  Ends with a lift-off held 0.1 s (the final state).
    """
    import rclpy
    rclpy.init()
    node = rclpy.create_node('zmp_lqr_bench_flood')
    pub = node.create_publisher(WrenchStamped, 'left_foot/wrench', 10)
    clock = node.create_publisher(Clock, '/clock', 10)
    end = time.monotonic() + 10.0
    while pub.get_subscription_count() == 0 and time.monotonic() < end:
        time.sleep(0.01)
    time.sleep(0.2)
    n = int(rate * seconds)
    step_ns = int(round(1e9 / rate))
    start = time.monotonic()
    sent = 0

    def change(i: int, force: float, hold_ns: int) -> None:
        ns = start_ns + i * step_ns
        clock.publish(Clock(clock=Time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)))
        pub.publish(_wrench(force, ns, time.monotonic()))
        pub.publish(_wrench(force, ns + hold_ns, time.monotonic()))

    for i in range(n):
        delay = start + i / rate - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        change(i, 800.0 if i % 2 else 0.0, HOLD_NS)  # i even: lift-off
        sent += 1
    if n % 2 == 0:  # the last change was a touchdown: end with a lift-off
        change(n, 0.0, HOLD_NS)
        sent += 1
        n += 1
    for k in range(1, 11):  # hold the lift-off for 0.1 s of clock (the deferred replan)
        time.sleep(0.01)
        ns = start_ns + n * step_ns + k * 10_000_000
        clock.publish(Clock(clock=Time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)))
        pub.publish(_wrench(0.0, ns, time.monotonic()))
    print(json.dumps({'sent': sent, 'seconds': time.monotonic() - start,
                      'sim_seconds': (n * step_ns + 100_000_000) * 1e-9}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def sustain_benchmark(rate: float = 1000.0, seconds: float = 3.0) -> Dict[str, object]:
    """Run part 2 with a flood process; return counts, rates, lag and the final state."""
    import rclpy
    plan = load_plan(config_path('paper_walk.yaml'))
    planner = _BenchPlanner(parameter_overrides=[
        Parameter('use_sim_time', value=True),
        Parameter('contact_debounce', value=MIN_CONTACT_DEBOUNCE)])
    node = rclpy.create_node('zmp_lqr_bench_driver')
    ex = SingleThreadedExecutor()
    ex.add_node(planner)
    ex.add_node(node)
    d = Driver(planner, ex, node)
    child = None
    try:
        t_ns = SIM_START_NS
        d.set_time(t_ns)
        for side, f in (('left', plan.initial_left), ('right', plan.initial_right)):
            d.poses[side].publish(_pose(f.x, f.y, f.yaw, t_ns))
            d.wrenches[side].publish(_wrench(800.0, t_ns))
        d.spin_until(lambda: all(planner.detectors[s].in_contact for s in ('left', 'right')))
        before = planner.replans
        d.path.publish(plan_to_path(plan, t_ns))
        d.spin_until(lambda: planner.replans > before)
        start_ns = t_ns + 5 * NS_PER_S  # mid-walk: every change asks for a replan
        d.set_time(start_ns)
        replans0, changes0 = planner.replans, planner.contact_changes
        coalesced0, deferred0 = planner.coalesced_replans, planner.deferred_replans
        child = subprocess.Popen(
            [sys.executable, '-m', 'zmp_lqr_ros.nodes.latency_bench', '--_flood',
             '--rate', str(rate), '--seconds', str(seconds), '--_start-ns', str(start_ns)],
            stdout=subprocess.PIPE, text=True, env=dict(os.environ))
        start = time.monotonic()
        while child.poll() is None and time.monotonic() - start < seconds + 30.0:
            ex.spin_once(timeout_sec=0.01)
        end_wall = time.monotonic()
        for _ in range(20):  # drain whatever is left
            ex.spin_once(timeout_sec=0.01)
        report = json.loads(child.stdout.read().strip().splitlines()[-1])
    finally:
        if child is not None and child.poll() is None:
            child.kill()
        ex.shutdown()
        planner.destroy_node()
        node.destroy_node()
    lags = np.array(planner.wrench_lags)
    t_first, t_last = lags[0, 0], lags[-1, 0]
    first = lags[lags[:, 0] < t_first + 1.0, 1] * 1e3
    last = lags[lags[:, 0] > t_last - 1.0, 1] * 1e3
    replans = planner.replans - replans0
    sim_seconds = report['sim_seconds']
    interval = _default('min_replan_interval')
    return {
        'rate_hz': rate, 'sent': report['sent'], 'received': int(lags.shape[0]),
        'contact_changes': planner.contact_changes - changes0,
        'replans': replans, 'sim_seconds': sim_seconds,
        'replans_per_sim_s': replans / sim_seconds,
        'replan_bound': int(math.floor(sim_seconds / interval)) + 1,
        'min_replan_interval': interval,
        'coalesced_replans': planner.coalesced_replans - coalesced0,
        'deferred_replans': planner.deferred_replans - deferred0,
        'lag_ms_median_first_second': float(np.median(first)),
        'lag_ms_median_last_second': float(np.median(last)),
        'lag_ms_max': float(lags[:, 1].max() * 1e3),
        'final_contact_left': planner.detectors['left'].in_contact,
        'final_contact_state_ok': (planner.detectors['left'].in_contact is False
                                   and planner.session.contact['left'] is False
                                   and planner.last_cause.startswith('left lift-off')),
        'final_replan_cause': planner.last_cause,
        'wall_s': end_wall - start,
    }


def main(argv: Optional[List[str]] = None) -> int:
    """Run the benchmark and print the numbers."""
    parser = argparse.ArgumentParser(prog='zmp-lqr-node-bench', description=__doc__.split(
        '\n\n')[0])
    parser.add_argument('--repeats', type=int, default=3, help='walks of 32 contact changes')
    parser.add_argument('--rate', type=float, default=1000.0, help='sustain: changes per s')
    parser.add_argument('--seconds', type=float, default=3.0, help='sustain: duration (s)')
    parser.add_argument('--skip-sustain', action='store_true')
    parser.add_argument('--json', help='also write the results to this file')
    parser.add_argument('--_flood', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--_start-ns', type=int, default=0, help=argparse.SUPPRESS)
    opts = parser.parse_args(argv)
    if opts._flood:
        _flood(opts.rate, opts.seconds, opts._start_ns)
        return 0
    import rclpy
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if 'ROS_DOMAIN_ID' not in os.environ:
        os.environ['ROS_DOMAIN_ID'] = str(150 + os.getpid() % 60)  # keep off others' nodes
    rclpy.init()
    try:
        try:
            lat = latency_benchmark(opts.repeats)
        except RuntimeError as err:
            print(err, file=sys.stderr)
            return 1
        print('Replan latency, contact change received -> com_reference + lqr_gains published')
        print('(16-footstep paper plan, sample_period %g s, %d contact changes, %.0f points '
              'median, %d max; %d of them solved, the others restarted)'
              % (lat['sample_period'], lat['contact_changes'], lat['points_median'],
                 lat['points_max'], lat['solved_replans']))
        print('  %-8s %8s %10s %10s' % ('part', 'median', 'touchdown', 'lift-off'))
        for key in KEYS:
            print('  %-8s %6.3f ms %7.3f ms %7.3f ms'
                  % (key, lat['%s_ms_median' % key], lat['%s_ms_median_touchdown' % key],
                     lat['%s_ms_median_liftoff' % key]))
        print('  total p90 %.3f ms, p99 %.3f ms, max %.3f ms'
              % (lat['total_ms_p90'], lat['total_ms_p99'], lat['total_ms_max']))
        print('  (after the total: paths %.3f ms median)' % lat['paths_ms_median'])
        print("Drake ZmpPlanner.Plan() on the whole paper plan, interleaved: median %.3f ms, "
              "p99 %.3f ms (COM vs ZmpLqr within %.1e m)"
              % (lat['drake_plan_ms_median'], lat['drake_plan_ms_p99'],
                 lat['drake_com_difference_m']))
        print('  node replan / Drake Plan(): median %.2fx (goal <= 1.0), p99 %.2fx of '
              "Drake's median (goal <= 3)" % (lat['ratio_median'], lat['ratio_p99']))
        result = {'latency': lat}
        if not opts.skip_sustain:
            sus = sustain_benchmark(opts.rate, opts.seconds)
            result['sustain'] = sus
            print('Storm: %(sent)d contact changes sent at %(rate_hz).0f/s (%(sim_seconds).2f s '
                  'simulated), %(received)d wrenches received (sensor QoS keeps the latest), '
                  '%(contact_changes)d changes committed' % sus)
            print('  %(replans)d replans (%(replans_per_sim_s).1f per simulated s; bound '
                  '%(replan_bound)d for min_replan_interval %(min_replan_interval)g s), '
                  '%(coalesced_replans)d of them coalesced, %(deferred_replans)d deferred' % sus)
            print('  final contact state: left in contact = %s (expected False), last replan: '
                  '%r -> %s' % (sus['final_contact_left'], sus['final_replan_cause'],
                                'correct' if sus['final_contact_state_ok'] else 'WRONG'))
            print('  send->callback lag median: first second %.2f ms, last second %.2f ms; '
                  'max %.2f ms' % (sus['lag_ms_median_first_second'],
                                   sus['lag_ms_median_last_second'], sus['lag_ms_max']))
        if opts.json:
            with open(opts.json, 'w') as f:
                json.dump(result, f, indent=2)
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
