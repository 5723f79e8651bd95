"""
The walk recording as rosbag2 MCAP: the recorder node against known publications.

A publisher node in the same process publishes a known number of messages on
every topic of the walk, with values of its own; the recorder writes walk.mcap;
the test decodes the file with ``mcap_ros2`` (independently of the project's
reader) and compares types, counts and values with what was published.
"""

import time

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Transform
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from nav_msgs.msg import Path
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from trajectory_msgs.msg import (JointTrajectory, JointTrajectoryPoint,
                                 MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint)

from ros_fixtures import odom_msg, pose_msg, ros_context, wrench_msg  # noqa: F401
from zmp_lqr_ros import rosbag_mcap
from zmp_lqr_ros.nodes.stamps_and_quaternions import NS_PER_S, ns_to_time
from zmp_lqr_ros.nodes.walk_recorder import message_class, TOPICS, WalkRecorder
from zmp_lqr_ros.walk_recording import read_mcap

NS = NS_PER_S
SENSING = 40          # messages per sensing topic
PLANS = 3


def _qos(kind):
    latched = kind in ('latched', 'plans')
    return QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if latched
                      else DurabilityPolicy.VOLATILE)


def _plan(stamp_ns, offset):
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.joint_names = ['com', 'zmp']
    for i in range(5):
        point = MultiDOFJointTrajectoryPoint()
        for value in (offset + i, offset - i):
            tf = Transform()
            tf.translation.x = float(value)
            tf.rotation.w = 1.0
            point.transforms.append(tf)
        point.time_from_start = Duration(sec=i)
        msg.points.append(point)
    return msg


def _publications():
    """Return topic -> list of messages to publish (distinct values per message)."""
    stamp = [int(0.01 * i * NS) for i in range(SENSING)]
    joints = []
    for i in range(SENSING):
        js = JointState(name=['a', 'b'], position=[0.1 * i, -0.1 * i])
        js.header.stamp = ns_to_time(stamp[i])
        joints.append(js)
    footsteps = Path()
    footsteps.poses = [pose_msg(0.25, 0.13, frame='l_foot'), pose_msg(0.5, -0.13, frame='r_foot')]
    gains = JointTrajectory(joint_names=['k'], points=[JointTrajectoryPoint(positions=[1.0])])
    status = DiagnosticStatus(name='zmp_planner', message='ok',
                              values=[KeyValue(key='total_ms_median', value='1.5'),
                                      KeyValue(key='total_ms_p90', value='2.25'),
                                      KeyValue(key='cpu_ms_median', value='0.75')])
    return {
        '/clock': [Clock(clock=ns_to_time(s)) for s in stamp],
        'joint_states': joints,
        'left_foot/pose': [pose_msg(0.0, 0.13, stamp_ns=s) for s in stamp],
        'right_foot/pose': [pose_msg(0.0, -0.13, stamp_ns=s) for s in stamp],
        'left_foot/wrench': [wrench_msg(10.0 * i, stamp_ns=s) for i, s in enumerate(stamp)],
        'right_foot/wrench': [wrench_msg(800.0, stamp_ns=s) for s in stamp],
        'com_state': [odom_msg([0.001 * i, 0.0, 0.0, 0.0], stamp_ns=s)
                      for i, s in enumerate(stamp)],
        'pelvis/pose': [pose_msg(0.002 * i, 0.0, z=0.84, stamp_ns=s)
                        for i, s in enumerate(stamp)],
        'ground_truth/pelvis': [odom_msg([0.003 * i, 0.0, 0.0, 0.0], z=0.84, stamp_ns=s)
                                for i, s in enumerate(stamp)],
        'ground_truth/com': [odom_msg([0.004 * i, 0.0, 0.0, 0.0], stamp_ns=s)
                             for i, s in enumerate(stamp)],
        'ground_truth/left_foot/pose': [pose_msg(0.005 * i, 0.13, stamp_ns=s)
                                        for i, s in enumerate(stamp)],
        'ground_truth/right_foot/pose': [pose_msg(0.006 * i, -0.13, stamp_ns=s)
                                         for i, s in enumerate(stamp)],
        'fallen': [Bool(data=False)],
        'footsteps': [footsteps],
        'com_reference': [_plan(int(0.1 * k * NS), 10.0 * k) for k in range(PLANS)],
        'lqr_gains': [gains] * 2,
        'diagnostics': [DiagnosticArray(status=[status])] * 3,
    }


@pytest.fixture(scope='module')
def recorded(ros_context, tmp_path_factory):  # noqa: F811
    """Publish _publications() to a recorder; return (path, what was published)."""
    path = tmp_path_factory.mktemp('rec') / 'walk.mcap'
    recorder = WalkRecorder(ros_context, path)
    node = Node('test_publisher', context=ros_context)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(recorder.node)
    executor.add_node(node)
    published = _publications()
    kinds = {topic: kind for topic, _, kind in TOPICS}
    pubs = {topic: node.create_publisher(type(msgs[0]), topic, _qos(kinds[topic]))
            for topic, msgs in published.items()}
    deadline = time.monotonic() + 20.0
    while any(recorder.node.count_publishers(t) == 0 for t in pubs):
        assert time.monotonic() < deadline, 'recorder never matched the publishers'
        executor.spin_once(timeout_sec=0.05)
    for topic, msgs in published.items():
        for msg in msgs:
            pubs[topic].publish(msg)
    names = recorder.topic_names
    while any(recorder.bag.counts[names[t]] < len(m) for t, m in published.items()):
        assert time.monotonic() < deadline, recorder.bag.counts
        executor.spin_once(timeout_sec=0.05)
    recorder.drain(executor, idle_s=0.2, timeout_s=2.0)     # nothing more comes: returns
    last = SENSING - 1
    caught_up = (recorder.caught_up(0.01 * last), recorder.caught_up(0.01 * last + 0.001))
    last_stamp = dict(recorder.last_stamp)
    recorder.mark_walk_end()
    recorder.close(12.5, push_time=1.2, push_duration=0.1)
    executor.shutdown()
    node.destroy_node()
    recorder.node.destroy_node()
    return path, published, last_stamp, caught_up


def test_the_file_is_rosbag2_mcap_with_every_topic_its_type_and_count(recorded):
    path, published = recorded[:2]
    types = {topic: type_name for topic, type_name, _ in TOPICS}
    counts, schemas = {}, {}
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == 'ros2'
        summary = reader.get_summary()
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert summary.schemas[channel.schema_id].encoding == 'ros2msg'
            assert 'durability:' in channel.metadata['offered_qos_profiles']
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            topic = channel.topic.lstrip('/')
            counts[topic] = counts.get(topic, 0) + 1
            schemas[topic] = schema.name
            assert message.log_time > 1.6e18        # receive time, ns since the epoch
    published = {t.lstrip('/'): m for t, m in published.items()}
    assert counts == {topic: len(msgs) for topic, msgs in published.items()}
    assert schemas == {topic.lstrip('/'): types[topic] for topic in types}


def test_the_decoded_values_are_the_published_ones(recorded):
    path, published = recorded[:2]
    decoded = {}
    for topic, _, _, msg in rosbag_mcap.iter_decoded(path):
        decoded.setdefault(topic.lstrip('/'), []).append(msg)
    joints = decoded['joint_states']
    expected = [list(m.position) for m in published['joint_states']]
    assert [list(m.position) for m in joints] == expected
    plans = decoded['com_reference']
    assert [p.points[3].transforms[1].translation.x for p in plans] == [
        10.0 * k - 3 for k in range(PLANS)]


def test_read_mcap_rebuilds_the_walk(recorded):
    path, published = recorded[:2]
    rec = read_mcap(path)
    assert rec.joint_names == ['a', 'b']
    assert rec.joint_position[:, 0] == pytest.approx([0.1 * i for i in range(SENSING)])
    assert rec.pelvis[:, 0] == pytest.approx([0.002 * i for i in range(SENSING)])
    assert rec.pelvis_orientation[:, 3] == pytest.approx([1.0] * SENSING)
    assert rec.wrench['left'][:, 2] == pytest.approx([10.0 * i for i in range(SENSING)])
    assert rec.planned_sides == ['left', 'right']
    assert rec.planned_xy.tolist() == [[0.25, 0.13], [0.5, -0.13]]
    assert len(rec.plans) == PLANS
    assert rec.plans[2].t == pytest.approx([0.2 + i for i in range(5)])
    assert rec.plans[2].zmp[:, 0] == pytest.approx([20.0 - i for i in range(5)])
    assert rec.sim_time_elapsed == pytest.approx(0.01 * (SENSING - 1))
    assert rec.wall_time_elapsed == 12.5
    # the walk's end as the recorder saw it live: the last clock, after the first one
    assert rec.walk_sim_elapsed == pytest.approx(0.01 * (SENSING - 1))
    assert rec.walk_wall_elapsed > 0.0
    assert rec.push_time == 1.2 and rec.push_duration == 0.1
    assert rec.replan_times_ms == [1.5]
    assert rec.replan_stats_ms == {'total_ms_p90': 2.25, 'cpu_ms_median': 0.75}
    assert rec.fall_time is None


def _dependencies(cls, seen=None):
    """Independent reference: the nested message types from the Python classes' introspection."""
    seen = [] if seen is None else seen
    for kind in cls.get_fields_and_field_types().values():
        kind = kind.split('<')[-1].rstrip('>').split('[')[0]
        if '/' in kind and kind not in seen:
            seen.append(kind)
            package, name = kind.split('/')
            _dependencies(getattr(__import__(f'{package}.msg', fromlist=[name]), name), seen)
    return seen


@pytest.mark.parametrize('type_name', sorted({t for _, t, _ in TOPICS}))
def test_definition_holds_every_dependency_once(type_name):
    text = rosbag_mcap.message_definition(type_name)
    listed = [line[5:] for line in text.splitlines() if line.startswith('MSG: ')]
    assert sorted(listed) == sorted(_dependencies(message_class(type_name)))
    assert len(listed) == len(set(listed))
    blocks = text.split(rosbag_mcap.DEFINITION_SEPARATOR + '\n')
    assert len(blocks) == len(listed) + 1


def test_field_types_skip_primitives_constants_and_qualify_local_types():
    """A parser that kept constants or dropped the package would fail here."""
    text = ('uint8 LEFT=0  # a constant\nstring<=8 name\nHeader header\n'
            'Point[] points\ngeometry_msgs/Twist[3] twists\nfloat64 x 0.5\n')
    assert rosbag_mcap.field_types(text, 'geometry_msgs') == [
        'std_msgs/Header', 'geometry_msgs/Point', 'geometry_msgs/Twist']


def test_a_missing_definition_names_where_it_looked(tmp_path):
    with pytest.raises(FileNotFoundError, match=str(tmp_path)):
        rosbag_mcap.message_definition('no_such_msgs/msg/Thing', roots=[tmp_path])
    with pytest.raises(ValueError, match='pkg/msg/Type'):
        rosbag_mcap.split_type_name('Thing')


def test_the_live_stamps_read_from_the_raw_bytes_are_the_published_ones(recorded):
    """The recorder reads header stamps straight from the CDR bytes (no deserializing)."""
    _, published, last_stamp, caught_up = recorded
    for topic, stamp in last_stamp.items():
        header = published[topic][-1].header.stamp
        assert stamp == pytest.approx(header.sec + 1e-9 * header.nanosec, abs=1e-12), topic
    assert caught_up == (True, False)


def test_the_live_counts_read_the_clock_and_wrench_bytes(ros_context, tmp_path):  # noqa: F811
    """Touchdowns and sim time from CDR bytes, as the analysis counts them; bad bytes skipped."""
    from rclpy.serialization import serialize_message
    recorder = WalkRecorder(ros_context, tmp_path / 'walk.mcap', contact_threshold=50.0)
    try:
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = 7, 250_000_000
        recorder._on_clock('/clock', serialize_message(clock))
        assert recorder.sim_time == pytest.approx(7.25)
        recorder.plans = [(0.0, 10.0)]
        # stance, lift-off at 1.0 s, touchdown at 1.5 s, weight carried to 1.8 s
        for t, force in ((0.5, 800.0), (1.0, 0.0), (1.5, 800.0), (1.6, 800.0), (1.8, 800.0)):
            recorder._on_wrench('left_foot/wrench',
                                serialize_message(wrench_msg(force, int(t * 1e9))))
            if t < 1.8:
                assert recorder.touchdowns == 0
        assert recorder.touchdowns == 1
        recorder._on_wrench('left_foot/wrench',
                            serialize_message(wrench_msg(float('nan'), int(2e9))))
        recorder._on_wrench('right_foot/wrench', b'\x00\x01\x00\x00\x01')   # truncated
        assert recorder.touchdowns == 1
    finally:
        recorder.close(1.0)
        recorder.node.destroy_node()
