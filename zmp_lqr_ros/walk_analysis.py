"""
Summary metrics of a recorded closed-loop walk (what the demo's summary.json holds).

Pure numpy: no rclpy. Takes a :class:`~zmp_lqr_ros.walk_recording.WalkRecording`
(read with :func:`~zmp_lqr_ros.walk_recording.read_mcap`); its contacts and
touchdowns come from :mod:`~zmp_lqr_ros.walk_contacts`, the figures from
:mod:`~zmp_lqr_ros.walk_plots`.
"""

import math
from typing import Sequence

import numpy as np

from zmp_lqr_ros.angles import wrap_angle
from zmp_lqr_ros.contact_detection import ContactDetector
from zmp_lqr_ros.robot.model import SIDES, SOLE_WIDTH
from zmp_lqr_ros.walk_contacts import (
    MIN_STANCE_DURATION_S, Touchdown, active_reference, desired_zmp_outside_support,
    final_stance, match_touchdowns, measured_zmp, plan_start, sensed_touchdowns)
from zmp_lqr_ros.walk_recording import WalkRecording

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
    # wall p90 and the CPU median of a replan: wall minus CPU is the wait for a core
    for key, name in (('total_ms_p90', 'replan_time_ms_p90'),
                      ('cpu_ms_median', 'replan_cpu_ms_median')):
        summary[name] = _finite_stats([rec.replan_stats_ms.get(key, math.nan)])[2]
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
    (:class:`~zmp_lqr_ros.contact_detection.ContactDetector`, its default hysteresis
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
