"""
``zmp-lqr-node-bench``: replan latency and throughput of the zmp_planner node.

Part 1 (latency, in-process, :mod:`~zmp_lqr_ros.nodes.latency_bench_walk`):
a zmp_planner node and a driver node in one process, over DDS, on the
paper's 16-footstep plan; for each contact change the node measures from the
entry of the wrench callback that commits the change to both com_reference
and lqr_gains published, with the breakdown: spline (ZMP reference rebuild
and truncation), solve (ZmpLqr.solve), sample (evaluating the plan on its
points), message (CDR bytes from the arrays), publish, and other (the rest
of the total: decoding the wrench, contact detection, Python overhead);
``paths`` (com_reference_path and zmp_reference_path, published after the
two plan messages) is reported beside, outside the total.  After each
replan the same process times one call of Drake's ``ZmpPlanner.Plan`` on
the whole paper plan (35 segments, same Q, R, height; its COM checked
against ours once), so both see the same load and caches, and the ratios
node / Drake are printed.

Part 2 (storm, :mod:`~zmp_lqr_ros.nodes.latency_bench_storm`): a separate
process floods ``left_foot/wrench`` with 1,000 contact changes per
simulated second; reported: messages sent / received, contact changes
committed, replans (bounded by ``min_replan_interval``), the final contact
state and the send-to-callback lag in the first and last second.

This module is the command line: it runs the parts and prints their report
(:mod:`~zmp_lqr_ros.latency_bench_results`).
"""

import argparse
import json
import os
import sys
from typing import List, Optional

from zmp_lqr_ros.latency_bench_results import latency_report, storm_report
from zmp_lqr_ros.nodes.latency_bench_storm import sustain_benchmark
from zmp_lqr_ros.nodes.latency_bench_walk import latency_benchmark


def main(argv: Optional[List[str]] = None) -> int:
    """Run the benchmark and print the numbers."""
    parser = argparse.ArgumentParser(prog='zmp-lqr-node-bench', description=__doc__.split(
        '\n\n')[0])
    parser.add_argument('--repeats', type=int, default=3, help='walks of 32 contact changes')
    parser.add_argument('--rate', type=float, default=1000.0, help='sustain: changes per s')
    parser.add_argument('--seconds', type=float, default=3.0, help='sustain: duration (s)')
    parser.add_argument('--skip-sustain', action='store_true')
    parser.add_argument('--json', help='also write the results to this file')
    opts = parser.parse_args(argv)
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
        print('\n'.join(latency_report(lat)))
        result = {'latency': lat}
        if not opts.skip_sustain:
            sus = sustain_benchmark(opts.rate, opts.seconds)
            result['sustain'] = sus
            print('\n'.join(storm_report(sus)))
        if opts.json:
            with open(opts.json, 'w') as f:
                json.dump(result, f, indent=2)
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
