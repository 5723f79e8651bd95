"""The bridge's patched CDR bytes decoded by rclpy's own deserializer, field by field."""

import random

from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu

from zmp_lqr_ros.nodes.cdr_templates import (CdrTemplate, COM_STATE_FIELDS, IMU_FIELDS,
                                             POSE_FIELDS, WRENCH_FIELDS)


def _set(msg, dotted, value):
    *parents, name = dotted.split('.')
    for part in parents:
        msg = getattr(msg, part)
    setattr(msg, name, value)


def _prepared(cls, frame_id):
    msg = cls()
    if cls is Odometry:
        msg.child_frame_id = 'com'
        msg.pose.covariance[0] = 0.25        # a fixed field must survive the patching
    if cls is Imu:
        msg.orientation_covariance[8] = 1e-6
    if cls is not Clock:
        msg.header.frame_id = frame_id
    return msg


CASES = [(PoseStamped, POSE_FIELDS), (WrenchStamped, WRENCH_FIELDS),
         (Odometry, COM_STATE_FIELDS), (Imu, IMU_FIELDS)]


@pytest.mark.parametrize('cls, fields', CASES, ids=[c.__name__ for c, _ in CASES])
@pytest.mark.parametrize('frame_id', ['', 'w', 'world', 'l_foot', 'a_longer_frame'])
def test_patched_bytes_equal_the_serializer(cls, fields, frame_id):
    """Each frame-id length shifts the alignment of the doubles: all must match anyway."""
    rng = random.Random(7)
    template = CdrTemplate(_prepared(cls, frame_id), fields)
    for _ in range(5):
        ns = rng.randrange(0, 10**12)
        values = [rng.uniform(-1e3, 1e3) for _ in fields]
        expected = _prepared(cls, frame_id)
        expected.header.stamp.sec, expected.header.stamp.nanosec = divmod(ns, 10**9)
        for path, value in zip(fields, values):
            _set(expected, path, value)
        data = template.serialize(ns, values)
        # not byte for byte: rclpy's serializer leaves CDR padding bytes uninitialized
        assert len(data) == len(serialize_message(expected))
        assert deserialize_message(data, cls) == expected


def test_clock_carries_the_stamp():
    template = CdrTemplate(Clock(), (), stamp='clock')
    ns = 12 * 10**9 + 345_678_901
    msg = deserialize_message(template.serialize(ns, ()), Clock)
    assert (msg.clock.sec, msg.clock.nanosec) == (12, 345_678_901)


def test_wrong_value_count_is_an_error():
    template = CdrTemplate(PoseStamped(), POSE_FIELDS)
    with pytest.raises(ValueError, match='expected 7 values, got 6'):
        template.serialize(0, [0.0] * 6)


def test_a_field_that_is_not_a_double_is_refused():
    with pytest.raises((ValueError, TypeError, AssertionError, AttributeError)):
        CdrTemplate(PoseStamped(), ('header.frame_id',))
