"""
The plan messages written as CDR bytes straight from numpy arrays (the fast path).

Building a trajectory message as Python objects and letting rclpy serialize
it costs about 14 ms for 425 points (MultiDOFJointTrajectory: every Vector3
and Twist is a Python object that rclpy's C converter walks).  The planner
instead writes the serialized CDR bytes of ``com_reference`` and
``lqr_gains`` straight from numpy arrays (a structured array per point
layout) and publishes them with ``Publisher.publish(bytes)``: about 0.1 ms.
:func:`cdr_self_test` checks at node start-up that the bytes deserialize to
exactly the message the object path builds, and the node falls back to the
object path if they do not (for an rmw whose wire format differs).
"""

import functools
import struct
from typing import Optional, Tuple

from nav_msgs.msg import Path
import numpy as np
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from zmp_lqr_ros.nodes.cdr_encoding import CdrWriter, ENCAPSULATION
from zmp_lqr_ros.nodes.plan_messages import (com_reference_to_msg, GAIN_COUNT, GAIN_JOINT_NAMES,
                                             COM_JOINT_NAMES, lqr_gains_to_msg, path_to_msg,
                                             TrajectoryArrays)
from zmp_lqr_ros.nodes.stamps_and_quaternions import NS_PER_S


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
    w = CdrWriter()
    w.u32(len(names))
    for name in names:
        w.string(name)
    w.align(4)
    return bytes(w.buf)


def _header_bytes(stamp_ns: int, frame_id: str, names: Tuple[str, ...]) -> bytes:
    w = CdrWriter()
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

    return ENCAPSULATION + head + _points_bytes(len(head), _COM_POINT_OPS, fill, m)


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

    return ENCAPSULATION + head + _points_bytes(len(head), _GAIN_POINT_OPS, fill, m)


def path_to_cdr(stamp_ns: int, frame_id: str, offsets_ns: np.ndarray, xy: np.ndarray,
                z: float) -> bytes:
    """Serialize the Path of :func:`path_to_msg` to CDR bytes with numpy."""
    w = CdrWriter()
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

    return ENCAPSULATION + head + _points_bytes(len(head), ops, fill, m)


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
