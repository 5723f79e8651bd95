"""
The DDS driver of ``zmp-lqr-node-bench``: publishes the clock, the plan, feet and wrenches.

:class:`Driver` owns a ROS node beside the zmp_planner node under test, in
one executor: it publishes /clock (simulated time), the footstep plan, the
foot poses, the COM state and the foot wrenches, and spins until the planner
has reacted.  :func:`pose_message` and :func:`wrench_message` build the
sensor messages (a wrench carries its wall send time in ``torque.x``, for
the storm's lag).
"""

import time

from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock

from zmp_lqr_ros.contact_detection import MIN_CONTACT_DEBOUNCE
from zmp_lqr_ros.nodes.sensing_messages import COM_FRAME
from zmp_lqr_ros.nodes.stamps_and_quaternions import NS_PER_S, ns_to_time, quaternion_from_yaw
from zmp_lqr_ros.nodes.zmp_planner import LATCHED_QOS, ZmpPlannerNode

SIM_START_NS = 1000 * NS_PER_S
# a change is held this long (stamps) so that it commits with the smallest debounce
HOLD_NS = int(round(1.6 * MIN_CONTACT_DEBOUNCE * 1e9))


def pose_message(x: float, y: float, yaw: float, stamp_ns: int) -> PoseStamped:
    """Return a sole pose in the world frame stamped stamp_ns."""
    ps = PoseStamped()
    ps.header.frame_id = 'world'
    ps.header.stamp = ns_to_time(stamp_ns)
    ps.pose.position.x, ps.pose.position.y = float(x), float(y)
    ps.pose.orientation = quaternion_from_yaw(float(yaw))
    return ps


def wrench_message(force: float, stamp_ns: int, sent: float = 0.0) -> WrenchStamped:
    """Return a foot wrench of normal force ``force`` (N), its send time in torque.x."""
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

    @classmethod
    def beside(cls, planner: ZmpPlannerNode) -> 'Driver':
        """Create the driver node and one executor spinning it and the planner."""
        node = rclpy.create_node('zmp_lqr_bench_driver')
        executor = SingleThreadedExecutor()
        executor.add_node(planner)
        executor.add_node(node)
        return cls(planner, executor, node)

    def close(self) -> None:
        """Shut the executor down and destroy both nodes."""
        self.executor.shutdown()
        self.planner.destroy_node()
        self.node.destroy_node()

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
        """Spin the executor until condition() holds; RuntimeError after timeout (s)."""
        end = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > end:
                raise RuntimeError('timed out waiting for the planner')
            self.executor.spin_once(timeout_sec=0.01)

    def set_time(self, ns: int) -> None:
        """Publish /clock at ns and wait until the planner's clock is there."""
        self.clock.publish(Clock(clock=Time(sec=ns // NS_PER_S,
                                            nanosec=ns % NS_PER_S)))
        self.spin_until(lambda: self.planner.now_ns() == ns)
