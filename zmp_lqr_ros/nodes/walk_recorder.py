"""
The walk recorder: an in-process ROS 2 node that records a closed-loop walk as rosbag2 MCAP.

It subscribes with ``raw=True`` to every topic of the walk (:data:`TOPICS`:
the bridge's clock, joint states and sensing, the fall flag, the footstep
plan, the planner's ``com_reference`` and ``lqr_gains``, both nodes'
diagnostics, the simulator's truth on ``ground_truth/*``) and writes each
message's CDR bytes, unchanged, with its ROS 2 type and receive time to
``walk.mcap`` (:mod:`zmp_lqr_ros.rosbag_mcap`), as ``ros2 bag record`` would.
Log time = publish time = the wall-clock receive time in ns since the epoch
(rclpy's events executor does not hand out the publisher's source timestamp).
The few messages the demo's live loop needs (clock, wrenches, fall flag,
footsteps, plans, diagnostics) are also read for the progress line and the
end-of-walk decision: the clock and the wrenches (750 a second) straight from
their CDR bytes, the rare others deserialized; the analysis reads everything
back from the file (:func:`zmp_lqr_ros.walk_recording.read_mcap`).
"""

import importlib
import math
import struct
import time
from typing import Dict, Optional

from zmp_lqr_ros import rosbag_mcap
from zmp_lqr_ros.nodes.sensing_messages import normal_force_from_cdr
from zmp_lqr_ros.robot.model import SIDES
from zmp_lqr_ros.walk_contacts import MIN_STANCE_DURATION_S

# QoS per kind: depth, transient local. Deep sensing queues: the recorder must not drop.
QOS_KINDS = {
    'clock': rosbag_mcap.TopicQos(depth=1000),
    'sensing': rosbag_mcap.TopicQos(depth=1000),
    'latched': rosbag_mcap.TopicQos(depth=1, transient_local=True),
    'plans': rosbag_mcap.TopicQos(depth=100, transient_local=True),
    'diagnostics': rosbag_mcap.TopicQos(depth=50),
}
TOPICS = (      # topic, ROS 2 type, QoS kind
    ('/clock', 'rosgraph_msgs/msg/Clock', 'clock'),
    ('joint_states', 'sensor_msgs/msg/JointState', 'sensing'),
    ('left_foot/pose', 'geometry_msgs/msg/PoseStamped', 'sensing'),
    ('right_foot/pose', 'geometry_msgs/msg/PoseStamped', 'sensing'),
    ('left_foot/wrench', 'geometry_msgs/msg/WrenchStamped', 'sensing'),
    ('right_foot/wrench', 'geometry_msgs/msg/WrenchStamped', 'sensing'),
    ('com_state', 'nav_msgs/msg/Odometry', 'sensing'),
    ('pelvis/pose', 'geometry_msgs/msg/PoseStamped', 'sensing'),
    ('fallen', 'std_msgs/msg/Bool', 'latched'),
    ('footsteps', 'nav_msgs/msg/Path', 'latched'),
    ('com_reference', 'trajectory_msgs/msg/MultiDOFJointTrajectory', 'plans'),
    ('lqr_gains', 'trajectory_msgs/msg/JointTrajectory', 'plans'),
    ('diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', 'diagnostics'),
    # the simulator's truth, for the estimator's errors (analysis only)
    ('ground_truth/pelvis', 'nav_msgs/msg/Odometry', 'sensing'),
    ('ground_truth/com', 'nav_msgs/msg/Odometry', 'sensing'),
    ('ground_truth/left_foot/pose', 'geometry_msgs/msg/PoseStamped', 'sensing'),
    ('ground_truth/right_foot/pose', 'geometry_msgs/msg/PoseStamped', 'sensing'),
)
METADATA_NAME = 'zmp_lqr_demo'
STAMPED = ('joint_states', 'left_foot/pose', 'right_foot/pose', 'left_foot/wrench',
           'right_foot/wrench', 'com_state', 'pelvis/pose', 'ground_truth/pelvis',
           'ground_truth/com', 'ground_truth/left_foot/pose', 'ground_truth/right_foot/pose')
# CDR: a 4-byte encapsulation header, then std_msgs/Header's stamp (int32 sec, uint32 ns)
_CDR_STAMP = struct.Struct('<iI')


def message_class(type_name: str):
    """Return the Python class of 'pkg/msg/Type'."""
    package, name = rosbag_mcap.split_type_name(type_name)
    return getattr(importlib.import_module(f'{package}.msg'), name)


def _qos_profile(kind: str):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    spec = QOS_KINDS[kind]
    return QoSProfile(depth=spec.depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local
                      else DurabilityPolicy.VOLATILE)


class WalkRecorder:
    """In-process node recording the walk to an MCAP file (rclpy imported lazily)."""

    def __init__(self, context, path, left_frame: str = 'l_foot', right_frame: str = 'r_foot',
                 contact_threshold: float = 50.0):
        """Create the node, open ``path`` and subscribe to :data:`TOPICS`."""
        from rclpy.node import Node
        from rclpy.serialization import deserialize_message

        self.node = Node('walk_recorder', context=context)
        self.path = path
        self.frames = {left_frame: 'left', right_frame: 'right'}
        self.threshold = contact_threshold
        self.sim_time = None
        self.first_clock_wall = None
        self.first_clock_sim = None
        self.advance_wall = None        # wall time the sim clock first moved on
        self.last_clock_wall = None
        self.walk_end = None            # (sim, wall) when the walk proper ended (mark_walk_end)
        self.footsteps = None           # planned sides, in walking order
        self.plans = []                 # (stamp, t_final) of each received plan
        self.fallen = False
        self.bridge_diag = {}
        self.planner_diag = {}
        self._contact = {s: True for s in SIDES}
        self._lifted = {s: None for s in SIDES}
        self._landed = {s: None for s in SIDES}
        self.touchdowns = 0
        self.write_error: Optional[str] = None
        self._deserialize = deserialize_message
        self.bag = rosbag_mcap.BagWriter(path)
        self.topic_names: Dict[str, str] = {}
        self.last_stamp = {topic: -math.inf for topic in STAMPED}    # sim s, per topic
        self.received = 0
        # the clock and wrench handlers take the CDR bytes, the others the message
        self._raw_handlers = {'/clock', 'left_foot/wrench', 'right_foot/wrench'}
        live = {'/clock': self._on_clock, 'left_foot/wrench': self._on_wrench,
                'right_foot/wrench': self._on_wrench, 'fallen': self._on_fallen,
                'footsteps': self._on_footsteps, 'com_reference': self._on_reference,
                'diagnostics': self._on_diagnostics}
        for topic, type_name, kind in TOPICS:
            cls = message_class(type_name)
            sub = self.node.create_subscription(
                cls, topic, self._writer(topic, cls, live.get(topic)), _qos_profile(kind),
                raw=True)
            self.topic_names[topic] = sub.topic_name        # fully qualified, as ros2 bag
            self.bag.add_topic(sub.topic_name, type_name, QOS_KINDS[kind])

    def _writer(self, topic: str, cls, handler):
        name = None
        raw = topic in self._raw_handlers

        def callback(data: bytes) -> None:
            nonlocal name
            if name is None:
                name = self.topic_names[topic]
            now = time.time_ns()
            self.received += 1
            if topic in self.last_stamp and len(data) >= 12:
                sec, nanosec = _CDR_STAMP.unpack_from(data, 4)
                self.last_stamp[topic] = sec + 1e-9 * nanosec
            try:
                self.bag.write(name, data, now)
            except (OSError, ValueError) as err:
                if self.write_error is None:
                    self.write_error = f'writing {self.path} failed: {err}'
                    self.node.get_logger().error(self.write_error)
            if handler is not None:
                handler(topic, data if raw else self._deserialize(data, cls))
        return callback

    @staticmethod
    def _stamp(msg) -> float:
        return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec

    def _on_clock(self, topic, data: bytes) -> None:
        if data[:2] != b'\x00\x01' or len(data) < 12:     # not little-endian CDR
            msg = self._deserialize(data, message_class('rosgraph_msgs/msg/Clock'))
            t = msg.clock.sec + 1e-9 * msg.clock.nanosec
        else:
            sec, nanosec = _CDR_STAMP.unpack_from(data, 4)
            t = sec + 1e-9 * nanosec
        wall = time.monotonic()
        if self.first_clock_wall is None:
            self.first_clock_wall, self.first_clock_sim = wall, t
        elif self.advance_wall is None and t > self.first_clock_sim:
            self.advance_wall = wall    # the bridge stops holding sim time at its start
        self.last_clock_wall = wall
        self.sim_time = t

    def _on_wrench(self, topic, data: bytes) -> None:
        """Count touchdowns live, as the analysis does: weight carried for a minimum time."""
        side = 'left' if topic.startswith('left') else 'right'
        try:
            stamp_ns, fz, _ = normal_force_from_cdr(data, topic)
        except ValueError:
            return      # recorded as it is; the analysis reports what it makes of it
        t = 1e-9 * stamp_ns
        if not self.plans or t < self.plans[0][0]:
            self._contact[side] = fz > self.threshold
            return
        if self._contact[side] and fz < 0.5 * self.threshold:
            self._contact[side] = False
            self._lifted[side] = t
            self._landed[side] = None
        elif not self._contact[side] and fz > self.threshold:
            self._contact[side] = True
            self._landed[side] = t
        landed = self._landed[side]
        if (self._contact[side] and landed is not None and self._lifted[side] is not None
                and t - landed >= MIN_STANCE_DURATION_S):
            self.touchdowns += 1
            self._landed[side] = None       # counted once

    def _on_fallen(self, topic, msg) -> None:
        self.fallen = self.fallen or bool(msg.data)

    def _on_footsteps(self, topic, msg) -> None:
        self.footsteps = [self.frames[p.header.frame_id] for p in msg.poses
                          if p.header.frame_id in self.frames]

    def _on_reference(self, topic, msg) -> None:
        stamp = self._stamp(msg)
        if not msg.points:
            self.node.get_logger().error('com_reference without points: not counted as a plan')
            return
        last = msg.points[-1].time_from_start
        self.plans.append((stamp, stamp + last.sec + 1e-9 * last.nanosec))

    def _on_diagnostics(self, topic, msg) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            name = status.name.lower()
            if 'bridge' in name:
                self.bridge_diag = {'message': status.message, **values}
            elif 'planner' in name:
                self.planner_diag = {'message': status.message, **values}

    def caught_up(self, t: float) -> bool:
        """Tell whether every stamped sensing topic has been received up to sim time ``t``."""
        return all(stamp >= t for stamp in self.last_stamp.values())

    def drain(self, executor, idle_s: float = 0.3, timeout_s: float = 10.0) -> None:
        """Take what is still queued (after the nodes stopped) until idle for ``idle_s``."""
        deadline = time.monotonic() + timeout_s
        last, quiet_since = self.received, time.monotonic()
        while time.monotonic() < deadline and time.monotonic() - quiet_since < idle_s:
            executor.spin_once(timeout_sec=0.02)
            if self.received != last:
                last, quiet_since = self.received, time.monotonic()

    def plan_end(self) -> float:
        """Return the end time of the latest plan (sim s; -inf before the first)."""
        return self.plans[-1][1] if self.plans else -math.inf

    def mark_walk_end(self) -> None:
        """
        Note the sim and wall time the walk ended at, before catch-up and node shutdown.

        The real-time factor is measured up to here: messages drained while the nodes
        stop arrive in a burst, late, and would count the shutdown as walking time.
        """
        if self.advance_wall is not None and self.sim_time is not None:
            self.walk_end = (self.sim_time - self.first_clock_sim,
                             time.monotonic() - self.advance_wall)

    def close(self, wall_elapsed: float, push_time: Optional[float] = None,
              push_duration: float = 0.0) -> None:
        """Write the run's metadata (not on any topic) and finish the file."""
        self.bag.add_metadata(METADATA_NAME, {
            'wall_time_elapsed': repr(float(wall_elapsed)),
            'push_time': 'none' if push_time is None else repr(float(push_time)),
            'push_duration': repr(float(push_duration)),
            'contact_threshold': repr(float(self.threshold)),
            'walk_sim_s': 'none' if self.walk_end is None else repr(self.walk_end[0]),
            'walk_wall_s': 'none' if self.walk_end is None else repr(self.walk_end[1]),
            'left_foot_frame': next(k for k, v in self.frames.items() if v == 'left'),
            'right_foot_frame': next(k for k, v in self.frames.items() if v == 'right')})
        self.bag.close()
