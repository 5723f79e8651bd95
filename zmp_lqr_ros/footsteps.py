"""
Footsteps to a ZMP reference: the contact schedule and the desired ZMP spline.

The reference passes through the sole centres of the stance feet in sequence,
piecewise linear (Fig. 1 left of the paper) or as a clamped cubic spline
through the same knots (Fig. 1 right). Its ``breaks`` and ``coefs`` feed
``ZmpLqr.solve`` directly: y_d(t) = sum_i coefs[j, i] (t - breaks[j])**i on
[breaks[j], breaks[j+1]) (eq. 5).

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
"""

from bisect import bisect_right
from dataclasses import dataclass, field
import math
from typing import NamedTuple, Optional, Sequence, Tuple

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.spatial import ConvexHull

SIDES = ('left', 'right')
INTERPOLATIONS = ('linear', 'cubic')


def _finite_float(value, what: str) -> float:
    """Return value as a float, or raise ValueError naming what is wrong."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{what} must be a number, got {value!r}') from None
    if not math.isfinite(number):
        raise ValueError(f'{what} must be finite, got {number}')
    return number


def other_side(side: str) -> str:
    """Return the other foot: 'left' <-> 'right'."""
    if side not in SIDES:
        raise ValueError(f"side must be 'left' or 'right', got {side!r}")
    return 'right' if side == 'left' else 'left'


@dataclass(frozen=True)
class SoleGeometry:
    """Sole rectangle (m), centred on the sole centre, aligned with the foot yaw."""

    length: float = 0.2604
    width: float = 0.1286

    def __post_init__(self):
        for name in ('length', 'width'):
            value = _finite_float(getattr(self, name), f'sole {name}')
            if value <= 0.0:
                raise ValueError(f'sole {name} must be positive, got {value}')
            object.__setattr__(self, name, value)


@dataclass(frozen=True)
class Footstep:
    """
    A foot placement: which foot, its sole centre (x, y) in the world, yaw about z.

    Positions are the SOLE CENTRE on the ground (m), yaw in radians.
    """

    side: str
    x: float
    y: float
    yaw: float = 0.0

    def __post_init__(self):
        if self.side not in SIDES:
            raise ValueError(f"footstep side must be 'left' or 'right', got {self.side!r}")
        for name in ('x', 'y', 'yaw'):
            object.__setattr__(self, name, _finite_float(getattr(self, name),
                                                         f'footstep {name}'))

    @property
    def position(self) -> np.ndarray:
        """Sole centre (2,) in the world frame."""
        return np.array([self.x, self.y])

    @property
    def pose(self) -> np.ndarray:
        """(x, y, yaw) as a (3,) array."""
        return np.array([self.x, self.y, self.yaw])

    def corners(self, sole: SoleGeometry = SoleGeometry()) -> np.ndarray:
        """Return the 4 sole corners, counter-clockwise, in the world frame: (4, 2)."""
        half_l, half_w = 0.5 * sole.length, 0.5 * sole.width
        local = np.array([[half_l, half_w], [-half_l, half_w],
                          [-half_l, -half_w], [half_l, -half_w]])
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        rotation = np.array([[c, -s], [s, c]])
        return local @ rotation.T + self.position


@dataclass(frozen=True)
class StepTiming:
    """Default walking timing (s); every duration must be finite and positive."""

    single_support: float = 0.8
    double_support: float = 0.4
    initial_shift: float = 1.0
    final_settle: float = 1.0

    def __post_init__(self):
        for name in ('single_support', 'double_support', 'initial_shift', 'final_settle'):
            value = _finite_float(getattr(self, name), f'timing {name}')
            if value <= 0.0:
                raise ValueError(f'timing {name} must be positive, got {value}')
            object.__setattr__(self, name, value)


@dataclass(frozen=True)
class ContactPhase:
    """
    One contact phase [start, end) of the schedule.

    ``support`` names the feet on the ground ('left', 'right' order in double
    support) and ``support_feet`` gives their poses in the same order. In single
    support ``swing_side`` is the swinging foot, moving from ``swing_start`` to
    ``swing_target``, and ``step_index`` is that step's index. In double support
    the swing fields are None and ``step_index`` is the index of the step that
    just touched down (None for the initial double support).
    """

    start: float
    end: float
    support: Tuple[str, ...]
    support_feet: Tuple[Footstep, ...]
    swing_side: Optional[str] = None
    swing_start: Optional[Footstep] = None
    swing_target: Optional[Footstep] = None
    step_index: Optional[int] = None

    @property
    def is_double_support(self) -> bool:
        """Tell whether both feet are on the ground."""
        return len(self.support) == 2

    @property
    def duration(self) -> float:
        """Phase length (s)."""
        return self.end - self.start


@dataclass
class ContactSchedule:
    """
    Which feet are in support over time, with their poses.

    ``touchdown_times[i]`` (T_i) and ``liftoff_times[i]`` (L_i) are absolute
    times of step i over the whole plan (a truncated schedule keeps them, so
    ``phase.step_index`` always indexes them).
    """

    phases: list
    touchdown_times: np.ndarray
    liftoff_times: np.ndarray
    initial_left: Footstep
    initial_right: Footstep
    final_left: Footstep
    final_right: Footstep
    _starts: list = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        self._starts = [phase.start for phase in self.phases]

    @property
    def t_start(self) -> float:
        """Start of the first phase (s)."""
        return self.phases[0].start

    @property
    def t_final(self) -> float:
        """End of the last phase (s)."""
        return self.phases[-1].end

    def phase_at(self, t: float) -> ContactPhase:
        """Return the phase containing t (first before the start, last after the end)."""
        t = _finite_float(t, 'time')
        index = bisect_right(self._starts, t) - 1
        return self.phases[min(max(index, 0), len(self.phases) - 1)]

    def phase_indices(self, t) -> np.ndarray:
        """Vectorized phase_at: indices into ``phases`` for an array of times."""
        t = np.asarray(t, dtype=float)
        index = np.searchsorted(np.asarray(self._starts), t, side='right') - 1
        return np.clip(index, 0, len(self.phases) - 1)

    def truncated(self, t_start: float) -> 'ContactSchedule':
        """Return the schedule from t_start on (the phase containing it clipped)."""
        phases = []
        for phase in self.phases:
            if phase.end <= t_start:
                continue
            if phase.start < t_start:
                phase = _replace_start(phase, t_start)
            phases.append(phase)
        if not phases:
            phases = [_replace_start(self.phases[-1], t_start)]
        if phases[0].start > t_start:  # t_start before the plan: hold the first contact
            phases[0] = _replace_start(phases[0], t_start)
        return ContactSchedule(phases, self.touchdown_times, self.liftoff_times,
                               self.initial_left, self.initial_right,
                               self.final_left, self.final_right)


def _replace_start(phase: ContactPhase, start: float) -> ContactPhase:
    """Return a copy of phase starting at start."""
    return ContactPhase(start, max(phase.end, start), phase.support, phase.support_feet,
                        phase.swing_side, phase.swing_start, phase.swing_target,
                        phase.step_index)


def _taylor_shift(coefs: np.ndarray, delta: float) -> np.ndarray:
    """Re-expand polynomial coefficients (k+1, 2) about tau = delta."""
    k = coefs.shape[0] - 1
    shifted = np.zeros_like(coefs)
    for m in range(k + 1):
        for i in range(m, k + 1):
            shifted[m] += coefs[i] * math.comb(i, m) * delta ** (i - m)
    return shifted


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
        t = np.asarray(t, dtype=float)
        if not np.all(np.isfinite(t)):
            raise ValueError('times must be finite')
        shape = t.shape
        flat = t.ravel()
        n, order = self.coefs.shape[0], self.coefs.shape[1]
        index = np.clip(np.searchsorted(self.breaks, flat, side='right') - 1, 0, n - 1)
        tau = np.clip(flat - self.breaks[index], 0.0, self.breaks[index + 1] - self.breaks[index])
        out = np.zeros((flat.size, 2))
        if derivative < order:
            powers = np.arange(derivative, order)
            factors = np.array([math.perm(int(p), derivative) for p in powers], dtype=float)
            local = self.coefs[:, derivative:, :] * factors[None, :, None]
            selected = local[index]  # (m, order - derivative, 2)
            for i in range(selected.shape[1] - 1, -1, -1):  # Horner
                out = out * tau[:, None] + selected[:, i, :]
            if derivative > 0:
                held = (flat < self.breaks[0]) | (flat >= self.breaks[-1])
                out[held] = 0.0
        return out.reshape(shape + (2,))

    def truncated(self, t_start: float) -> 'ZmpReference':
        """
        Return the reference from t_start on, identical to this one there.

        The segment containing t_start is re-expanded (Taylor shift) about
        t_start, so breaks[0] == t_start exactly; a remainder shorter than 1e-9 s
        is merged into the next segment. t_start before the plan prepends a
        constant hold; t_start at or after t_final raises ValueError.
        """
        t_start = _finite_float(t_start, 't_start')
        if t_start >= self.t_final:
            raise ValueError(f't_start {t_start} is at or after the end of the reference '
                             f'({self.t_final}): nothing left to plan')
        breaks, coefs = self.breaks, self.coefs
        if t_start < breaks[0]:
            hold = np.zeros((1,) + coefs.shape[1:])
            hold[0, 0] = self.value(breaks[0])
            new_breaks = np.concatenate([[t_start], breaks])
            new_coefs = np.concatenate([hold, coefs])
        else:
            j = int(np.searchsorted(breaks, t_start, side='right') - 1)
            if breaks[j + 1] - t_start < 1e-9 and j + 1 < coefs.shape[0]:
                j += 1  # extend the next segment backward by less than 1e-9 s
            first = _taylor_shift(coefs[j], t_start - breaks[j])
            new_breaks = np.concatenate([[t_start], breaks[j + 1:]])
            new_coefs = np.concatenate([first[None], coefs[j + 1:]])
        keep = self.knot_times > t_start
        knot_times = np.concatenate([[t_start], self.knot_times[keep]])
        knot_points = np.concatenate([self.value(t_start)[None], self.knot_points[keep]])
        return ZmpReference(new_breaks, new_coefs, knot_times, knot_points,
                            self.interpolation, self.schedule.truncated(t_start))


class SupportViolation(NamedTuple):
    """An interval where the ZMP reference leaves the support polygon."""

    t_start: float
    t_end: float
    max_distance: float


def _midpoint(left: Footstep, right: Footstep) -> Tuple[float, float]:
    """Midpoint of the two sole centres."""
    return 0.5 * (left.x + right.x), 0.5 * (left.y + right.y)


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


def build_zmp_reference(initial_left: Footstep, initial_right: Footstep,
                        steps: Sequence[Footstep], timing: StepTiming = StepTiming(),
                        t0: float = 0.0, interpolation: str = 'linear',
                        touchdown_times: Optional[Sequence[Optional[float]]] = None
                        ) -> ZmpReference:
    """
    Build the ZMP reference and contact schedule from the feet and a step sequence.

    ``interpolation``: 'linear' (k = 1, Fig. 1 left) or 'cubic' (clamped
    scipy CubicSpline through the same knots, k = 3, Fig. 1 right).
    ``touchdown_times``: None, or one absolute time (or None = default) per step.
    Raises ValueError on any invalid input.
    """
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f"unknown interpolation {interpolation!r}: use 'linear' or 'cubic'")
    if not isinstance(timing, StepTiming):
        raise ValueError(f'timing must be a StepTiming, got {type(timing).__name__}')
    steps = _check_feet(initial_left, initial_right, steps)
    t0 = _finite_float(t0, 't0')
    if touchdown_times is None:
        touchdown_times = [None] * len(steps)
    else:
        try:
            touchdown_times = list(touchdown_times)
        except TypeError:
            raise ValueError('touchdown_times must be a sequence (one entry per step), got '
                             f'{type(touchdown_times).__name__}') from None
        if len(touchdown_times) != len(steps):
            raise ValueError(f'touchdown_times has {len(touchdown_times)} entries '
                             f'for {len(steps)} steps')
    feet = {'left': initial_left, 'right': initial_right}
    both = ('left', 'right')
    times = [t0]
    points = [_midpoint(initial_left, initial_right)]
    phases = []
    touchdowns, liftoffs = [], []
    if not steps:
        t_final = t0 + timing.final_settle
        times.append(t_final)
        points.append(points[0])
        phases.append(ContactPhase(t0, t_final, both, (initial_left, initial_right)))
    else:
        liftoff = t0 + timing.initial_shift
        times.append(liftoff)
        first = feet[other_side(steps[0].side)]
        points.append((first.x, first.y))
        phases.append(ContactPhase(t0, liftoff, both, (initial_left, initial_right)))
        for i, step in enumerate(steps):
            requested = touchdown_times[i]
            if requested is None:
                touchdown = liftoff + timing.single_support
            else:
                touchdown = _finite_float(requested, f'touchdown time of step {i}')
                if touchdown <= liftoff:
                    raise ValueError(f'touchdown time {touchdown} of step {i} leaves no single '
                                     f'support (lift-off at {liftoff})')
            stance_side = other_side(step.side)
            stance = feet[stance_side]
            phases.append(ContactPhase(liftoff, touchdown, (stance_side,), (stance,),
                                       step.side, feet[step.side], step, i))
            liftoffs.append(liftoff)
            touchdowns.append(touchdown)
            times.append(touchdown)
            points.append((stance.x, stance.y))
            feet[step.side] = step
            liftoff = touchdown + timing.double_support
            times.append(liftoff)
            if i + 1 < len(steps):
                following = feet[other_side(steps[i + 1].side)]
                points.append((following.x, following.y))
                end = liftoff
            else:
                points.append(_midpoint(feet['left'], feet['right']))
                end = liftoff + timing.final_settle
                times.append(end)
                points.append(points[-1])
            phases.append(ContactPhase(touchdown, end, both, (feet['left'], feet['right']),
                                       step_index=i))
    knot_times = np.asarray(times, dtype=float)
    knot_points = np.asarray(points, dtype=float)
    if np.any(np.diff(knot_times) <= 0.0):
        raise ValueError('knot times are not strictly increasing (durations too small for '
                         'floating point at this t0)')
    if interpolation == 'linear':
        dt = np.diff(knot_times)
        coefs = np.stack([knot_points[:-1],
                          np.diff(knot_points, axis=0) / dt[:, None]], axis=1)
    else:
        spline = CubicSpline(knot_times, knot_points, bc_type='clamped', axis=0)
        coefs = np.transpose(spline.c[::-1], (1, 0, 2)).copy()
    schedule = ContactSchedule(phases, np.asarray(touchdowns, dtype=float),
                               np.asarray(liftoffs, dtype=float), initial_left,
                               initial_right, feet['left'], feet['right'])
    return ZmpReference(knot_times.copy(), coefs, knot_times, knot_points, interpolation,
                        schedule)


def _polygon(feet: Sequence[Footstep], sole: SoleGeometry) -> np.ndarray:
    """Counter-clockwise convex hull vertices (K, 2) of the soles of feet."""
    corners = np.concatenate([foot.corners(sole) for foot in feet])
    hull = ConvexHull(corners)
    return corners[hull.vertices]  # 2-D hull vertices are counter-clockwise


def distance_outside_polygon(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Distance (m,) of points (m, 2) outside a CCW convex polygon (K, 2); 0 inside."""
    points = np.asarray(points, dtype=float).reshape(-1, 2)
    start = vertices
    edge = np.roll(vertices, -1, axis=0) - vertices
    rel = points[:, None, :] - start[None, :, :]  # (m, K, 2)
    # outward normal of a CCW edge (ex, ey) is (ey, -ex)
    outward = rel[..., 0] * edge[None, :, 1] - rel[..., 1] * edge[None, :, 0]
    inside = np.all(outward <= 0.0, axis=1)
    along = np.clip(np.einsum('mkd,kd->mk', rel, edge) / np.sum(edge ** 2, axis=1), 0.0, 1.0)
    nearest = rel - along[..., None] * edge[None, :, :]
    distance = np.min(np.linalg.norm(nearest, axis=2), axis=1)
    return np.where(inside, 0.0, distance)


def support_polygon_violations(reference: ZmpReference, sole: SoleGeometry = SoleGeometry(),
                               sample_period: float = 0.005, tolerance: float = 1e-6
                               ) -> list:
    """
    Report where the ZMP reference leaves the support polygon.

    The support polygon at time t is the convex hull of the soles in support
    (``reference.schedule.phase_at(t)``). The reference is sampled every
    ``sample_period`` seconds (and at every break); returns a list of
    ``SupportViolation(t_start, t_end, max_distance)`` for each run of samples
    more than ``tolerance`` metres outside, with the largest distance in the run.
    """
    sample_period = _finite_float(sample_period, 'sample_period')
    if sample_period <= 0.0:
        raise ValueError(f'sample_period must be positive, got {sample_period}')
    tolerance = _finite_float(tolerance, 'tolerance')
    t0, tf = reference.t_start, reference.t_final
    count = int(math.ceil((tf - t0) / sample_period)) + 1
    times = np.union1d(np.linspace(t0, tf, count), reference.breaks)
    times = times[times < tf]  # [t0, t_final): t_final itself is the held final stance
    zmp = reference.value(times)
    schedule = reference.schedule
    phase_index = schedule.phase_indices(times)
    distance = np.zeros(times.size)
    for index in np.unique(phase_index):
        mask = phase_index == index
        vertices = _polygon(schedule.phases[index].support_feet, sole)
        distance[mask] = distance_outside_polygon(zmp[mask], vertices)
    outside = distance > tolerance
    violations = []
    if not np.any(outside):
        return violations
    edges = np.diff(np.concatenate([[0], outside.astype(np.int8), [0]]))
    for first, stop in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
        violations.append(SupportViolation(float(times[first]), float(times[stop - 1]),
                                           float(np.max(distance[first:stop]))))
    return violations
