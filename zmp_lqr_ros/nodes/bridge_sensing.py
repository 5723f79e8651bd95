"""
The ``atlas_bridge`` node's sensing publication: /clock, the sensor topics and the truth.

:class:`SensingPublisher` creates the publishers and pre-built messages and
publishes one sensed state at a time (doc/bridge.md lists the topics). The
250 Hz messages go out as CDR bytes patched in place (cdr_templates); the
simulator's truth goes to ``ground_truth/*`` for analysis only.
"""

from typing import Callable, Dict

from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState

from zmp_lqr_ros.contact_detection import ContactDetector
from zmp_lqr_ros.contact_schedule import SIDES
from zmp_lqr_ros.nodes.sensing_messages import COM_FRAME
from zmp_lqr_ros.nodes.stamps_and_quaternions import ns_to_time
from zmp_lqr_ros.nodes.cdr_templates import (CdrTemplate, COM_STATE_FIELDS, IMU_FIELDS,
                                             POSE_FIELDS, WRENCH_FIELDS)
from zmp_lqr_ros.robot.rotations import matrix_to_quat


class SensingPublisher:
    """
    The bridge's sensing publishers and their messages.

    ``node`` creates the publishers, ``backend`` is the bridge's (its
    ``readings``, ``torques``, ``ground_truth()`` and ``sensors`` are read, as
    far as it has them), ``value(name)`` reads a node parameter, and
    ``contacts`` are the bridge's contact detectors, fed the published
    wrenches.
    """

    def __init__(self, node, backend, value: Callable[[str], object], qos,
                 contacts: Dict[str, ContactDetector]) -> None:
        """Create the publishers (``qos`` for all) and pre-build the messages."""
        self.backend = backend
        self._value = value
        self._contacts = contacts
        self.pub_clock = node.create_publisher(Clock, '/clock', qos)
        self.pub_joints = node.create_publisher(JointState, 'joint_states', qos)
        self.pub_pose = {s: node.create_publisher(PoseStamped, f'{s}_foot/pose', qos)
                         for s in SIDES}
        self.pub_wrench = {s: node.create_publisher(WrenchStamped, f'{s}_foot/wrench', qos)
                           for s in SIDES}
        self.pub_com = node.create_publisher(Odometry, 'com_state', qos)
        self.pub_pelvis = node.create_publisher(PoseStamped, 'pelvis/pose', qos)
        self.pub_imu = node.create_publisher(Imu, 'imu/data', qos)
        self.pub_truth_pelvis = node.create_publisher(Odometry, 'ground_truth/pelvis', qos)
        self.pub_truth_com = node.create_publisher(Odometry, 'ground_truth/com', qos)
        self.pub_truth_pose = {s: node.create_publisher(PoseStamped, f'ground_truth/{s}_foot/pose',
                                                        qos) for s in SIDES}
        self._joint_msg = JointState()
        self._joint_msg.name = list(backend.joint_names)
        self._make_messages()
        self._joint_state_every = max(1, int(round(value('publish_rate')
                                                   / value('joint_state_rate'))))
        self._ground_truth_every = max(1, int(round(value('publish_rate')
                                                    / value('ground_truth_rate'))))

    def _make_messages(self) -> None:
        """Pre-build the sensing messages (fields are overwritten at every publication)."""
        world = self._value('world_frame')
        self._m_pelvis = PoseStamped()
        self._m_pelvis.header.frame_id = world
        self._m_com = Odometry()
        self._m_com.header.frame_id = world
        self._m_com.child_frame_id = COM_FRAME
        self._m_com.pose.pose.orientation.w = 1.0
        self._m_truth_com = Odometry()
        self._m_truth_com.header.frame_id = world
        self._m_truth_com.child_frame_id = COM_FRAME
        self._m_truth_com.pose.pose.orientation.w = 1.0
        self._m_truth_pelvis = Odometry()
        self._m_truth_pelvis.header.frame_id = world
        self._m_truth_pelvis.child_frame_id = self._value('imu_frame')
        self._m_truth_pose = {s: PoseStamped() for s in SIDES}
        self._m_imu = Imu()
        self._m_imu.header.frame_id = self._value('imu_frame')
        self._imu_covariances()
        self._m_pose = {s: PoseStamped() for s in SIDES}
        self._m_wrench = {s: WrenchStamped() for s in SIDES}
        for side in SIDES:
            self._m_pose[side].header.frame_id = world
            self._m_wrench[side].header.frame_id = world
            self._m_truth_pose[side].header.frame_id = world
        self._publish_count = 0
        # the 250 Hz messages go out as CDR bytes patched in place (cdr_templates)
        self._cdr_clock = CdrTemplate(Clock(), (), stamp='clock')
        self._cdr_pelvis = CdrTemplate(self._m_pelvis, POSE_FIELDS)
        self._cdr_com = CdrTemplate(self._m_com, COM_STATE_FIELDS)
        self._cdr_imu = CdrTemplate(self._m_imu, IMU_FIELDS)
        self._cdr_pose = {s: CdrTemplate(self._m_pose[s], POSE_FIELDS) for s in SIDES}
        self._cdr_wrench = {s: CdrTemplate(self._m_wrench[s], WRENCH_FIELDS) for s in SIDES}

    def _imu_covariances(self) -> None:
        """Fill the imu/data covariances (diagonal) from the sensor parameters."""
        value = self._value
        exact = value('sensing') == 'ideal'
        tiny = 1e-12      # an all-zero covariance would mean "unknown" in sensor_msgs/Imu
        tilt = value('imu_orientation_noise') ** 2
        yaw = value('imu_yaw_random_walk') ** 2 + value('imu_yaw_drift_rate') ** 2
        gyro = value('gyro_noise') ** 2 + value('gyro_bias') ** 2
        accel = value('accelerometer_noise') ** 2 + value('accelerometer_bias') ** 2
        m = self._m_imu
        m.orientation_covariance = _diagonal(*([tiny] * 3 if exact else (tilt, tilt, yaw)))
        m.angular_velocity_covariance = _diagonal(*([tiny if exact else gyro] * 3))
        m.linear_acceleration_covariance = _diagonal(*([tiny if exact else accel] * 3))

    def publish(self, ns: int, s) -> bool:
        """
        Publish clock and sensing at sim time ``ns``; wrenches last, so a change sees fresh state.

        Return True if the contact detectors saw a contact change in the wrenches.
        """
        self.pub_clock.publish(self._cdr_clock.serialize(ns, ()))
        self._publish_count += 1
        if self._publish_count % self._joint_state_every == 0:
            js = self._joint_msg
            js.header.stamp = ns_to_time(ns)
            js.position = s.q.tolist()
            js.velocity = s.qd.tolist()
            readings = getattr(self.backend, 'readings', None)
            effort = readings.effort if readings is not None else self.backend.torques
            js.effort = np.asarray(effort, float).tolist()
            self.pub_joints.publish(js)
        self._publish_imu(ns)
        if self._publish_count % self._ground_truth_every == 0:
            self._publish_ground_truth(ns_to_time(ns))
        self.pub_pelvis.publish(self._cdr_pelvis.serialize(
            ns, _pose_values(s.pelvis_position, s.pelvis_rotation)))
        self.pub_com.publish(self._cdr_com.serialize(
            ns, s.com_position.tolist() + s.com_velocity.tolist()))
        for side in SIDES:
            self.pub_pose[side].publish(self._cdr_pose[side].serialize(
                ns, _pose_values(s.sole_positions[side], s.sole_rotations[side])))
        changed = False
        t = ns * 1e-9
        for side in SIDES:
            contact = s.contacts[side]
            wrench = contact.force.tolist() + contact.torque.tolist()
            self.pub_wrench[side].publish(self._cdr_wrench[side].serialize(ns, wrench))
            if self._contacts[side].update(wrench[2], t) is not None:
                changed = True
        return changed

    def _publish_imu(self, ns: int) -> None:
        readings = getattr(self.backend, 'readings', None)
        if readings is None:
            return
        values = (list(matrix_to_quat(readings.imu_orientation))
                  + readings.imu_angular_velocity.tolist()
                  + readings.imu_linear_acceleration.tolist())
        self.pub_imu.publish(self._cdr_imu.serialize(ns, values))

    def _publish_ground_truth(self, stamp) -> None:
        """Publish the simulator's truth (analysis only; nothing that controls reads it)."""
        ground_truth = getattr(self.backend, 'ground_truth', None)
        if ground_truth is None:
            return
        truth = ground_truth()
        rot = truth.pelvis_rotation
        pelvis = self._m_truth_pelvis
        pelvis.header.stamp = stamp
        _fill_pose(pelvis.pose.pose, truth.pelvis_position, rot)
        # twist in the child (pelvis) frame, of the pelvis frame origin
        velocity = self.backend.sensors.imu_velocity(truth)
        linear, angular = pelvis.twist.twist.linear, pelvis.twist.twist.angular
        linear.x, linear.y, linear.z = (rot.T @ velocity).tolist()
        angular.x, angular.y, angular.z = (rot.T @ truth.pelvis_angular_velocity).tolist()
        self.pub_truth_pelvis.publish(pelvis)
        com = self._m_truth_com
        com.header.stamp = stamp
        position, linear = com.pose.pose.position, com.twist.twist.linear
        position.x, position.y, position.z = truth.com_position.tolist()
        linear.x, linear.y, linear.z = truth.com_velocity.tolist()
        self.pub_truth_com.publish(com)
        for side in SIDES:
            pose = self._m_truth_pose[side]
            pose.header.stamp = stamp
            _fill_pose(pose.pose, truth.sole_positions[side], truth.sole_rotations[side])
            self.pub_truth_pose[side].publish(pose)


def _diagonal(a: float, b: float, c: float) -> list:
    """Return a row-major 3x3 diagonal covariance as the 9 floats of a ROS message."""
    return [float(a), 0.0, 0.0, 0.0, float(b), 0.0, 0.0, 0.0, float(c)]


def _pose_values(position, rotation) -> list:
    """Return the 7 values of a geometry_msgs/Pose: position, then quaternion x y z w."""
    return position.tolist() + [float(v) for v in matrix_to_quat(rotation)]


def _fill_pose(pose, position, rotation) -> None:
    p, q = pose.position, pose.orientation
    p.x, p.y, p.z = position.tolist()
    q.x, q.y, q.z, q.w = (float(v) for v in matrix_to_quat(rotation))
