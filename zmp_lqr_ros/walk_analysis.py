"""
Analysis of a recorded closed-loop walk: summary metrics and Fig. 3/4-like plots.

Pure numpy + matplotlib (object-oriented API, Agg canvas): no rclpy. The demo's
recorder node writes the walk's topics to ``walk.mcap`` (rosbag2 MCAP);
:func:`read_mcap` decodes it (``mcap_ros2``, no ROS install needed) into a
:class:`WalkRecording`, which :func:`summarize` and the ``plot_*`` functions
take; tests feed synthetic arrays or synthetic MCAP files.

Conventions (the bridge's topics):
- foot wrenches are expressed in world axes about the sole centre (the point
  published on ``<side>_foot/pose``); the centre of pressure of one foot on
  the ground is ``(px - tau_y / fz, py + tau_x / fz)``;
- yaw angles are in radians, positions in metres, times in (simulated) seconds.
"""

from dataclasses import dataclass, field
import logging
import math
from typing import Optional, Sequence

import numpy as np

from zmp_lqr_ros.replanning import ContactDetector
from zmp_lqr_ros.robot.model import SIDES, SOLE_LENGTH, SOLE_WIDTH

_LOG = logging.getLogger(__name__)
# A touchdown is a step only once the foot carried weight (normal force above the
# contact threshold) this long: taps and bounces do not use up planned steps. Every
# real stance lasts at least one double support (0.4 s by default).
MIN_STANCE_DURATION_S = 0.2
# `completed` needs the pelvis and the COM this close to the final stance midpoint.
FINAL_ERROR_LIMIT_M = 0.10
# Placement limit: half the sole width. A foot landing farther than this from its plan
# leaves the planned sole centre (the un-replanned ZMP) off its sensed sole.
FOOT_PLACEMENT_LIMIT_M = SOLE_WIDTH / 2
DEFINITIONS = {
    'final_position_error_m': 'pelvis frame origin (x, y) at the end of the recording '
                              'against the final stance midpoint; the simulator\'s truth '
                              '(ground_truth/pelvis) when recorded, else pelvis/pose',
    'final_com_error_m': 'whole-body centre of mass (x, y) at the end of the recording '
                         'against the final stance midpoint; the simulator\'s truth '
                         '(ground_truth/com) when recorded, else com_state',
    'completed': 'every planned step taken, no fall, final_position_error_m and '
                 'final_com_error_m <= final_error_limit_m (the demo also needs a clean run)',
    'foot_placement_within_limit': 'foot_placement_error_max_m <= '
                                   'foot_placement_error_limit_m (half the sole width)',
    'steps_completed': 'touchdowns matched to planned steps; a touchdown counts once the '
                       'foot carried weight for min_stance_duration_s',
}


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


@dataclass
class Touchdown:
    """A sensed touchdown of one foot."""

    time: float
    side: str
    x: float
    y: float
    yaw: float


def wrap_angle(angle):
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(angle, float) + np.pi) % (2.0 * np.pi) - np.pi


def yaw_from_quaternion(x, y, z, w) -> float:
    """Return the yaw (rotation about world z) of a unit quaternion."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def sole_corners(x: float, y: float, yaw: float, length: float = SOLE_LENGTH,
                 width: float = SOLE_WIDTH) -> np.ndarray:
    """Return the (4, 2) corners of a sole rectangle centred on (x, y) with yaw."""
    half = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], float) * [length / 2, width / 2]
    c, s = math.cos(yaw), math.sin(yaw)
    return half @ np.array([[c, s], [-s, c]]) + [x, y]


def contact_intervals(t: np.ndarray, fz: np.ndarray, on_threshold: float = 50.0,
                      off_threshold: Optional[float] = None, min_gap: float = 0.1,
                      min_duration: float = 0.0) -> list:
    """
    Return the contact intervals [(t_on, t_off), ...] of one foot.

    Contact starts when the normal force rises above ``on_threshold`` and ends
    when it falls below ``off_threshold`` (default half of it: hysteresis).
    Intervals separated by less than ``min_gap`` s (a bounce at touchdown) are
    merged; then intervals shorter than ``min_duration`` s (a tap; an open one
    is measured to the last sample) are dropped. An interval still open at the
    end has ``t_off = inf``.
    """
    t = np.asarray(t, float)
    fz = np.asarray(fz, float)
    if off_threshold is None:
        off_threshold = 0.5 * on_threshold
    if off_threshold > on_threshold:
        raise ValueError('off_threshold must not exceed on_threshold')
    intervals = []
    in_contact = False
    start = 0.0
    # A Python loop over transitions only (hysteresis is a state machine).
    above = fz > on_threshold
    below = fz < off_threshold
    i = 0
    n = len(t)
    while i < n:
        if not in_contact:
            idx = np.flatnonzero(above[i:])
            if not len(idx):
                break
            i += int(idx[0])
            in_contact, start = True, float(t[i])
        else:
            idx = np.flatnonzero(below[i:])
            if not len(idx):
                break
            i += int(idx[0])
            in_contact = False
            intervals.append((start, float(t[i])))
    if in_contact:
        intervals.append((start, math.inf))
    merged = []
    for interval in intervals:
        if merged and interval[0] - merged[-1][1] < min_gap:
            merged[-1] = (merged[-1][0], interval[1])
        else:
            merged.append(interval)
    t_last = float(t[-1]) if n else -math.inf
    return [(on, off) for on, off in merged if min(off, t_last) - on >= min_duration]


def sensed_touchdowns(rec: WalkRecording, t_start: float, contact_threshold: float = 50.0,
                      settle: float = 0.05, window: float = 0.1,
                      min_stance: float = MIN_STANCE_DURATION_S) -> list:
    """
    Return the sensed touchdowns after ``t_start`` (a lift-off must precede each).

    Only contacts that carry weight for ``min_stance`` s count (taps and
    bounces are not steps; see :func:`contact_intervals`).

    The sensed foothold is the median sole pose over [t_on + settle,
    t_on + settle + window] (clipped to the contact interval): the pose the
    foot settled at, as the sensed feet of the paper's Fig. 3/4.
    """
    events = []
    for side in SIDES:
        wt = np.asarray(rec.wrench_t.get(side, np.zeros(0)), float)
        if not len(wt):
            continue
        fz = np.asarray(rec.wrench[side], float)[:, 2]
        pt = np.asarray(rec.foot_t.get(side, np.zeros(0)), float)
        pose = np.asarray(rec.foot_pose.get(side, np.zeros((0, 4))), float)
        intervals = contact_intervals(wt, fz, contact_threshold, min_duration=min_stance)
        for k, (t_on, t_off) in enumerate(intervals):
            # a touchdown counts only after a lift-off during the walk (not the initial stance)
            prev_off = intervals[k - 1][1] if k > 0 else -math.inf
            if prev_off < t_start:
                continue
            if not len(pt):
                continue
            lo = t_on + settle
            hi = min(t_on + settle + window, t_off)
            sel = (pt >= lo) & (pt <= hi)
            if not np.any(sel):
                sel = pt >= t_on
                if not np.any(sel):
                    continue
                sel = np.flatnonzero(sel)[:1]
            p = pose[sel]
            yaw = float(np.arctan2(np.median(np.sin(p[:, 3])), np.median(np.cos(p[:, 3]))))
            events.append(Touchdown(t_on, side, float(np.median(p[:, 0])),
                                    float(np.median(p[:, 1])), yaw))
    events.sort(key=lambda e: e.time)
    return events


def match_touchdowns(planned_sides: Sequence[str], touchdowns: Sequence[Touchdown]) -> list:
    """
    Match sensed touchdowns to planned steps in walking order, per side.

    Returns a list of (step_index, Touchdown) pairs; a touchdown of a side whose
    planned steps are used up is dropped (e.g. feet flailing after a fall).
    """
    queues = {side: [i for i, s in enumerate(planned_sides) if s == side] for side in SIDES}
    matched = []
    for td in touchdowns:
        queue = queues.get(td.side)
        if queue:
            matched.append((queue.pop(0), td))
    return matched


def initial_feet(rec: WalkRecording, t_start: float) -> dict:
    """Return the sensed (x, y, yaw) of each foot at ``t_start``."""
    feet = {}
    for side in SIDES:
        pt = np.asarray(rec.foot_t.get(side, np.zeros(0)), float)
        if not len(pt):
            continue
        i = int(np.clip(np.searchsorted(pt, t_start), 0, len(pt) - 1))
        p = rec.foot_pose[side][i]
        feet[side] = (float(p[0]), float(p[1]), float(p[3]))
    return feet


def final_stance(rec: WalkRecording, t_start: float) -> tuple:
    """Return the plan's final stance midpoint (x, y) and heading (rad)."""
    feet = initial_feet(rec, t_start)
    for i, side in enumerate(rec.planned_sides):
        feet[side] = (float(rec.planned_xy[i, 0]), float(rec.planned_xy[i, 1]),
                      float(rec.planned_yaw[i]))
    if set(feet) != set(SIDES):
        raise ValueError('final stance needs both feet (plan or sensed)')
    mid = 0.5 * (np.array(feet['left'][:2]) + np.array(feet['right'][:2]))
    yl, yr = feet['left'][2], feet['right'][2]
    heading = math.atan2(math.sin(yl) + math.sin(yr), math.cos(yl) + math.cos(yr))
    return mid, heading


def measured_zmp(rec: WalkRecording, min_force: float = 10.0) -> tuple:
    """
    Return (t, zmp (m, 2)): the centre of pressure from both foot wrenches.

    Sampled on the left wrench times (the other foot interpolated); NaN where
    the total normal force is below ``min_force``.
    """
    if not len(rec.wrench_t.get('left', ())) or not len(rec.wrench_t.get('right', ())):
        return np.zeros(0), np.zeros((0, 2))
    t = np.asarray(rec.wrench_t['left'], float)
    num = np.zeros((len(t), 2))
    den = np.zeros(len(t))
    for side in SIDES:
        wt = np.asarray(rec.wrench_t[side], float)
        w = np.asarray(rec.wrench[side], float)
        w = np.column_stack([np.interp(t, wt, w[:, j]) for j in range(6)])
        pt = np.asarray(rec.foot_t[side], float)
        pose = np.asarray(rec.foot_pose[side], float)
        px = np.interp(t, pt, pose[:, 0])
        py = np.interp(t, pt, pose[:, 1])
        fz = np.where(w[:, 2] > min_force * 0.5, w[:, 2], 0.0)
        num[:, 0] += px * fz - np.where(fz > 0, w[:, 4], 0.0)
        num[:, 1] += py * fz + np.where(fz > 0, w[:, 3], 0.0)
        den += fz
    zmp = np.full((len(t), 2), np.nan)
    ok = den > min_force
    zmp[ok] = num[ok] / den[ok, None]
    return t, zmp


def active_reference(plans: Sequence[PlanRecord], t: np.ndarray, key: str = 'zmp') -> np.ndarray:
    """
    Return the reference in force at each time (the latest plan received by then).

    Linear interpolation on each plan's grid, held at its ends; NaN before the
    first plan.
    """
    t = np.asarray(t, float)
    out = np.full((len(t), 2), np.nan)
    if not plans:
        return out
    starts = np.array([p.received for p in plans])
    which = np.searchsorted(starts, t, side='right') - 1
    for i, plan in enumerate(plans):
        sel = which == i
        if not np.any(sel) or not len(plan.t):
            continue
        values = getattr(plan, key)
        out[sel, 0] = np.interp(t[sel], plan.t, values[:, 0])
        out[sel, 1] = np.interp(t[sel], plan.t, values[:, 1])
    return out


def desired_zmp_outside_support(rec: WalkRecording, contact_threshold: float = 50.0,
                                rate: float = 50.0, t_end: Optional[float] = None,
                                plans: Optional[Sequence[PlanRecord]] = None) -> tuple:
    """
    Return (t, distance): how far the desired ZMP lies outside the SENSED support polygon.

    The polygon is the convex hull of the soles in contact (``contact_intervals``:
    threshold with hysteresis, bounces merged) at their sensed poses; the desired ZMP is the one
    in force (``plans``, default all received plans: after replanning; pass
    ``rec.plans[:1]`` for the reference before replanning). Sampled at
    ``rate`` Hz from the plan start to ``t_end`` (default: the fall or the end
    of the plans); distance 0 inside.
    """
    from scipy.spatial import ConvexHull
    from zmp_lqr_ros.footsteps import distance_outside_polygon
    plans = rec.plans if plans is None else plans
    t0 = plan_start(rec)
    if not plans or not math.isfinite(t0) or not len(rec.wrench_t.get('left', ())):
        return np.zeros(0), np.zeros(0)
    if t_end is None:
        t_end = rec.fall_time if rec.fall_time is not None else max(p.t_final for p in plans)
    t = np.arange(t0, t_end, 1.0 / rate)
    desired = active_reference(plans, t)
    feet = {}
    for side in SIDES:
        pt, pose = rec.foot_t[side], rec.foot_pose[side]
        yaw = np.arctan2(np.interp(t, pt, np.sin(pose[:, 3])),
                         np.interp(t, pt, np.cos(pose[:, 3])))
        contact = np.zeros(len(t), bool)
        for t_on, t_off in contact_intervals(rec.wrench_t[side], rec.wrench[side][:, 2],
                                             contact_threshold):
            contact |= (t >= t_on) & (t < t_off)
        feet[side] = (np.interp(t, pt, pose[:, 0]), np.interp(t, pt, pose[:, 1]), yaw, contact)
    distance = np.full(len(t), np.nan)
    ok = np.all(np.isfinite(desired), axis=1)
    left, right = feet['left'][3] & ok, feet['right'][3] & ok
    for side, only in (('left', left & ~right), ('right', right & ~left)):
        # one sole: distance outside a rotated rectangle, in the sole frame
        x, y, yaw, _ = feet[side]
        dx, dy = desired[only, 0] - x[only], desired[only, 1] - y[only]
        c, sn = np.cos(yaw[only]), np.sin(yaw[only])
        lx = np.maximum(np.abs(c * dx + sn * dy) - SOLE_LENGTH / 2, 0.0)
        ly = np.maximum(np.abs(-sn * dx + c * dy) - SOLE_WIDTH / 2, 0.0)
        distance[only] = np.hypot(lx, ly)
    for i in np.flatnonzero(left & right):
        points = np.vstack([sole_corners(feet[s][0][i], feet[s][1][i], feet[s][2][i])
                            for s in SIDES])
        hull = points[ConvexHull(points).vertices]     # counter-clockwise in 2-D
        distance[i] = float(distance_outside_polygon(desired[i], hull)[0])
    return t, distance


def plan_start(rec: WalkRecording) -> float:
    """Return the walk's start: the first plan's start stamp (inf if none)."""
    return rec.plans[0].stamp if rec.plans else math.inf


def lags_to_plans(rec: WalkRecording, change_times: Sequence[float]) -> list:
    """
    Return, per contact change, the sim time (ms) until its replan reached the recorder.

    A change's replan is the first plan stamped at or after it, however late:
    a change that got no plan before the recording ends (or the robot fell)
    counts up to that end, a lower bound, so a stalled planner shows as a long
    lag instead of no lag. Empty with replanning off (the first plan is the
    only one).
    """
    if len(rec.plans) < 2:
        return []
    last_sample = max((float(t[-1]) for t in rec.wrench_t.values() if len(t)), default=0.0)
    end = rec.fall_time if rec.fall_time is not None else last_sample
    stamps = np.array([plan.stamp for plan in rec.plans])
    received = np.array([plan.received for plan in rec.plans])
    lags = []
    for t in sorted(change_times):
        later = np.flatnonzero(stamps >= t - 1e-9)
        arrival = received[later[0]] if len(later) else end
        lags.append(1e3 * max(0.0, float(arrival) - t))
    return lags


def replan_lags(rec: WalkRecording, touchdowns: Sequence[Touchdown]) -> list:
    """Return, per touchdown, the sim time (ms) until its replan reached the recorder."""
    return lags_to_plans(rec, [td.time for td in touchdowns])


def _finite_stats(values) -> tuple:
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    if not len(values):
        return None, None, None
    return float(np.mean(values)), float(np.max(values)), float(np.median(values))


def summarize(rec: WalkRecording, contact_threshold: float = 50.0) -> dict:
    """
    Return the summary metrics of one walk (JSON-ready: floats, ints, bools, None).

    Keys: steps_planned, steps_completed, completed, fell, fall_time_s,
    final_position_error_m (pelvis), final_com_error_m (COM), final_error_limit_m,
    final_yaw_error_deg, foot_placement_error_mean_m / _max_m / _limit_m,
    foot_placement_within_limit, min_stance_duration_s, foot_yaw_error_mean_deg,
    replans, replan_time_ms_median, real_time_factor (sim seconds per wall second
    while the sim clock advanced), zmp_tracking_error_rms_m,
    com_error_vs_first_plan_max_m, sim_time_s, wall_time_s (whole run),
    sim_wall_time_s, per-step errors, ``definitions`` (what the ambiguous
    fields measure), and, with a push, the COM error peak and its value 1.5-2 s later.
    """
    t0 = plan_start(rec)
    summary = {'steps_planned': len(rec.planned_sides)}
    tds = sensed_touchdowns(rec, t0, contact_threshold) if math.isfinite(t0) else []
    if rec.fall_time is not None:
        tds = [td for td in tds if td.time < rec.fall_time]
    matched = match_touchdowns(rec.planned_sides, tds)
    errors = []
    yaw_errors = []
    per_step = []
    for i, td in matched:
        dx = td.x - float(rec.planned_xy[i, 0])
        dy = td.y - float(rec.planned_xy[i, 1])
        err = math.hypot(dx, dy)
        yerr = math.degrees(abs(float(wrap_angle(td.yaw - float(rec.planned_yaw[i])))))
        errors.append(err)
        yaw_errors.append(yerr)
        per_step.append({'step': i, 'side': td.side, 'touchdown_time_s': td.time,
                         'planned_xy': [float(rec.planned_xy[i, 0]),
                                        float(rec.planned_xy[i, 1])],
                         'sensed_xy': [td.x, td.y], 'error_m': err, 'yaw_error_deg': yerr})
    summary['steps_completed'] = len(matched)
    summary['fell'] = rec.fall_time is not None
    summary['fall_time_s'] = rec.fall_time
    summary.update(_final_errors(rec, t0))
    mean, mx, _ = _finite_stats(errors)
    summary['foot_placement_error_mean_m'] = mean
    summary['foot_placement_error_max_m'] = mx
    summary['foot_placement_error_limit_m'] = FOOT_PLACEMENT_LIMIT_M
    summary['foot_placement_within_limit'] = mx is not None and mx <= FOOT_PLACEMENT_LIMIT_M
    summary['min_stance_duration_s'] = MIN_STANCE_DURATION_S
    summary['final_error_limit_m'] = FINAL_ERROR_LIMIT_M
    finals = (summary['final_position_error_m'], summary['final_com_error_m'])
    summary['completed'] = (summary['steps_planned'] > 0
                            and summary['steps_completed'] == summary['steps_planned']
                            and not summary['fell']
                            and all(e is not None and e <= FINAL_ERROR_LIMIT_M for e in finals))
    summary['foot_yaw_error_mean_deg'] = _finite_stats(yaw_errors)[0]
    summary['replans'] = max(0, len(rec.plans) - 1)
    summary['replan_time_ms_median'] = _finite_stats(rec.replan_times_ms)[2]
    lags = replan_lags(rec, tds)
    summary['replan_lag_sim_ms_median'] = _finite_stats(lags)[2]
    summary['replan_lag_sim_ms_max'] = _finite_stats(lags)[1]
    # simulation speed while the sim clock runs; node start-up is in wall_time_s only
    walk_wall = rec.sim_wall_elapsed if rec.sim_wall_elapsed > 0 else rec.wall_time_elapsed
    if rec.walk_wall_elapsed > 0:
        # up to the walk's end: the shutdown's drained tail is not walking time
        summary['real_time_factor'] = float(rec.walk_sim_elapsed / rec.walk_wall_elapsed)
    else:
        summary['real_time_factor'] = (float(rec.sim_time_elapsed / walk_wall)
                                       if walk_wall > 0 else None)
    summary['sim_time_s'] = float(rec.sim_time_elapsed)
    summary['wall_time_s'] = float(rec.wall_time_elapsed)
    summary['sim_wall_time_s'] = float(walk_wall)
    # ZMP tracking: measured centre of pressure against the reference in force
    t, zmp = measured_zmp(rec)
    rms = None
    if len(t) and rec.plans:
        end = rec.fall_time if rec.fall_time is not None else math.inf
        sel = (t >= t0) & (t <= min(end, rec.plans[-1].t_final))
        desired = active_reference(rec.plans, t[sel])
        d = np.linalg.norm(zmp[sel] - desired, axis=1)
        d = d[np.isfinite(d)]
        rms = float(np.sqrt(np.mean(d ** 2))) if len(d) else None
    summary['zmp_tracking_error_rms_m'] = rms
    summary.update(_com_error_metrics(rec, t0))
    summary.update(estimation_metrics(rec, tds))
    summary.update(contact_change_lag_metrics(rec, t0, contact_threshold))
    for name, plans in (('after_replanning', None), ('before_replanning', rec.plans[:1])):
        _, dist = desired_zmp_outside_support(rec, contact_threshold, plans=plans)
        dist = dist[np.isfinite(dist)]
        summary[f'desired_zmp_outside_support_max_m_{name}'] = (
            float(np.max(dist)) if len(dist) else None)
    summary['definitions'] = dict(DEFINITIONS)
    summary['steps'] = per_step
    return summary


def _final_errors(rec: WalkRecording, t0: float) -> dict:
    """
    Pelvis origin and COM at the end against the final stance midpoint; pelvis yaw.

    On the simulator's truth when the recording has it (the published pelvis and
    COM are the state estimate, which drifts), else on the published state.
    """
    out = {'final_position_error_m': None, 'final_com_error_m': None,
           'final_yaw_error_deg': None}
    pelvis_t, pelvis = rec.pelvis_t, rec.pelvis
    if len(rec.truth.get('pelvis_t', ())):
        pelvis_t, pelvis = rec.truth['pelvis_t'], rec.truth['pelvis']
    com_t, com = rec.com_t, rec.com
    if len(rec.truth.get('com_t', ())):
        com_t, com = rec.truth['com_t'], rec.truth['com']
    if not rec.planned_sides or not math.isfinite(t0):
        return out
    try:
        mid, heading = final_stance(rec, t0)
    except ValueError:
        return out
    if len(pelvis_t):
        p = pelvis[-1]
        out['final_position_error_m'] = float(math.hypot(p[0] - mid[0], p[1] - mid[1]))
        out['final_yaw_error_deg'] = float(math.degrees(abs(float(wrap_angle(p[3] - heading)))))
    if len(com_t):
        c = com[-1]
        out['final_com_error_m'] = float(math.hypot(c[0] - mid[0], c[1] - mid[1]))
    return out


def estimation_metrics(rec: WalkRecording, touchdowns: Sequence[Touchdown],
                       settle: float = 0.05, window: float = 0.1) -> dict:
    """
    Return the state estimator's errors against the simulator's truth (m).

    estimated_foot_error_mean_m / _max_m: at each touchdown, the published
    (estimated) foothold (as sensed_touchdowns takes it) against the truth's
    median sole position over the same window; estimated_com_error_rms_m: the
    horizontal COM of com_state against ground_truth/com, at the truth's
    samples; estimator_drift_final_m: the horizontal pelvis estimate against
    ground_truth/pelvis at the last truth sample. None without the truth.
    """
    out = {'estimated_foot_error_mean_m': None, 'estimated_foot_error_max_m': None,
           'estimated_com_error_rms_m': None, 'estimator_drift_final_m': None}
    errors = []
    for td in touchdowns:
        times = rec.truth.get(f'{td.side}_foot_t')
        if times is None or not len(times):
            continue
        sel = (times >= td.time + settle) & (times <= td.time + settle + window)
        if not np.any(sel):
            continue
        truth = rec.truth[f'{td.side}_foot_pose'][sel]
        errors.append(math.hypot(td.x - float(np.median(truth[:, 0])),
                                 td.y - float(np.median(truth[:, 1]))))
    mean, mx, _ = _finite_stats(errors)
    out['estimated_foot_error_mean_m'], out['estimated_foot_error_max_m'] = mean, mx
    t_truth = rec.truth.get('com_t')
    if t_truth is not None and len(t_truth) and len(rec.com_t) >= 2:
        inside = (t_truth >= rec.com_t[0]) & (t_truth <= rec.com_t[-1])
        estimate = np.column_stack([np.interp(t_truth[inside], rec.com_t, rec.com[:, j])
                                    for j in range(2)])
        error = np.linalg.norm(estimate - rec.truth['com'][inside, :2], axis=1)
        if len(error):
            out['estimated_com_error_rms_m'] = float(np.sqrt(np.mean(error ** 2)))
    t_pelvis = rec.truth.get('pelvis_t')
    if t_pelvis is not None and len(t_pelvis) and len(rec.pelvis_t):
        t_end = float(t_pelvis[-1])
        estimate = [np.interp(t_end, rec.pelvis_t, rec.pelvis[:, j]) for j in range(2)]
        truth = rec.truth['pelvis'][-1]
        out['estimator_drift_final_m'] = float(math.hypot(estimate[0] - truth[0],
                                                          estimate[1] - truth[1]))
    return out


def contact_change_lag_metrics(rec: WalkRecording, t0: float,
                               contact_threshold: float = 50.0) -> dict:
    """
    Return replan_lag_ms_median / _max: sim time from each contact change to its replan.

    Contact changes (lift-offs and touchdowns) after the plan start and before
    a fall, found in the recorded wrenches by the planner's own detector
    (:class:`~zmp_lqr_ros.replanning.ContactDetector`, its default hysteresis
    and debounce), so that a tap the planner rightly ignores is not counted as
    a change waiting for its replan; each is matched by :func:`lags_to_plans`.
    The lag ends when the plan was received (the bridge takes a plan over at
    its next physics step, so this is when it is in force in the controller).
    Zero in lockstep, up to the debounce.
    """
    changes = []
    end = rec.fall_time if rec.fall_time is not None else math.inf
    for side in SIDES:
        detector = ContactDetector(contact_threshold)
        for t, wrench in zip(rec.wrench_t.get(side, ()), rec.wrench.get(side, ())):
            if not (math.isfinite(t) and math.isfinite(wrench[2])):
                continue
            event = detector.update(float(wrench[2]), float(t))
            if event is not None and t0 < event[1] < end:
                changes.append(event[1])
    _, mx, median = _finite_stats(lags_to_plans(rec, changes))
    return {'replan_lag_ms_median': median, 'replan_lag_ms_max': mx}


#: The bridge's controller diagnostics copied into the summary (name: type).
CONTROLLER_FIELDS = {'controller': str, 'controller_rate_hz': float,
                     'controller_tick_ms_median': float, 'controller_tick_ms_p99': float,
                     'qp_solve_ms_median': float, 'qp_failures': int,
                     'loop_cpu_per_sim_second': float}


def controller_summary(bridge_diagnostics: dict) -> dict:
    """Return the controller fields of the summary from the bridge's last diagnostics."""
    out = {}
    for name, kind in CONTROLLER_FIELDS.items():
        text = bridge_diagnostics.get(name)
        try:
            value = kind(float(text)) if kind is int else kind(text)
        except (TypeError, ValueError):
            value = None
        out[name] = None if isinstance(value, float) and not math.isfinite(value) else value
    return out


def _com_error_metrics(rec: WalkRecording, t0: float) -> dict:
    """
    COM error against the first (un-replanned) plan, overall and around a push.

    On the simulator's true COM when recorded (com_state is the estimate, whose own
    error would blur the comparison), else on com_state.
    """
    out = {'com_error_vs_first_plan_max_m': None}
    com_t, com = rec.com_t, rec.com
    if len(rec.truth.get('com_t', ())):
        com_t, com = rec.truth['com_t'], rec.truth['com']
    if not rec.plans or not len(com_t):
        return out
    first = rec.plans[0]
    end = rec.fall_time if rec.fall_time is not None else first.t_final
    sel = (com_t >= t0) & (com_t <= end)
    if not np.any(sel):
        return out
    t = com_t[sel]
    ref = np.column_stack([np.interp(t, first.t, first.com[:, j]) for j in range(2)])
    err = np.linalg.norm(com[sel, :2] - ref, axis=1)
    out['com_error_vs_first_plan_max_m'] = float(np.max(err))
    if rec.push_time is not None:
        # error relative to the reference in force (replans restart from the measured state)
        active = active_reference(rec.plans, t, key='com')
        err_active = np.linalg.norm(com[sel, :2] - active, axis=1)
        before = (t >= rec.push_time - 0.5) & (t < rec.push_time)
        peak = (t >= rec.push_time) & (t < rec.push_time + 1.0)
        after = (t >= rec.push_time + 1.5) & (t < rec.push_time + 2.0)
        for name, mask in (('before', before), ('peak', peak), ('after', after)):
            out[f'push_com_error_{name}_m'] = (float(np.max(err[mask])) if np.any(mask)
                                               else None)
            out[f'push_com_error_active_{name}_m'] = (
                float(np.max(err_active[mask])) if np.any(mask) else None)
    return out


# ----------------------------------------------------------------------------- plots

def _new_figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def _draw_sole(ax, x, y, yaw, **kw):
    from matplotlib.patches import Polygon
    ax.add_patch(Polygon(sole_corners(x, y, yaw), closed=True, **kw))


def _draw_footsteps(ax, rec: WalkRecording, summary_steps, show_error: bool = False):
    for i, side in enumerate(rec.planned_sides):
        color = 'tab:blue' if side == 'left' else 'tab:red'
        _draw_sole(ax, rec.planned_xy[i, 0], rec.planned_xy[i, 1], rec.planned_yaw[i],
                   fill=False, ec=color, ls='--', lw=1.0,
                   label='planned' if i == 0 else None)
    for k, step in enumerate(summary_steps):
        color = 'tab:blue' if step['side'] == 'left' else 'tab:red'
        sx, sy = step['sensed_xy']
        i = step['step']
        _draw_sole(ax, sx, sy, float(rec.planned_yaw[i]), fill=True, fc=color, alpha=0.25,
                   ec=color, lw=0.8, label='sensed' if k == 0 else None)
        if show_error:
            px, py = step['planned_xy']
            ax.plot([px, sx], [py, sy], color='k', lw=1.0)


def _time_series(rec: WalkRecording):
    t, zmp = measured_zmp(rec)
    t0 = plan_start(rec)
    end = rec.fall_time + 0.5 if rec.fall_time is not None else math.inf
    sel = (t >= t0 - 0.5) & (t <= end) if math.isfinite(t0) else np.ones(len(t), bool)
    return t[sel], zmp[sel]


def plot_walk(rec: WalkRecording, summary: dict, path, title: str = '') -> None:
    """
    Write a Fig. 3-like PNG: footsteps top view, ZMP and COM over time.

    Left: planned (dashed) vs sensed (filled) footsteps with the desired ZMP,
    measured ZMP (centre of pressure) and COM paths. Right: x and y of the
    desired vs measured ZMP and the measured COM against time.
    """
    fig = _new_figure(13, 6)
    grid = fig.add_gridspec(2, 2, width_ratios=[1.1, 1.4])
    ax = fig.add_subplot(grid[:, 0])
    _draw_footsteps(ax, rec, summary.get('steps', []))
    t, zmp = _time_series(rec)
    desired = active_reference(rec.plans, t)
    ax.plot(desired[:, 0], desired[:, 1], color='tab:green', lw=1.5, label='desired ZMP')
    ax.plot(zmp[:, 0], zmp[:, 1], color='tab:orange', lw=0.6, alpha=0.8,
            label='measured ZMP (CoP)')
    csel = np.ones(len(rec.com_t), bool)
    if len(t):
        csel = (rec.com_t >= t[0]) & (rec.com_t <= t[-1])
    ax.plot(rec.com[csel, 0], rec.com[csel, 1], color='k', lw=1.2, label='measured COM')
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    ax.set_title('footsteps: planned vs sensed' + (' (FELL)' if summary.get('fell') else ''))
    for row, (axis, name) in enumerate(((0, 'x'), (1, 'y'))):
        a = fig.add_subplot(grid[row, 1])
        a.plot(t, desired[:, axis], color='tab:green', lw=1.5, label=f'desired ZMP {name}')
        a.plot(t, zmp[:, axis], color='tab:orange', lw=0.6, label=f'measured ZMP {name}')
        a.plot(rec.com_t[csel], rec.com[csel, axis], color='k', lw=1.0,
               label=f'measured COM {name}')
        if rec.plans:
            ct = rec.plans[-1].t
            a.plot(ct, rec.plans[-1].com[:, axis], color='tab:purple', lw=0.8, ls=':',
                   label=f'planned COM {name} (last plan)')
        if rec.fall_time is not None:
            a.axvline(rec.fall_time, color='r', ls='--', label='fall')
        if rec.push_time is not None:
            a.axvspan(rec.push_time, rec.push_time + max(rec.push_duration, 0.02),
                      color='r', alpha=0.2, label='push')
        a.set_ylabel(f'{name} [m]')
        a.grid(True, alpha=0.3)
        a.legend(loc='best', fontsize=7)
    a.set_xlabel('time [s]')
    fig.suptitle(title or _caption(summary))
    fig.tight_layout()
    fig.savefig(str(path))


def _caption(summary: dict) -> str:
    def fmt(key, unit, scale=1.0):
        value = summary.get(key)
        return 'n/a' if value is None else f'{value * scale:.3g}{unit}'
    return (f"{summary.get('steps_completed', 0)}/{summary.get('steps_planned', 0)} steps, "
            f"fell={summary.get('fell')}, foot error mean "
            f"{fmt('foot_placement_error_mean_m', ' cm', 100)}, final error "
            f"{fmt('final_position_error_m', ' m')}, replans {summary.get('replans')}")


def plot_foot_tracking(rec: WalkRecording, summary: dict, path, title: str = '') -> None:
    """
    Write a Fig. 4-like PNG: footstep errors and ZMP before/after replanning.

    Left: planned vs sensed footsteps joined by their error. Right: the y (and
    x) of the desired ZMP of the first plan (before replanning), of the plans
    in force (after replanning) and the measured ZMP.
    """
    fig = _new_figure(13, 6)
    grid = fig.add_gridspec(2, 2, width_ratios=[1.1, 1.4])
    ax = fig.add_subplot(grid[:, 0])
    _draw_footsteps(ax, rec, summary.get('steps', []), show_error=True)
    t, zmp = _time_series(rec)
    _zmp_before_after(ax, rec, t, zmp, top_view=True)
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8)
    ax.set_title('planned vs sensed footsteps (black: error)')
    for row, axis in enumerate((0, 1)):
        a = fig.add_subplot(grid[row, 1])
        _zmp_before_after(a, rec, t, zmp, axis=axis)
        a.set_ylabel('xy'[axis] + ' [m]')
        a.grid(True, alpha=0.3)
        a.legend(loc='best', fontsize=7)
    a.set_xlabel('time [s]')
    fig.suptitle(title or _caption(summary))
    fig.tight_layout()
    fig.savefig(str(path))


def _zmp_before_after(ax, rec, t, zmp, axis=None, top_view=False):
    before = active_reference(rec.plans[:1], t)
    after = active_reference(rec.plans, t)
    if top_view:
        ax.plot(before[:, 0], before[:, 1], color='tab:gray', ls='--', lw=1.2,
                label='desired ZMP before replanning')
        ax.plot(after[:, 0], after[:, 1], color='tab:green', lw=1.5,
                label='desired ZMP after replanning')
        ax.plot(zmp[:, 0], zmp[:, 1], color='tab:orange', lw=0.6, label='measured ZMP')
        return
    ax.plot(t, before[:, axis], color='tab:gray', ls='--', lw=1.2,
            label='desired ZMP before replanning')
    ax.plot(t, after[:, axis], color='tab:green', lw=1.5, label='desired ZMP after replanning')
    ax.plot(t, zmp[:, axis], color='tab:orange', lw=0.6, label='measured ZMP')
    if rec.fall_time is not None:
        ax.axvline(rec.fall_time, color='r', ls='--', label='fall')


def plot_experiment(runs: Sequence[tuple], path) -> None:
    """
    Write the side-by-side experiment figure (Fig. 4-like, one column per run).

    ``runs``: (name, WalkRecording, summary) tuples. Top row: planned vs sensed
    footsteps with their errors and the ZMP paths; bottom row: lateral ZMP,
    desired before/after replanning vs measured, over time.
    """
    n = max(1, len(runs))
    fig = _new_figure(5.2 * n, 8.5)
    grid = fig.add_gridspec(2, n, height_ratios=[1.4, 1.0])
    for col, (name, rec, summary) in enumerate(runs):
        ax = fig.add_subplot(grid[0, col])
        _draw_footsteps(ax, rec, summary.get('steps', []), show_error=True)
        t, zmp = _time_series(rec)
        _zmp_before_after(ax, rec, t, zmp, top_view=True)
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(True, alpha=0.3)
        ax.set_xlabel('x [m]')
        ax.set_ylabel('y [m]')
        mean = summary.get('foot_placement_error_mean_m')
        ax.set_title(f"{name}\n{summary.get('steps_completed')}/{summary.get('steps_planned')}"
                     f" steps, {'FELL' if summary.get('fell') else 'no fall'}, foot error "
                     f"{'n/a' if mean is None else f'{100 * mean:.1f} cm'}", fontsize=10)
        if col == 0:
            ax.legend(loc='best', fontsize=7)
        a = fig.add_subplot(grid[1, col])
        _zmp_before_after(a, rec, t, zmp, axis=1)
        a.set_xlabel('time [s]')
        a.set_ylabel('ZMP y [m]')
        a.grid(True, alpha=0.3)
        if col == 0:
            a.legend(loc='best', fontsize=7)
    fig.tight_layout()
    fig.savefig(str(path))
