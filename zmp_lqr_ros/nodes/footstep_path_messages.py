"""The footstep plan message (nav_msgs/Path of foot poses) <-> numbers, with checks."""

import struct
from typing import List, Optional, Sequence

from geometry_msgs.msg import Point, PoseStamped
from nav_msgs.msg import Path
import numpy as np

from zmp_lqr_ros.nodes.sensing_messages import check_frame, pose_from_msg
from zmp_lqr_ros.nodes.stamps_and_quaternions import ns_to_time, quaternion_from_yaw, time_to_ns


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
    check_frame(msg.header.frame_id, world_frame, 'footstep plan')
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
