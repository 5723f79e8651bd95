"""
The ``zmp_planner`` node's outputs: its latched publishers and the messages of a replan.

:class:`PlanOutputs` creates the publishers (reliable, transient local,
depth 1: ``com_reference``, ``lqr_gains``, ``com_reference_path``,
``zmp_reference_path``, ``footstep_markers``),
decides once at start-up whether the plan messages are written as CDR bytes
(the fast path, if its self-test passes) or built as message objects, and
builds and publishes them (doc/planner_node.md describes every field).
"""

import time
from typing import Dict, Optional, Tuple

from nav_msgs.msg import Path
import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from zmp_lqr_ros.nodes.monitoring_messages import footstep_markers
from zmp_lqr_ros.nodes.plan_cdr_writers import (cdr_self_test, com_reference_to_cdr,
                                                lqr_gains_to_cdr, path_to_cdr)
from zmp_lqr_ros.nodes.plan_messages import (com_reference_to_msg, lqr_gains_to_msg, path_to_msg,
                                             TrajectoryArrays)
from zmp_lqr_ros.trajectory_samples import LEFT_LIMIT_NS, Replan

LATCHED_QOS = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)


def trajectory_arrays(replan: Replan, epoch_ns: int) -> TrajectoryArrays:
    """Return a replan's samples as message arrays stamped on the node clock."""
    s = replan.samples
    return TrajectoryArrays(
        epoch_ns + s.start_ns, s.offsets_ns, s.com, s.com_velocity, s.com_acceleration, s.zmp,
        s.zmp_velocity, s.zmp_acceleration, s.com_z, s.gains, zmp_z=s.ground_z)


def path_points(offsets_ns: np.ndarray) -> np.ndarray:
    """Mask of the points without the left-limit points (1 us before a break)."""
    keep = np.ones(offsets_ns.size, dtype=bool)
    keep[:-1] = np.diff(offsets_ns) > LEFT_LIMIT_NS
    return keep


class PlanOutputs:
    """The planner's publishers and the messages it publishes on them."""

    def __init__(self, node) -> None:
        """Create the publishers on ``node``; run the CDR self-test (a WARN if it fails)."""
        self.pub_com = node.create_publisher(MultiDOFJointTrajectory, 'com_reference',
                                             LATCHED_QOS)
        self.pub_gains = node.create_publisher(JointTrajectory, 'lqr_gains', LATCHED_QOS)
        self.pub_com_path = node.create_publisher(Path, 'com_reference_path', LATCHED_QOS)
        self.pub_zmp_path = node.create_publisher(Path, 'zmp_reference_path', LATCHED_QOS)
        self.pub_markers = node.create_publisher(MarkerArray, 'footstep_markers', LATCHED_QOS)
        self.markers_due = False    # a replan since the last footstep_markers
        mismatch = cdr_self_test()
        self.fast_serialization = mismatch is None
        if mismatch:
            node.get_logger().warn('CDR fast path disabled (%s): publishing message objects'
                                   % mismatch)

    def publish_replan(self, replan: Replan, epoch_ns: int, frame: str, received: float,
                       cpu_start: Optional[float]) -> Tuple[Dict[str, float], float]:
        """
        Publish com_reference and lqr_gains of a replan, then its paths.

        Returns the replan's timed parts (s, :data:`~zmp_lqr_ros.planner_statistics.LATENCY_KEYS`:
        its own, ``message``, ``publish``, ``total`` from the wall clock ``received``,
        ``cpu`` from this thread's CPU time ``cpu_start``, 0 without one) and the paths'
        time (s).
        """
        c0 = time.perf_counter()
        arrays = trajectory_arrays(replan, epoch_ns)
        if self.fast_serialization:
            com, gains = com_reference_to_cdr(arrays, frame), lqr_gains_to_cdr(arrays, frame)
        else:
            com, gains = com_reference_to_msg(arrays, frame), lqr_gains_to_msg(arrays, frame)
        c1 = time.perf_counter()
        self.pub_com.publish(com)       # then the gains: the bridge pairs them by stamp
        self.pub_gains.publish(gains)
        cpu_end = time.thread_time()
        c2 = time.perf_counter()
        latency = dict(replan.durations, message=c1 - c0, publish=c2 - c1, total=c2 - received,
                       cpu=cpu_end - (cpu_end if cpu_start is None else cpu_start))
        self.markers_due = True
        self.publish_paths(arrays, frame)
        return latency, time.perf_counter() - c2

    def publish_paths(self, arrays: TrajectoryArrays, frame: str) -> None:
        """Publish com_reference_path and zmp_reference_path (RViz) at the plan's points."""
        keep = path_points(arrays.offsets_ns)
        offsets = arrays.offsets_ns[keep]
        build = path_to_cdr if self.fast_serialization else path_to_msg
        self.pub_com_path.publish(build(arrays.stamp_ns, frame, offsets, arrays.com[keep],
                                        arrays.com_z))
        self.pub_zmp_path.publish(build(arrays.stamp_ns, frame, offsets, arrays.zmp[keep],
                                        arrays.zmp_z))

    def publish_markers(self, session, frame: str, epoch_ns: int) -> None:
        """Publish footstep_markers: the steps still to take, the sensed ones, ZMP and COM."""
        last = session.last
        if last is None:
            return
        self.markers_due = False
        steps = session.steps[last.steps_taken:]
        planned = np.array([[f.x, f.y, f.yaw] for f in steps]).reshape(-1, 3)
        sensed = np.array([[x, y, yaw] for _, _, x, y, yaw in session.sensed_touchdowns])
        stride = max(1, last.samples.times.size // 200)
        self.pub_markers.publish(footstep_markers(
            frame, epoch_ns + last.samples.start_ns, planned, [f.side for f in steps],
            sensed.reshape(-1, 3), last.samples.zmp[::stride], last.samples.com[::stride],
            ground_z=last.samples.ground_z, com_z=last.samples.com_z))
