"""
Figures of a recorded walk: the walk (Fig. 3-like), foot tracking and the experiment (Fig. 4).

matplotlib's object-oriented API on an Agg canvas (headless): no pyplot, no rclpy.
"""

import math
from typing import Sequence

import numpy as np

from zmp_lqr_ros.robot.model import SOLE_LENGTH, SOLE_WIDTH
from zmp_lqr_ros.sole_geometry import sole_corners
from zmp_lqr_ros.walk_contacts import active_reference, measured_zmp, plan_start
from zmp_lqr_ros.walk_recording import WalkRecording


def _new_figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=(width, height), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def _top_view(ax) -> None:
    """Label a top-view axes: metres, equal scale."""
    ax.set_aspect('equal', adjustable='datalim')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.grid(True, alpha=0.3)


def _save(fig, bottom_axes, title: str, path) -> None:
    """Label the bottom time axis, title the figure and write it."""
    bottom_axes.set_xlabel('time [s]')
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(str(path))


def _draw_sole(ax, x, y, yaw, **kw):
    from matplotlib.patches import Polygon
    ax.add_patch(Polygon(sole_corners((x, y, yaw), SOLE_LENGTH, SOLE_WIDTH), closed=True, **kw))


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
    _top_view(ax)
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
    _save(fig, a, title or _caption(summary), path)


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
    _top_view(ax)
    ax.legend(loc='best', fontsize=8)
    ax.set_title('planned vs sensed footsteps (black: error)')
    for row, axis in enumerate((0, 1)):
        a = fig.add_subplot(grid[row, 1])
        _zmp_before_after(a, rec, t, zmp, axis=axis)
        a.set_ylabel('xy'[axis] + ' [m]')
        a.grid(True, alpha=0.3)
        a.legend(loc='best', fontsize=7)
    _save(fig, a, title or _caption(summary), path)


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
        _top_view(ax)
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
