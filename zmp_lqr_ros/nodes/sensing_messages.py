"""
Sensing messages (PoseStamped, WrenchStamped, Odometry) -> numbers, with checks.

Each parser takes the message object (``*_from_msg``) or its serialized CDR
bytes (``*_from_cdr``) and raises ValueError naming the problem (NaN, a
wrong frame, a zero quaternion, a truncated message).
"""

import math
import struct
from typing import Optional, Sequence, Tuple

from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np

from zmp_lqr_ros.angles import yaw_from_quaternion
from zmp_lqr_ros.nodes.cdr_encoding import cdr_doubles, cdr_header, cdr_string, ENCAPSULATION
from zmp_lqr_ros.nodes.stamps_and_quaternions import time_to_ns


def _finite(values: Sequence[float], what: str) -> None:
    for v in values:
        if not math.isfinite(v):
            raise ValueError('%s contains NaN or inf' % what)


def check_frame(frame_id: str, expected: Optional[str], what: str) -> None:
    """Raise ValueError naming what unless frame_id is expected (None: any frame)."""
    if expected is not None and frame_id != expected:
        raise ValueError('%s is in frame %r, expected the world frame %r'
                         % (what, frame_id, expected))


def pose_from_msg(msg: PoseStamped, world_frame: Optional[str] = None,
                  what: str = 'pose') -> Tuple[float, float, float, float]:
    """Return (x, y, z, yaw) of a PoseStamped; ValueError on NaN or a wrong frame."""
    p, q = msg.pose.position, msg.pose.orientation
    return _pose_values((p.x, p.y, p.z, q.x, q.y, q.z, q.w), msg.header.frame_id,
                        world_frame, what)


def _pose_values(values: Sequence[float], frame_id: str, world_frame: Optional[str],
                 what: str) -> Tuple[float, float, float, float]:
    """(x, y, z, yaw) of position and quaternion values (7); the checks of pose_from_msg."""
    _finite(values, what)
    x, y, z, qx, qy, qz, qw = values
    norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    if norm < 1e-6:
        raise ValueError('%s has a zero quaternion' % what)
    check_frame(frame_id, world_frame, what)
    return x, y, z, yaw_from_quaternion(qx / norm, qy / norm, qz / norm, qw / norm)


def normal_force_from_msg(msg: WrenchStamped, what: str = 'wrench') -> float:
    """Return the normal (world z) force of a WrenchStamped; ValueError on NaN."""
    f, t = msg.wrench.force, msg.wrench.torque
    _finite((f.x, f.y, f.z, t.x, t.y, t.z), what)
    return f.z


#: child_frame_id of a COM Odometry: a frame at the COM with the world's axes, so
#: the twist (which nav_msgs/Odometry gives in child_frame_id) is in world axes.
COM_FRAME = 'com'


def com_state_from_msg(msg: Odometry, world_frame: Optional[str] = None
                       ) -> Tuple[np.ndarray, float]:
    """
    Return ([x, y, xd, yd], z) from an Odometry COM estimate; ValueError on NaN.

    The pose must be in the world frame and the twist in a world-aligned
    child frame (COM_FRAME or the world frame itself); a twist in another
    child frame would be in axes this cannot know, so it is refused.
    """
    p, v = msg.pose.pose.position, msg.twist.twist.linear
    return _com_state_values((p.x, p.y, p.z, v.x, v.y, v.z), msg.header.frame_id,
                             msg.child_frame_id, world_frame)


def _com_state_values(values: Sequence[float], frame_id: str, child_frame_id: str,
                      world_frame: Optional[str]) -> Tuple[np.ndarray, float]:
    """([x, y, xd, yd], z) of position and linear velocity (6); com_state_from_msg's checks."""
    _finite(values, 'com_state')
    check_frame(frame_id, world_frame, 'com_state')
    aligned = (COM_FRAME, frame_id)
    if child_frame_id not in aligned:
        raise ValueError('com_state twist is in child frame %r, expected a world-aligned '
                         'frame %r' % (child_frame_id, aligned))
    return np.array([values[0], values[1], values[3], values[4]]), values[2]


# Sensor messages read straight from their CDR bytes (little endian, as rmw_fastrtps
# writes): a rclpy message object costs 20-60 us to build, the reads below a few.

def _read_cdr(data: bytes, msg_type, read, from_msg, what: str):
    """
    Return read(data) for little-endian CDR, else from_msg of the deserialized message.

    A truncated or undecodable message is a ValueError naming ``what``.
    """
    if data[:2] != ENCAPSULATION[:2]:
        from rclpy.serialization import deserialize_message
        try:
            msg = deserialize_message(data, msg_type)
        except Exception as err:  # noqa: B902 - any undecodable message is a bad input
            raise ValueError('%s cannot be decoded: %s' % (what, err)) from None
        return time_to_ns(msg.header.stamp), from_msg(msg)
    try:
        return read(data)
    except (struct.error, UnicodeDecodeError, ValueError) as err:
        raise ValueError('%s message is malformed (%s)' % (what, err)) from None


def pose_from_cdr(data: bytes, world_frame: Optional[str] = None, what: str = 'pose'
                  ) -> Tuple[int, Tuple[float, float, float, float]]:
    """Return (stamp ns, (x, y, z, yaw)) of serialized PoseStamped (pose_from_msg's checks)."""
    def read(data):
        stamp, frame_id, end = cdr_header(data)
        return stamp, (frame_id, cdr_doubles(data, end, 7))

    def from_msg(msg):
        p, q = msg.pose.position, msg.pose.orientation
        return msg.header.frame_id, (p.x, p.y, p.z, q.x, q.y, q.z, q.w)

    stamp, (frame_id, values) = _read_cdr(data, PoseStamped, read, from_msg, what)
    return stamp, _pose_values(values, frame_id, world_frame, what)


def normal_force_from_cdr(data: bytes, what: str = 'wrench') -> Tuple[int, float, float]:
    """
    Return (stamp ns, normal force, torque x) of serialized WrenchStamped.

    The checks of normal_force_from_msg (every number finite).  torque x is
    returned for the latency benchmark, which carries its send time there.
    """
    def read(data):
        stamp, _, end = cdr_header(data)
        return stamp, cdr_doubles(data, end, 6)

    def from_msg(msg):
        f, t = msg.wrench.force, msg.wrench.torque
        return (f.x, f.y, f.z, t.x, t.y, t.z)

    stamp, values = _read_cdr(data, WrenchStamped, read, from_msg, what)
    _finite(values, what)
    return stamp, values[2], values[3]


def com_state_from_cdr(data: bytes, world_frame: Optional[str] = None
                       ) -> Tuple[int, np.ndarray, float]:
    """Return (stamp ns, [x, y, xd, yd], z) of serialized Odometry (com_state_from_msg)."""
    def read(data):
        stamp, frame_id, end = cdr_header(data)
        child, end = cdr_string(data, end)
        position = cdr_doubles(data, end, 3)
        aligned = end + (-(end - 4)) % 8
        # pose: position, orientation (4), covariance (36); then the twist's linear part
        linear = cdr_doubles(data, aligned + 8 * 43, 3)
        return stamp, (position + linear, frame_id, child)

    def from_msg(msg):
        p, v = msg.pose.pose.position, msg.twist.twist.linear
        return ((p.x, p.y, p.z, v.x, v.y, v.z), msg.header.frame_id, msg.child_frame_id)

    stamp, (values, frame_id, child) = _read_cdr(data, Odometry, read, from_msg, 'com_state')
    x0, z = _com_state_values(values, frame_id, child, world_frame)
    return stamp, x0, z
