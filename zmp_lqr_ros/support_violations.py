"""
Where a ZMP reference leaves the support polygon of its contact schedule.

The support polygon at time t is the convex hull of the soles in support
(``ZmpReference.schedule``); ``support_polygon_violations`` finds the
intervals where the reference is outside it, with the exact largest distance
(the ``cubic_clamped`` overshoot; ``linear`` and ``cubic`` have none). The
sole geometry itself (rectangles, hulls, exact distances over a polynomial
piece) is ``sole_geometry``'s.
"""

from typing import List, NamedTuple

import numpy as np

from zmp_lqr_ros.contact_schedule import SoleGeometry
from zmp_lqr_ros.polynomials import segment_values, taylor_shift
from zmp_lqr_ros.sole_geometry import distance_to_hull, max_distance_outside, SupportPolygons
from zmp_lqr_ros.validation import finite_float
from zmp_lqr_ros.zmp_reference import ZmpReference

__all__ = ['SupportViolation', 'distance_outside_polygon', 'support_polygon_violations']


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
        piece_coefs = taylor_shift(coefs[segment], low - breaks[segment])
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
