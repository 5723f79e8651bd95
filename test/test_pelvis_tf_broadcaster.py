"""
pelvis_tf_broadcaster: world -> pelvis from pelvis/pose; a clear exit without tf2_ros.

tf2_ros has no PyPI wheel, so the DDS test hands the node a stand-in for
tf2_ros.TransformBroadcaster that records what it is asked to send.
"""

import math
import subprocess
import sys
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from ros_fixtures import pose_msg
from zmp_lqr_ros.angles import yaw_from_quaternion
from zmp_lqr_ros.nodes.pelvis_tf_broadcaster import PelvisTfBroadcaster, transform_from_pose
from zmp_lqr_ros.nodes.stamps_and_quaternions import time_to_ns


class RecordingBroadcaster:
    """Stand-in for tf2_ros.TransformBroadcaster."""

    def __init__(self, node):
        self.sent = []

    def sendTransform(self, transform):  # noqa: N802 - the tf2_ros name
        self.sent.append(transform)


def test_transform_is_the_pose_with_a_unit_quaternion():
    msg = pose_msg(1.5, -0.25, yaw=0.7, z=0.84, stamp_ns=12_345_000_000)
    q = msg.pose.orientation
    q.x, q.y, q.z, q.w = 2 * q.x, 2 * q.y, 2 * q.z, 2 * q.w       # not normalized
    t = transform_from_pose(msg, 'world', 'pelvis')
    assert (t.header.frame_id, t.child_frame_id) == ('world', 'pelvis')
    assert time_to_ns(t.header.stamp) == 12_345_000_000
    tr, r = t.transform.translation, t.transform.rotation
    assert (tr.x, tr.y, tr.z) == (1.5, -0.25, 0.84)
    assert math.isclose(r.x ** 2 + r.y ** 2 + r.z ** 2 + r.w ** 2, 1.0)
    assert math.isclose(yaw_from_quaternion(r.x, r.y, r.z, r.w), 0.7)


@pytest.mark.parametrize('bad, reason', [('nan', 'NaN or inf'), ('frame', "frame 'odom'"),
                                         ('quaternion', 'zero quaternion')])
def test_bad_poses_are_rejected_with_the_reason(bad, reason):
    msg = pose_msg(0.0, 0.0, frame='odom' if bad == 'frame' else 'world')
    if bad == 'nan':
        msg.pose.position.y = float('nan')
    if bad == 'quaternion':
        msg.pose.orientation.w = 0.0
    with pytest.raises(ValueError, match=reason):
        transform_from_pose(msg, 'world', 'pelvis')


def test_broadcasts_received_poses_and_skips_bad_ones_over_dds():
    context = rclpy.Context()
    rclpy.init(context=context)
    node = PelvisTfBroadcaster(RecordingBroadcaster, context=context)
    probe = rclpy.create_node('pelvis_probe', context=context)
    pub = probe.create_publisher(type(pose_msg(0, 0)), 'pelvis/pose', 10)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    executor.add_node(probe)
    try:
        def spin_until(condition, timeout=10.0):
            deadline = time.monotonic() + timeout
            while not condition() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.02)
            return condition()
        assert spin_until(lambda: pub.get_subscription_count() > 0)
        bad = pose_msg(0.2, 0.0, frame='map')
        pub.publish(bad)
        assert spin_until(lambda: node.errors == 1)
        pub.publish(pose_msg(0.3, 0.1, yaw=0.2, z=0.84, stamp_ns=7_000_000_000))
        assert spin_until(lambda: len(node.broadcaster.sent) == 1)
        t = node.broadcaster.sent[0]
        assert (t.header.frame_id, t.child_frame_id) == ('world', 'pelvis')
        assert time_to_ns(t.header.stamp) == 7_000_000_000
        assert (t.transform.translation.x, t.transform.translation.z) == (0.3, 0.84)
        # an empty frame id is rejected at run time; the node keeps the old one
        result = node.set_parameters([Parameter('pelvis_frame', value='')])[0]
        assert not result.successful and 'non-empty' in result.reason
        assert node.get_parameter('pelvis_frame').value == 'pelvis'
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        probe.destroy_node()
        rclpy.try_shutdown(context=context)


def test_without_tf2_ros_it_says_what_is_missing_and_exits_1():
    code = ("import sys; sys.modules['tf2_ros'] = None\n"
            "from zmp_lqr_ros.nodes.pelvis_tf_broadcaster import main\n"
            "sys.exit(main())\n")
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    text = out.stdout + out.stderr
    assert out.returncode == 1, text
    assert 'tf2_ros cannot be imported' in text and 'ros-jazzy-tf2-ros' in text
    assert 'Traceback' not in text
