"""Arrays <-> messages: CDR fast path, parsers and their errors (no DDS needed)."""

import math

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from zmp_lqr_ros.nodes import echo, plan_cdr_writers
from zmp_lqr_ros.nodes.footstep_path_messages import path_pose_count, path_to_steps, steps_to_path
from zmp_lqr_ros.nodes.footstep_publisher import plan_to_path, resolve_plan_file
from zmp_lqr_ros.nodes.monitoring_messages import (diagnostic_array, diagnostic_level_name,
                                                   footstep_markers)
from zmp_lqr_ros.nodes.plan_cdr_writers import (cdr_self_test, com_reference_to_cdr,
                                                lqr_gains_to_cdr, path_to_cdr)
from zmp_lqr_ros.nodes.plan_messages import (com_reference_from_msg, com_reference_to_msg,
                                             lqr_gains_from_msg, lqr_gains_to_msg, path_to_msg,
                                             TrajectoryArrays)
from zmp_lqr_ros.nodes.sensing_messages import (COM_FRAME, com_state_from_cdr, com_state_from_msg,
                                                normal_force_from_cdr, normal_force_from_msg,
                                                pose_from_cdr, pose_from_msg)
from zmp_lqr_ros.nodes.stamps_and_quaternions import NS_PER_S, quaternion_from_yaw, time_to_ns
from zmp_lqr_ros.plan_files import load_plan
from zmp_lqr_ros.replanning import WalkingSession
from zmp_lqr_ros.resources import config_path


@pytest.fixture(scope='module')
def paper():
    return load_plan(config_path('paper_walk.yaml'))


@pytest.fixture(scope='module')
def arrays(paper):
    s = WalkingSession(com_height=0.95)
    r = s.set_plan(paper.steps, 0.0, 1.234)
    sm = r.samples
    return TrajectoryArrays(1_765_000_000_000_000_000 + sm.start_ns, sm.offsets_ns, sm.com,
                            sm.com_velocity, sm.com_acceleration, sm.zmp, sm.zmp_velocity,
                            sm.zmp_acceleration, sm.com_z, sm.gains, zmp_z=sm.ground_z)


def test_cdr_self_test_passes():
    assert cdr_self_test() is None


def test_cdr_self_test_catches_a_wrong_length_or_a_wrong_byte(monkeypatch):
    """The start-up check fails (and the node falls back to objects) on any byte-level fault."""
    right = com_reference_to_cdr
    monkeypatch.setattr(plan_cdr_writers, 'com_reference_to_cdr',
                        lambda a, f: right(a, f) + b'\x00' * 8)
    assert cdr_self_test() == ('MultiDOFJointTrajectory: 388 bytes, rclpy 380 '
                               "(frame 'w', 1 points)")
    right_path = path_to_cdr

    def nonzero_padding(*args):
        # the 4-byte encapsulation options field: never read by the decoder, not a zero
        data = bytearray(right_path(*args))
        data[2] = 0x5A
        return bytes(data)
    monkeypatch.setattr(plan_cdr_writers, 'com_reference_to_cdr', right)
    monkeypatch.setattr(plan_cdr_writers, 'path_to_cdr', nonzero_padding)
    assert cdr_self_test() == "Path: byte 2 differs from rclpy's (frame 'w', 1 points)"


@pytest.mark.parametrize('frame', ['world', 'odom', 'w'])
def test_cdr_bytes_equal_the_object_messages(arrays, frame):
    com = deserialize_message(com_reference_to_cdr(arrays, frame), MultiDOFJointTrajectory)
    assert com == com_reference_to_msg(arrays, frame)
    gains = deserialize_message(lqr_gains_to_cdr(arrays, frame), JointTrajectory)
    assert gains == lqr_gains_to_msg(arrays, frame)
    # and rclpy's serializer reads the object message back to the same numbers
    again = deserialize_message(serialize_message(com), MultiDOFJointTrajectory)
    assert again == com


@pytest.mark.parametrize('frame', ['world', 'odom', 'w', 'map_frame_x'])
def test_path_cdr_bytes_are_rclpys_and_hold_the_points(arrays, frame):
    path = (arrays.stamp_ns, frame, arrays.offsets_ns, arrays.com, arrays.com_z)
    msg = deserialize_message(path_to_cdr(*path), Path)
    assert msg == path_to_msg(*path)  # (rclpy leaves padding bytes unset: no byte compare)
    assert msg.header.frame_id == frame and len(msg.poses) == arrays.offsets_ns.size
    stamps = np.array([time_to_ns(ps.header.stamp) for ps in msg.poses])
    np.testing.assert_array_equal(stamps, arrays.stamp_ns + arrays.offsets_ns)
    xyz = np.array([[ps.pose.position.x, ps.pose.position.y, ps.pose.position.z]
                    for ps in msg.poses])
    np.testing.assert_array_equal(xyz[:, :2], arrays.com)
    assert np.all(xyz[:, 2] == arrays.com_z)


def test_com_reference_fields_round_trip(arrays):
    msg = deserialize_message(com_reference_to_cdr(arrays, 'world'),
                              MultiDOFJointTrajectory)
    assert msg.header.frame_id == 'world'
    assert list(msg.joint_names) == ['com', 'zmp']
    assert time_to_ns(msg.header.stamp) == arrays.stamp_ns
    d = com_reference_from_msg(msg)
    np.testing.assert_array_equal(d['offsets_ns'], arrays.offsets_ns)
    np.testing.assert_array_equal(d['com'][:, :2], arrays.com)
    np.testing.assert_array_equal(d['com'][:, 2], arrays.com_z)
    np.testing.assert_array_equal(d['zmp'][:, :2], arrays.zmp)
    np.testing.assert_array_equal(d['com_velocity'][:, :2], arrays.com_velocity)
    np.testing.assert_array_equal(d['com_acceleration'][:, :2], arrays.com_acceleration)
    np.testing.assert_array_equal(d['zmp_velocity'][:, :2], arrays.zmp_velocity)
    np.testing.assert_array_equal(d['zmp_acceleration'][:, :2], arrays.zmp_acceleration)
    p = msg.points[3]
    assert p.transforms[0].rotation.w == 1.0 and p.velocities[0].angular.z == 0.0


def test_lqr_gains_fields_round_trip(arrays):
    msg = deserialize_message(lqr_gains_to_cdr(arrays, 'world'), JointTrajectory)
    assert list(msg.joint_names)[:6] == ['k2_x', 'k2_y', 's2_0', 's2_1', 's2_2', 's2_3']
    assert msg.joint_names[6] == 'K1_00' and msg.joint_names[13] == 'K1_13'
    assert msg.joint_names[14] == 'S1_00' and msg.joint_names[29] == 'S1_33'
    assert list(msg.joint_names)[30:] == ['zmp_final_x', 'zmp_final_y']
    d = lqr_gains_from_msg(msg)
    np.testing.assert_array_equal(d['values'], arrays.gains)
    np.testing.assert_array_equal(d['K1'], arrays.gains[0, 6:14].reshape(2, 4))
    assert d['S1'].shape == (4, 4) and np.allclose(d['S1'], d['S1'].T)
    with pytest.raises(ValueError, match='joint_names'):
        lqr_gains_from_msg(JointTrajectory(joint_names=['a']))
    with pytest.raises(ValueError, match='joint_names'):
        com_reference_from_msg(MultiDOFJointTrajectory(joint_names=['zmp', 'com']))


def test_plan_to_path_and_back(paper):
    t0 = 1_765_000_123_456_789_000
    msg = plan_to_path(paper, t0)
    assert msg.header.frame_id == 'world' and time_to_ns(msg.header.stamp) == t0
    steps = path_to_steps(msg, 'world', 'l_foot', 'r_foot', 100)
    assert steps.t0_ns == t0 and steps.sides == [f.side for f in paper.steps]
    ref = paper.zmp_reference()
    expected = [t0 + int(round(t * 1e9)) for t in ref.schedule.touchdown_times]
    assert steps.touchdown_ns == expected
    np.testing.assert_allclose(steps.poses[:, [0, 1, 3]],
                               [[f.x, f.y, f.yaw] for f in paper.steps], atol=1e-12)
    unstamped = path_to_steps(plan_to_path(paper, t0, stamp_touchdowns=False), 'world',
                              'l_foot', 'r_foot', 100)
    assert unstamped.touchdown_ns == [0] * 16
    assert resolve_plan_file('').endswith('paper_walk.yaml')
    assert resolve_plan_file('straight_3m.yaml').endswith('config/straight_3m.yaml')


def _path(n=2, frame='world', foot_frames=('l_foot', 'r_foot'), stamps=None):
    msg = steps_to_path(['left', 'right'] * (n // 2) + ['left'] * (n % 2),
                        np.array([[0.25 * (i + 1), 0.13 * (-1) ** i, 0.0]
                                  for i in range(n)]),
                        frame, *foot_frames, t0_ns=10 ** 9, touchdown_ns=stamps)
    return msg


@pytest.mark.parametrize('mutate, match', [
    (lambda m: setattr(m, 'poses', []), 'empty'),
    (lambda m: setattr(m.header, 'frame_id', 'map'), 'world frame'),
    (lambda m: setattr(m.poses[1].header, 'frame_id', 'hand'), 'unknown foot frame'),
    (lambda m: setattr(m.poses[0].pose.position, 'x', math.nan), 'NaN'),
    (lambda m: setattr(m.poses[1].pose.orientation, 'z', math.inf), 'NaN or inf'),
    (lambda m: setattr(m.poses[0].pose, 'orientation',
                       type(m.poses[0].pose.orientation)(w=0.0)), 'zero quaternion'),
    (lambda m: setattr(m, 'poses', list(m.poses) * 60), 'max_steps'),
])
def test_path_errors(mutate, match):
    msg = _path()
    mutate(msg)
    with pytest.raises(ValueError, match=match):
        path_to_steps(msg, 'world', 'l_foot', 'r_foot', 100)


@pytest.mark.parametrize('frame', ['', 'w', 'wo', 'wor', 'world', 'a_longer_frame'])
def test_path_pose_count_from_bytes(frame):
    for n in (0, 1, 3):
        msg = _path(n=max(n, 1), frame=frame)
        msg.poses = msg.poses[:n]
        assert path_pose_count(serialize_message(msg)) == n
    with pytest.raises(ValueError, match='truncated'):
        path_pose_count(b'\x00\x01\x00\x00\x00')


def test_path_stamp_errors():
    ok = _path(stamps=[2 * 10 ** 9, 3 * 10 ** 9])
    assert path_to_steps(ok, 'world', 'l_foot', 'r_foot', 10).touchdown_ns[1] == 3 * 10 ** 9
    with pytest.raises(ValueError, match='not after'):
        path_to_steps(_path(stamps=[3 * 10 ** 9, 2 * 10 ** 9]), 'world', 'l_foot',
                      'r_foot', 10)
    with pytest.raises(ValueError, match='not after'):  # before the plan start
        path_to_steps(_path(stamps=[5 * 10 ** 8, 0]), 'world', 'l_foot', 'r_foot', 10)


def test_sensor_parsers():
    ps = PoseStamped()
    ps.header.frame_id = 'world'
    ps.pose.position.x = 1.0
    ps.pose.orientation = quaternion_from_yaw(0.7)
    x, y, z, yaw = pose_from_msg(ps, 'world')
    assert (x, y, z) == (1.0, 0.0, 0.0) and yaw == pytest.approx(0.7)
    with pytest.raises(ValueError, match='world frame'):
        pose_from_msg(ps, 'map')
    ps.pose.position.y = math.nan
    with pytest.raises(ValueError, match='NaN'):
        pose_from_msg(ps, 'world')
    w = WrenchStamped()
    w.wrench.force.z = 612.0
    assert normal_force_from_msg(w) == 612.0
    w.wrench.torque.x = math.inf
    with pytest.raises(ValueError, match='NaN or inf'):
        normal_force_from_msg(w)
    o = Odometry()
    o.header.frame_id = 'world'
    o.child_frame_id = COM_FRAME
    o.pose.pose.position.x, o.pose.pose.position.z = 0.1, 0.9
    o.twist.twist.linear.y = -0.2
    x0, z = com_state_from_msg(o, 'world')
    np.testing.assert_array_equal(x0, [0.1, 0.0, 0.0, -0.2])
    assert z == 0.9
    o.twist.twist.linear.x = math.nan
    with pytest.raises(ValueError, match='com_state'):
        com_state_from_msg(o, 'world')


def test_com_state_twist_must_be_in_a_world_aligned_child_frame():
    """nav_msgs/Odometry: twist in child_frame_id; a body-frame twist is refused."""
    o = Odometry()
    o.header.frame_id = 'world'
    o.twist.twist.linear.x = 0.3
    for child in (COM_FRAME, 'world'):
        o.child_frame_id = child
        assert com_state_from_msg(o, 'world')[0][2] == 0.3
    for child in ('pelvis', ''):
        o.child_frame_id = child
        with pytest.raises(ValueError, match='child frame'):
            com_state_from_msg(o, 'world')


def test_markers_diagnostics_and_echo_summaries(arrays, paper):
    planned = np.array([[f.x, f.y, f.yaw] for f in paper.steps])
    markers = footstep_markers('world', arrays.stamp_ns, planned,
                               [f.side for f in paper.steps], planned[:2],
                               arrays.zmp, arrays.com)
    namespaces = [m.ns for m in markers.markers]
    assert namespaces.count('planned_footsteps') == 16
    assert namespaces.count('sensed_footsteps') == 2 and 'zmp' in namespaces
    diag = diagnostic_array(5, 'zmp_planner', 'ERROR', 'bad', {'a': 1})
    assert diag.status[0].level == DiagnosticStatus.ERROR
    assert diagnostic_level_name(diag.status[0].level) == 'ERROR'
    com = com_reference_to_msg(arrays, 'world')
    text = echo.summarize('com_reference', com, 3)
    assert 'com_reference' in text and '%d points' % arrays.offsets_ns.size in text
    assert 'K1 =' in echo.summarize('lqr_gains', lqr_gains_to_msg(arrays, 'world'), 3)
    assert '[ERROR] zmp_planner: bad' in echo.summarize('diagnostics', diag, 3)
    text = echo.summarize('footsteps', plan_to_path(paper, 10 ** 9), 3)
    assert 'touchdown t0 + 1.800 s' in text
    assert 'planned_footsteps x16' in echo.summarize('footstep_markers', markers, 3)


def _outcome(read):
    """Return read()'s result as plain floats and ints, or the ValueError's text."""
    try:
        result = read()
    except ValueError as err:
        return 'error: %s' % err
    return [float(v) for part in result for v in np.ravel(part)]


FRAMES = ['world', '', 'w', 'odom', 'world_frame_1']   # CDR string lengths move the padding
BAD = [float('nan'), float('inf'), 0.5]


@pytest.mark.parametrize('frame', FRAMES)
@pytest.mark.parametrize('child', ['com', 'c', 'base_link_x'])
@pytest.mark.parametrize('bad', BAD)
def test_sensor_cdr_readers_equal_the_message_parsers(frame, child, bad):
    """The planner reads sensor messages from their bytes: the same values and errors."""
    rng = np.random.default_rng(len(frame) + 7 * len(child))
    odom = Odometry()
    odom.header.frame_id, odom.child_frame_id = frame, child
    odom.header.stamp.sec, odom.header.stamp.nanosec = 12, 345
    position = odom.pose.pose.position
    position.x, position.y, position.z = (float(v) for v in rng.normal(size=3))
    odom.pose.pose.orientation.w = 0.3
    odom.pose.covariance = [float(v) for v in rng.normal(size=36)]
    odom.twist.covariance = [float(v) for v in rng.normal(size=36)]
    linear = odom.twist.twist.linear
    linear.x, linear.y, linear.z = (float(v) for v in rng.normal(size=3))
    linear.y = bad
    odom.twist.twist.angular.x = 5.0
    data = serialize_message(odom)
    assert _outcome(lambda: com_state_from_cdr(data, 'world')) == _outcome(
        lambda: (12 * NS_PER_S + 345,) + com_state_from_msg(odom, 'world'))
    pose = PoseStamped()
    pose.header.frame_id = frame
    pose.header.stamp.sec = 3
    p = pose.pose.position
    p.x, p.y, p.z = (float(v) for v in rng.normal(size=3))
    pose.pose.orientation.z, pose.pose.orientation.w = bad, 0.8
    data = serialize_message(pose)
    assert _outcome(lambda: pose_from_cdr(data, 'world', 'left_foot/pose')) == _outcome(
        lambda: (3 * NS_PER_S, pose_from_msg(pose, 'world', 'left_foot/pose')))
    wrench = WrenchStamped()
    wrench.header.frame_id = frame
    wrench.header.stamp.nanosec = 7
    wrench.wrench.force.z, wrench.wrench.torque.x, wrench.wrench.torque.z = 812.5, 1.25, bad
    data = serialize_message(wrench)
    assert _outcome(lambda: normal_force_from_cdr(data, 'w')) == _outcome(
        lambda: (7, normal_force_from_msg(wrench, 'w'), 1.25))


def test_sensor_cdr_readers_reject_truncated_and_other_encodings():
    pose = PoseStamped()
    pose.header.frame_id = 'world'
    pose.pose.orientation.w = 1.0
    data = serialize_message(pose)
    assert pose_from_cdr(data, 'world')[1] == (0.0, 0.0, 0.0, 0.0)
    for cut in (8, 20, len(data) - 1):
        with pytest.raises(ValueError, match='left_foot/pose message is malformed'):
            pose_from_cdr(data[:cut], 'world', 'left_foot/pose')
    with pytest.raises(ValueError, match='com_state message is malformed'):
        com_state_from_cdr(serialize_message(Odometry())[:100])
    # not little-endian CDR: decoded by rclpy (here it is garbage, so an error naming it)
    with pytest.raises(ValueError, match='left_foot/wrench cannot be decoded'):
        normal_force_from_cdr(b'\x00\x00' + data[2:], 'left_foot/wrench')
