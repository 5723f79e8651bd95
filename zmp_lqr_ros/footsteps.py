"""
Footsteps to a ZMP reference: the contact schedule and the desired ZMP spline.

The reference passes through the sole centres of the stance feet in sequence
(the knots), with one of the ``INTERPOLATIONS``:

- ``linear``: piecewise linear (Fig. 1 left of the paper), k = 1.
- ``cubic``: a shape-preserving C1 cubic (Fig. 1 right), k = 3: on each
  segment the cubic Hermite with zero slope at both knots,
  y = p_j + (3 s**2 - 2 s**3) (p_{j+1} - p_j) with s = (t - t_j) / h_j. It
  moves monotonically along the straight line between consecutive knots, so
  it never leaves the support polygon the linear reference stays in. Every
  interior knot borders a hold (single support, final settle), where the
  Fritsch-Carlson slope is zero, so this is exactly Drake's
  ``PiecewisePolynomial.CubicShapePreserving(t, y, zero_end_point_derivatives
  =True)`` and scipy's ``PchipInterpolator`` away from the two end knots.
- ``cubic_clamped``: scipy's C2 ``CubicSpline`` with zero end slopes through
  the same knots. Knots that repeat during each hold make it loop outside the
  soles by up to 5 cm between steps (``support_polygon_violations`` reports
  it, the planner warns): kept only to show why the paper's cubic is not a
  C2 spline; a robot that keeps its centre of pressure in its soles falls.

``breaks`` and ``coefs`` feed ``ZmpLqr.solve`` directly:
y_d(t) = sum_i coefs[j, i] (t - breaks[j])**i on [breaks[j], breaks[j+1]) (eq. 5).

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

Outside [t0, t_final] the reference is held at its end values (derivatives
zero), as the LQR formulation does past t_final.

Everything is computed with numpy over all steps at once (a replan rebuilds
and cuts the reference on every contact change). The feet, timing and
schedule types live in ``contact_schedule`` and are re-exported here; the
sole geometry (overlap, support polygons, exact distances) in
``sole_geometry``.
"""

from dataclasses import dataclass
import functools
import math
from typing import List, NamedTuple, Optional, Sequence, Tuple

import numpy as np
from scipy.interpolate import CubicSpline

from zmp_lqr_ros.contact_schedule import (ContactPhase, ContactSchedule, finite_float,
                                          Footstep, other_side, placement_rows, SIDES,
                                          SoleGeometry, StepTiming)
from zmp_lqr_ros.polynomials import segment_values
from zmp_lqr_ros.sole_geometry import distance_to_hull, max_distance_outside, SupportPolygons
from zmp_lqr_ros.validation import finite_array

__all__ = ['SIDES', 'INTERPOLATIONS', 'INTERPOLATION_HELP', 'check_interpolation', 'finite_float',
           'other_side', 'SoleGeometry', 'Footstep', 'StepTiming', 'ContactPhase',
           'ContactSchedule', 'ZmpReference', 'placement_rows', 'build_zmp_reference',
           'placement_coefs', 'SupportViolation',
           'support_polygon_violations', 'distance_outside_polygon']

INTERPOLATIONS = ('linear', 'cubic', 'cubic_clamped')
INTERPOLATION_HELP = ("'linear' or 'cubic' (shape-preserving C1, stays in the soles), or "
                      "'cubic_clamped' (C2 spline, leaves the soles between steps)")


def check_interpolation(interpolation) -> str:
    """Return interpolation if it is one of INTERPOLATIONS, else raise ValueError."""
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f'unknown interpolation {interpolation!r}: use {INTERPOLATION_HELP}')
    return interpolation


@functools.lru_cache(maxsize=8)
def _shift_tables(order: int) -> Tuple[np.ndarray, np.ndarray]:
    """C(i, m) and max(i - m, 0), (order, order) each, read-only (C zero for m > i)."""
    binomials = np.array([[math.comb(i, m) for i in range(order)] for m in range(order)], float)
    powers = np.maximum(np.arange(order)[None, :] - np.arange(order)[:, None], 0)
    binomials.flags.writeable = powers.flags.writeable = False
    return binomials, powers


def _taylor_shift(coefs: np.ndarray, delta) -> np.ndarray:
    """
    Re-expand polynomial coefficients (..., k+1, 2) about tau = delta (...).

    shifted[m] = sum_{i >= m} C(i, m) delta**(i - m) coefs[i].
    """
    coefs = np.asarray(coefs, dtype=float)
    binomials, powers = _shift_tables(coefs.shape[-2])
    delta = np.asarray(delta, dtype=float)[..., None, None]
    return (binomials * delta ** powers) @ coefs                     # (..., m, i) @ (..., i, d)


@dataclass(eq=False)
class ZmpReference:
    """
    A piecewise polynomial desired ZMP y_d(t) with its contact schedule.

    ``breaks`` (n+1,) and ``coefs`` (n, k+1, 2) follow eq. 5:
    y_d(t) = sum_i coefs[j, i] (t - breaks[j])**i on [breaks[j], breaks[j+1]).
    ``knot_times``/``knot_points`` are the interpolated points (sole centres,
    midpoints); they coincide with the breaks.
    """

    breaks: np.ndarray
    coefs: np.ndarray
    knot_times: np.ndarray
    knot_points: np.ndarray
    interpolation: str
    schedule: ContactSchedule
    placement_map: Optional[np.ndarray] = None
    """knot_points = placement_map @ xy of the schedule's feet (read-only), None when cut."""

    @property
    def t_start(self) -> float:
        """First break (s)."""
        return float(self.breaks[0])

    @property
    def t_final(self) -> float:
        """Last break (s); the ZMP is held at zmp_final afterwards."""
        return float(self.breaks[-1])

    @property
    def segment_count(self) -> int:
        """Return the number n of polynomial segments."""
        return int(self.coefs.shape[0])

    @property
    def degree(self) -> int:
        """Polynomial degree k."""
        return int(self.coefs.shape[1] - 1)

    @property
    def zmp_final(self) -> np.ndarray:
        """y_d(t_f) (2,): the held final ZMP (midpoint of the final feet)."""
        dt = self.breaks[-1] - self.breaks[-2]
        powers = dt ** np.arange(self.coefs.shape[1])
        return powers @ self.coefs[-1]

    def value(self, t, derivative: int = 0) -> np.ndarray:
        """
        Evaluate y_d or its derivative at scalar or array times.

        Returns shape t.shape + (2,). Before t_start and from t_final on the
        reference is held (value at the end, derivatives zero).
        """
        if isinstance(derivative, bool) or int(derivative) != derivative or derivative < 0:
            raise ValueError(f'derivative must be a non-negative integer, got {derivative!r}')
        derivative = int(derivative)
        t = finite_array(t, 'times')
        shape = t.shape
        flat = t.ravel()
        n = self.coefs.shape[0]
        index = np.clip(np.searchsorted(self.breaks, flat, side='right') - 1, 0, n - 1)
        tau = np.clip(flat - self.breaks[index], 0.0, self.breaks[index + 1] - self.breaks[index])
        out = segment_values(self.coefs, index, tau, derivative)
        if derivative > 0:
            out[(flat < self.breaks[0]) | (flat >= self.breaks[-1])] = 0.0
        return out.reshape(shape + (2,))

    def truncated_arrays(self, t_start: float) -> Tuple[np.ndarray, np.ndarray]:
        """
        Return the (breaks, coefs) of ``truncated(t_start)`` (what a solve needs), new arrays.

        ``t_start`` must be finite (ValueError at or after t_final).
        """
        if t_start >= self.t_final:
            raise ValueError(f't_start {t_start} is at or after the end of the reference '
                             f'({self.t_final}): nothing left to plan')
        breaks, coefs = self.breaks, self.coefs
        if t_start < breaks[0]:
            first = np.zeros(coefs.shape[1:])
            first[0] = coefs[0, 0]   # held start value
            j = -1
        else:
            j = int(np.searchsorted(breaks, t_start, side='right') - 1)
            if breaks[j + 1] - t_start < 1e-9 and j + 1 < coefs.shape[0]:
                j += 1  # extend the next segment backward by less than 1e-9 s
            first = _taylor_shift(coefs[j], t_start - breaks[j])
        new_breaks = np.empty(breaks.size - j)
        new_breaks[0] = t_start
        new_breaks[1:] = breaks[j + 1:]
        new_coefs = np.empty((coefs.shape[0] - j,) + coefs.shape[1:])
        new_coefs[0] = first
        new_coefs[1:] = coefs[j + 1:]
        return new_breaks, new_coefs

    def truncated(self, t_start: float) -> 'ZmpReference':
        """
        Return the reference from t_start on, identical to this one there.

        The segment containing t_start is re-expanded (Taylor shift) about
        t_start, so breaks[0] == t_start exactly; a remainder shorter than 1e-9 s
        is merged into the next segment. t_start before the plan prepends a
        constant hold; t_start at or after t_final raises ValueError.
        """
        t_start = finite_float(t_start, 't_start')
        new_breaks, new_coefs = self.truncated_arrays(t_start)
        keep = int(np.searchsorted(self.knot_times, t_start, side='right'))
        knot_times = np.empty(self.knot_times.size - keep + 1)
        knot_times[0] = t_start
        knot_times[1:] = self.knot_times[keep:]
        knot_points = np.empty((knot_times.size, 2))
        knot_points[0] = new_coefs[0, 0]
        knot_points[1:] = self.knot_points[keep:]
        return ZmpReference(new_breaks, new_coefs, knot_times, knot_points,
                            self.interpolation, self.schedule.truncated(t_start))


def _check_feet(initial_left, initial_right, steps) -> list:
    """Validate the initial feet and the step list; return the steps as a list."""
    for foot, side in ((initial_left, 'left'), (initial_right, 'right')):
        if not isinstance(foot, Footstep):
            raise ValueError(f'initial {side} foot must be a Footstep, got {type(foot).__name__}')
        if foot.side != side:
            raise ValueError(f"initial {side} foot has side {foot.side!r}")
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


def _interpolate(times: np.ndarray, points: np.ndarray, interpolation: str,
                 durations: Optional[np.ndarray] = None) -> np.ndarray:
    """
    Coefficients (n, k+1, 2) of eq. 5 through the knots (see the module docstring).

    ``durations``: the segment durations as a column (n, 1), if known (a layout's).
    """
    if interpolation == 'cubic_clamped':
        spline = CubicSpline(times, points, bc_type='clamped', axis=0)
        return np.transpose(spline.c[::-1], (1, 0, 2)).copy()
    dt = np.diff(times)[:, None] if durations is None else durations
    order = 2 if interpolation == 'linear' else 4
    coefs = np.empty((dt.shape[0], order, 2))
    coefs[:, 0] = points[:-1]
    change = coefs[:, 1]
    np.subtract(points[1:], points[:-1], out=change)
    if interpolation == 'linear':
        change /= dt
        return coefs
    # Hermite with zero slopes: p + (3 s^2 - 2 s^3) change
    np.divide(3.0 * change, dt ** 2, out=coefs[:, 2])
    np.divide(-2.0 * change, dt ** 3, out=coefs[:, 3])
    change[:] = 0.0
    return coefs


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
    if not isinstance(timing, StepTiming):
        raise ValueError(f'timing must be a StepTiming, got {type(timing).__name__}')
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
    coefs = _interpolate(times, points, interpolation, layout.durations)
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
        out[axis] = _interpolate(times, points, reference.interpolation, durations)
        points[:, axis] = 0.0
    return out


class SupportViolation(NamedTuple):
    """An interval where the ZMP reference leaves the support polygon."""

    t_start: float
    t_end: float
    max_distance: float


def distance_outside_polygon(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Distance (m,) of points (m, 2) outside a CCW convex polygon (K, 2); 0 inside."""
    points = np.asarray(points, dtype=float).reshape(1, -1, 2)
    vertices = np.asarray(vertices, dtype=float)
    return distance_to_hull(points, vertices[None], np.roll(vertices, -1, axis=0)[None],
                            np.ones((1, len(vertices)), dtype=bool))[0]


def support_polygon_violations(reference: ZmpReference, sole: SoleGeometry = SoleGeometry(),
                               sample_period: float = 0.005, tolerance: float = 1e-6
                               ) -> List[SupportViolation]:
    """
    Report where the ZMP reference leaves the support polygon.

    The support polygon at time t is the convex hull of the soles in support
    (``reference.schedule.phase_at(t)``). Over each piece of [t_start, t_final]
    with one polynomial segment and one phase, the largest distance of the
    reference outside it is computed exactly (to 1e-9 m, see
    ``sole_geometry.max_distance_outside``). Returns a
    ``SupportViolation(t_start, t_end, max_distance)`` for each run of pieces
    more than ``tolerance`` metres outside that joins across piece ends, with
    its exact largest distance; t_start and t_end (the first and last time more
    than ``tolerance`` outside) are found by sampling only the pieces outside,
    every ``sample_period`` seconds at most, with their ends and the time of
    the maximum.
    """
    sample_period = finite_float(sample_period, 'sample_period')
    if sample_period <= 0.0:
        raise ValueError(f'sample_period must be positive, got {sample_period}')
    tolerance = finite_float(tolerance, 'tolerance')
    schedule = reference.schedule
    breaks, coefs = reference.breaks, reference.coefs
    t0, tf = reference.t_start, reference.t_final
    inner_starts = schedule.starts[(schedule.starts > t0) & (schedule.starts < tf)]
    at_break = np.minimum(np.searchsorted(breaks, inner_starts), breaks.size - 1)
    if np.array_equal(breaks[at_break], inner_starts):   # phases change at breaks (as built)
        low, high, piece_coefs = breaks[:-1], breaks[1:], coefs
    else:
        cuts = np.union1d(breaks, inner_starts)
        low, high = cuts[:-1], cuts[1:]
        segment = np.clip(np.searchsorted(breaks, low, side='right') - 1, 0,
                          coefs.shape[0] - 1)
        piece_coefs = _taylor_shift(coefs[segment], low - breaks[segment])
    phase = schedule.phase_indices(low)
    polygons = SupportPolygons(schedule.support_poses()[phase],
                               schedule.support_rows[phase, 1] >= 0, sole.length, sole.width)
    worst, worst_tau, at_ends = max_distance_outside(piece_coefs, high - low, polygons.distance)
    outside = np.flatnonzero(worst > tolerance)
    if outside.size == 0:
        return []
    # first and last time outside in each piece outside: sampled, with its ends and maximum
    span = high[outside] - low[outside]
    counts = np.ceil(span / sample_period).astype(int) + 1
    piece = np.repeat(np.arange(outside.size), counts)
    fraction = (np.arange(piece.size) - np.repeat(np.cumsum(counts) - counts, counts)) \
        / np.repeat(counts - 1, counts)
    tau = np.concatenate([fraction * span[piece], worst_tau[outside]])
    piece = np.concatenate([piece, np.arange(outside.size)])
    values = segment_values(piece_coefs, outside[piece], tau)
    distance = polygons.distance(values[:, None, :], outside[piece])[:, 0]
    times = low[outside[piece]] + tau
    flagged = distance > tolerance
    first = np.full(outside.size, np.inf)
    last = np.full(outside.size, -np.inf)
    np.minimum.at(first, piece[flagged], times[flagged])
    np.maximum.at(last, piece[flagged], times[flagged])
    first = np.where(at_ends[outside, 0] > tolerance, low[outside], first)
    last = np.where(at_ends[outside, 1] > tolerance, high[outside], last)
    # a run continues into the next piece when both are outside at the shared end
    joins = ((outside[1:] == outside[:-1] + 1) & (at_ends[outside[:-1], 1] > tolerance)
             & (at_ends[outside[1:], 0] > tolerance))
    run_starts = np.flatnonzero(np.r_[True, ~joins])
    run_ends = np.r_[run_starts[1:], outside.size]
    return [SupportViolation(float(first[a]), float(last[b - 1]),
                             float(np.max(worst[outside[a:b]])))
            for a, b in zip(run_starts, run_ends)]
