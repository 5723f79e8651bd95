"""
Replans without a solve: restarting the last solve, or the placement responses (pure).

A contact change that moved no placement keeps the ZMP reference, s2 and k2:
the replan restarts the last solve's samples from the new COM state (the
closed loop's free response, ``ZmpPlan.free_response``).  One that moved a
foot keeps the timing: the replan is the placement responses' plan of the new
placements (:class:`~zmp_lqr_ros.plan_responses.PlacementResponses`).
"""

import functools
import time
from typing import List, Optional, Tuple

import numpy as np

from zmp_lqr_ros.contact_schedule import SIDES
from zmp_lqr_ros.footsteps import build_zmp_reference
from zmp_lqr_ros.plan_responses import PlacementResponses
from zmp_lqr_ros.trajectory_samples import Replan, TrajectorySamples
from zmp_lqr_ros.zmp_reference import ZmpReference


class ReplanRestarts:
    """
    Restart and placement-response replans of a WalkingSession.

    A mixin of :class:`~zmp_lqr_ros.replanning.WalkingSession`: it uses the
    session's plan (``_steps``, ``_t0``, ``_touchdown_times``, ``timing``,
    ``interpolation``, ``sample_period``, ``lqr``, ``last``, ``_base``,
    ``_responses``, ``responses_error``, ``_full_cache``) and its
    ``_initial_state``, ``_commit``, ``_grid``, ``_samples`` and
    ``_constant_gains``.
    """

    def _responses_key(self, steps) -> tuple:
        """Return what the placement responses depend on: all but the placements."""
        return (self.lqr, self.sample_period, self.interpolation, self.timing, self._t0,
                tuple(self._touchdown_times), tuple(step.side for step in steps))

    def prepare_responses(self) -> bool:
        """
        Solve the placement responses of the current plan's timing, unless done (idle time).

        Call it after publishing a replan (it takes one solve and one sampling per
        foot and axis: about 5-10 ms for the paper plan); until then, and without
        the LQR's fast path, replans solve.  Returns True when they are ready;
        False with ``responses_error`` set when a response could not be solved.
        """
        if self.last is None or not self.lqr.fast_path_available or self._full_cache is None:
            return False
        key = self._responses_key(self._steps)
        try:
            if self._responses is None or self._responses[0] != key:
                full = self._full_cache[1]
                self._responses = None
                self._responses = (key, PlacementResponses(self.lqr, full, *self._grid(full)))
            self._responses[1].prepare(self._movable_feet())
        except ValueError as e:   # a response overflowed: replans keep solving
            self._responses = None
            self.responses_error = str(e)
            return False
        self.responses_error = ''
        return True

    def _movable_feet(self) -> List[int]:
        """
        Return the feet whose sensed pose a next replan may use, by schedule index.

        Each side's current placement (its last step taken, else its initial
        foot) and the feet of the next two steps (rows: 0, 1 the initial
        feet, 2 + i step i).
        """
        taken = self.last.steps_taken
        feet = []
        for side, initial in zip(SIDES, (0, 1)):
            j = next((i for i in range(taken - 1, -1, -1) if self._steps[i].side == side), None)
            feet.append(initial if j is None else j + 2)
        return feet + [i + 2 for i in range(taken, min(taken + 2, len(self._steps)))]

    def _replan_from_responses(self, responses: PlacementResponses, now: float, cause: str,
                               c0: float, taken: int, steps, initial, landed, stale
                               ) -> Optional[Replan]:
        """
        Replan from the placement responses: the plan of these placements from x0 at now.

        No reference is built (``Replan.full_reference`` is, on first use) and
        nothing is solved (``Replan.plan`` is, on first use).  None (nothing
        changed) when a moved foot has no response.
        """
        full = functools.partial(build_zmp_reference, initial['left'], initial['right'], steps,
                                 self.timing, t0=self._t0, interpolation=self.interpolation,
                                 touchdown_times=self._touchdown_times)
        start_ns = int(round(max(now, self._t0) * 1e9))
        start = start_ns * 1e-9
        c1 = time.perf_counter()
        x0, source = self._initial_state(start, initial, steps, taken, stale)
        feet = [initial['left'], initial['right']] + steps
        grid_ns, grid_t = responses.grid_ns, responses.grid_t
        i = int(np.searchsorted(grid_ns, start_ns, side='right'))
        restarted = responses.restart([(foot.x, foot.y) for foot in feet], start, i, x0)
        if restarted is None:
            return None
        block, zmp_final = restarted
        c2 = time.perf_counter()
        offsets = grid_ns[i - 1:] - start_ns       # i >= 1: start is at or after t0
        offsets[0] = 0
        t = grid_t[i - 1:].copy()
        t[0] = start
        gains = np.empty((block.shape[0], 32))
        gains[:, 0:6] = block[:, 6:12]              # k2, s2
        gains[:, 6:30] = self._constant_gains()
        gains[:, 30:32] = zmp_final
        samples = self._samples(start_ns, offsets, t, block, gains)
        return self._commit(cause, start, samples, taken, steps, initial, landed, x0, source,
                            full, (c0, c1, c2), stale, None, block)

    def _restart_base(self, full: ZmpReference, start_ns: int) -> Optional[Replan]:
        """
        Return the solved replan of this same reference to restart from, if any.

        The same full reference (the cached object: no placement moved, e.g. a
        lift-off), LQR and sample period, and a start at or after its start.
        """
        if self._base is None:
            return None
        base, period = self._base
        if (base.full_reference is not full or base.lqr is not self.lqr
                or period != self.sample_period or start_ns < base.samples.start_ns):
            return None
        return base

    def _restart(self, base: Replan, start_ns: int, x0: np.ndarray
                 ) -> Tuple[TrajectorySamples, np.ndarray, float]:
        """
        Sample the plan from x0 at start_ns from the samples of a plan of the same reference.

        s2, k2 and the reference at the grid's points are the base's; the COM,
        its velocity and u differ by the closed loop's free response from the
        new state (ZmpPlan.free_response).  Returns the samples, their block and
        the time when the free response was known (the end of the "solve").
        """
        old = base.samples
        i = 1 + int(np.searchsorted(old.offsets_ns[1:], start_ns - old.start_ns, side='right'))
        m = old.offsets_ns.size - i + 1
        offsets = np.concatenate(([0], old.offsets_ns[i:] + (old.start_ns - start_ns)))
        start = start_ns * 1e-9
        t = np.concatenate(([start], old.times[i:]))    # = (start_ns + offsets) * 1e-9
        row, change = base.plan.free_response(start, x0, t - start)
        solved = time.perf_counter()
        block = np.empty((m, base._block.shape[1]))
        block[0] = row
        block[1:] = base._block[i:]
        block[:, :6] += change
        gains = np.empty((m, old.gains.shape[1]))
        gains[0, :6] = row[6:12]            # k2, s2
        gains[0, 6:] = old.gains[0, 6:]     # K1, S1, zmp_final: the same plan's
        gains[1:] = old.gains[i:]
        return self._samples(start_ns, offsets, t, block, gains), block, solved
