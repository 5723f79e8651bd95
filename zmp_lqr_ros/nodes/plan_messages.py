"""
The planner's plan messages as objects: com_reference, lqr_gains, reference Paths.

:class:`TrajectoryArrays` holds the numbers of one plan; the ``*_to_msg``
builders make the message objects from them (the reference path, which
``plan_cdr_writers`` matches byte for byte) and the ``*_from_msg`` decoders
turn received messages back into arrays.
"""

import array
from typing import Dict

from geometry_msgs.msg import Point, PoseStamped, Transform, Twist, Vector3
from nav_msgs.msg import Path
import numpy as np
from trajectory_msgs.msg import (JointTrajectory, JointTrajectoryPoint,
                                 MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint)

from zmp_lqr_ros.nodes.stamps_and_quaternions import ns_to_duration, ns_to_time, time_to_ns

COM_JOINT_NAMES = ['com', 'zmp']
GAIN_JOINT_NAMES = (
    ['k2_x', 'k2_y']
    + ['s2_%d' % i for i in range(4)]
    + ['K1_%d%d' % (i, j) for i in range(2) for j in range(4)]
    + ['S1_%d%d' % (i, j) for i in range(4) for j in range(4)]
    + ['zmp_final_x', 'zmp_final_y'])
GAIN_COUNT = len(GAIN_JOINT_NAMES)  # 32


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
