"""
Sole overlap and support polygon distance against brute-force references.

The references here share no code with zmp_lqr_ros.sole_geometry: the sole
overlap against the area of the intersection (Sutherland-Hodgman clipping),
the support polygon check against dense sampling with scipy's ConvexHull.
"""

import math

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from zmp_lqr_ros.contact_schedule import Footstep, SoleGeometry, StepTiming
from zmp_lqr_ros.footsteps import build_zmp_reference
from zmp_lqr_ros.sole_geometry import sole_corners, sole_overlap_depth
from zmp_lqr_ros.support_violations import support_polygon_violations
from zmp_lqr_ros.zmp_reference import ZmpReference

SOLE = SoleGeometry()


def clip_area(subject: np.ndarray, clip: np.ndarray) -> float:
    """Area of the intersection of two CCW convex polygons (Sutherland-Hodgman)."""
    output = list(subject)
    for a, b in zip(clip, np.roll(clip, -1, axis=0)):
        def inside(p):
            return (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]) >= 0.0
        points, output = output, []
        for p, q in zip(points, points[1:] + points[:1]):
            if inside(q):
                if not inside(p):
                    output.append(intersection(p, q, a, b))
                output.append(q)
            elif inside(p):
                output.append(intersection(p, q, a, b))
        if not output:
            return 0.0
    x, y = np.array(output).T
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def intersection(p, q, a, b):
    """Point where segment p-q crosses the line a-b."""
    d1, d2 = q - p, b - a
    t = ((a[0] - p[0]) * d2[1] - (a[1] - p[1]) * d2[0]) / (d1[0] * d2[1] - d1[1] * d2[0])
    return p + t * d1


def test_sole_corners_rotate_counter_clockwise_about_the_sole_centre():
    # a quarter turn: the front-left corner (+l/2, +w/2) goes to (-w/2, +l/2)
    corners = sole_corners([1.0, 2.0, math.pi / 2], length=0.2, width=0.1)
    assert corners[0] == pytest.approx([1.0 - 0.05, 2.0 + 0.1])
    # counter-clockwise: positive signed area (shoelace), equal to length * width
    x, y = corners[:, 0], corners[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert area == pytest.approx(0.2 * 0.1)


def test_sole_overlap_is_exact_against_the_intersection_area():
    rng = np.random.default_rng(3)
    decided = {True: 0, False: 0}
    for _ in range(3000):
        a = Footstep('left', 0.0, 0.0, rng.uniform(-math.pi, math.pi))
        b = Footstep('right', *rng.uniform(-0.3, 0.3, 2), rng.uniform(-math.pi, math.pi))
        depth = float(sole_overlap_depth(a.pose, b.pose, SOLE.length, SOLE.width))
        area = clip_area(a.corners(SOLE), b.corners(SOLE))
        if abs(depth) < 1e-6:
            continue   # touching within rounding: both answers are right
        assert (depth > 0.0) == (area > 1e-12), (a, b, depth, area)
        decided[depth > 0.0] += 1
    assert min(decided.values()) > 300       # plenty of both cases
    # rotated soles whose bounding boxes overlap although the soles do not: an
    # axis-aligned test would call this an overlap
    a = Footstep('left', 0.0, 0.0, math.pi / 4)
    b = Footstep('right', 0.16, -0.16, math.pi / 4)
    assert clip_area(a.corners(SOLE), b.corners(SOLE)) == 0.0
    assert sole_overlap_depth(a.pose, b.pose, SOLE.length, SOLE.width) < 0.0
    box_a, box_b = a.corners(SOLE), b.corners(SOLE)
    assert box_a[:, 0].max() > box_b[:, 0].min() and box_a[:, 1].min() < box_b[:, 1].max()


def brute_force_distance(reference: ZmpReference, times: np.ndarray) -> np.ndarray:
    """Distance of the reference outside scipy's hull of the support soles at each time."""
    zmp = reference.value(times)
    distance = np.zeros(times.size)
    for index, phase in enumerate(reference.schedule.phases):
        mask = reference.schedule.phase_indices(times) == index
        if not np.any(mask):
            continue
        corners = np.concatenate([foot.corners(SOLE) for foot in phase.support_feet])
        hull = ConvexHull(corners)
        points = zmp[mask]
        outside = np.max(points @ hull.equations[:, :2].T + hull.equations[:, 2], axis=1) > 0
        best = np.full(points.shape[0], np.inf)
        for i, j in hull.simplices:
            a, b = corners[i], corners[j]
            t = np.clip((points - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
            best = np.minimum(best, np.linalg.norm(points - a - t[:, None] * (b - a), axis=1))
        distance[mask] = np.where(outside, best, 0.0)
    return distance


def random_reference(rng, count: int, interpolation: str, noise: float) -> ZmpReference:
    """Build a random walk's reference, its coefficients disturbed to leave the soles."""
    left, right = Footstep('left', 0.0, 0.15), Footstep('right', 0.0, -0.15)
    feet, steps = {'left': left, 'right': right}, []
    for i in range(count):
        side = 'left' if i % 2 == 0 else 'right'
        stance = feet['right' if side == 'left' else 'left']
        yaw = stance.yaw + rng.uniform(-0.4, 0.4)
        sign = 1.0 if side == 'left' else -1.0
        forward, across = rng.uniform(-0.2, 0.3), sign * rng.uniform(0.2, 0.35)
        steps.append(Footstep(side, stance.x + math.cos(yaw) * forward - math.sin(yaw) * across,
                              stance.y + math.sin(yaw) * forward + math.cos(yaw) * across, yaw))
        feet[side] = steps[-1]
    ref = build_zmp_reference(left, right, steps, StepTiming(*rng.uniform(0.3, 1.0, 4)),
                              t0=rng.uniform(-5, 5), interpolation=interpolation)
    coefs = ref.coefs + noise * rng.standard_normal(ref.coefs.shape)
    return ZmpReference(ref.breaks, coefs, ref.knot_times, ref.knot_points,
                        interpolation, ref.schedule)


@pytest.mark.parametrize('seed, interpolation, noise', [
    (0, 'linear', 0.05), (1, 'cubic', 0.05), (6, 'cubic_clamped', 0.0),
    (3, 'cubic_clamped', 0.1), (4, 'cubic', 0.0), (5, 'linear', 0.0)])
def test_support_check_is_exact_against_dense_sampling(seed, interpolation, noise):
    rng = np.random.default_rng(seed)
    ref = random_reference(rng, 8, interpolation, noise)
    dt = 2e-4
    times = np.arange(ref.t_start, ref.t_final, dt)
    dense = brute_force_distance(ref, times)
    speed = float(np.max(np.linalg.norm(ref.value(times, 1), axis=1)))
    slack = speed * dt + 1e-9    # how far a sample can miss the maximum between samples
    tolerance = 1e-6
    # the run ends are resolved to sample_period: as fine as the dense samples here
    violations = support_polygon_violations(ref, sole=SOLE, sample_period=dt,
                                            tolerance=tolerance)
    reported = np.zeros(times.size, dtype=bool)
    for v in violations:
        inside_run = (times >= v.t_start - dt) & (times <= v.t_end + dt)
        reported |= inside_run
        # exact maximum: never below what the samples see, and above them by no more
        # than the samples can miss
        assert v.max_distance >= np.max(dense[inside_run]) - 1e-9
        assert v.max_distance <= np.max(dense[inside_run]) + slack
    # every sample outside lies in a reported run; no run without samples outside
    assert not np.any((dense > tolerance + slack) & ~reported)
    for v in violations:
        if v.max_distance > tolerance + slack:
            assert np.any(dense[(times >= v.t_start - dt) & (times <= v.t_end + dt)]
                          > tolerance)
    if interpolation == 'cubic_clamped' and noise == 0.0:
        # the maximum lies between breaks: a check of the ends of the segments only
        # would be caught by the max_distance assertion above
        assert np.max(dense) > np.max(brute_force_distance(ref, ref.breaks[:-1])) + 1e-3
    if noise == 0.0 and interpolation != 'cubic_clamped':
        assert violations == [] and np.max(dense) == 0.0
    if noise > 0.0:
        assert violations      # the disturbed references do leave the soles


def test_a_zmp_outside_the_sole_is_caught_with_its_exact_distance():
    steps = [Footstep('left', 0.25, 0.13), Footstep('right', 0.5, -0.13),
             Footstep('left', 0.5, 0.13)]
    ref = build_zmp_reference(Footstep('left', 0.0, 0.13), Footstep('right', 0.0, -0.13),
                              steps, StepTiming(), interpolation='cubic')
    assert support_polygon_violations(ref) == []
    # deliberately wrong: in the second single support (stance: left foot at y = 0.13)
    # the ZMP bulges 0.3 m to the left in the middle: 4 s (1 - s) 0.3
    phase = [p for p in ref.schedule.phases if not p.is_double_support][1]
    j = int(np.searchsorted(ref.breaks, phase.start))
    h = ref.breaks[j + 1] - ref.breaks[j]
    coefs = ref.coefs.copy()
    coefs[j, 1, 1] += 4 * 0.3 / h
    coefs[j, 2, 1] -= 4 * 0.3 / h ** 2
    wrong = ZmpReference(ref.breaks, coefs, ref.knot_times, ref.knot_points, 'cubic',
                         ref.schedule)
    (violation,) = support_polygon_violations(wrong)
    assert violation.max_distance == pytest.approx(0.3 - 0.5 * SOLE.width, abs=1e-9)
    assert phase.start < violation.t_start < violation.t_end < phase.end
    # outside where 1.2 s (1 - s) > half the sole width
    s = np.roots([-1.2, 1.2, -0.5 * SOLE.width])
    np.testing.assert_allclose([violation.t_start, violation.t_end],
                               np.sort(phase.start + s * h), atol=0.005)
