"""
Fixed-layout messages published as CDR bytes patched in place: the bridge's sensing path.

The bridge publishes about 2,000 sensing messages per simulated second (``/clock``,
poses, wrenches, ``com_state``, ``imu/data`` at 250 Hz). Through rclpy each costs the
filling of nested message objects (every attribute assignment type-checked) and their
conversion to C before the DDS write. These messages have no variable-length part that
changes during a walk (the frame ids and the covariances are set once), so their CDR
bytes keep one layout: :class:`CdrTemplate` serializes the message once with rclpy,
finds where the stamp and each changing float64 field lie by writing distinct
sentinel values, and afterwards only packs the new numbers at those offsets; rclpy
publishes the bytes as they are (``Publisher.publish`` takes serialized bytes).
test_cdr_templates.py decodes the bytes with rclpy's deserializer for random values.
"""

import copy
import struct
from typing import List, Sequence, Tuple

from rclpy.serialization import serialize_message

_STAMP = struct.Struct('<iI')
NS = 1_000_000_000


def _attribute_path(msg, dotted: str) -> Tuple[object, str]:
    """Return (the object holding the last attribute, its name) of 'a.b.c'."""
    *parents, name = dotted.split('.')
    holder = msg
    for part in parents:
        holder = getattr(holder, part)
    return holder, name


def _find_once(data: bytes, pattern: bytes, what: str) -> int:
    offset = data.find(pattern)
    if offset < 0 or data.find(pattern, offset + 1) >= 0:
        raise ValueError(f'cannot place {what} in the serialized message')
    return offset


class CdrTemplate:
    """
    The CDR bytes of one message whose stamp and float64 ``fields`` change.

    ``stamp`` is the dotted path of its builtin_interfaces/Time (``header.stamp``, or
    ``clock`` for rosgraph_msgs/Clock); ``fields`` are dotted paths of float64 fields,
    in the order :meth:`serialize` takes their values. Everything else (frame ids,
    covariances) is taken from ``msg`` as it is now.
    """

    def __init__(self, msg, fields: Sequence[str], stamp: str = 'header.stamp'):
        probe = copy.deepcopy(msg)
        time_holder, time_name = _attribute_path(probe, stamp)
        stamp_msg = getattr(time_holder, time_name)
        stamp_msg.sec, stamp_msg.nanosec = 0x1A2B3C4D, 0x0F1E2D3C
        sentinels = [1.0e300 + (1 + i) * 1.0e286 for i in range(len(fields))]
        for path, value in zip(fields, sentinels):
            holder, name = _attribute_path(probe, path)
            setattr(holder, name, value)
        data = serialize_message(probe)
        self._stamp_offset = _find_once(data, _STAMP.pack(0x1A2B3C4D, 0x0F1E2D3C), stamp)
        offsets = [_find_once(data, struct.pack('<d', v), path)
                   for path, v in zip(fields, sentinels)]
        self._runs = self._contiguous_runs(offsets)
        self._buffer = bytearray(serialize_message(msg))
        self.field_count = len(fields)

    @staticmethod
    def _contiguous_runs(offsets: List[int]) -> List[Tuple[int, int, struct.Struct]]:
        """Group the fields into runs of adjacent doubles: (first value, offset, struct)."""
        runs = []
        start = 0
        for i in range(1, len(offsets) + 1):
            if i == len(offsets) or offsets[i] != offsets[i - 1] + 8:
                runs.append((start, offsets[start], struct.Struct('<%dd' % (i - start))))
                start = i
        return runs

    def serialize(self, stamp_ns: int, values: Sequence[float]) -> bytes:
        """Return the message's CDR bytes with this stamp and these field values."""
        if len(values) != self.field_count:
            raise ValueError(f'expected {self.field_count} values, got {len(values)}')
        buffer = self._buffer
        sec, nanosec = divmod(int(stamp_ns), NS)
        _STAMP.pack_into(buffer, self._stamp_offset, sec, nanosec)
        for first, offset, layout in self._runs:
            layout.pack_into(buffer, offset, *values[first:first + layout.size // 8])
        return bytes(buffer)


#: the changing fields of the bridge's sensing messages
POSE_FIELDS = ('pose.position.x', 'pose.position.y', 'pose.position.z',
               'pose.orientation.x', 'pose.orientation.y', 'pose.orientation.z',
               'pose.orientation.w')
WRENCH_FIELDS = ('wrench.force.x', 'wrench.force.y', 'wrench.force.z',
                 'wrench.torque.x', 'wrench.torque.y', 'wrench.torque.z')
COM_STATE_FIELDS = ('pose.pose.position.x', 'pose.pose.position.y', 'pose.pose.position.z',
                    'twist.twist.linear.x', 'twist.twist.linear.y', 'twist.twist.linear.z')
IMU_FIELDS = ('orientation.x', 'orientation.y', 'orientation.z', 'orientation.w',
              'angular_velocity.x', 'angular_velocity.y', 'angular_velocity.z',
              'linear_acceleration.x', 'linear_acceleration.y', 'linear_acceleration.z')
