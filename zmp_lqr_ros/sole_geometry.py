"""
Sole rectangles in the ground plane: corners, overlap, support polygons, distances.

Pure numpy on arrays of poses (x, y, yaw) of sole centres, vectorized over
any number of feet, so that a whole plan is checked in one pass:

- :func:`sole_corners`: the four corners of each sole rectangle.
- :func:`sole_overlap_depth`: how far two sole rectangles interpenetrate
  (separating axis theorem: two convex polygons are disjoint if and only if
  their projections on one of their edge normals are; for rectangles these
  are the two axes of each), > 0 exactly when their interiors intersect.
- :class:`SupportPolygons`, :func:`hull_edges`, :func:`distance_to_hull`:
  the support polygon (one sole, or the convex hull of both) and the exact
  distance of points outside it.
- :func:`max_distance_outside`: the exact maximum, over each polynomial
  segment of a ZMP reference, of its distance outside a support polygon
  (branch and bound on the Bezier control points, see its docstring).
"""

import functools
import math
from typing import Callable, Tuple

import numpy as np

# Relative tolerance of the orientation tests (cross products of corner
# differences, scaled by the polygon's size): rounding of collinear corners
HULL_RELATIVE_TOLERANCE = 1e-12
# Largest number of halvings of a segment in max_distance_outside (2**-60 of a
# segment is far below float resolution of time)
MAX_SUBDIVISIONS = 60


def sole_corners(poses: np.ndarray, length: float, width: float) -> np.ndarray:
    """Corners (..., 4, 2), counter-clockwise, of sole rectangles at poses (..., 3)."""
    poses = np.asarray(poses, dtype=float)
    half_l, half_w = 0.5 * length, 0.5 * width
    local = np.array([[half_l, half_w], [-half_l, half_w],
                      [-half_l, -half_w], [half_l, -half_w]])
    c, s = np.cos(poses[..., 2]), np.sin(poses[..., 2])
    x = c[..., None] * local[:, 0] - s[..., None] * local[:, 1] + poses[..., None, 0]
    y = s[..., None] * local[:, 0] + c[..., None] * local[:, 1] + poses[..., None, 1]
    return np.stack([x, y], axis=-1)


def sole_overlap_depth(poses_a: np.ndarray, poses_b: np.ndarray, length: float,
                       width: float) -> np.ndarray:
    """
    Penetration depth (...,) of sole rectangles at poses_a and poses_b (..., 3).

    The smallest overlap of their projections on the four candidate
    separating axes (each rectangle's length and width directions): > 0 if and
    only if the interiors intersect, <= 0 (minus the gap along the best
    separating axis) if they are disjoint or only touch.
    """
    a = np.asarray(poses_a, dtype=float)
    b = np.asarray(poses_b, dtype=float)
    half = np.array([0.5 * length, 0.5 * width])
    axes_a = _axes(a[..., 2])     # (..., 2 axes, 2)
    axes_b = _axes(b[..., 2])
    axes = np.concatenate([axes_a, axes_b], axis=-2)           # (..., 4, 2)
    centre = np.einsum('...kd,...d->...k', axes, b[..., :2] - a[..., :2])
    radius_a = np.abs(np.einsum('...kd,...jd->...kj', axes, axes_a)) @ half
    radius_b = np.abs(np.einsum('...kd,...jd->...kj', axes, axes_b)) @ half
    return np.min(radius_a + radius_b - np.abs(centre), axis=-1)


def _axes(yaw: np.ndarray) -> np.ndarray:
    """Length and width directions (..., 2, 2) of soles with yaw (...)."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.stack([np.stack([c, s], axis=-1), np.stack([-s, c], axis=-1)], axis=-2)


def hull_edges(corners: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Counter-clockwise hull edges of point sets corners (P, M, 2).

    Returns (start, end, valid), (P, M, 2), (P, M, 2), (P, M): from each
    corner that starts a hull edge (no corner to its right), the edge to the
    farthest such corner; a corner inside the hull has no valid edge. Every
    ordered pair is tested against every corner (M**3 per set: meant for the
    few sets that need it, see SupportPolygons).
    """
    rel = corners[:, None, :, :] - corners[:, :, None, :]     # rel[p, i, j] = c_j - c_i
    # cross[p, i, j, k] = (c_j - c_i) x (c_k - c_i)
    cross = (rel[:, :, :, None, 0] * rel[:, :, None, :, 1]
             - rel[:, :, :, None, 1] * rel[:, :, None, :, 0])
    length2 = np.sum(rel ** 2, axis=-1)                      # (P, i, j)
    tolerance = HULL_RELATIVE_TOLERANCE * np.max(length2, axis=(1, 2))[:, None, None]
    is_edge = (np.min(cross, axis=3) >= -tolerance) & (length2 > tolerance)
    end_index = np.argmax(np.where(is_edge, length2, -1.0), axis=2)   # (P, M)
    end = np.take_along_axis(corners, end_index[..., None], axis=1)
    return corners, end, np.any(is_edge, axis=2)


def distance_to_hull(points: np.ndarray, start: np.ndarray, end: np.ndarray,
                     valid: np.ndarray) -> np.ndarray:
    """
    Distance (P, m) of points (P, m, 2) outside convex polygons; 0 inside.

    The polygons are given by their CCW boundary edges (P, E, 2) (start,
    end, flagged ``valid``, as hull_edges returns them). Inside
    (on the left of every edge): 0; outside: the distance to the nearest
    edge, which for a convex polygon is the Euclidean distance to it.
    """
    edge = end - start                                        # (P, E, 2)
    length2 = np.sum(edge ** 2, axis=-1)                      # (P, E)
    real = valid & (length2 > 0.0)
    rel = points[:, :, None, :] - start[:, None, :, :]        # (P, m, E, 2)
    cross = edge[:, None, :, 0] * rel[..., 1] - edge[:, None, :, 1] * rel[..., 0]
    scale = np.sqrt(np.max(length2, axis=1))[:, None, None]
    right = (cross < -HULL_RELATIVE_TOLERANCE * scale * np.sqrt(length2)[:, None, :]) \
        & real[:, None, :]
    along = np.sum(rel * edge[:, None], axis=-1) / np.where(real, length2, 1.0)[:, None, :]
    along = np.clip(along, 0.0, 1.0)
    nearest = rel - along[..., None] * edge[:, None, :, :]
    distance = np.where(real[:, None, :], np.sum(nearest ** 2, axis=-1), np.inf)
    return np.where(np.any(right, axis=2), np.sqrt(np.min(distance, axis=2)), 0.0)


def rectangle_distance(points: np.ndarray, poses: np.ndarray, length: float,
                       width: float) -> np.ndarray:
    """Euclidean distance (Q, m) of points (Q, m, 2) outside sole rectangles at poses (Q, 3)."""
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    dx = points[..., 0] - poses[:, None, 0]
    dy = points[..., 1] - poses[:, None, 1]
    along = np.maximum(np.abs(c * dx + s * dy) - 0.5 * length, 0.0)
    across = np.maximum(np.abs(c * dy - s * dx) - 0.5 * width, 0.0)
    return np.sqrt(along ** 2 + across ** 2)


class SupportPolygons:
    """
    Support polygons of pieces of a plan: one sole, or the convex hull of two.

    ``poses`` (I, 2, 3) are the soles in support of each piece (single
    support: the second is ignored), ``double`` (I,) tells which have two.
    A point inside either sole is inside the hull (distance 0), so the hull
    is built only for points of double support outside both soles.
    """

    def __init__(self, poses: np.ndarray, double: np.ndarray, length: float, width: float):
        """Hold the poses (see the class docstring)."""
        self.poses = np.asarray(poses, dtype=float)
        self.double = np.asarray(double, dtype=bool)
        self.length, self.width = float(length), float(width)

    def distance(self, points: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """Distance (Q, m) of points (Q, m, 2) outside the polygons of pieces rows (Q,)."""
        poses = self.poses[rows]
        distance = rectangle_distance(points, poses[:, 0], self.length, self.width)
        double = self.double[rows]
        if np.any(double):
            second = rectangle_distance(points[double], poses[double, 1], self.length,
                                        self.width)
            distance[double] = np.minimum(distance[double], second)
            hull = double & np.any(distance > 0.0, axis=1)
            if np.any(hull):
                corners = sole_corners(poses[hull], self.length, self.width)
                edges = hull_edges(corners.reshape(-1, 8, 2))
                distance[hull] = distance_to_hull(points[hull], *edges)
        return distance


@functools.lru_cache(maxsize=8)
def bernstein_matrix(degree: int) -> np.ndarray:
    """M (k+1, k+1): Bezier control points b = M @ (a_m h^m) of sum_m a_m tau^m on [0, h]."""
    k = degree
    matrix = np.zeros((k + 1, k + 1))
    for i in range(k + 1):
        for m in range(i + 1):
            matrix[i, m] = math.comb(i, m) / math.comb(k, m)
    return matrix


def _split_half(control: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """De Casteljau at s = 1/2 of control points (Q, k+1, 2): left and right halves."""
    levels = [control]
    while levels[-1].shape[1] > 1:
        level = levels[-1]
        levels.append(0.5 * (level[:, :-1] + level[:, 1:]))
    left = np.stack([level[:, 0] for level in levels], axis=1)
    right = np.stack([level[:, -1] for level in levels[::-1]], axis=1)
    return left, right


def max_distance_outside(coefs: np.ndarray, durations: np.ndarray,
                         distance: Callable[[np.ndarray, np.ndarray], np.ndarray],
                         gap: float = 1e-9) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """
    Exact maximum over each segment of a polynomial's distance outside a convex set.

    ``coefs`` (I, k+1, 2): y(tau) = sum_m coefs[i, m] tau**m on [0, durations[i]];
    ``distance(points (Q, m, 2), segments (Q,))`` gives the distance of points
    outside the convex set of each segment (SupportPolygons.distance).
    Returns (maximum (I,), tau at the maximum (I,), distance at both ends (I, 2)).

    Why this is exact: the distance to a convex set is a convex function of
    the point, so over a Bezier piece (which lies in the convex hull of its
    control points) it is at most its largest value at the control points,
    and at least its value at the piece's two ends (points of the curve).
    Pieces whose upper bound exceeds the best value found by more than
    ``gap`` are halved (de Casteljau) until none is left: the result is a
    value attained by the curve and the true maximum exceeds it by at most
    ``gap`` (m). A segment that is a straight line or stays on one (linear,
    or a cubic Hermite with zero end slopes) needs no halving at all.
    """
    coefs = np.asarray(coefs, dtype=float)
    durations = np.asarray(durations, dtype=float)
    count, order = coefs.shape[0], coefs.shape[1]
    scaled = coefs * (durations[:, None] ** np.arange(order))[:, :, None]
    control = bernstein_matrix(order - 1) @ scaled              # (I, k+1, 2)
    segment = np.arange(count)
    d = distance(control, segment)                            # (I, k+1)
    ends = d[:, [0, -1]]
    best = np.max(ends, axis=1)
    best_s = np.where(d[:, -1] > d[:, 0], 1.0, 0.0)
    keep = np.max(d, axis=1) > best + gap
    s0, width = np.zeros(count), np.ones(count)
    for _ in range(MAX_SUBDIVISIONS):
        if not np.any(keep):
            break
        left, right = _split_half(control[keep])
        control = np.concatenate([left, right])
        half = 0.5 * width[keep]
        s0 = np.concatenate([s0[keep], s0[keep] + half])
        width = np.concatenate([half, half])
        segment = np.concatenate([segment[keep], segment[keep]])
        d = distance(control, segment)
        lower = np.maximum(d[:, 0], d[:, -1])
        at = np.where(d[:, -1] > d[:, 0], s0 + width, s0)
        # best value per segment: sort by value and keep the last of each segment
        by_value = np.lexsort((lower, segment))
        last = np.r_[segment[by_value][1:] != segment[by_value][:-1], True]
        winners = by_value[last]
        better = winners[lower[winners] > best[segment[winners]]]
        best[segment[better]] = lower[better]
        best_s[segment[better]] = at[better]
        keep = np.max(d, axis=1) > best[segment] + gap
    return best, best_s * durations, ends
