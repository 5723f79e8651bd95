"""
The walk recorder: an in-process ROS 2 node that records what a closed-loop walk publishes.

It subscribes to the bridge's clock and sensing (foot poses and wrenches, COM
state, pelvis pose, fall flag), the simulator's truth (``ground_truth/*``, for
the estimator's errors), the footstep plan, every COM reference the
planner publishes and both nodes' diagnostics, counts touchdowns for the live
progress, and returns it all as a :class:`zmp_lqr_ros.walk_analysis.WalkRecording`.
"""

import math
import time
from typing import List, Optional

import numpy as np

from zmp_lqr_ros import walk_analysis as wa


class WalkRecorder:
    """In-process node recording everything the outputs need (rclpy imported lazily)."""

    def __init__(self, context, left_frame: str = 'l_foot', right_frame: str = 'r_foot',
                 contact_threshold: float = 50.0):
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseStamped, WrenchStamped
        from nav_msgs.msg import Odometry, Path as PathMsg
        from rclpy.node import Node
        from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Bool
        from trajectory_msgs.msg import MultiDOFJointTrajectory

        self.node = Node('walk_recorder', context=context)
        self.frames = {left_frame: 'left', right_frame: 'right'}
        self.threshold = contact_threshold
        self.sim_time = None
        self.first_clock_wall = None
        self.first_clock_sim = None
        self.advance_wall = None        # wall time the sim clock first moved on
        self.last_clock_wall = None
        self.footsteps = None           # (sides, xy, yaw)
        self.plans: List[wa.PlanRecord] = []
        self.fall_time = None
        self.fallen = False
        self.bridge_diag = {}
        self.planner_diag = {}
        self.feet = {s: [] for s in wa.SIDES}
        self.wrenches = {s: [] for s in wa.SIDES}
        self.com = []
        self.pelvis = []
        self._contact = {s: True for s in wa.SIDES}
        self._lifted = {s: None for s in wa.SIDES}
        self.touchdowns = 0
        sensing = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        n = self.node
        n.create_subscription(Clock, '/clock', self._on_clock, 50)
        for side in wa.SIDES:
            n.create_subscription(PoseStamped, f'{side}_foot/pose',
                                  lambda m, s=side: self._on_pose(s, m), sensing)
            n.create_subscription(WrenchStamped, f'{side}_foot/wrench',
                                  lambda m, s=side: self._on_wrench(s, m), sensing)
        n.create_subscription(Odometry, 'com_state', self._on_com, sensing)
        n.create_subscription(PoseStamped, 'pelvis/pose', self._on_pelvis, sensing)
        self.truth = {key: [] for key in ('pelvis', 'com', 'left_foot', 'right_foot')}
        n.create_subscription(Odometry, 'ground_truth/pelvis', lambda m: self.truth[
            'pelvis'].append(self._pose_row(m.header, m.pose.pose)), sensing)
        n.create_subscription(Odometry, 'ground_truth/com', lambda m: self.truth['com'].append(
            self._com_row(m)), sensing)
        for side in wa.SIDES:
            n.create_subscription(PoseStamped, f'ground_truth/{side}_foot/pose',
                                  lambda m, s=side: self.truth[f'{s}_foot'].append(
                                      self._pose_row(m.header, m.pose)), sensing)
        n.create_subscription(Bool, 'fallen', self._on_fallen, latched)
        n.create_subscription(PathMsg, 'footsteps', self._on_footsteps, latched)
        plans = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)
        n.create_subscription(MultiDOFJointTrajectory, 'com_reference', self._on_reference,
                              plans)
        n.create_subscription(DiagnosticArray, 'diagnostics', self._on_diagnostics, 50)

    @staticmethod
    def _stamp(msg) -> float:
        return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec

    def _on_clock(self, msg) -> None:
        t = msg.clock.sec + 1e-9 * msg.clock.nanosec
        wall = time.monotonic()
        if self.first_clock_wall is None:
            self.first_clock_wall, self.first_clock_sim = wall, t
        elif self.advance_wall is None and t > self.first_clock_sim:
            self.advance_wall = wall    # the bridge stops holding sim time at its start
        self.last_clock_wall = wall
        self.sim_time = t

    def _on_pose(self, side, msg) -> None:
        p, q = msg.pose.position, msg.pose.orientation
        self.feet[side].append((self._stamp(msg), p.x, p.y, p.z,
                                wa.yaw_from_quaternion(q.x, q.y, q.z, q.w)))

    def _on_wrench(self, side, msg) -> None:
        f, tau = msg.wrench.force, msg.wrench.torque
        t = self._stamp(msg)
        self.wrenches[side].append((t, f.x, f.y, f.z, tau.x, tau.y, tau.z))
        # live step count (the summary recomputes it from the arrays)
        if self.plans and t >= self.plans[0].stamp:
            if self._contact[side] and f.z < 0.5 * self.threshold:
                self._contact[side] = False
                self._lifted[side] = t
            elif not self._contact[side] and f.z > self.threshold:
                self._contact[side] = True
                lifted = self._lifted[side]
                if lifted is not None and t - lifted >= 0.1:    # not a bounce
                    self.touchdowns += 1
        else:
            self._contact[side] = f.z > self.threshold

    def _on_com(self, msg) -> None:
        self.com.append(self._com_row(msg))

    @classmethod
    def _com_row(cls, msg) -> tuple:
        """Return (t, x, y, z, vx, vy, vz) of a COM Odometry (twist in world axes)."""
        p, v = msg.pose.pose.position, msg.twist.twist.linear
        return (cls._stamp(msg), p.x, p.y, p.z, v.x, v.y, v.z)

    @staticmethod
    def _pose_row(header, pose) -> tuple:
        """Return (t, x, y, z, yaw) of a pose."""
        p, q = pose.position, pose.orientation
        return (header.stamp.sec + 1e-9 * header.stamp.nanosec, p.x, p.y, p.z,
                wa.yaw_from_quaternion(q.x, q.y, q.z, q.w))

    def _on_pelvis(self, msg) -> None:
        p, q = msg.pose.position, msg.pose.orientation
        self.pelvis.append((self._stamp(msg), p.x, p.y, p.z,
                            wa.yaw_from_quaternion(q.x, q.y, q.z, q.w)))

    def _on_fallen(self, msg) -> None:
        if msg.data and not self.fallen:
            self.fallen = True
            self.fall_time = self.sim_time if self.sim_time is not None else 0.0

    def _on_footsteps(self, msg) -> None:
        sides, xy, yaw = [], [], []
        for pose in msg.poses:
            side = self.frames.get(pose.header.frame_id)
            if side is None:
                continue
            p, q = pose.pose.position, pose.pose.orientation
            sides.append(side)
            xy.append((p.x, p.y))
            yaw.append(wa.yaw_from_quaternion(q.x, q.y, q.z, q.w))
        self.footsteps = (sides, np.array(xy, float).reshape(-1, 2), np.array(yaw, float))

    def _on_reference(self, msg) -> None:
        stamp = self._stamp(msg)
        n = len(msg.points)
        t = np.empty(n)
        com = np.empty((n, 2))
        zmp = np.empty((n, 2))
        for i, point in enumerate(msg.points):
            t[i] = point.time_from_start.sec + 1e-9 * point.time_from_start.nanosec
            c, z = point.transforms[0].translation, point.transforms[1].translation
            com[i] = (c.x, c.y)
            zmp[i] = (z.x, z.y)
        received = self.sim_time if self.sim_time is not None else stamp
        self.plans.append(wa.PlanRecord(stamp, max(received, stamp), stamp + t, com, zmp))

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            name = status.name.lower()
            if 'bridge' in name:
                self.bridge_diag = {'message': status.message, **values}
            elif 'planner' in name:
                self.planner_diag = {'message': status.message, **values}

    def planner_replan_ms_median(self) -> Optional[float]:
        """Return the planner's median replan time (contact change to published), ms."""
        try:
            value = float(self.planner_diag.get('total_ms_median', 'nan'))
        except ValueError:
            return None
        return value if math.isfinite(value) else None

    def recording(self, wall_elapsed: float, push_time=None, push_duration=0.0):
        """Return the recorded data as a WalkRecording."""
        rec = wa.WalkRecording()
        if self.footsteps is not None:
            rec.planned_sides, rec.planned_xy, rec.planned_yaw = self.footsteps
        for side in wa.SIDES:
            f = np.array(self.feet[side], float).reshape(-1, 5)
            w = np.array(self.wrenches[side], float).reshape(-1, 7)
            f = f[np.argsort(f[:, 0], kind='stable')]
            w = w[np.argsort(w[:, 0], kind='stable')]
            rec.foot_t[side], rec.foot_pose[side] = f[:, 0], f[:, 1:]
            rec.wrench_t[side], rec.wrench[side] = w[:, 0], w[:, 1:]
        c = np.array(self.com, float).reshape(-1, 7)
        rec.com_t, rec.com = c[:, 0], c[:, 1:]
        p = np.array(self.pelvis, float).reshape(-1, 5)
        rec.pelvis_t, rec.pelvis = p[:, 0], p[:, 1:]
        rec.plans = list(self.plans)
        rec.fall_time = self.fall_time
        if self.first_clock_sim is not None and self.sim_time is not None:
            rec.sim_time_elapsed = self.sim_time - self.first_clock_sim
        rec.wall_time_elapsed = wall_elapsed
        if self.advance_wall is not None:
            rec.sim_wall_elapsed = self.last_clock_wall - self.advance_wall
        median = self.planner_replan_ms_median()
        rec.replan_times_ms = [] if median is None else [median]
        rec.push_time = push_time
        rec.push_duration = push_duration
        for key, rows in self.truth.items():
            width = 7 if key == 'com' else 5
            a = np.array(rows, float).reshape(-1, width)
            a = a[np.argsort(a[:, 0], kind='stable')]
            name = key if key in ('pelvis', 'com') else f'{key}_pose'
            rec.truth[f'{key}_t'], rec.truth[name] = a[:, 0], a[:, 1:]
        return rec


def make_executor(context):
    """Return the recorder's executor: the C++ events executor if rclpy has it."""
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor(context=context)
    except ImportError:
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor(context=context)
