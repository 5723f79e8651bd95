"""
Replans of a fixed contact timing as a base plan plus linear responses to the placements.

The knot times of a ZMP reference depend on the step timing only, and its
coefficients are linear in the feet's xy (``footsteps.placement_coefs``); the
plan (s2, k2, the nominal COM) is linear in the reference and the initial
state.  So once, for a plan's timing, :class:`PlacementResponses` solves the
full reference (from t0), and then the unit responses of the feet that can
move next (per foot and axis, ``prepare``: the feet in contact and the next
steps', so memory stays bounded for long plans), and keeps each as one flat
vector: the fast path's point data (``ZmpPlan.point_data``),
y_d(t_f) and the ``sample_block`` rows on the session's grid.  A replan after
feet moved by d then adds sum d[f, a] * response[f, a] to the base (one product
per moved foot) and restarts the result from the new COM state at now
(``zmp_plan.free_response_change``, doc/derivation.md, "Restarting a plan from
another state"): no reference rebuild, truncation, solve or Horner pass.  The
result is exactly the plan a fresh solve gives, to rounding (tested in
test_replanning.py against ``ZmpLqr.solve``).  Pure: numpy only.
"""

from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from zmp_lqr_ros.footsteps import placement_coefs
from zmp_lqr_ros.lqr import ZmpLqr
from zmp_lqr_ros.zmp_plan import fast_row, free_response_change, POINT_WIDTH
from zmp_lqr_ros.zmp_reference import ZmpReference

__all__ = ['PlacementResponses']


class PlacementResponses:
    """
    The plan of one reference timing for any placements, restarted at any time.

    ``reference`` is an uncut reference from ``build_zmp_reference`` (its
    placement map), ``grid_ns`` / ``grid_seg`` / ``grid_t`` the sample stamps,
    their segments in it and their times (m,).  Needs the LQR's fast path
    (ValueError otherwise).  The base follows the placements of the last
    ``restart`` (updated in place).
    """

    def __init__(self, lqr: ZmpLqr, reference: ZmpReference, grid_ns: np.ndarray,
                 grid_seg: np.ndarray, grid_t: np.ndarray) -> None:
        if not lqr.fast_path_available:
            raise ValueError('placement responses need the fast path (eigenbasis condition '
                             '%.3g)' % lqr.eigenbasis_condition)
        self.lqr = lqr
        self.breaks = reference.breaks
        # the base from the first knot at rest (any state: a restart replaces it)
        x0 = np.concatenate((reference.coefs[0, 0], np.zeros(2)))
        base = lqr.solve_trusted(reference.breaks, reference.coefs, x0)
        # flat layout: stacked point polynomial, modes (real view), the row offset, y_d(t_f),
        # the block
        stacked, _, modes, _, _ = base.point_data()
        self._shapes = [stacked.shape, modes.view(float).shape, (POINT_WIDTH,), (2,),
                        (grid_t.size, POINT_WIDTH)]
        ends = np.cumsum([int(np.prod(shape)) for shape in self._shapes]).tolist()
        self._slices = [slice(a, b) for a, b in zip([0] + ends[:-1], ends)]
        self._grid = (grid_t, grid_seg)
        self.grid_ns, self.grid_t = grid_ns, grid_t
        self.xy = [tuple(xy) for xy in reference.schedule.poses[:, :2].tolist()]
        """The placements [(x, y)] * F of the base plan."""
        self.base = self._flatten(base, ends[-1])
        self._reference = reference
        self.responses: Dict[int, np.ndarray] = {}
        """Flat plan per unit x and y of a foot (2, L), from the zero state, by foot index."""
        self._views = self._unflatten(self.base)

    def prepare(self, feet: Sequence[int]) -> None:
        """Solve the responses of these feet (two solves each) and drop the others'."""
        zero = np.zeros(4)
        size = self.base.size
        kept = {}
        for f in feet:
            if f not in self.responses:
                unit = placement_coefs(self._reference, f)
                self.responses[f] = np.array(
                    [self._flatten(self.lqr.solve_trusted(self.breaks, unit[axis], zero), size)
                     for axis in (0, 1)])
            kept[f] = self.responses[f]
        self.responses = kept

    def _flatten(self, plan, size: int) -> np.ndarray:
        stacked, _, modes, _, row_offset = plan.point_data()
        flat = np.empty(size)
        parts = (stacked, modes.view(float), row_offset, plan.zmp_final,
                 plan.sample_block(*self._grid))
        for part, where in zip(parts, self._slices):
            flat[where] = part.ravel()
        return flat

    def _unflatten(self, flat: np.ndarray) -> tuple:
        stacked, modes, row_offset, zmp_final, block = (
            flat[where].reshape(shape) for where, shape in zip(self._slices, self._shapes))
        point_data = (stacked, None, modes.view(complex), self.breaks[1:] - self.breaks[:-1],
                      row_offset)
        return point_data, zmp_final, block

    def move_to(self, xy: List[Tuple[float, float]]) -> bool:
        """
        Make the base the plan of the placements xy [(x, y)] * F: a product per moved foot.

        Returns False (and changes nothing) when a moved foot has no response.
        """
        moved = [f for f, (new, old) in enumerate(zip(xy, self.xy)) if new != old]
        if any(f not in self.responses for f in moved):
            return False
        for f in moved:
            new, old = xy[f], self.xy[f]
            self.base += np.dot((new[0] - old[0], new[1] - old[1]), self.responses[f])
        self.xy = xy
        return True

    def restart(self, xy: List[Tuple[float, float]], start: float, first: int, x0: np.ndarray
                ) -> Optional[Tuple[np.ndarray, np.ndarray]]:
        """
        Return the plan of the placements xy from x0 at start, at start and the grid's points.

        ``first`` is the first grid point after start.  Returns the block (m, 18)
        (row 0 at start, then the grid's rows from ``first``) and y_d(t_f), or
        None when a moved foot has no response (see ``prepare``).
        """
        if not self.move_to(xy):
            return None
        point_data, zmp_final, grid_block = self._views
        segment = min(int(np.searchsorted(self.breaks, start, side='right')) - 1,
                      self.breaks.size - 2)
        block = grid_block[first - 1:].copy()      # row 0 becomes the row at start
        block[0] = fast_row(self.lqr, self.breaks, point_data, start, segment)
        tau = self._grid[0][first - 1:] - start
        tau[0] = 0.0
        block[:, :6] += free_response_change(self.lqr, block[0], x0, tau)
        return block, zmp_final.copy()
