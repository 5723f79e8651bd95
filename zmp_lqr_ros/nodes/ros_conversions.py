"""
Numpy arrays <-> ROS 2 messages for the planner's topics.

Building a trajectory message as Python objects and letting rclpy serialize
it costs about 14 ms for 425 points (MultiDOFJointTrajectory: every Vector3
and Twist is a Python object that rclpy's C converter walks).  The planner
instead writes the serialized CDR bytes of ``com_reference`` and
``lqr_gains`` straight from numpy arrays (a structured array per point
layout) and publishes them with ``Publisher.publish(bytes)``: about 0.1 ms.
:func:`cdr_self_test` checks at node start-up that the bytes deserialize to
exactly the message the object path builds, and the node falls back to the
object path if they do not (for an rmw whose wire format differs).

Parsers (``*_from_msg``) turn incoming messages into numbers and raise
ValueError naming the problem (NaN, wrong frame, unknown foot, ...).
"""

import array
import functools
import math
import struct
from typing import Dict, List, Optional, Sequence, Tuple

from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (Point, PoseStamped, Quaternion, Transform, Twist, Vector3,
                               WrenchStamped)
from nav_msgs.msg import Odometry, Path
import numpy as np
from trajectory_msgs.msg import (JointTrajectory, JointTrajectoryPoint,
                                 MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint)
from visualization_msgs.msg import Marker, MarkerArray

from zmp_lqr_ros.robot.model import SOLE_LENGTH, SOLE_WIDTH

COM_JOINT_NAMES = ['com', 'zmp']
GAIN_JOINT_NAMES = (
    ['k2_x', 'k2_y']
    + ['s2_%d' % i for i in range(4)]
    + ['K1_%d%d' % (i, j) for i in range(2) for j in range(4)]
    + ['S1_%d%d' % (i, j) for i in range(4) for j in range(4)]
    + ['zmp_final_x', 'zmp_final_y'])
GAIN_COUNT = len(GAIN_JOINT_NAMES)  # 32

NS_PER_S = 1_000_000_000


# ---------------------------------------------------------------- time helpers

def time_to_ns(stamp) -> int:
    """Return a builtin_interfaces Time/Duration as integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def ns_to_time(ns: int) -> Time:
    """Return integer nanoseconds as builtin_interfaces/Time (ns >= 0)."""
    sec, nsec = divmod(int(ns), NS_PER_S)
    return Time(sec=sec, nanosec=nsec)


def ns_to_duration(ns: int) -> Duration:
    """Return integer nanoseconds as builtin_interfaces/Duration."""
    sec, nsec = divmod(int(ns), NS_PER_S)
    return Duration(sec=sec, nanosec=nsec)


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Heading (rotation about world z) of a quaternion."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quaternion_from_yaw(yaw: float) -> Quaternion:
    """Return the quaternion of a pure rotation about z."""
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


# ------------------------------------------------------------------ parsers

def _finite(values: Sequence[float], what: str) -> None:
    for v in values:
        if not math.isfinite(v):
            raise ValueError('%s contains NaN or inf' % what)


def _check_frame(frame_id: str, expected: Optional[str], what: str) -> None:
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
    _check_frame(frame_id, world_frame, what)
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
    _check_frame(frame_id, world_frame, 'com_state')
    aligned = (COM_FRAME, frame_id)
    if child_frame_id not in aligned:
        raise ValueError('com_state twist is in child frame %r, expected a world-aligned '
                         'frame %r' % (child_frame_id, aligned))
    return np.array([values[0], values[1], values[3], values[4]]), values[2]


# Sensor messages read straight from their CDR bytes (little endian, as rmw_fastrtps
# writes): a rclpy message object costs 20-60 us to build, the reads below a few.

def _cdr_string(data: bytes, pos: int) -> Tuple[str, int]:
    """Read a CDR string at absolute offset pos (4-aligned in the payload): (text, end)."""
    pos += (-(pos - 4)) % 4
    (length,) = struct.unpack_from('<I', data, pos)
    end = pos + 4 + length
    if length < 1 or end > len(data):
        raise ValueError('string of %d bytes at %d' % (length, pos))
    return data[pos + 4:end - 1].decode('utf-8'), end


def _cdr_doubles(data: bytes, pos: int, count: int) -> Tuple[float, ...]:
    """Read count doubles from absolute offset pos, 8-aligned in the payload."""
    return struct.unpack_from('<%dd' % count, data, pos + (-(pos - 4)) % 8)


def _cdr_header(data: bytes) -> Tuple[int, str, int]:
    """Return (stamp ns, frame_id, offset after it) of a message starting with a Header."""
    sec, nsec = struct.unpack_from('<iI', data, 4)
    frame_id, end = _cdr_string(data, 12)
    return sec * NS_PER_S + nsec, frame_id, end


def _read_cdr(data: bytes, msg_type, read, from_msg, what: str):
    """
    Return read(data) for little-endian CDR, else from_msg of the deserialized message.

    A truncated or undecodable message is a ValueError naming ``what``.
    """
    if data[:2] != _ENCAPSULATION[:2]:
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
        stamp, frame_id, end = _cdr_header(data)
        return stamp, (frame_id, _cdr_doubles(data, end, 7))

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
        stamp, _, end = _cdr_header(data)
        return stamp, _cdr_doubles(data, end, 6)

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
        stamp, frame_id, end = _cdr_header(data)
        child, end = _cdr_string(data, end)
        position = _cdr_doubles(data, end, 3)
        aligned = end + (-(end - 4)) % 8
        # pose: position, orientation (4), covariance (36); then the twist's linear part
        linear = _cdr_doubles(data, aligned + 8 * 43, 3)
        return stamp, (position + linear, frame_id, child)

    def from_msg(msg):
        p, v = msg.pose.pose.position, msg.twist.twist.linear
        return ((p.x, p.y, p.z, v.x, v.y, v.z), msg.header.frame_id, msg.child_frame_id)

    stamp, (values, frame_id, child) = _read_cdr(data, Odometry, read, from_msg, 'com_state')
    x0, z = _com_state_values(values, frame_id, child, world_frame)
    return stamp, x0, z


class PathSteps:
    """A footstep Path decoded into numbers (times in integer ns, 0 = unset)."""

    def __init__(self, t0_ns: int, sides: List[str], poses: np.ndarray,
                 touchdown_ns: List[int]):
        """Store the decoded plan: poses (n, 4) rows x, y, z, yaw."""
        self.t0_ns = t0_ns
        self.sides = sides
        self.poses = poses
        self.touchdown_ns = touchdown_ns


def path_pose_count(data: bytes) -> int:
    """
    Read the number of poses of a serialized nav_msgs/Path without deserializing it.

    Lets the planner reject a huge plan (e.g. 100,000 poses) before paying for
    100,000 Python PoseStamped objects.  ValueError on truncated data.
    """
    try:
        (length,) = struct.unpack_from('<I', data, 4 + 8)  # after encapsulation, stamp
        pos = 4 + 12 + length
        pos += (-(pos - 4)) % 4
        (count,) = struct.unpack_from('<I', data, pos)
    except struct.error:
        raise ValueError('footstep plan message is truncated') from None
    return int(count)


def path_to_steps(msg: Path, world_frame: str, left_frame: str, right_frame: str,
                  max_poses: int) -> PathSteps:
    """
    Decode a footstep Path; ValueError naming the first problem found.

    Checks: the plan frame, non-empty, at most max_poses poses (checked before
    anything else is read, so a 100,000-pose message costs nothing), finite
    numbers, each pose's frame_id a foot frame, touchdown stamps either zero
    or strictly increasing and after the plan start.
    """
    n = len(msg.poses)
    if n == 0:
        raise ValueError('footstep plan is empty (no poses)')
    if n > max_poses:
        raise ValueError('footstep plan has %d poses, more than max_steps = %d'
                         % (n, max_poses))
    _check_frame(msg.header.frame_id, world_frame, 'footstep plan')
    t0_ns = time_to_ns(msg.header.stamp)
    sides = []
    poses = np.empty((n, 4))
    touchdown = []
    names = {left_frame: 'left', right_frame: 'right'}
    last_ns = t0_ns
    for i, ps in enumerate(msg.poses):
        side = names.get(ps.header.frame_id)
        if side is None:
            raise ValueError('footstep %d: unknown foot frame %r (expected %r or %r)'
                             % (i, ps.header.frame_id, left_frame, right_frame))
        sides.append(side)
        x, y, z, yaw = pose_from_msg(ps, None, 'footstep %d' % i)
        poses[i] = (x, y, z, yaw)
        ns = time_to_ns(ps.header.stamp)
        if ns:
            if ns <= last_ns:
                raise ValueError('footstep %d: touchdown stamp %.9f s is not after the '
                                 'previous stamp / plan start %.9f s'
                                 % (i, ns * 1e-9, last_ns * 1e-9))
            last_ns = ns
        touchdown.append(ns)
    return PathSteps(t0_ns, sides, poses, touchdown)


def steps_to_path(sides: Sequence[str], poses: np.ndarray, world_frame: str,
                  left_frame: str, right_frame: str, t0_ns: int,
                  touchdown_ns: Optional[Sequence[int]] = None) -> Path:
    """Build a footstep Path (poses (n, 3 or 4): x, y, yaw or x, y, z, yaw)."""
    poses = np.asarray(poses, dtype=float)
    msg = Path()
    msg.header.frame_id = world_frame
    msg.header.stamp = ns_to_time(t0_ns)
    frames = {'left': left_frame, 'right': right_frame}
    out = []
    for i, side in enumerate(sides):
        row = poses[i]
        x, y = float(row[0]), float(row[1])
        z = float(row[2]) if row.size == 4 else 0.0
        yaw = float(row[-1])
        ps = PoseStamped()
        ps.header.frame_id = frames[side]
        ps.header.stamp = ns_to_time(touchdown_ns[i] if touchdown_ns else 0)
        ps.pose.position = Point(x=x, y=y, z=z)
        ps.pose.orientation = quaternion_from_yaw(yaw)
        out.append(ps)
    msg.poses = out
    return msg


# ------------------------------------------------- trajectory <-> arrays

class TrajectoryArrays:
    """
    The numbers of one published plan (what com_reference + lqr_gains carry).

    stamp_ns: header.stamp (plan start); offsets_ns (m,) time_from_start;
    com, com_velocity, com_acceleration, zmp, zmp_velocity, zmp_acceleration
    (m, 2); com_z (float, COM height above the world origin); gains (m, 32)
    in GAIN_JOINT_NAMES order.
    """

    def __init__(self, stamp_ns: int, offsets_ns: np.ndarray, com: np.ndarray,
                 com_velocity: np.ndarray, com_acceleration: np.ndarray, zmp: np.ndarray,
                 zmp_velocity: np.ndarray, zmp_acceleration: np.ndarray, com_z: float,
                 gains: np.ndarray, zmp_z: float = 0.0):
        """Store the arrays (no copies)."""
        self.stamp_ns = int(stamp_ns)
        self.offsets_ns = np.asarray(offsets_ns, dtype=np.int64)
        self.com = com
        self.com_velocity = com_velocity
        self.com_acceleration = com_acceleration
        self.zmp = zmp
        self.zmp_velocity = zmp_velocity
        self.zmp_acceleration = zmp_acceleration
        self.com_z = float(com_z)
        self.zmp_z = float(zmp_z)
        self.gains = gains

    @property
    def times(self) -> np.ndarray:
        """Absolute point times in seconds (float; loses sub-us precision for wall times)."""
        return (self.stamp_ns + self.offsets_ns) * 1e-9

    def com_block(self) -> np.ndarray:
        """(m, 18): per point com xyz, zmp xyz, com vel, zmp vel, com acc, zmp acc."""
        m = self.offsets_ns.size
        out = np.zeros((m, 18))
        out[:, 0:2] = self.com
        out[:, 2] = self.com_z
        out[:, 3:5] = self.zmp
        out[:, 5] = self.zmp_z
        out[:, 6:8] = self.com_velocity
        out[:, 9:11] = self.zmp_velocity
        out[:, 12:14] = self.com_acceleration
        out[:, 15:17] = self.zmp_acceleration
        return out


def com_reference_from_msg(msg: MultiDOFJointTrajectory) -> Dict[str, np.ndarray]:
    """
    Decode com_reference into arrays: stamp_ns, offsets_ns, com/zmp xyz, vel, acc.

    Returned keys: 'stamp_ns' (int), 'offsets_ns' (m,), 'com', 'com_velocity',
    'com_acceleration', 'zmp', 'zmp_velocity', 'zmp_acceleration' (each (m, 3)).
    """
    if list(msg.joint_names) != COM_JOINT_NAMES:
        raise ValueError('com_reference joint_names must be %r, got %r'
                         % (COM_JOINT_NAMES, list(msg.joint_names)))
    m = len(msg.points)
    vals = np.empty((m, 18))
    offs = np.empty(m, dtype=np.int64)
    for i, p in enumerate(msg.points):
        tr, ve, ac = p.transforms, p.velocities, p.accelerations
        a, b = tr[0].translation, tr[1].translation
        c, d = ve[0].linear, ve[1].linear
        e, f = ac[0].linear, ac[1].linear
        vals[i] = (a.x, a.y, a.z, b.x, b.y, b.z, c.x, c.y, c.z, d.x, d.y, d.z,
                   e.x, e.y, e.z, f.x, f.y, f.z)
        offs[i] = time_to_ns(p.time_from_start)
    return {
        'stamp_ns': time_to_ns(msg.header.stamp), 'offsets_ns': offs,
        'com': vals[:, 0:3], 'zmp': vals[:, 3:6], 'com_velocity': vals[:, 6:9],
        'zmp_velocity': vals[:, 9:12], 'com_acceleration': vals[:, 12:15],
        'zmp_acceleration': vals[:, 15:18],
    }


def lqr_gains_from_msg(msg: JointTrajectory) -> Dict[str, np.ndarray]:
    """
    Decode lqr_gains: stamp_ns, offsets_ns (m,), k2 (m,2), s2 (m,4), K1, S1, zmp_final.

    K1 (2, 4), S1 (4, 4) and zmp_final (2,) are taken from the first point
    (they are the same at every point).
    """
    names = list(msg.joint_names)
    if names != GAIN_JOINT_NAMES:
        raise ValueError('lqr_gains joint_names must be %r, got %r' % (GAIN_JOINT_NAMES, names))
    m = len(msg.points)
    if m == 0:
        raise ValueError('lqr_gains has no points')
    vals = np.empty((m, GAIN_COUNT))
    offs = np.empty(m, dtype=np.int64)
    for i, p in enumerate(msg.points):
        vals[i] = p.positions
        offs[i] = time_to_ns(p.time_from_start)
    return {
        'stamp_ns': time_to_ns(msg.header.stamp), 'offsets_ns': offs, 'values': vals,
        'k2': vals[:, 0:2], 's2': vals[:, 2:6], 'K1': vals[0, 6:14].reshape(2, 4),
        'S1': vals[0, 14:30].reshape(4, 4), 'zmp_final': vals[0, 30:32],
    }


# ------------------------------------------------------ object-path builders

def com_reference_to_msg(arrays: TrajectoryArrays, frame_id: str) -> MultiDOFJointTrajectory:
    """Build com_reference as message objects (the slow reference path)."""
    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = frame_id
    msg.header.stamp = ns_to_time(arrays.stamp_ns)
    msg.joint_names = list(COM_JOINT_NAMES)
    block = arrays.com_block().tolist()
    points = []
    for row, off in zip(block, arrays.offsets_ns.tolist()):
        p = MultiDOFJointTrajectoryPoint()
        p.transforms = [
            Transform(translation=Vector3(x=row[0], y=row[1], z=row[2])),
            Transform(translation=Vector3(x=row[3], y=row[4], z=row[5]))]
        p.velocities = [Twist(linear=Vector3(x=row[6], y=row[7], z=row[8])),
                        Twist(linear=Vector3(x=row[9], y=row[10], z=row[11]))]
        p.accelerations = [Twist(linear=Vector3(x=row[12], y=row[13], z=row[14])),
                           Twist(linear=Vector3(x=row[15], y=row[16], z=row[17]))]
        p.time_from_start = ns_to_duration(off)
        points.append(p)
    msg.points = points
    return msg


def lqr_gains_to_msg(arrays: TrajectoryArrays, frame_id: str) -> JointTrajectory:
    """Build lqr_gains as message objects (array.array into the float64[] field)."""
    msg = JointTrajectory()
    msg.header.frame_id = frame_id
    msg.header.stamp = ns_to_time(arrays.stamp_ns)
    msg.joint_names = list(GAIN_JOINT_NAMES)
    gains = np.ascontiguousarray(arrays.gains, dtype=float)
    points = []
    for row, off in zip(gains, arrays.offsets_ns.tolist()):
        p = JointTrajectoryPoint()
        p.positions = array.array('d', row.tobytes())
        p.time_from_start = ns_to_duration(off)
        points.append(p)
    msg.points = points
    return msg


# --------------------------------------------------------- CDR fast path

_ENCAPSULATION = b'\x00\x01\x00\x00'  # CDR little endian, as rmw_fastrtps writes


class _CdrWriter:
    """Minimal little-endian CDR writer for the non-repeated message parts."""

    def __init__(self):
        self.buf = bytearray()

    def align(self, n: int) -> None:
        pad = (-len(self.buf)) % n
        if pad:
            self.buf += b'\x00' * pad

    def u32(self, v: int) -> None:
        self.align(4)
        self.buf += struct.pack('<I', v)

    def i32(self, v: int) -> None:
        self.align(4)
        self.buf += struct.pack('<i', v)

    def string(self, s: str) -> None:
        data = s.encode('utf-8') + b'\x00'
        self.u32(len(data))
        self.buf += data

    def header(self, stamp_ns: int, frame_id: str) -> None:
        sec, nsec = divmod(int(stamp_ns), NS_PER_S)
        self.i32(sec)
        self.u32(nsec)
        self.string(frame_id)


@functools.lru_cache(maxsize=64)
def _point_layout(start: int, ops) -> Tuple[np.dtype, int]:
    """
    Numpy dtype of one sequence element laid out from payload offset start.

    ops: (kind, name, count) with kind 'u32', 'i32' (one value), 'f64'
    (count doubles, 8-aligned when count > 0) or 'raw' (count bytes, not
    aligned: the characters of a string after its length).  Returns the
    dtype (offsets relative to the element start) and the element size.
    """
    pos = start
    names, formats, offsets = [], [], []
    for kind, name, count in ops:
        if kind == 'raw':
            names.append(name)
            formats.append(('u1', (count,)))
            offsets.append(pos - start)
            pos += count
        elif kind in ('u32', 'i32'):
            pos += (-pos) % 4
            names.append(name)
            formats.append('<u4' if kind == 'u32' else '<i4')
            offsets.append(pos - start)
            pos += 4
        else:
            pos += (-pos) % 8
            names.append(name)
            formats.append(('<f8', (count,)))
            offsets.append(pos - start)
            pos += 8 * count
    size = pos - start
    return np.dtype({'names': names, 'formats': formats, 'offsets': offsets,
                     'itemsize': size}), size


_COM_POINT_OPS = (('u32', 'n_tf', 0), ('f64', 'tf', 14), ('u32', 'n_vel', 0),
                  ('f64', 'vel', 12), ('u32', 'n_acc', 0), ('f64', 'acc', 12),
                  ('i32', 'sec', 0), ('u32', 'nsec', 0))
_GAIN_POINT_OPS = (('u32', 'n_pos', 0), ('f64', 'pos', GAIN_COUNT), ('u32', 'n_vel', 0),
                   ('u32', 'n_acc', 0), ('u32', 'n_eff', 0), ('i32', 'sec', 0),
                   ('u32', 'nsec', 0))


def _points_bytes(start: int, ops, fill, m: int) -> bytes:
    """
    Serialize m sequence elements from payload offset start with numpy.

    The first element may need other padding than the rest (its start
    residue mod 8 differs); from the second on the layout is periodic.
    fill(structured_array, slice) writes the values of those points: it is
    called once, for all m points in the periodic layout, and the first
    point is then moved into its own layout (one assignment by field).
    """
    if m == 0:
        return b''
    first, size0 = _point_layout(start % 8, ops)
    rest_start = (start % 8 + size0) % 8
    rest, size1 = _point_layout(rest_start, ops)
    if (rest_start + size1) % 8 != rest_start:  # pragma: no cover - both layouts here are
        raise RuntimeError('non-periodic CDR layout')  # periodic after one element
    points = np.zeros(m, dtype=rest)
    fill(points, slice(0, m))
    if rest_start == start % 8:
        return points.tobytes()
    head = np.zeros(1, dtype=first)     # zeros: the padding bytes stay zero
    head[:] = points[:1]                # structured assignment is by field position
    return head.tobytes() + points[1:].tobytes()


def _sec_nsec(offsets_ns: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    sec, nsec = np.divmod(np.asarray(offsets_ns, dtype=np.int64), NS_PER_S)
    return sec, nsec


@functools.lru_cache(maxsize=8)
def _names_blob(names: Tuple[str, ...]) -> bytes:
    """CDR of a sequence<string> starting 4-aligned (its padding is then always the same)."""
    w = _CdrWriter()
    w.u32(len(names))
    for name in names:
        w.string(name)
    w.align(4)
    return bytes(w.buf)


def _header_bytes(stamp_ns: int, frame_id: str, names: Tuple[str, ...]) -> bytes:
    w = _CdrWriter()
    w.header(stamp_ns, frame_id)
    w.align(4)
    return bytes(w.buf) + _names_blob(names)


def com_reference_to_cdr(arrays: TrajectoryArrays, frame_id: str) -> bytes:
    """Serialize com_reference (MultiDOFJointTrajectory) to CDR bytes from arrays."""
    head = _header_bytes(arrays.stamp_ns, frame_id, tuple(COM_JOINT_NAMES))
    m = int(arrays.offsets_ns.size)
    head += struct.pack('<I', m)
    sec, nsec = _sec_nsec(arrays.offsets_ns)

    def fill(a, sl):
        a['n_tf'] = 2
        a['n_vel'] = 2
        a['n_acc'] = 2
        tf = a['tf']
        tf[:, 0:2] = arrays.com[sl]
        tf[:, 2] = arrays.com_z
        tf[:, 6] = 1.0  # identity rotations
        tf[:, 7:9] = arrays.zmp[sl]
        tf[:, 9] = arrays.zmp_z
        tf[:, 13] = 1.0
        vel = a['vel']
        vel[:, 0:2] = arrays.com_velocity[sl]
        vel[:, 6:8] = arrays.zmp_velocity[sl]
        acc = a['acc']
        acc[:, 0:2] = arrays.com_acceleration[sl]
        acc[:, 6:8] = arrays.zmp_acceleration[sl]
        a['sec'] = sec[sl]
        a['nsec'] = nsec[sl]

    return _ENCAPSULATION + head + _points_bytes(len(head), _COM_POINT_OPS, fill, m)


def lqr_gains_to_cdr(arrays: TrajectoryArrays, frame_id: str) -> bytes:
    """Serialize lqr_gains (JointTrajectory) to CDR bytes from arrays."""
    head = _header_bytes(arrays.stamp_ns, frame_id, tuple(GAIN_JOINT_NAMES))
    m = int(arrays.offsets_ns.size)
    head += struct.pack('<I', m)
    gains = np.asarray(arrays.gains, dtype=float)
    if gains.shape != (m, GAIN_COUNT):
        raise ValueError('gains must have shape (%d, %d), got %s' % (m, GAIN_COUNT, gains.shape))
    sec, nsec = _sec_nsec(arrays.offsets_ns)

    def fill(a, sl):
        a['n_pos'] = GAIN_COUNT
        a['pos'] = gains[sl]
        a['sec'] = sec[sl]
        a['nsec'] = nsec[sl]

    return _ENCAPSULATION + head + _points_bytes(len(head), _GAIN_POINT_OPS, fill, m)


def path_to_msg(stamp_ns: int, frame_id: str, offsets_ns: np.ndarray, xy: np.ndarray,
                z: float) -> Path:
    """Build a nav_msgs/Path of points (x, y, z) stamped stamp_ns + offsets (object path)."""
    msg = Path()
    msg.header.frame_id = frame_id
    msg.header.stamp = ns_to_time(stamp_ns)
    poses = []
    for (x, y), off in zip(np.asarray(xy, dtype=float).tolist(),
                           np.asarray(offsets_ns, dtype=np.int64).tolist()):
        ps = PoseStamped()
        ps.header.frame_id = frame_id
        ps.header.stamp = ns_to_time(stamp_ns + off)
        ps.pose.position = Point(x=x, y=y, z=float(z))
        ps.pose.orientation.w = 1.0
        poses.append(ps)
    msg.poses = poses
    return msg


def path_to_cdr(stamp_ns: int, frame_id: str, offsets_ns: np.ndarray, xy: np.ndarray,
                z: float) -> bytes:
    """Serialize the Path of :func:`path_to_msg` to CDR bytes with numpy."""
    w = _CdrWriter()
    w.header(stamp_ns, frame_id)
    xy = np.asarray(xy, dtype=float)
    m = int(xy.shape[0])
    w.u32(m)
    head = bytes(w.buf)
    frame = frame_id.encode('utf-8') + b'\x00'
    ops = (('i32', 'sec', 0), ('u32', 'nsec', 0), ('u32', 'n_frame', 0),
           ('raw', 'frame', len(frame)), ('f64', 'pose', 7))
    sec, nsec = _sec_nsec(stamp_ns + np.asarray(offsets_ns, dtype=np.int64))
    frame_bytes = np.frombuffer(frame, dtype=np.uint8)

    def fill(a, sl):
        a['sec'] = sec[sl]
        a['nsec'] = nsec[sl]
        a['n_frame'] = len(frame)
        a['frame'] = frame_bytes
        pose = a['pose']
        pose[:, 0:2] = xy[sl]
        pose[:, 2] = z
        pose[:, 6] = 1.0  # identity orientation

    return _ENCAPSULATION + head + _points_bytes(len(head), ops, fill, m)


def cdr_self_test() -> Optional[str]:
    """
    Check the CDR fast path against rclpy's own (de)serialization.

    Returns None when the bytes (com_reference, lqr_gains and the reference
    Paths) deserialize to exactly the messages that the object path builds
    (for several frame-id lengths, i.e. all paddings) and equal rclpy's
    serialization of those messages byte for byte, except where ours hold a
    zero (alignment padding, which rclpy leaves as it finds it in its buffer)
    and past our end (rclpy's JointTrajectory bytes run 16 bytes per point
    longer than the content, bytes that no decoder reads), else a string
    describing the mismatch.
    """
    from rclpy.serialization import deserialize_message, serialize_message

    def bytes_differ(ours: bytes, msg) -> Optional[str]:
        theirs = serialize_message(msg)
        if len(ours) > len(theirs):
            return '%d bytes, rclpy %d' % (len(ours), len(theirs))
        mine = np.frombuffer(ours, np.uint8)
        other = np.frombuffer(theirs, np.uint8)[:len(ours)]
        wrong = np.flatnonzero((mine != other) & (mine != 0))
        return None if wrong.size == 0 else 'byte %d differs from rclpy\'s' % wrong[0]
    rng = np.random.default_rng(1)
    for frame in ('w', 'wo', 'wor', 'worl', 'world', 'map_frame_x'):
        for m in (1, 2, 3, 7):
            arr = TrajectoryArrays(
                1_700_000_000_123_456_789 + m, np.cumsum(rng.integers(1, 10 ** 8, m)),
                *(rng.normal(size=(m, 2)) for _ in range(6)), com_z=rng.normal(),
                gains=rng.normal(size=(m, GAIN_COUNT)), zmp_z=rng.normal())
            for build_bytes, build_msg, kind in (
                    (com_reference_to_cdr, com_reference_to_msg, MultiDOFJointTrajectory),
                    (lqr_gains_to_cdr, lqr_gains_to_msg, JointTrajectory)):
                try:
                    got = deserialize_message(build_bytes(arr, frame), kind)
                except Exception as e:  # noqa: B902 - report any failure as a mismatch
                    return '%s: %s' % (kind.__name__, e)
                expected = build_msg(arr, frame)
                if got != expected:
                    return '%s differs (frame %r, %d points)' % (kind.__name__, frame, m)
                problem = bytes_differ(build_bytes(arr, frame), expected)
                if problem:
                    return '%s: %s (frame %r, %d points)' % (kind.__name__, problem, frame, m)
            path = (arr.stamp_ns, frame, arr.offsets_ns, arr.com, arr.com_z)
            try:
                got = deserialize_message(path_to_cdr(*path), Path)
            except Exception as e:  # noqa: B902 - report any failure as a mismatch
                return 'Path: %s' % e
            if got != path_to_msg(*path):
                return 'Path differs (frame %r, %d points)' % (frame, m)
            problem = bytes_differ(path_to_cdr(*path), got)
            if problem:
                return 'Path: %s (frame %r, %d points)' % (problem, frame, m)
    return None


# ------------------------------------------------------------- markers etc.

def _color(r: float, g: float, b: float, a: float = 1.0):
    from std_msgs.msg import ColorRGBA
    return ColorRGBA(r=r, g=g, b=b, a=a)


def footstep_markers(frame_id: str, stamp_ns: int, planned: np.ndarray,
                     planned_sides: Sequence[str], sensed: np.ndarray,
                     zmp_path: np.ndarray, com_path: np.ndarray,
                     sole: Tuple[float, float] = (SOLE_LENGTH, SOLE_WIDTH),
                     ground_z: float = 0.0, com_z: float = 1.0) -> MarkerArray:
    """
    Build RViz markers: planned (left green, right red), sensed (grey) soles, ZMP, COM.

    planned/sensed (n, 3): x, y, yaw; zmp_path/com_path (m, 2).  The first
    marker is a DELETEALL, so steps that dropped out disappear.
    """
    stamp = ns_to_time(stamp_ns)
    out = [Marker(action=Marker.DELETEALL)]

    def base(ns: str, mid: int, mtype: int) -> Marker:
        mk = Marker()
        mk.header.frame_id = frame_id
        mk.header.stamp = stamp
        mk.ns = ns
        mk.id = mid
        mk.type = mtype
        mk.action = Marker.ADD
        mk.pose.orientation.w = 1.0
        return mk

    for ns, rows, sides in (('planned_footsteps', planned, planned_sides),
                            ('sensed_footsteps', sensed, None)):
        for i, row in enumerate(np.asarray(rows, dtype=float).reshape(-1, 3)):
            mk = base(ns, i, Marker.CUBE)
            mk.pose.position = Point(x=float(row[0]), y=float(row[1]), z=ground_z + 0.005)
            mk.pose.orientation = quaternion_from_yaw(float(row[2]))
            mk.scale = Vector3(x=sole[0], y=sole[1], z=0.01)
            if sides is None:
                mk.color = _color(0.6, 0.6, 0.6, 0.6)
            elif sides[i] == 'left':
                mk.color = _color(0.1, 0.7, 0.2, 0.5)
            else:
                mk.color = _color(0.8, 0.2, 0.1, 0.5)
            out.append(mk)
    for ns, mid, path, z, color in (('zmp', 0, zmp_path, ground_z + 0.01, (0.1, 0.3, 1.0)),
                                    ('com', 0, com_path, com_z, (1.0, 0.6, 0.0))):
        mk = base(ns, mid, Marker.LINE_STRIP)
        mk.scale.x = 0.01
        mk.color = _color(*color)
        mk.points = [Point(x=x, y=y, z=z) for x, y in np.asarray(path).tolist()]
        out.append(mk)
    return MarkerArray(markers=out)


_LEVELS = {'OK': DiagnosticStatus.OK, 'WARN': DiagnosticStatus.WARN,
           'ERROR': DiagnosticStatus.ERROR, 'STALE': DiagnosticStatus.STALE}


def diagnostic_array(stamp_ns: int, name: str, level: str, message: str,
                     values: Dict[str, object], hardware_id: str = '') -> DiagnosticArray:
    """One-status DiagnosticArray; level is 'OK', 'WARN', 'ERROR' or 'STALE'."""
    msg = DiagnosticArray()
    msg.header.stamp = ns_to_time(stamp_ns)
    status = DiagnosticStatus()
    status.level = _LEVELS[level]
    status.name = name
    status.message = message
    status.hardware_id = hardware_id
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    msg.status = [status]
    return msg


def diagnostic_level_name(level) -> str:
    """Return 'OK'/'WARN'/'ERROR'/'STALE' for a DiagnosticStatus level byte."""
    for k, v in _LEVELS.items():
        if v == level:
            return k
    return repr(level)
