"""
A recorded closed-loop walk: the demo's ``walk.mcap`` read back into numpy arrays.

Pure numpy: no rclpy. The demo's recorder node writes the walk's topics to
``walk.mcap`` (rosbag2 MCAP); :func:`read_mcap` decodes it (``mcap_ros2``, no
ROS install needed) into a :class:`WalkRecording`, which
:mod:`~zmp_lqr_ros.walk_analysis` and :mod:`~zmp_lqr_ros.walk_plots` take;
tests feed synthetic arrays or synthetic MCAP files.

Conventions (the bridge's topics):
- foot wrenches are expressed in world axes about the sole centre (the point
  published on ``<side>_foot/pose``); the centre of pressure of one foot on
  the ground is ``(px - tau_y / fz, py + tau_x / fz)``;
- yaw angles are in radians, positions in metres, times in (simulated) seconds.
"""

from dataclasses import dataclass, field
import logging
import math
from typing import Optional

import numpy as np

from zmp_lqr_ros.angles import yaw_from_quaternion
from zmp_lqr_ros.robot.model import SIDES

_LOG = logging.getLogger(__name__)


@dataclass
class PlanRecord:
    """One received plan: ``com_reference`` sampled on its time grid."""

    stamp: float            # plan start time (header.stamp), s
    received: float         # sim time at which the recorder got it, s
    t: np.ndarray           # (p,) absolute times, s
    com: np.ndarray         # (p, 2) nominal COM x, y
    zmp: np.ndarray         # (p, 2) desired ZMP x, y

    @property
    def t_final(self) -> float:
        """Return the time of the last sample of the plan."""
        return float(self.t[-1]) if len(self.t) else self.stamp


@dataclass
class WalkRecording:
    """Everything the recorder saw during one walk (arrays, one per topic)."""

    planned_sides: list = field(default_factory=list)      # 'left' | 'right' per step
    planned_xy: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    planned_yaw: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # Per side: times (m,), poses (m, 4) [x, y, z, yaw], wrenches (m, 6) [f, tau].
    foot_t: dict = field(default_factory=dict)
    foot_pose: dict = field(default_factory=dict)
    wrench_t: dict = field(default_factory=dict)
    wrench: dict = field(default_factory=dict)
    com_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    com: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))   # pos, vel
    pelvis_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pelvis: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # x, y, z, yaw
    plans: list = field(default_factory=list)               # PlanRecord, in arrival order
    fall_time: Optional[float] = None
    sim_time_elapsed: float = 0.0
    wall_time_elapsed: float = 0.0      # the whole run, node start-up included
    sim_wall_elapsed: float = 0.0       # wall time while the sim clock advanced
    walk_sim_elapsed: float = 0.0       # sim / wall time from the start to the walk's end,
    walk_wall_elapsed: float = 0.0      # before catch-up and shutdown (recorder metadata)
    replan_times_ms: list = field(default_factory=list)     # planner-reported, per replan
    # the planner's diagnostics over its replans (ms): 'total_ms_p90' (wall) and
    # 'cpu_ms_median' (its thread's CPU time over the same span)
    replan_stats_ms: dict = field(default_factory=dict)
    push_time: Optional[float] = None
    push_duration: float = 0.0
    pelvis_orientation: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))  # xyzw
    joint_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    joint_names: list = field(default_factory=list)
    joint_position: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))   # (m, n)
    # the simulator's truth (ground_truth/* topics), see estimation_metrics: 'pelvis_t',
    # 'pelvis' (m, 4) [x, y, z, yaw], 'com_t', 'com' (m, 6), '<side>_foot_t',
    # '<side>_foot_pose' (m, 4)
    truth: dict = field(default_factory=dict)


def _stamp(msg) -> float:
    return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec


def _duration(d) -> float:
    return d.sec + 1e-9 * d.nanosec


def _rows(rows: list, width: int) -> np.ndarray:
    """Return the rows as an (m, width) array sorted by their first column (the stamp)."""
    a = np.array(rows, float).reshape(-1, width)
    return a[np.argsort(a[:, 0], kind='stable')]


def read_mcap(path) -> WalkRecording:
    """
    Read a walk recorded by the demo (``walk.mcap``, rosbag2 MCAP) into a WalkRecording.

    Decodes with ``mcap_ros2`` (no ROS install needed). Sensing arrays are in
    header-stamp order; a plan's ``received`` time is the sim time (last
    ``/clock``) when the recorder got it; the fall time is the bridge's own
    (its diagnostics' ``fall_time_s``; without it, the sim time when the
    recorder got ``fallen``: that lags when the recorder's clock queue is
    long); the sim-clock wall time is measured on the receive (log) times of
    ``/clock``. Metadata not on
    any topic (whole-run wall time, push) comes from the ``zmp_lqr_demo``
    metadata record. Malformed plans are skipped with a logged warning.
    """
    from zmp_lqr_ros import rosbag_mcap
    meta = rosbag_mcap.read_metadata(path).get('zmp_lqr_demo', {})
    frames = {meta.get('left_foot_frame', 'l_foot'): 'left',
              meta.get('right_foot_frame', 'r_foot'): 'right'}
    rec = WalkRecording()
    feet = {s: [] for s in SIDES}
    wrenches = {s: [] for s in SIDES}
    com, pelvis, joints = [], [], []
    truth = {key: [] for key in ('pelvis', 'com', 'left_foot', 'right_foot')}
    sim_time = None
    first_clock = last_clock = None
    advance_ns = last_clock_ns = None
    planner_diag = {}
    bridge_fall = math.nan
    for topic, _, log_ns, msg in rosbag_mcap.iter_decoded(path):
        topic = topic.lstrip('/')
        if topic == 'clock':
            t = _duration(msg.clock)
            if first_clock is None:
                first_clock = t
            elif advance_ns is None and t > first_clock:
                advance_ns = log_ns
            sim_time, last_clock, last_clock_ns = t, t, log_ns
        elif topic.startswith('ground_truth/'):
            _read_truth(truth, topic, msg)
        elif topic.endswith('_foot/pose'):
            p, q = msg.pose.position, msg.pose.orientation
            feet[topic.split('_')[0]].append(
                (_stamp(msg), p.x, p.y, p.z, yaw_from_quaternion(q.x, q.y, q.z, q.w)))
        elif topic.endswith('_foot/wrench'):
            f, tau = msg.wrench.force, msg.wrench.torque
            wrenches[topic.split('_')[0]].append(
                (_stamp(msg), f.x, f.y, f.z, tau.x, tau.y, tau.z))
        elif topic == 'com_state':
            p, v = msg.pose.pose.position, msg.twist.twist.linear
            com.append((_stamp(msg), p.x, p.y, p.z, v.x, v.y, v.z))
        elif topic == 'pelvis/pose':
            p, q = msg.pose.position, msg.pose.orientation
            pelvis.append((_stamp(msg), p.x, p.y, p.z, yaw_from_quaternion(q.x, q.y, q.z, q.w),
                           q.x, q.y, q.z, q.w))
        elif topic == 'joint_states':
            if not rec.joint_names:
                rec.joint_names = list(msg.name)
            if list(msg.name) == rec.joint_names and len(msg.position) == len(msg.name):
                joints.append([_stamp(msg)] + list(msg.position))
            else:
                _LOG.warning('joint_states with other joints than the first: skipped')
        elif topic == 'fallen':
            if msg.data and rec.fall_time is None:
                rec.fall_time = sim_time if sim_time is not None else 0.0
        elif topic == 'footsteps':
            _read_footsteps(rec, msg, frames)
        elif topic == 'com_reference':
            plan = _plan_record(msg, sim_time)
            if plan is not None:
                rec.plans.append(plan)
        elif topic == 'diagnostics':
            for status in msg.status:
                values = {kv.key: kv.value for kv in status.values}
                if 'planner' in status.name.lower():
                    planner_diag = values
                elif 'bridge' in status.name.lower():
                    bridge_fall = _float(values.get('fall_time_s'))
    for side in SIDES:
        f, w = _rows(feet[side], 5), _rows(wrenches[side], 7)
        rec.foot_t[side], rec.foot_pose[side] = f[:, 0], f[:, 1:]
        rec.wrench_t[side], rec.wrench[side] = w[:, 0], w[:, 1:]
    c = _rows(com, 7)
    rec.com_t, rec.com = c[:, 0], c[:, 1:]
    p = _rows(pelvis, 9)
    rec.pelvis_t, rec.pelvis, rec.pelvis_orientation = p[:, 0], p[:, 1:5], p[:, 5:]
    j = _rows(joints, 1 + len(rec.joint_names))
    rec.joint_t, rec.joint_position = j[:, 0], j[:, 1:]
    for key, rows in truth.items():
        a = _rows(rows, 7 if key == 'com' else 5)
        rec.truth[f'{key}_t'] = a[:, 0]
        rec.truth[key if key in ('pelvis', 'com') else f'{key}_pose'] = a[:, 1:]
    if rec.fall_time is not None and math.isfinite(bridge_fall):
        rec.fall_time = bridge_fall
    if first_clock is not None:
        rec.sim_time_elapsed = last_clock - first_clock
    if advance_ns is not None:
        rec.sim_wall_elapsed = 1e-9 * (last_clock_ns - advance_ns)
    rec.wall_time_elapsed = float(meta.get('wall_time_elapsed', 0.0))
    if meta.get('walk_wall_s', 'none') != 'none':
        rec.walk_sim_elapsed = float(meta['walk_sim_s'])
        rec.walk_wall_elapsed = float(meta['walk_wall_s'])
    push = meta.get('push_time', 'none')
    rec.push_time = None if push == 'none' else float(push)
    rec.push_duration = float(meta.get('push_duration', 0.0))
    median = _float(planner_diag.get('total_ms_median'))
    rec.replan_times_ms = [median] if math.isfinite(median) else []
    rec.replan_stats_ms = {key: _float(planner_diag.get(key))
                           for key in ('total_ms_p90', 'cpu_ms_median')}
    return rec


def _read_truth(truth: dict, topic: str, msg) -> None:
    """Append a ground_truth/* message to its rows (t, x, y, z, yaw) or (t, pos, vel)."""
    if topic == 'ground_truth/com':
        p, v = msg.pose.pose.position, msg.twist.twist.linear
        truth['com'].append((_stamp(msg), p.x, p.y, p.z, v.x, v.y, v.z))
        return
    key = {'ground_truth/pelvis': 'pelvis', 'ground_truth/left_foot/pose': 'left_foot',
           'ground_truth/right_foot/pose': 'right_foot'}.get(topic)
    if key is None:
        return
    pose = msg.pose.pose if key == 'pelvis' else msg.pose
    p, q = pose.position, pose.orientation
    truth[key].append((_stamp(msg), p.x, p.y, p.z, yaw_from_quaternion(q.x, q.y, q.z, q.w)))


def _float(text: Optional[str]) -> float:
    """Return a diagnostics value as a float (NaN when absent or not a number)."""
    try:
        return float(text)
    except (TypeError, ValueError):
        return math.nan


def _read_footsteps(rec: WalkRecording, msg, frames: dict) -> None:
    sides, xy, yaw = [], [], []
    for pose in msg.poses:
        side = frames.get(pose.header.frame_id)
        if side is None:
            _LOG.warning('footstep in frame %r (not a foot): skipped', pose.header.frame_id)
            continue
        p, q = pose.pose.position, pose.pose.orientation
        sides.append(side)
        xy.append((p.x, p.y))
        yaw.append(yaw_from_quaternion(q.x, q.y, q.z, q.w))
    rec.planned_sides = sides
    rec.planned_xy = np.array(xy, float).reshape(-1, 2)
    rec.planned_yaw = np.array(yaw, float)


def _plan_record(msg, sim_time: Optional[float]) -> Optional[PlanRecord]:
    stamp = _stamp(msg)
    n = len(msg.points)
    if n == 0 or any(len(point.transforms) < 2 for point in msg.points):
        _LOG.warning('com_reference at %.3f s without COM and ZMP transforms: skipped', stamp)
        return None
    t = np.empty(n)
    com = np.empty((n, 2))
    zmp = np.empty((n, 2))
    for i, point in enumerate(msg.points):
        t[i] = _duration(point.time_from_start)
        c, z = point.transforms[0].translation, point.transforms[1].translation
        com[i] = (c.x, c.y)
        zmp[i] = (z.x, z.y)
    received = sim_time if sim_time is not None else stamp
    return PlanRecord(stamp, max(received, stamp), stamp + t, com, zmp)
