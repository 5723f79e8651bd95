"""
Fig. 1 of the paper: a footstep plan's ZMP reference, piecewise linear and cubic.

Pure matplotlib (Agg canvas, no pyplot, no ROS): two top-view panels with the
sole rectangles, the ZMP reference through the sole centres, the COM trajectory
of the LQR plan of each reference when given, and every interval where the
reference leaves the support polygon (the cubic overshoot) marked in red.
"""

from pathlib import Path
from typing import Mapping, Optional, Union

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Polygon
import numpy as np

from zmp_lqr_ros.contact_schedule import SoleGeometry
from zmp_lqr_ros.footstep_plans import FootstepPlan
from zmp_lqr_ros.support_violations import support_polygon_violations
from zmp_lqr_ros.zmp_reference import ZmpReference

PANELS = (('linear', 'Piecewise linear ZMP reference'),
          ('cubic', 'Cubic spline ZMP reference'))
FOOT_COLOURS = {'left': '#4c72b0', 'right': '#c44e52'}
ZMP_COLOUR = '#1f3fbf'
COM_COLOUR = '#2ca02c'
VIOLATION_COLOUR = '#e31a1c'


def _com_plan(entry):
    """Return the LQR plan of a lqr_plans value: a plan or a (reference, plan) pair."""
    if isinstance(entry, tuple):
        return entry[1]
    return entry


def build_zmp_reference_figure(plan: FootstepPlan, lqr_plans: Optional[Mapping] = None,
                               lqr=None, x0: Optional[np.ndarray] = None,
                               sole: SoleGeometry = SoleGeometry(),
                               sample_period: float = 0.01,
                               title: Optional[str] = None) -> Figure:
    """
    Draw the two-panel figure and return it (not saved).

    ``lqr_plans`` maps 'linear'/'cubic' to the LQR plan of that reference (an
    object with ``com(t)``), or to a (ZmpReference, plan) pair. Without it, a
    solver ``lqr`` (anything with ``solve(breaks, coefs, x0)``, e.g. ZmpLqr)
    plans both from ``x0`` (default: at rest over the initial midpoint).
    Without either, only footsteps and ZMP references are drawn.
    """
    corners = np.concatenate([foot.corners(sole) for foot in
                              [plan.initial_left, plan.initial_right] + list(plan.steps)])
    width, height = np.ptp(corners, axis=0) + 0.2
    stacked = width > 1.5 * height  # long walks: one panel above the other
    panel_width = 11.0 if stacked else min(max(7.0 * width / height, 3.5), 6.0)
    # the axes are equal-aspect: size the figure to them (+ title and tick labels), so
    # constrained_layout leaves no blank bands; the legend below gets two rows
    panel_height = min(max(0.8 * panel_width * height / width, 1.5), 8.0) + 0.6
    figsize = (panel_width, 2 * panel_height + 1.1) if stacked else \
        (2 * panel_width, panel_height + 1.1)
    figure = Figure(figsize=figsize, constrained_layout=True)
    axes = figure.subplots(2 if stacked else 1, 1 if stacked else 2, sharex=True,
                           sharey=True)
    for ax, (interpolation, panel_title) in zip(axes, PANELS):
        reference = plan.zmp_reference(interpolation)
        com_plan = None
        if lqr_plans is not None and interpolation in lqr_plans:
            com_plan = _com_plan(lqr_plans[interpolation])
        elif lqr is not None:
            if x0 is None:
                mid = 0.5 * (plan.initial_left.position + plan.initial_right.position)
                start = np.array([mid[0], mid[1], 0.0, 0.0])
            else:
                start = np.asarray(x0, dtype=float)
            com_plan = lqr.solve(reference.breaks, reference.coefs, start)
        _draw_panel(ax, plan, reference, com_plan, sole, sample_period)
        ax.set_title(panel_title)
    for ax in axes:
        ax.set_ylabel('y (m)')
    if stacked:
        axes[0].set_xlabel('')      # shared x: the lower panel's label serves both
    handles, labels = {}, []
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            if label not in handles:
                handles[label] = handle
                labels.append(label)
    figure.legend([handles[label] for label in labels], labels, loc='outside lower center',
                  ncol=min(len(labels), 4), fontsize=9)
    figure.suptitle(title if title is not None else
                    f"{plan.name or 'footstep plan'}: {len(plan.steps)} footsteps")
    return figure


def _draw_panel(ax, plan: FootstepPlan, reference: ZmpReference, com_plan,
                sole: SoleGeometry, sample_period: float) -> None:
    """Draw feet, ZMP reference, COM and support polygon violations on ax."""
    for number, foot in enumerate((plan.initial_left, plan.initial_right)):
        ax.add_patch(Polygon(foot.corners(sole), closed=True, fill=True, alpha=0.15,
                             facecolor='grey', edgecolor='grey', linestyle='--',
                             label='initial feet' if number == 0 else None))
    labelled = set()
    for index, step in enumerate(plan.steps):
        colour = FOOT_COLOURS[step.side]
        label = None if step.side in labelled else f'{step.side} footsteps'
        labelled.add(step.side)
        ax.add_patch(Polygon(step.corners(sole), closed=True, fill=True, alpha=0.12,
                             facecolor=colour, edgecolor=colour, linewidth=1.2,
                             label=label))
        ax.annotate(str(index + 1), step.position, fontsize=7, ha='center', va='center',
                    color=colour)
    t = np.linspace(reference.t_start, reference.t_final,
                    int(np.ceil((reference.t_final - reference.t_start) / sample_period)) + 1)
    zmp = reference.value(t)
    ax.plot(zmp[:, 0], zmp[:, 1], color=ZMP_COLOUR, linewidth=1.6, label='ZMP reference')
    ax.plot(reference.knot_points[:, 0], reference.knot_points[:, 1], 'o', color=ZMP_COLOUR,
            markersize=3, label='knots (sole centres)')
    if com_plan is not None:
        com = np.asarray(com_plan.com(t))
        ax.plot(com[:, 0], com[:, 1], '--', color=COM_COLOUR, linewidth=1.4,
                label='COM (LQR plan)')
    violations = support_polygon_violations(reference, sole=sole)
    worst = 0.0
    for number, violation in enumerate(violations):
        span = np.linspace(violation.t_start, violation.t_end, 50)
        points = reference.value(span)
        ax.plot(points[:, 0], points[:, 1], color=VIOLATION_COLOUR, linewidth=3.0,
                label='outside support polygon' if number == 0 else None)
        worst = max(worst, violation.max_distance)
    if violations:
        ax.text(0.99, 0.02, f'{len(violations)} support polygon violations, '
                f'max {100.0 * worst:.1f} cm outside', transform=ax.transAxes, fontsize=9,
                color=VIOLATION_COLOUR, ha='right', va='bottom')
    ax.set_xlabel('x (m)')
    ax.set_aspect('equal', adjustable='box')
    ax.grid(True, alpha=0.3)
    ax.autoscale_view()


def plot_zmp_reference_figure(plan: FootstepPlan, path: Union[str, Path],
                              lqr_plans: Optional[Mapping] = None, lqr=None,
                              x0: Optional[np.ndarray] = None,
                              sole: SoleGeometry = SoleGeometry(),
                              title: Optional[str] = None, dpi: int = 120) -> Path:
    """
    Write the Fig. 1-like PNG of plan to path and return the path.

    See build_zmp_reference_figure for lqr_plans, lqr and x0.
    """
    figure = build_zmp_reference_figure(plan, lqr_plans=lqr_plans, lqr=lqr, x0=x0,
                                        sole=sole, title=title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    FigureCanvasAgg(figure)
    figure.savefig(path, dpi=dpi)
    return path


def plot_zmp_plan(plan: FootstepPlan, solved: Mapping, path: Union[str, Path]) -> Path:
    """Write the Fig. 1-like PNG from {'linear'|'cubic': (reference, lqr_plan)}."""
    return plot_zmp_reference_figure(plan, path, lqr_plans=solved)
