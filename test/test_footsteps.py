"""Tests of the footstep ZMP reference, contact schedule and support polygon check."""

import math

import numpy as np
import pytest

from zmp_lqr_ros.contact_schedule import Footstep, SoleGeometry, StepTiming
from zmp_lqr_ros.footstep_generator import generate_plan
from zmp_lqr_ros.footstep_plans import FootstepPlan
from zmp_lqr_ros.footsteps import build_zmp_reference, placement_coefs
from zmp_lqr_ros.support_violations import distance_outside_polygon, support_polygon_violations
from zmp_lqr_ros.zmp_interpolation import INTERPOLATIONS

LEFT = Footstep('left', 0.0, 0.13)
RIGHT = Footstep('right', 0.0, -0.13)
STEPS = [Footstep('left', 0.25, 0.13), Footstep('right', 0.5, -0.13, 0.1),
         Footstep('left', 0.75, 0.15, 0.2), Footstep('right', 0.75, -0.11, 0.2)]
TIMING = StepTiming(single_support=0.7, double_support=0.3, initial_shift=0.9,
                    final_settle=1.1)


def build(interpolation='linear', **kwargs):
    """Build the reference of the small test walk."""
    kwargs.setdefault('timing', TIMING)
    kwargs.setdefault('t0', 2.0)
    return build_zmp_reference(LEFT, RIGHT, STEPS, interpolation=interpolation, **kwargs)


def polynomial(reference, t):
    """Evaluate eq. 5 directly from breaks and coefs, one time at a time."""
    j = min(max(np.searchsorted(reference.breaks, t, side='right') - 1, 0),
            reference.segment_count - 1)
    tau = t - reference.breaks[j]
    return sum(reference.coefs[j, i] * tau ** i for i in range(reference.coefs.shape[1]))


@pytest.mark.parametrize('interpolation', INTERPOLATIONS)
def test_knots_at_sole_centres_and_timeline(interpolation):
    ref = build(interpolation)
    t0, ss, ds = 2.0, TIMING.single_support, TIMING.double_support
    mid0 = np.array([0.0, 0.0])
    final_mid = 0.5 * (STEPS[2].position + STEPS[3].position)
    expected_times = [t0, t0 + 0.9]
    expected_points = [mid0, RIGHT.position]
    stance = [RIGHT, STEPS[0], STEPS[1], STEPS[2]]  # support foot of each step
    liftoff = t0 + 0.9
    for i in range(4):
        touchdown = liftoff + ss
        expected_times.append(touchdown)
        expected_points.append(stance[i].position)
        liftoff = touchdown + ds
        expected_times.append(liftoff)
        expected_points.append(stance[i + 1].position if i < 3 else final_mid)
    expected_times.append(liftoff + TIMING.final_settle)
    expected_points.append(final_mid)
    np.testing.assert_allclose(ref.knot_times, expected_times, atol=1e-12)
    np.testing.assert_allclose(ref.breaks, expected_times, atol=1e-12)
    np.testing.assert_allclose(ref.knot_points, expected_points, atol=1e-12)
    np.testing.assert_allclose(ref.value(ref.knot_times), expected_points, atol=1e-12)
    assert ref.segment_count == 2 * len(STEPS) + 2
    assert ref.degree == (1 if interpolation == 'linear' else 3)
    assert ref.coefs.shape == (ref.segment_count, ref.degree + 1, 2)
    assert ref.interpolation == interpolation
    np.testing.assert_allclose(ref.value(t0), mid0, atol=1e-12)
    np.testing.assert_allclose(ref.zmp_final, final_mid, atol=1e-12)
    np.testing.assert_allclose(ref.value([ref.t_final, ref.t_final + 5.0]),
                               [final_mid, final_mid], atol=1e-12)
    np.testing.assert_allclose(ref.value(ref.t_final + 5.0, 1), [0.0, 0.0])
    np.testing.assert_allclose(ref.value(t0 - 3.0), mid0, atol=1e-12)
    np.testing.assert_allclose(ref.value(t0 - 3.0, 2), [0.0, 0.0])
    assert math.isclose(ref.t_final, expected_times[-1])


def test_linear_holds_on_stance_foot_in_single_support():
    ref = build('linear')
    for phase in ref.schedule.phases:
        if not phase.is_double_support:
            t = np.linspace(phase.start, phase.end, 7)
            np.testing.assert_allclose(ref.value(t), np.tile(phase.support_feet[0].position,
                                                             (7, 1)), atol=1e-12)
            np.testing.assert_allclose(ref.value(t[:-1], 1), 0.0, atol=1e-12)


@pytest.mark.parametrize('interpolation', INTERPOLATIONS)
def test_coefs_follow_eq5_and_value_is_vectorized(interpolation):
    ref = build(interpolation)
    t = np.linspace(ref.t_start, ref.t_final, 301)[:-1]
    direct = np.array([polynomial(ref, ti) for ti in t])
    np.testing.assert_allclose(ref.value(t), direct, atol=1e-12)
    grid = t.reshape(3, 100)
    assert ref.value(grid).shape == (3, 100, 2)
    assert ref.value(float(t[5])).shape == (2,)
    # derivatives against finite differences
    h = 1e-6
    inner = t[(t > ref.t_start + h) & (t < ref.t_final - h)]
    inner = inner[np.min(np.abs(inner[:, None] - ref.breaks[None, :]), axis=1) > 2 * h]
    for d in (1, 2):
        numeric = (ref.value(inner + h, d - 1) - ref.value(inner - h, d - 1)) / (2 * h)
        np.testing.assert_allclose(ref.value(inner, d), numeric, atol=1e-4)
    assert np.all(ref.value(t, 4) == 0.0)


@pytest.mark.parametrize('interpolation,smooth', [
    ('linear', 0), ('cubic', 1), ('cubic_clamped', 2)])
def test_continuity_at_breaks(interpolation, smooth):
    ref = build(interpolation)
    jumps = []
    for j in range(ref.segment_count - 1):
        dt = ref.breaks[j + 1] - ref.breaks[j]
        for d in range(smooth + 2):
            left = sum(ref.coefs[j, i] * math.perm(i, d) * dt ** (i - d)
                       for i in range(d, ref.degree + 1))
            right = ref.coefs[j + 1, d] * math.factorial(d) if d <= ref.degree else 0.0
            if d <= smooth:
                np.testing.assert_allclose(left, right, atol=1e-9, err_msg=f'break {j} d{d}')
            else:
                jumps.append(np.max(np.abs(left - right)))
    # and not one derivative more: linear kinks, the cubics jump in acceleration / jerk
    assert max(jumps) > 0.1


def drake_pp(ref, method):
    """Drake's PiecewisePolynomial through the knots of ref, by its own construction."""
    trajectories = pytest.importorskip('pydrake.trajectories')
    pp = trajectories.PiecewisePolynomial
    points = ref.knot_points.T
    if method == 'CubicShapePreserving':
        return pp.CubicShapePreserving(ref.knot_times, points, zero_end_point_derivatives=True)
    return pp.CubicWithContinuousSecondDerivatives(ref.knot_times, points, np.zeros((2, 1)),
                                                   np.zeros((2, 1)))


def drake_values(pp, t, derivative=0):
    """Evaluate a Drake trajectory at times t: (m, 2)."""
    traj = pp if derivative == 0 else pp.derivative(derivative)
    return np.array([traj.value(ti).ravel() for ti in t])


@pytest.mark.parametrize('interpolation, method, other', [
    ('cubic', 'CubicShapePreserving', 'CubicWithContinuousSecondDerivatives'),
    ('cubic_clamped', 'CubicWithContinuousSecondDerivatives', 'CubicShapePreserving')])
def test_cubics_equal_drakes_constructions(interpolation, method, other):
    ref = build(interpolation, touchdown_times=[None, 6.1, None, None])
    t = np.r_[np.linspace(ref.t_start, ref.t_final, 1201)[:-1], ref.breaks[1:-1] - 1e-9]
    for d in (0, 1, 2):
        np.testing.assert_allclose(ref.value(t, d), drake_values(drake_pp(ref, method), t, d),
                                   atol=1e-9, err_msg=f'derivative {d}')
    # the comparison can fail: the other construction differs by centimetres
    assert np.max(np.abs(ref.value(t) - drake_values(drake_pp(ref, other), t))) > 0.01


def test_cubic_passes_the_knots_and_moves_monotonically_between_them():
    ref = build('cubic')
    np.testing.assert_allclose(ref.value(ref.knot_times), ref.knot_points, atol=1e-12)
    np.testing.assert_allclose(ref.value(ref.knot_times[:-1], 1), 0.0, atol=1e-12)
    for j in range(ref.segment_count):
        a, b = ref.knot_points[j], ref.knot_points[j + 1]
        t = np.linspace(ref.breaks[j], ref.breaks[j + 1], 101)
        y = ref.value(t)
        chord = b - a
        if np.linalg.norm(chord) < 1e-12:
            np.testing.assert_allclose(y, np.tile(a, (101, 1)), atol=1e-12)   # a hold
            continue
        s = (y - a) @ chord / (chord @ chord)
        off_line = np.abs((y - a) @ np.array([-chord[1], chord[0]])) / np.linalg.norm(chord)
        assert np.all(off_line < 1e-12)              # on the line through the two knots
        assert np.all(np.diff(s) >= -1e-12)          # moving one way only
        assert s[0] == pytest.approx(0.0, abs=1e-12) and s[-1] == pytest.approx(1.0)
    # a cubic that overshoots (the clamped spline) breaks the same property
    clamped = build('cubic_clamped')
    s_all = []
    for j in range(clamped.segment_count):
        a, b = clamped.knot_points[j], clamped.knot_points[j + 1]
        y = clamped.value(np.linspace(clamped.breaks[j], clamped.breaks[j + 1], 101))
        s_all.append(np.max(np.linalg.norm(y - a, axis=1)) - np.linalg.norm(b - a))
    assert max(s_all) > 0.005


def test_schedule_phases_consistent_with_timing():
    ref = build('linear')
    schedule = ref.schedule
    phases = schedule.phases
    assert len(phases) == 2 * len(STEPS) + 1
    assert phases[0].start == ref.t_start and phases[-1].end == ref.t_final
    for a, b in zip(phases[:-1], phases[1:]):
        assert a.end == b.start
        assert a.is_double_support != b.is_double_support
    singles = [p for p in phases if not p.is_double_support]
    assert [p.step_index for p in singles] == list(range(len(STEPS)))
    feet = {'left': LEFT, 'right': RIGHT}
    for i, (phase, step) in enumerate(zip(singles, STEPS)):
        assert math.isclose(phase.duration, TIMING.single_support)
        assert phase.swing_side == step.side
        assert phase.swing_target == step
        assert phase.swing_start == feet[step.side]
        stance_side = 'right' if step.side == 'left' else 'left'
        assert phase.support == (stance_side,)
        assert phase.support_feet == (feet[stance_side],)
        assert schedule.liftoff_times[i] == phase.start
        assert schedule.touchdown_times[i] == phase.end
        feet[step.side] = step
    doubles = [p for p in phases if p.is_double_support]
    assert math.isclose(doubles[0].duration, TIMING.initial_shift)
    assert doubles[0].step_index is None and doubles[0].support_feet == (LEFT, RIGHT)
    for p in doubles[1:-1]:
        assert math.isclose(p.duration, TIMING.double_support)
    assert math.isclose(doubles[-1].duration, TIMING.double_support + TIMING.final_settle)
    assert doubles[-1].support == ('left', 'right')
    assert doubles[-1].support_feet == (STEPS[2], STEPS[3])
    assert (schedule.final_left, schedule.final_right) == (STEPS[2], STEPS[3])
    np.testing.assert_allclose(np.diff(schedule.touchdown_times),
                               TIMING.single_support + TIMING.double_support)
    assert schedule.phase_at(singles[1].start + 0.1) is singles[1]
    assert schedule.phase_at(singles[1].start) is singles[1]
    assert schedule.phase_at(-100.0) is phases[0]
    assert schedule.phase_at(1e6) is phases[-1]
    times = np.array([p.start + 0.5 * p.duration for p in phases])
    np.testing.assert_array_equal(schedule.phase_indices(times), np.arange(len(phases)))


def test_per_step_touchdown_times_absorbed_by_single_support():
    default = build('linear')
    requested = [None, float(default.schedule.touchdown_times[1] + 0.5), None, None]
    ref = build('linear', touchdown_times=requested)
    td, lo = ref.schedule.touchdown_times, ref.schedule.liftoff_times
    assert td[0] == default.schedule.touchdown_times[0]
    assert td[1] == requested[1]
    assert math.isclose(td[1] - lo[1], TIMING.single_support + 0.5)
    assert math.isclose(lo[2], td[1] + TIMING.double_support)
    assert math.isclose(td[2] - lo[2], TIMING.single_support)
    assert math.isclose(ref.t_final, default.t_final + 0.5)
    # shorter single support also allowed as long as some remains
    shorter = build('linear', touchdown_times=[None, float(lo[1] + 0.05), None, None])
    assert math.isclose(shorter.schedule.touchdown_times[1] - lo[1], 0.05)


@pytest.mark.parametrize('interpolation', INTERPOLATIONS)
@pytest.mark.parametrize('offset', [0.37, 0.0, 1e-12, -1e-12])
def test_truncated_equals_original_after_t_start(interpolation, offset):
    ref = build(interpolation)
    t_start = float(ref.breaks[5]) + offset
    cut = ref.truncated(t_start)
    assert cut.breaks[0] == t_start
    assert np.all(np.diff(cut.breaks) > 0.0)
    assert cut.t_final == ref.t_final
    assert cut.interpolation == interpolation
    assert cut.coefs.shape[1:] == ref.coefs.shape[1:]
    t = np.linspace(t_start, ref.t_final + 1.0, 500)
    for d in range(3):
        # a remainder under 1e-9 s is merged into the next segment: derivatives of
        # the C0 linear reference may differ within that remainder only
        tt = t if d == 0 else t[1:]
        np.testing.assert_allclose(cut.value(tt, d), ref.value(tt, d), atol=1e-8)
    t_inner = t[t < ref.t_final]
    direct = np.array([polynomial(cut, ti) for ti in t_inner])
    np.testing.assert_allclose(direct, ref.value(t_inner), atol=1e-8)
    np.testing.assert_allclose(cut.zmp_final, ref.zmp_final, atol=1e-12)
    assert cut.knot_times[0] == t_start
    phase = cut.schedule.phase_at(t_start)
    assert phase.start == t_start
    assert phase.support == ref.schedule.phase_at(t_start).support
    assert cut.schedule.t_final == ref.t_final


def test_truncated_before_start_and_after_end():
    ref = build('cubic')
    early = ref.truncated(ref.t_start - 0.5)
    assert early.breaks[0] == ref.t_start - 0.5
    np.testing.assert_allclose(early.value([ref.t_start - 0.5, ref.t_start - 0.1]),
                               [ref.value(ref.t_start)] * 2)
    t = np.linspace(ref.t_start, ref.t_final, 200)
    np.testing.assert_allclose(early.value(t), ref.value(t), atol=1e-12)
    with pytest.raises(ValueError, match='end of the reference'):
        ref.truncated(ref.t_final)
    with pytest.raises(ValueError, match='t_start'):
        ref.truncated(float('nan'))


def test_clamped_overshoot_detected_and_linear_and_cubic_not():
    linear = build('linear', timing=StepTiming())
    cubic = build('cubic', timing=StepTiming())
    clamped = build('cubic_clamped', timing=StepTiming())
    assert support_polygon_violations(linear) == []
    assert support_polygon_violations(cubic) == []
    violations = support_polygon_violations(clamped)
    assert violations
    for v in violations:
        assert clamped.t_start <= v.t_start <= v.t_end < clamped.t_final
        assert v.max_distance > 1e-6
        # the overshoot is in single support
        assert not clamped.schedule.phase_at(0.5 * (v.t_start + v.t_end)).is_double_support
    worst = max(v.max_distance for v in violations)
    assert 0.005 < worst < 0.2
    # larger soles cover part of the overshoot
    big = support_polygon_violations(clamped, sole=SoleGeometry(0.5, 0.5))
    assert max((v.max_distance for v in big), default=0.0) < worst


def test_violation_distance_is_exact_for_a_known_polygon():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    points = np.array([[0.5, 0.5], [1.5, 0.5], [2.0, 2.0], [0.5, -0.25], [1.0, 1.0]])
    np.testing.assert_allclose(distance_outside_polygon(points, square),
                               [0.0, 0.5, math.sqrt(2.0), 0.25, 0.0])
    corners = Footstep('left', 1.0, 2.0, math.pi / 2).corners(SoleGeometry(0.4, 0.2))
    np.testing.assert_allclose(np.sort(corners[:, 0]), [0.9, 0.9, 1.1, 1.1])
    np.testing.assert_allclose(np.sort(corners[:, 1]), [1.8, 1.8, 2.2, 2.2])


def test_violation_reported_for_a_step_off_the_support():
    # a tiny sole: the clamped overshoot then exceeds it in every single support
    ref = build('cubic_clamped')
    violations = support_polygon_violations(ref, sole=SoleGeometry(0.01, 0.01),
                                            sample_period=0.01)
    assert len(violations) >= len(STEPS)
    with pytest.raises(ValueError, match='sample_period'):
        support_polygon_violations(ref, sample_period=0.0)


def test_empty_step_list_stands_still():
    for interpolation in INTERPOLATIONS:
        ref = build_zmp_reference(LEFT, RIGHT, [], TIMING, t0=1.0,
                                  interpolation=interpolation)
        assert ref.segment_count == 1
        np.testing.assert_allclose(ref.breaks, [1.0, 1.0 + TIMING.final_settle])
        np.testing.assert_allclose(ref.value(np.linspace(0.0, 5.0, 11)), 0.0, atol=1e-15)
        assert len(ref.schedule.phases) == 1
        assert ref.schedule.phases[0].support == ('left', 'right')
        assert ref.schedule.touchdown_times.shape == (0,)
        assert support_polygon_violations(ref) == []


def test_same_foot_twice_keeps_zmp_on_the_stance_foot():
    steps = [Footstep('left', 0.1, 0.13), Footstep('left', 0.2, 0.13),
             Footstep('right', 0.2, -0.13)]
    ref = build_zmp_reference(LEFT, RIGHT, steps, TIMING)
    singles = [p for p in ref.schedule.phases if not p.is_double_support]
    assert [p.support for p in singles] == [('right',), ('right',), ('left',)]
    np.testing.assert_allclose(ref.value(singles[1].start + 0.1), RIGHT.position)
    assert singles[1].swing_start == steps[0]
    assert support_polygon_violations(ref) == []


def test_validation_errors():
    with pytest.raises(ValueError, match='finite'):
        Footstep('left', float('nan'), 0.0)
    with pytest.raises(ValueError, match='finite'):
        Footstep('left', 0.0, 0.0, float('inf'))
    with pytest.raises(ValueError, match='number'):
        Footstep('left', 'a', 0.0)
    with pytest.raises(ValueError, match='side'):
        Footstep('middle', 0.0, 0.0)
    for name in ('single_support', 'double_support', 'initial_shift', 'final_settle'):
        with pytest.raises(ValueError, match=name):
            StepTiming(**{name: 0.0})
        with pytest.raises(ValueError, match=name):
            StepTiming(**{name: float('nan')})
    with pytest.raises(ValueError, match='sole length'):
        SoleGeometry(length=-1.0)
    with pytest.raises(ValueError, match='interpolation'):
        build('quintic')
    with pytest.raises(ValueError, match='no single support'):
        build(touchdown_times=[None, 2.0 + 0.9 + 0.7 + 0.3, None, None])
    with pytest.raises(ValueError, match='touchdown time of step 0'):
        build(touchdown_times=[float('nan'), None, None, None])
    with pytest.raises(ValueError, match='entries'):
        build(touchdown_times=[None])
    with pytest.raises(ValueError, match='touchdown_times must be a sequence'):
        build(touchdown_times=3.0)
    with pytest.raises(ValueError, match='steps must be a sequence'):
        build_zmp_reference(LEFT, RIGHT, 5)
    with pytest.raises(ValueError, match='initial left'):
        build_zmp_reference(RIGHT, RIGHT, STEPS)
    with pytest.raises(ValueError, match='initial right'):
        build_zmp_reference(LEFT, (0.0, 0.0), STEPS)
    with pytest.raises(ValueError, match='step 1'):
        build_zmp_reference(LEFT, RIGHT, [STEPS[0], (0.5, 0.1)])
    with pytest.raises(ValueError, match='t0'):
        build(t0=float('inf'))
    with pytest.raises(ValueError, match='timing'):
        build(timing={'single_support': 1.0})
    ref = build()
    with pytest.raises(ValueError, match='derivative'):
        ref.value(1.0, -1)
    with pytest.raises(ValueError, match='derivative'):
        ref.value(1.0, 1.5)
    with pytest.raises(ValueError, match='finite'):
        ref.value([1.0, float('nan')])


def straightforward_reference(left, right, steps, timing, t0, interpolation, touchdowns):
    """Build knots, schedule and coefficients step by step, as the module doc says."""
    feet = {'left': left, 'right': right}
    times, points, phases = [t0], [0.5 * (left.position + right.position)], []
    if not steps:
        times.append(t0 + timing.final_settle)
        points.append(points[0])
        phases.append((t0, times[-1], ('left', 'right'), (left, right), None, None, None))
    else:
        liftoff = t0 + timing.initial_shift
        stance = feet['right' if steps[0].side == 'left' else 'left']
        times.append(liftoff)
        points.append(stance.position)
        phases.append((t0, liftoff, ('left', 'right'), (left, right), None, None, None))
        for i, step in enumerate(steps):
            touchdown = liftoff + timing.single_support if touchdowns[i] is None \
                else touchdowns[i]
            stance_side = 'right' if step.side == 'left' else 'left'
            phases.append((liftoff, touchdown, (stance_side,), (feet[stance_side],), i,
                           feet[step.side], step))
            times.append(touchdown)
            points.append(feet[stance_side].position)
            feet[step.side] = step
            liftoff = touchdown + timing.double_support
            times.append(liftoff)
            end = liftoff
            if i + 1 < len(steps):
                points.append(feet['right' if steps[i + 1].side == 'left' else 'left'].position)
            else:
                points.append(0.5 * (feet['left'].position + feet['right'].position))
                end = liftoff + timing.final_settle
                times.append(end)
                points.append(points[-1])
            phases.append((touchdown, end, ('left', 'right'), (feet['left'], feet['right']), i,
                           None, None))
    times, points = np.array(times), np.array(points)
    coefs = []
    for j in range(len(times) - 1):
        h, a, b = times[j + 1] - times[j], points[j], points[j + 1]
        if interpolation == 'linear':
            coefs.append([a, (b - a) / h])
        elif interpolation == 'cubic':   # Hermite basis 3 s^2 - 2 s^3, zero end slopes
            coefs.append([a, 0.0 * a, 3.0 * (b - a) / h ** 2, -2.0 * (b - a) / h ** 3])
    if interpolation == 'cubic_clamped':
        from scipy.interpolate import CubicSpline
        spline = CubicSpline(times, points, bc_type='clamped', axis=0)
        coefs = np.transpose(spline.c[::-1], (1, 0, 2))
    return times, points, np.array(coefs, dtype=float), phases


def random_plan(rng, count):
    """Random feet, steps (sides may repeat), yaws and some explicit touchdown times."""
    left = Footstep('left', *rng.uniform(-1, 1, 2), rng.uniform(-3, 3))
    right = Footstep('right', *rng.uniform(-1, 1, 2), rng.uniform(-3, 3))
    steps = [Footstep(str(rng.choice(['left', 'right'])), *rng.uniform(-2, 2, 2),
                      rng.uniform(-3, 3)) for _ in range(count)]
    timing = StepTiming(*rng.uniform(0.1, 1.5, 4))
    t0 = float(rng.uniform(-50.0, 50.0))
    touchdowns = [None] * count
    elapsed = t0 + timing.initial_shift
    for i in range(count):
        if rng.random() < 0.3:
            touchdowns[i] = elapsed + float(rng.uniform(0.05, 2.0))
        elapsed = (touchdowns[i] or elapsed + timing.single_support) + timing.double_support
    return left, right, steps, timing, t0, touchdowns


@pytest.mark.parametrize('interpolation', INTERPOLATIONS)
@pytest.mark.parametrize('seed', range(6))
def test_vectorized_build_equals_the_straightforward_construction(interpolation, seed):
    rng = np.random.default_rng(seed)
    left, right, steps, timing, t0, touchdowns = random_plan(rng, [0, 1, 2, 7, 16, 40][seed])
    ref = build_zmp_reference(left, right, steps, timing, t0, interpolation, touchdowns)
    times, points, coefs, phases = straightforward_reference(left, right, steps, timing, t0,
                                                             interpolation, touchdowns)
    np.testing.assert_array_equal(ref.breaks, times)      # bit for bit
    np.testing.assert_array_equal(ref.knot_points, points)

    def same_coefs(a, b):
        if interpolation == 'cubic':   # h**3: numpy's and Python's pow may round differently
            np.testing.assert_allclose(a, b, rtol=1e-15, atol=0.0)
        else:
            np.testing.assert_array_equal(a, b)
    same_coefs(ref.coefs, coefs)
    got = [(p.start, p.end, p.support, p.support_feet, p.step_index, p.swing_start,
            p.swing_target) for p in ref.schedule.phases]
    assert got == phases
    # truncated: the segment at the cut re-expanded about it, the others unchanged
    for fraction in rng.uniform(0.0, 1.0, 5):
        t_cut = float(ref.t_start + fraction * (ref.t_final - ref.t_start))
        cut = ref.truncated(t_cut)
        j = int(np.searchsorted(times, t_cut, side='right') - 1)
        if times[j + 1] - t_cut < 1e-9:
            continue    # merged into the next segment (test_truncated_equals_original...)
        delta = t_cut - times[j]
        shifted = [sum(coefs[j, i] * math.comb(i, m) * delta ** (i - m)
                       for i in range(m, coefs.shape[1])) for m in range(coefs.shape[1])]
        np.testing.assert_array_equal(cut.breaks, np.r_[t_cut, times[j + 1:]])
        np.testing.assert_allclose(cut.coefs[0], shifted, rtol=1e-13, atol=1e-13)
        same_coefs(cut.coefs[1:], coefs[j + 1:])
        assert [(p.start, p.end, p.support, p.support_feet) for p in cut.schedule.phases] == \
            [(max(p[0], t_cut), p[1], p[2], p[3]) for p in phases if p[1] > t_cut]


@pytest.mark.parametrize('interpolation', INTERPOLATIONS)
def test_reference_is_the_sum_of_its_placement_coefs(interpolation):
    """Any placements' reference = sum of xy times placement_coefs (linear in the knots)."""
    ref = build(interpolation)
    feet = [LEFT, RIGHT] + STEPS
    total = sum(foot.x * placement_coefs(ref, f)[0] + foot.y * placement_coefs(ref, f)[1]
                for f, foot in enumerate(feet))
    np.testing.assert_allclose(total, ref.coefs, atol=1e-12)
    # a moved foot changes the reference by its coefficients times the move
    moved = list(STEPS)
    moved[1] = Footstep('right', 0.53, -0.16, 0.1)
    other = build_zmp_reference(LEFT, RIGHT, moved, timing=TIMING, t0=2.0,
                                interpolation=interpolation)
    unit = placement_coefs(ref, 3)
    np.testing.assert_allclose(other.coefs - ref.coefs, 0.03 * unit[0] - 0.03 * unit[1],
                               atol=1e-12)
    with pytest.raises(ValueError, match='uncut'):
        placement_coefs(ref.truncated(3.0), 0)


@pytest.mark.parametrize('left, right', [
    (Footstep('right', 0.0, 0.13), Footstep('right', 0.0, -0.13)),   # two right feet
    ((0.0, 0.13), Footstep('right', 0.0, -0.13)),                    # not a Footstep
    (Footstep('left', 0.0, 0.13), None),
])
def test_the_reference_and_the_plan_refuse_wrong_initial_feet(left, right):
    message = r'initial (left|right) foot must be a (left|right) Footstep, got '
    with pytest.raises(ValueError, match=message):
        build_zmp_reference(left, right, [])
    with pytest.raises(ValueError, match=message):
        FootstepPlan(left, right, [])


@pytest.mark.parametrize('timing', [None, 0.8, {'single_support': 0.8}])
def test_every_consumer_of_a_timing_refuses_anything_but_a_step_timing(timing):
    left, right = Footstep('left', 0.0, 0.13), Footstep('right', 0.0, -0.13)
    calls = [lambda: build_zmp_reference(left, right, [], timing=timing),
             lambda: FootstepPlan(left, right, [], timing),
             lambda: generate_plan(1.0, timing=timing)]
    for call in calls:
        with pytest.raises(ValueError, match='timing must be a StepTiming, got '):
            call()
