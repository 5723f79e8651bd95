"""
The outputs of one ``zmp-lqr-demo`` walk: summary.json, steps.json, plots, video, headline.

:func:`write_outputs` turns the walk's recording (read back from walk.mcap) into
summary.json and steps.json (the metrics of :mod:`zmp_lqr_ros.walk_analysis`
plus the run's options, diagnostics, exit codes and CPU), the plots and, if
asked, walk.mp4; :func:`print_summary` prints the headline numbers. Pure: no ROS
import.
"""

import json
import math
from pathlib import Path
from typing import Optional

import numpy as np

from zmp_lqr_ros import resources
from zmp_lqr_ros import walk_analysis as wa, walk_plots
from zmp_lqr_ros.walk_recording import WalkRecording
from zmp_lqr_ros.walk_setup import (configured_params, PAPER_PLAN, POOR_TRACKING_SCALE, say,
                                    VIDEO_FILE, WalkOptions)


def _write_video(out: Path, rec: WalkRecording, opts: WalkOptions) -> dict:
    """Render walk.mp4 from the recording (after the walk: the physics never sees it)."""
    from zmp_lqr_ros import video
    try:
        stats = video.render_walk(rec, out / VIDEO_FILE)
    except (ImportError, RuntimeError, ValueError, OSError) as err:
        say(opts, f'video not written: {err}')
        return {'error': str(err)}
    say(opts, f"video: {stats['frames']} frames, {stats['render_ms_per_frame']:.0f} ms "
              f"per frame -> {out / VIDEO_FILE}")
    return stats


def write_outputs(out: Path, rec: WalkRecording, recorder, opts: WalkOptions,
                  plan, codes: dict, cpu: dict, error: Optional[str],
                  scheduling: Optional[dict] = None) -> dict:
    """Write summary.json, steps.json, the plots (and the video if asked); return the summary."""
    summary = wa.summarize(rec, recorder.threshold)
    summary['plan'] = plan.name
    summary['options'] = {
        'plan': str(opts.plan or resources.config_path(PAPER_PLAN)),
        'push_newtons': opts.push, 'poor_foot_tracking': opts.poor_foot_tracking,
        'foot_tracking_gain_scale': POOR_TRACKING_SCALE if opts.poor_foot_tracking else 1.0,
        'replan_on_contact': opts.replan, 'feedback_gain_scale': opts.feedback_gain_scale,
        'real_time_factor_limit': opts.real_time_factor, 'controller': opts.controller,
        'planner_priority': opts.planner_priority}
    summary['sensing'] = str(opts.bridge_params.get('sensing', 'estimated'))
    configured_seed = configured_params('atlas_bridge').get('sensor_seed')
    summary['sensor_seed'] = opts.bridge_params.get('sensor_seed', configured_seed)
    summary['lockstep'] = bool(opts.replan and opts.lockstep)
    summary['completed'] = bool(summary['completed'] and error is None)
    summary.update(wa.controller_summary(recorder.bridge_diag))
    summary['bridge_diagnostics'] = recorder.bridge_diag
    summary['planner_diagnostics'] = recorder.planner_diag
    summary['exit_codes'] = codes
    # whole processes, start-up included: what the walk cost the machine's cores
    summary['process_cpu_s'] = cpu
    summary['scheduling'] = scheduling or {}
    summary['error'] = error
    steps = summary.pop('steps')
    (out / 'summary.json').write_text(json.dumps(jsonable(summary), indent=2) + '\n')
    (out / 'steps.json').write_text(json.dumps(jsonable(steps), indent=2) + '\n')
    summary['steps'] = steps
    if rec.plans:
        walk_plots.plot_walk(rec, summary, out / 'walk.png')
        walk_plots.plot_foot_tracking(rec, summary, out / 'foot_tracking.png')
    if opts.video:
        summary['video'] = _write_video(out, rec, opts)
    return summary


def jsonable(value):
    """Return ``value`` with numpy scalars as Python ones and non-finite floats as None."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return None if not math.isfinite(float(value)) else float(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def print_summary(summary: dict) -> None:
    """Print the headline numbers of one walk."""
    keys = ('steps_planned', 'steps_completed', 'fell', 'final_position_error_m',
            'final_com_error_m', 'final_yaw_error_deg', 'foot_placement_error_mean_m',
            'foot_placement_error_max_m', 'foot_placement_within_limit',
            'replans', 'replan_time_ms_median', 'replan_cpu_ms_median',
            'replan_lag_sim_ms_median', 'real_time_factor',
            'sensing', 'sensor_seed', 'lockstep', 'replan_lag_ms_median', 'replan_lag_ms_max',
            'estimated_foot_error_mean_m', 'estimated_foot_error_max_m',
            'estimated_com_error_rms_m', 'estimator_drift_final_m',
            'controller', 'controller_tick_ms_median', 'qp_failures', 'loop_cpu_per_sim_second')
    for key in keys:
        value = summary.get(key)
        if isinstance(value, float):
            value = f'{value:.4g}'
        print(f'  {key:30s} {value}')
