"""
``zmp-lqr-echo``: print readable summaries of what the planner publishes.

The no-CLI replacement for ``ros2 topic echo`` on machines without ros2cli::

    zmp-lqr-echo                      # com_reference, lqr_gains, diagnostics, footsteps
    zmp-lqr-echo --topic com_reference --once --points 5
    zmp-lqr-echo --topic diagnostics --ros-args -r __ns:=/robot

Topics are relative names (so ``__ns`` remapping works); latched topics are
subscribed with reliable + transient local QoS, so a plan published before
the echo started is still shown.  ``--once`` exits after one message of every
requested topic (or after ``--timeout`` seconds, exit code 1).
"""

import argparse
import sys
import time
from typing import List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Path
import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from zmp_lqr_ros.angles import yaw_from_quaternion
from zmp_lqr_ros.nodes.footstep_publisher import LATCHED_QOS
from zmp_lqr_ros.nodes.monitoring_messages import diagnostic_level_name
from zmp_lqr_ros.nodes.plan_messages import com_reference_from_msg, lqr_gains_from_msg
from zmp_lqr_ros.nodes.stamps_and_quaternions import time_to_ns

TOPICS = {
    'com_reference': (MultiDOFJointTrajectory, True),
    'lqr_gains': (JointTrajectory, True),
    'diagnostics': (DiagnosticArray, False),
    'footsteps': (Path, True),
    'footstep_markers': (MarkerArray, True),
}
DEFAULT_TOPICS = ['com_reference', 'lqr_gains', 'diagnostics', 'footsteps']


def _rows(n: int, count: int) -> List[int]:
    if n <= count:
        return list(range(n))
    return sorted(set(np.linspace(0, n - 1, count).round().astype(int).tolist()))


def summarize_com_reference(msg: MultiDOFJointTrajectory, points: int = 5) -> str:
    """Summarize a com_reference message."""
    d = com_reference_from_msg(msg)
    off = d['offsets_ns'] * 1e-9
    n = off.size
    lines = ['com_reference: frame %r, stamp %.9f s, %d points, time_from_start %.3f .. '
             '%.3f s, max spacing %.4f s'
             % (msg.header.frame_id, d['stamp_ns'] * 1e-9, n, off[0] if n else 0.0,
                off[-1] if n else 0.0, float(np.diff(off).max()) if n > 1 else 0.0)]
    lines.append('  %9s  %21s  %15s  %15s  %15s' % ('t [s]', 'com x y z [m]', 'com vel [m/s]',
                                                    'zmp x y [m]', 'zmp vel [m/s]'))
    for i in _rows(n, points):
        c, cv, z, zv = d['com'][i], d['com_velocity'][i], d['zmp'][i], d['zmp_velocity'][i]
        lines.append('  %9.4f  %7.4f %6.4f %6.4f  %7.4f %7.4f  %7.4f %7.4f  %7.4f %7.4f'
                     % (off[i], c[0], c[1], c[2], cv[0], cv[1], z[0], z[1], zv[0], zv[1]))
    return '\n'.join(lines)


def summarize_lqr_gains(msg: JointTrajectory, points: int = 5) -> str:
    """Summarize an lqr_gains message."""
    d = lqr_gains_from_msg(msg)
    off = d['offsets_ns'] * 1e-9
    lines = ['lqr_gains: stamp %.9f s, %d points, zmp_final (%.4f, %.4f)'
             % (d['stamp_ns'] * 1e-9, off.size, d['zmp_final'][0], d['zmp_final'][1])]
    lines.append('  K1 = ' + np.array2string(d['K1'], precision=4).replace('\n', '\n       '))
    lines.append('  S1 = ' + np.array2string(d['S1'], precision=4).replace('\n', '\n       '))
    lines.append('  %9s  %17s  %35s' % ('t [s]', 'k2 x y', 's2'))
    for i in _rows(off.size, points):
        k2, s2 = d['k2'][i], d['s2'][i]
        lines.append('  %9.4f  %8.4f %8.4f  %8.4f %8.4f %8.4f %8.4f'
                     % (off[i], k2[0], k2[1], s2[0], s2[1], s2[2], s2[3]))
    return '\n'.join(lines)


def summarize_diagnostics(msg: DiagnosticArray) -> str:
    """Summarize a DiagnosticArray."""
    lines = []
    for st in msg.status:
        lines.append('diagnostics: [%s] %s: %s' % (diagnostic_level_name(st.level),
                                                   st.name, st.message))
        for kv in st.values:
            lines.append('  %s: %s' % (kv.key, kv.value))
    return '\n'.join(lines) or 'diagnostics: (empty)'


def summarize_footsteps(msg: Path, points: int = 100) -> str:
    """Summarize a footstep Path (touchdown times relative to the plan start)."""
    t0 = time_to_ns(msg.header.stamp)
    lines = ['footsteps: frame %r, t0 %.9f s, %d poses'
             % (msg.header.frame_id, t0 * 1e-9, len(msg.poses))]
    for i in _rows(len(msg.poses), points):
        ps = msg.poses[i]
        p, q = ps.pose.position, ps.pose.orientation
        stamp = time_to_ns(ps.header.stamp)
        when = ('touchdown t0 + %.3f s' % ((stamp - t0) * 1e-9)) if stamp else 'default timing'
        lines.append('  %3d %-8s x %7.3f  y %7.3f  yaw %7.2f deg  %s'
                     % (i, ps.header.frame_id, p.x, p.y,
                        np.degrees(yaw_from_quaternion(q.x, q.y, q.z, q.w)), when))
    return '\n'.join(lines)


def summarize_markers(msg: MarkerArray) -> str:
    """Summarize a MarkerArray by namespace."""
    counts = {}
    for m in msg.markers:
        counts[m.ns or '(delete)'] = counts.get(m.ns or '(delete)', 0) + 1
    return 'footstep_markers: ' + ', '.join('%s x%d' % kv for kv in sorted(counts.items()))


def summarize(topic: str, msg, points: int) -> str:
    """Summarize one message of a known topic."""
    if topic == 'com_reference':
        return summarize_com_reference(msg, points)
    if topic == 'lqr_gains':
        return summarize_lqr_gains(msg, points)
    if topic == 'diagnostics':
        return summarize_diagnostics(msg)
    if topic == 'footsteps':
        return summarize_footsteps(msg)
    return summarize_markers(msg)


def main(argv: Optional[List[str]] = None) -> int:
    """Echo summaries until Ctrl-C (or one of each with --once)."""
    argv = sys.argv[1:] if argv is None else argv
    ros_args = rclpy.utilities.remove_ros_args(['zmp-lqr-echo'] + list(argv))[1:]
    parser = argparse.ArgumentParser(prog='zmp-lqr-echo', description=__doc__.split('\n\n')[0])
    parser.add_argument('--topic', action='append', choices=sorted(TOPICS),
                        help='topic to show (repeatable; default: %s)' % ', '.join(DEFAULT_TOPICS))
    parser.add_argument('--once', action='store_true',
                        help='exit after one message of every requested topic')
    parser.add_argument('--timeout', type=float, default=10.0,
                        help='with --once: give up after this many seconds (exit code 1)')
    parser.add_argument('--points', type=int, default=5, help='trajectory rows to print')
    opts = parser.parse_args(ros_args)
    topics = opts.topic or DEFAULT_TOPICS
    rclpy.init(args=['zmp-lqr-echo'] + list(argv))
    node = rclpy.create_node('zmp_lqr_echo')
    seen = set()

    def callback(topic):
        def cb(msg):
            try:
                text = summarize(topic, msg, opts.points)
            except ValueError as e:
                text = '%s: cannot decode: %s' % (topic, e)
            print(text, flush=True)
            seen.add(topic)
        return cb

    for topic in topics:
        kind, latched = TOPICS[topic]
        node.create_subscription(kind, topic, callback(topic), LATCHED_QOS if latched else 10)
    code = 0
    try:
        start = time.monotonic()
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.1)
            if opts.once and seen >= set(topics):
                break
            if opts.once and time.monotonic() - start > opts.timeout:
                missing = sorted(set(topics) - seen)
                print('timeout: nothing received on %s' % ', '.join(missing), file=sys.stderr)
                code = 1
                break
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())
