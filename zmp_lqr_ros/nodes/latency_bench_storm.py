"""
Part 2 of ``zmp-lqr-node-bench``: a storm of contact changes against the zmp_planner node.

A separate process (this module run as a script) publishes /clock and floods
``left_foot/wrench`` with contact changes that each hold for 0.8 ms (1,000
changes per simulated second, simulated time running at wall speed) and ends
with a lift-off.  :func:`sustain_benchmark` runs the planner (recording the
send-to-callback lag of each wrench) against it and reports messages sent /
received (the sensor QoS keeps only the last few, so nothing queues without
bound), contact changes committed, replans (bounded by
``min_replan_interval``: the rest are coalesced), the final contact state,
and the lag in the first and last second (not growing = not falling behind).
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
from geometry_msgs.msg import WrenchStamped
import numpy as np
import rclpy
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from zmp_lqr_ros.contact_detection import MIN_CONTACT_DEBOUNCE
from zmp_lqr_ros.nodes.footstep_publisher import plan_to_path
from zmp_lqr_ros.nodes.latency_bench_driver import (Driver, HOLD_NS, pose_message,
                                                    SIM_START_NS, wrench_message)
from zmp_lqr_ros.nodes.sensing_messages import normal_force_from_cdr
from zmp_lqr_ros.nodes.stamps_and_quaternions import NS_PER_S
from zmp_lqr_ros.nodes.zmp_planner import ZmpPlannerNode
from zmp_lqr_ros.plan_files import load_plan
from zmp_lqr_ros.planner_parameters import PARAMETERS
from zmp_lqr_ros.resources import config_path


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


def flood(rate: float, seconds: float, start_ns: int) -> None:
    """
    Child process of part 2: contact changes of the left foot, each held one debounce.

    Change i: /clock at start + i / rate, then the new force stamped there and
    again HOLD_NS later (so that it commits; below 1 / rate); simulated time
    runs at wall speed.  Ends with a lift-off held 0.1 s (the final state).
    """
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
        pub.publish(wrench_message(force, ns, time.monotonic()))
        pub.publish(wrench_message(force, ns + hold_ns, time.monotonic()))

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
        pub.publish(wrench_message(0.0, ns, time.monotonic()))
    print(json.dumps({'sent': sent, 'seconds': time.monotonic() - start,
                      'sim_seconds': (n * step_ns + 100_000_000) * 1e-9}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def sustain_benchmark(rate: float = 1000.0, seconds: float = 3.0) -> Dict[str, object]:
    """Run part 2 with a flood process; return counts, rates, lag and the final state."""
    plan = load_plan(config_path('paper_walk.yaml'))
    planner = _BenchPlanner(parameter_overrides=[
        Parameter('use_sim_time', value=True),
        Parameter('contact_debounce', value=MIN_CONTACT_DEBOUNCE)])
    d = Driver.beside(planner)
    child = None
    try:
        t_ns = SIM_START_NS
        d.set_time(t_ns)
        for side, f in (('left', plan.initial_left), ('right', plan.initial_right)):
            d.poses[side].publish(pose_message(f.x, f.y, f.yaw, t_ns))
            d.wrenches[side].publish(wrench_message(800.0, t_ns))
        d.spin_until(lambda: all(planner.detectors[s].in_contact for s in ('left', 'right')))
        before = planner.replans
        d.path.publish(plan_to_path(plan, t_ns))
        d.spin_until(lambda: planner.replans > before)
        start_ns = t_ns + 5 * NS_PER_S  # mid-walk: every change asks for a replan
        d.set_time(start_ns)
        replans0, changes0 = planner.replans, planner.contact_changes
        coalesced0, deferred0 = planner.coalesced_replans, planner.deferred_replans
        child = subprocess.Popen(
            [sys.executable, '-m', 'zmp_lqr_ros.nodes.latency_bench_storm',
             '--rate', str(rate), '--seconds', str(seconds), '--start-ns', str(start_ns)],
            stdout=subprocess.PIPE, text=True, env=dict(os.environ))
        start = time.monotonic()
        while child.poll() is None and time.monotonic() - start < seconds + 30.0:
            d.executor.spin_once(timeout_sec=0.01)
        end_wall = time.monotonic()
        for _ in range(20):  # drain whatever is left
            d.executor.spin_once(timeout_sec=0.01)
        report = json.loads(child.stdout.read().strip().splitlines()[-1])
    finally:
        if child is not None and child.poll() is None:
            child.kill()
        d.close()
    lags = np.array(planner.wrench_lags)
    t_first, t_last = lags[0, 0], lags[-1, 0]
    first = lags[lags[:, 0] < t_first + 1.0, 1] * 1e3
    last = lags[lags[:, 0] > t_last - 1.0, 1] * 1e3
    replans = planner.replans - replans0
    sim_seconds = report['sim_seconds']
    interval = PARAMETERS['min_replan_interval'][0]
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
    """Run the flood (the child process of :func:`sustain_benchmark`)."""
    parser = argparse.ArgumentParser(description=flood.__doc__.strip().split('\n')[0])
    parser.add_argument('--rate', type=float, default=1000.0, help='changes per s')
    parser.add_argument('--seconds', type=float, default=3.0, help='duration (s)')
    parser.add_argument('--start-ns', type=int, default=0, help='clock of the first change')
    opts = parser.parse_args(argv)
    flood(opts.rate, opts.seconds, opts.start_ns)
    return 0


if __name__ == '__main__':
    sys.exit(main())
