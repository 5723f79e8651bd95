"""
Part 1 of ``zmp-lqr-node-bench``: the replan latency of the zmp_planner node, over DDS.

A zmp_planner node (use_sim_time, its default parameters but the smallest
contact debounce) and the bench's driver node run in one process.  The
driver publishes /clock, the paper's 16-footstep plan, the foot poses and, at
every planned lift-off and touchdown, the two wrenches (0.8 ms apart) that
change that foot's contact; the node times each replan from the wrench
callback that commits the change to both plan messages published.  After
each replan Drake's ``Plan()`` on the whole plan is timed in the same
process (the same load and caches); :func:`latency_statistics` summarises.
"""

from typing import Dict, List, Optional

import numpy as np
from rclpy.parameter import Parameter

from zmp_lqr_ros.contact_detection import MIN_CONTACT_DEBOUNCE
from zmp_lqr_ros.latency_bench_drake import DrakePlan
from zmp_lqr_ros.latency_bench_results import latency_statistics, PARTS
from zmp_lqr_ros.nodes.footstep_publisher import plan_to_path
from zmp_lqr_ros.nodes.latency_bench_driver import (Driver, HOLD_NS, pose_message,
                                                    SIM_START_NS, wrench_message)
from zmp_lqr_ros.nodes.stamps_and_quaternions import NS_PER_S
from zmp_lqr_ros.nodes.zmp_planner import ZmpPlannerNode
from zmp_lqr_ros.plan_files import load_plan
from zmp_lqr_ros.planner_parameters import PARAMETERS
from zmp_lqr_ros.resources import config_path


def latency_benchmark(repeats: int = 3, sample_period: Optional[float] = None
                      ) -> Dict[str, object]:
    """Run part 1; return per-component medians (ms), Drake's Plan() times and the ratios."""
    plan = load_plan(config_path('paper_walk.yaml'))
    sample_period = PARAMETERS['sample_period'][0] if sample_period is None else sample_period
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
    d = Driver.beside(planner)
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
                d.poses[side].publish(pose_message(f.x, f.y, f.yaw, t_ns))
                d.wrenches[side].publish(wrench_message(800.0, t_ns))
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
                    d.poses[step.side].publish(pose_message(step.x + 0.01, step.y, step.yaw, ns))
                    d.spin_until(lambda: planner.session.sensed[step.side][0]
                                 == step.x + 0.01)
                before, solved_before = planner.replans, planner.session.solved_replans
                force = 800.0 if touchdown else 0.0
                # the same force again one debounce later: the change commits
                d.wrenches[step.side].publish(wrench_message(force, ns - HOLD_NS))
                d.wrenches[step.side].publish(wrench_message(force, ns))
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
        d.close()
    return latency_statistics(samples, touchdowns, points, paths, drake_times, drake_error,
                              sample_period, solved)
