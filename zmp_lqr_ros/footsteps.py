"""
Footsteps to a ZMP reference: the contact schedule and the desired ZMP spline.

``build_zmp_reference`` places the knots of the reference (the sole centres
of the stance feet in sequence, the midpoints of the initial and final feet)
on the timeline below, interpolates them (``zmp_interpolation``) and returns a
``ZmpReference`` (``zmp_reference``) with its ``ContactSchedule``
(``contact_schedule``); ``placement_coefs`` gives the reference's linear
response to one placement.

Timeline (t0 = plan start, N steps, step i swings ``steps[i].side`` to
``steps[i]``):

- [t0, L0): double support; the ZMP moves from the midpoint of the initial
  feet to the support foot of step 0 (the foot not swung); L0 = t0 +
  initial_shift.
- step i: single support [L_i, T_i) with the ZMP held on the stance foot;
  touchdown at T_i; double support [T_i, T_i + double_support) moving the
  ZMP to the support foot of step i + 1 (with alternating feet: the foot that
  just landed). L_{i+1} = T_i + double_support; by default
  T_i = L_i + single_support. Explicit absolute touchdown times (None
  entries keep the default) are absorbed by the single support.
- after the last touchdown: double support moving the ZMP to the midpoint of
  the final feet, then final_settle holding it; t_final = T_{N-1} +
  double_support + final_settle.
- no steps at all is a valid "stand still" reference: one segment of
  final_settle seconds holding the midpoint of the initial feet.

Everything is computed with numpy over all steps at once (a replan rebuilds
and cuts the reference on every contact change).
"""

import functools
from typing import NamedTuple, Optional, Sequence, Tuple

import numpy as np

from zmp_lqr_ros.contact_schedule import (check_initial_feet, check_timing, ContactSchedule,
                                          Footstep, placement_rows, StepTiming)
from zmp_lqr_ros.validation import finite_float
from zmp_lqr_ros.zmp_interpolation import check_interpolation, interpolate_knots
from zmp_lqr_ros.zmp_reference import ZmpReference

__all__ = ['build_zmp_reference', 'placement_coefs']


def _check_feet(initial_left, initial_right, steps) -> list:
    """Validate the initial feet and the step list; return the steps as a list."""
    check_initial_feet(initial_left, initial_right)
    if steps is None:
        return []
    try:
        steps = list(steps)
    except TypeError:
        raise ValueError(f'steps must be a sequence of Footstep, got {type(steps).__name__}') \
            from None
    for i, step in enumerate(steps):
        if not isinstance(step, Footstep):
            raise ValueError(f'step {i} must be a Footstep, got {type(step).__name__}')
    return steps


def _requested_touchdowns(touchdown_times, count: int) -> dict:
    """{step index: absolute touchdown time} of the explicit entries of touchdown_times."""
    if touchdown_times is None:
        return {}
    try:
        touchdown_times = list(touchdown_times)
    except TypeError:
        raise ValueError('touchdown_times must be a sequence (one entry per step), got '
                         f'{type(touchdown_times).__name__}') from None
    if len(touchdown_times) != count:
        raise ValueError(f'touchdown_times has {len(touchdown_times)} entries '
                         f'for {count} steps')
    return {i: finite_float(t, f'touchdown time of step {i}')
            for i, t in enumerate(touchdown_times) if t is not None}


def _knot_times(t0: float, timing: StepTiming, count: int, requested: dict) -> np.ndarray:
    """
    Knot times (2N+3,): t0, L_0, T_0, L_1, T_1, ..., T_{N-1}, L_N, t_final.

    Each time is the previous one plus its duration, added in sequence
    (np.add.accumulate), restarting at each requested touchdown time.
    """
    increments = np.empty(2 * count + 3)
    increments[0] = t0
    increments[1] = timing.initial_shift
    increments[2:-1:2] = timing.single_support
    increments[3:-1:2] = timing.double_support
    increments[-1] = timing.final_settle
    restarts = [0]
    for i, touchdown in sorted(requested.items()):
        increments[2 * i + 2] = touchdown
        restarts.append(2 * i + 2)
    restarts.append(increments.size)
    times = np.empty_like(increments)
    for a, b in zip(restarts[:-1], restarts[1:]):
        np.add.accumulate(increments[a:b], out=times[a:b])
    for i in sorted(requested):
        if times[2 * i + 2] <= times[2 * i + 1]:
            raise ValueError(f'touchdown time {times[2 * i + 2]} of step {i} leaves no single '
                             f'support (lift-off at {times[2 * i + 1]})')
    return times


class _Layout(NamedTuple):
    """What a reference's shape depends on: the sides, timing, t0, touchdowns (not placements)."""

    times: np.ndarray           # knot times = breaks (2N+3,), or (2,) without steps
    point_map: np.ndarray       # knot points = point_map @ xy of [initial L, initial R, *steps]
    schedule: tuple             # ContactSchedule's arrays after (feet, poses)
    durations: np.ndarray       # segment durations as a column (n, 1)


@functools.lru_cache(maxsize=32)
def _layout(is_left: Tuple[bool, ...], timing: StepTiming, t0: float,
            requested: Tuple[Tuple[int, float], ...]) -> _Layout:
    """
    Return the knot times, the map from placements to knot points, the schedule arrays.

    A replan after a touchdown moves a placement but keeps all of these
    (cached, read-only): the rebuild is then one product and the
    interpolation.  Raises ValueError on an infeasible timing.
    """
    count = len(is_left)
    feet = count + 2
    if count == 0:
        times = np.array([t0, t0 + timing.final_settle])
        point_map = np.zeros((2, feet))
        point_map[:, :2] = 0.5
        schedule = (times[:1].copy(), times[1:].copy(), np.array([[0, 1]]), np.array([-1]),
                    np.array([-1]), (0, 1), np.empty(0), np.empty(0))
    else:
        left_after, right_after, stance, swing_start = placement_rows(np.array(is_left))
        times = _knot_times(t0, timing, count, dict(requested))
        final = (int(left_after[-1]), int(right_after[-1]))
        point_map = np.zeros((2 * count + 3, feet))
        point_map[0, :2] = 0.5                              # midpoint of the initial feet
        knots = np.arange(1, 2 * count + 1)
        point_map[knots, np.repeat(stance, 2)] = 1.0         # stance foot, twice per step
        point_map[-2:, final[0]] += 0.5                       # midpoint of the final feet
        point_map[-2:, final[1]] += 0.5
        phases = 2 * count + 1      # initial double support, then single + double per step
        support = np.empty((phases, 2), dtype=int)
        support[0] = (0, 1)
        support[1::2, 0], support[1::2, 1] = stance, -1
        support[2::2, 0], support[2::2, 1] = left_after, right_after
        swing = np.full(phases, -1)
        swing[1::2] = swing_start
        ends = times[1:phases + 1].copy()
        ends[-1] = times[-1]
        schedule = (times[:phases].copy(), ends, support, swing,
                    np.r_[-1, np.repeat(np.arange(count), 2)], final,
                    times[2:phases:2].copy(), times[1:phases:2].copy())
    if np.any(np.diff(times) <= 0.0):
        raise ValueError('knot times are not strictly increasing (durations too small for '
                         'floating point at this t0)')
    durations = np.diff(times)[:, None]
    for arr in (times, point_map, durations) + schedule:
        if isinstance(arr, np.ndarray):
            arr.flags.writeable = False
    return _Layout(times, point_map, schedule, durations)


def build_zmp_reference(initial_left: Footstep, initial_right: Footstep,
                        steps: Sequence[Footstep], timing: StepTiming = StepTiming(),
                        t0: float = 0.0, interpolation: str = 'linear',
                        touchdown_times: Optional[Sequence[Optional[float]]] = None
                        ) -> ZmpReference:
    """
    Build the ZMP reference and contact schedule from the feet and a step sequence.

    ``interpolation``: one of INTERPOLATIONS (see the module docstring).
    ``touchdown_times``: None, or one absolute time (or None = default) per step.
    Raises ValueError on any invalid input.
    """
    check_interpolation(interpolation)
    check_timing(timing)
    steps = _check_feet(initial_left, initial_right, steps)
    t0 = finite_float(t0, 't0')
    count = len(steps)
    requested = _requested_touchdowns(touchdown_times, count)
    feet = [initial_left, initial_right] + steps
    poses = np.array([v for foot in feet for v in (foot.x, foot.y, foot.yaw)]).reshape(-1, 3)
    xy = poses[:, :2]
    layout = _layout(tuple(step.side == 'left' for step in steps), timing, t0,
                     tuple(sorted(requested.items())))
    times = layout.times
    points = layout.point_map @ xy          # exact: the weights are 1 and 0.5
    coefs = interpolate_knots(times, points, interpolation, layout.durations)
    schedule = ContactSchedule(feet, poses, *layout.schedule)
    return ZmpReference(times, coefs, times, points, interpolation, schedule, layout.point_map)


def placement_coefs(reference: ZmpReference, foot: int) -> np.ndarray:
    """
    Return the reference's coefficients per unit x and y of one placement, (2, n, k+1, 2).

    ``foot`` indexes the schedule's feet.  The knot times do not depend on the
    placements and every interpolation is linear in the knot points
    (= placement_map @ xy), so the reference of placements xy (F, 2) is
    sum_{f, a} xy[f, a] * placement_coefs(reference, f)[a].  Only for an uncut
    reference from build_zmp_reference (ValueError otherwise).
    """
    if reference.placement_map is None:
        raise ValueError('placement_coefs needs an uncut reference from build_zmp_reference')
    times, weights = reference.knot_times, reference.placement_map
    durations = np.diff(times)[:, None]
    out = np.empty((2,) + reference.coefs.shape)
    points = np.zeros((times.size, 2))
    for axis in (0, 1):
        points[:, axis] = weights[:, foot]
        out[axis] = interpolate_knots(times, points, reference.interpolation, durations)
        points[:, axis] = 0.0
    return out
