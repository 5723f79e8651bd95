"""
Helpers for tests that talk to the planner over real rclpy / DDS.

Everything runs in a private rclpy Context (so other test modules that init
rclpy are unaffected) on the session's private ROS_DOMAIN_ID (conftest.py).
The planner runs on simulated time: ``FakeRobot`` publishes /clock, so the
tests choose every time stamp and never sleep.
"""

import time
from typing import Callable, List, Optional

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from zmp_lqr_ros.nodes.monitoring_messages import diagnostic_level_name
from zmp_lqr_ros.nodes.sensing_messages import COM_FRAME
from zmp_lqr_ros.nodes.stamps_and_quaternions import NS_PER_S, ns_to_time, quaternion_from_yaw
from zmp_lqr_ros.nodes.zmp_planner import LATCHED_QOS

NS = NS_PER_S


@pytest.fixture(scope='module')
def ros_context():
    """Yield a private, initialized rclpy Context for one test module."""
    context = rclpy.Context()
    rclpy.init(context=context)
    yield context
    rclpy.try_shutdown(context=context)


def pose_msg(x: float, y: float, yaw: float = 0.0, z: float = 0.0, stamp_ns: int = 0,
             frame: str = 'world') -> PoseStamped:
    """Return a PoseStamped of a sole centre."""
    ps = PoseStamped()
    ps.header.frame_id = frame
    ps.header.stamp = ns_to_time(stamp_ns)
    ps.pose.position.x, ps.pose.position.y, ps.pose.position.z = float(x), float(y), float(z)
    ps.pose.orientation = quaternion_from_yaw(float(yaw))
    return ps


def wrench_msg(force_z: float, stamp_ns: int = 0) -> WrenchStamped:
    """Return a WrenchStamped with a normal force."""
    w = WrenchStamped()
    w.header.frame_id = 'world'
    w.header.stamp = ns_to_time(stamp_ns)
    w.wrench.force.z = float(force_z)
    return w


def odom_msg(x0, z: float = 1.0, stamp_ns: int = 0, frame: str = 'world') -> Odometry:
    """Return an Odometry COM state from [x, y, xd, yd]."""
    o = Odometry()
    o.header.frame_id = frame
    o.child_frame_id = COM_FRAME
    o.header.stamp = ns_to_time(stamp_ns)
    o.pose.pose.position.x, o.pose.pose.position.y = float(x0[0]), float(x0[1])
    o.pose.pose.position.z = float(z)
    o.twist.twist.linear.x, o.twist.twist.linear.y = float(x0[2]), float(x0[3])
    return o


class FakeRobot(Node):
    """Publishes clock, feet, forces, COM state and plans; records the planner's outputs."""

    def __init__(self, context, name: str = 'fake_robot'):
        """Create publishers and the recording subscriptions."""
        super().__init__(name, context=context)
        self.clock_pub = self.create_publisher(Clock, '/clock', 10)
        self.footsteps = self.create_publisher(Path, 'footsteps', LATCHED_QOS)
        self.pose = {s: self.create_publisher(PoseStamped, '%s_foot/pose' % s, 10)
                     for s in ('left', 'right')}
        self.wrench = {s: self.create_publisher(WrenchStamped, '%s_foot/wrench' % s, 10)
                       for s in ('left', 'right')}
        self.com = self.create_publisher(Odometry, 'com_state', 10)
        self.com_refs: List[MultiDOFJointTrajectory] = []
        self.gains: List[JointTrajectory] = []
        self.diagnostics: List[DiagnosticArray] = []
        self.markers: List[MarkerArray] = []
        self.com_paths: List[Path] = []
        self.zmp_paths: List[Path] = []
        self.create_subscription(MultiDOFJointTrajectory, 'com_reference',
                                 self.com_refs.append, LATCHED_QOS)
        self.create_subscription(JointTrajectory, 'lqr_gains', self.gains.append, LATCHED_QOS)
        self.create_subscription(DiagnosticArray, 'diagnostics', self.diagnostics.append, 10)
        self.create_subscription(MarkerArray, 'footstep_markers', self.markers.append,
                                 LATCHED_QOS)
        self.create_subscription(Path, 'com_reference_path', self.com_paths.append, LATCHED_QOS)
        self.create_subscription(Path, 'zmp_reference_path', self.zmp_paths.append, LATCHED_QOS)

    def publish_clock(self, ns: int) -> None:
        """Publish simulated time."""
        self.clock_pub.publish(Clock(clock=Time(sec=ns // NS, nanosec=ns % NS)))

    def warnings(self) -> List[str]:
        """Return the messages of all WARN statuses received so far."""
        return [st.message for d in self.diagnostics for st in d.status
                if diagnostic_level_name(st.level) == 'WARN']

    def errors(self) -> List[str]:
        """Return the messages of all ERROR statuses received so far."""
        return [st.message for d in self.diagnostics for st in d.status
                if diagnostic_level_name(st.level) == 'ERROR']


class Harness:
    """An executor with the robot (and optionally an in-process planner)."""

    def __init__(self, context, planner: Optional[Node] = None):
        """Add the nodes to a fresh executor."""
        self.context = context
        self.executor = SingleThreadedExecutor(context=context)
        self.robot = FakeRobot(context)
        self.executor.add_node(self.robot)
        self.planner = planner
        if planner is not None:
            self.executor.add_node(planner)

    def spin_until(self, condition: Callable[[], bool], timeout: float = 10.0,
                   repeat: Optional[Callable[[], None]] = None, every: float = 0.05) -> None:
        """Spin until condition() holds (optionally calling repeat() every `every` s)."""
        end = time.monotonic() + timeout
        next_repeat = time.monotonic()
        while not condition():
            now = time.monotonic()
            if now > end:
                raise AssertionError('timed out after %.1f s waiting for %s'
                                     % (timeout, getattr(condition, '__name__', 'condition')))
            if repeat is not None and now >= next_repeat:
                repeat()
                next_repeat = now + every
            self.executor.spin_once(timeout_sec=0.005)

    def spin_for(self, seconds: float) -> None:
        """Spin for a (short) wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.005)

    def set_time(self, ns: int) -> None:
        """Set simulated time and wait until the in-process planner's clock shows it."""
        self.spin_until(lambda: self.planner.now_ns() == ns,
                        repeat=lambda: self.robot.publish_clock(ns))

    def close(self) -> None:
        """Destroy the nodes and the executor."""
        self.executor.shutdown()
        self.robot.destroy_node()
        if self.planner is not None:
            self.planner.destroy_node()


def feet_arrays(left, right) -> np.ndarray:
    """Return [[x, y, yaw] left, right] of two Footsteps."""
    return np.array([[left.x, left.y, left.yaw], [right.x, right.y, right.yaw]])
