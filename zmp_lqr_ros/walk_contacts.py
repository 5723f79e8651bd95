"""
Contacts of a recorded walk: contact intervals, touchdowns, measured and desired ZMP.

Pure numpy (scipy for the support hull): no rclpy. Works on a
:class:`~zmp_lqr_ros.walk_recording.WalkRecording`.
"""

from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np

from zmp_lqr_ros.robot.model import SIDES, SOLE_LENGTH, SOLE_WIDTH
from zmp_lqr_ros.sole_geometry import sole_corners
from zmp_lqr_ros.walk_recording import PlanRecord, WalkRecording

# A touchdown is a step only once the foot carried weight (normal force above the
# contact threshold) this long: taps and bounces do not use up planned steps. Every
# real stance lasts at least one double support (0.4 s by default).
MIN_STANCE_DURATION_S = 0.2


@dataclass
class Touchdown:
    """A sensed touchdown of one foot."""

    time: float
    side: str
    x: float
    y: float
    yaw: float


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
    from zmp_lqr_ros.support_violations import distance_outside_polygon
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
    # (2 sides, len(t), 4, 2): both soles' corners at every sample
    corners = sole_corners(np.stack([np.column_stack(feet[s][:3]) for s in SIDES]),
                           SOLE_LENGTH, SOLE_WIDTH)
    for i in np.flatnonzero(left & right):
        points = corners[:, i].reshape(-1, 2)
        hull = points[ConvexHull(points).vertices]     # counter-clockwise in 2-D
        distance[i] = float(distance_outside_polygon(desired[i], hull)[0])
    return t, distance


def plan_start(rec: WalkRecording) -> float:
    """Return the walk's start: the first plan's start stamp (inf if none)."""
    return rec.plans[0].stamp if rec.plans else math.inf
