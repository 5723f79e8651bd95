"""
The walking session's footstep plan and its progress: steps taken, where the feet are (pure).

:class:`FootstepProgress` is a mixin of :class:`~zmp_lqr_ros.replanning.WalkingSession`:
it accepts a plan (``set_plan``: validated against the session's limits and
planned from the current feet, all or nothing), keeps its schedule (planned
lift-off and touchdown times), counts the steps taken and says where each foot
is now.

Timing is the plan's: contact events change where the feet are, not when the
steps happen (the bridge follows the same touchdown stamps).  A touchdown of
the foot of the next step, after that foot was seen lifting off, completes
the step even before its planned touchdown time (an early touchdown), once
``EARLY_TOUCHDOWN_FRACTION`` of its swing has passed (a foot unloaded before
its lift-off flickers across the contact threshold where it stands); a step
whose planned touchdown time has passed counts as taken as well.

A foot never sensed when the plan arrives starts from its default placement;
the plan remembers those feet (``default_placed_feet``) until their first
sensed pose, which :class:`~zmp_lqr_ros.sensed_state.SensedState` checks
against them (and may re-plan the plan: ``update_foot_pose``).
"""

import math
from typing import Dict, FrozenSet, List, Optional, Sequence, Set, Tuple

import numpy as np

from zmp_lqr_ros.contact_schedule import (check_timing, EARLY_TOUCHDOWN_FRACTION, Footstep, SIDES,
                                          StepTiming)
from zmp_lqr_ros.footsteps import build_zmp_reference
from zmp_lqr_ros.plan_responses import PlacementResponses
from zmp_lqr_ros.robot.model import check_side
from zmp_lqr_ros.trajectory_samples import Replan
from zmp_lqr_ros.validation import finite_float


class FootstepProgress:
    """
    The footstep plan of a WalkingSession and how far the walk has come.

    A mixin: it uses the session's ``timing``, ``interpolation``, ``limits``,
    ``default_feet``, ``contact``, ``_lifted``, ``sensed_touchdowns``, the
    sensed feet (``_sensed_feet``, ``stale``) and ``replan``; ``_clear_plan``
    also resets the replan caches (``_full_cache``, ``_base``, ``_responses``,
    ``last``).
    """

    def set_timing(self, timing: StepTiming) -> None:
        """
        Change the default timing; the current plan's schedule follows.

        ValueError (nothing changed) if the current plan is infeasible with it
        (an explicit touchdown time leaving no single support).
        """
        check_timing(timing)
        if self._steps:
            full = build_zmp_reference(self._initial['left'], self._initial['right'],
                                       self._steps, timing, t0=self._t0,
                                       interpolation=self.interpolation,
                                       touchdown_times=self._touchdown_times)
            self._planned_touchdowns = np.asarray(full.schedule.touchdown_times, dtype=float)
            self._planned_liftoffs = np.asarray(full.schedule.liftoff_times, dtype=float)
            self._t_final = full.t_final
        self.timing = timing

    @property
    def t_final(self) -> float:
        """Return the end of the current plan (settle included), -inf without a plan."""
        return self._t_final

    def contact_changed(self, side: str, in_contact: bool, t: float) -> bool:
        """
        Record a debounced contact change of a foot at time t.

        Returns True when a plan is active at t (the caller should replan).
        A touchdown of the next step's foot after it was seen lifting off
        completes that step (its placement becomes the sensed pose at the next
        replan).
        """
        side = check_side(side, 'foot side')
        t = finite_float(t, 'contact event time')
        self.contact[side] = bool(in_contact)
        if not in_contact:
            self._lifted[side] = t
        elif self.active(t):
            self._just_landed.add(side)
            k = self.steps_taken(t)
            lifted = self._lifted[side]
            if (k < len(self._steps) and self._steps[k].side == side and lifted is not None
                    and lifted >= self._completed_at and t >= self._early_touchdown_from(k)):
                self._completed = k + 1  # an early touchdown completes the step now
                self._completed_at = t
        return self.active(t)

    def _early_touchdown_from(self, k: int) -> float:
        """Earliest time a touchdown lands step k: EARLY_TOUCHDOWN_FRACTION into its swing."""
        liftoff, touchdown = self._planned_liftoffs[k], self._planned_touchdowns[k]
        return float(liftoff + EARLY_TOUCHDOWN_FRACTION * (touchdown - liftoff))

    def _clear_plan(self) -> None:
        self._steps: List[Footstep] = []
        self._initial: Dict[str, Footstep] = {}
        self._touchdown_times: List[Optional[float]] = []
        self._planned_touchdowns = np.zeros(0)
        self._planned_liftoffs = np.zeros(0)
        self._t0 = 0.0
        self._t_final = -math.inf
        self._completed = 0
        self._completed_at = -math.inf
        self._just_landed = set()
        self._default_placed: Set[str] = set()   # initial feet from default_feet, unsensed
        self._full_cache = None
        self._grid_cache = None
        self._gains_cache = None
        self._base: Optional[Tuple[Replan, float]] = None   # last solved replan (restarts)
        self._responses: Optional[Tuple[tuple, PlacementResponses]] = None
        self.responses_error = ''
        self.last: Optional[Replan] = None

    @property
    def has_plan(self) -> bool:
        """Return True once a plan was accepted."""
        return self.last is not None

    def active(self, now: float) -> bool:
        """Return True when a plan is loaded and not finished at now."""
        return self.last is not None and now < self._t_final

    @property
    def steps(self) -> List[Footstep]:
        """Return the plan's steps with the sensed placements substituted so far."""
        return list(self._steps)

    @property
    def initial_feet(self) -> Dict[str, Footstep]:
        """Return the initial feet of the current plan (sensed at plan time, then updated)."""
        return dict(self._initial)

    @property
    def default_placed_feet(self) -> FrozenSet[str]:
        """Return the sides that the plan placed by default and that no pose has reached yet."""
        return frozenset(self._default_placed)

    @property
    def t0(self) -> float:
        """Start time of the current plan."""
        return self._t0

    def steps_taken(self, now: float) -> int:
        """Count the steps whose touchdown was sensed or whose planned time has passed."""
        by_time = int(np.searchsorted(self._planned_touchdowns, now, side='right'))
        return max(self._completed, by_time)

    def current_feet(self, now: Optional[float] = None) -> Dict[str, Footstep]:
        """
        Where each foot is now.

        Its sensed pose if fresh at now (see max_state_age; always when now is
        None), else its placement in the current plan if there is one, else
        the stale sensed pose, else the default foot.
        """
        stale = self.stale(now) if now is not None else {}
        planned = self._planned_feet(now) if stale and self._steps else {}
        out = {}
        for side in SIDES:
            sensed = self._sensed_feet[side]
            if sensed is not None and side not in stale:
                out[side] = sensed
            elif side in planned:
                out[side] = planned[side]
            elif sensed is not None:
                out[side] = sensed
            else:
                out[side] = self.default_feet[side]
        return out

    def _planned_feet(self, now: float) -> Dict[str, Footstep]:
        """Return each foot's placement in the current plan at now (its last step taken)."""
        feet = dict(self._initial)
        for step in self._steps[:self.steps_taken(now)]:
            feet[step.side] = step
        return feet

    def set_plan(self, steps: Sequence[Footstep], t0: float, now: float,
                 touchdown_times: Optional[Sequence[Optional[float]]] = None,
                 cause: str = 'new plan') -> Replan:
        """
        Accept a new footstep plan starting at t0 and plan it at now.

        The initial feet are the current sensed feet (a foot never sensed: its
        default placement, remembered in ``default_placed_feet``).  ValueError
        (nothing changed) on any invalid plan, including one that has already
        ended at now.
        """
        t0 = finite_float(t0, 'plan start time t0')
        now = finite_float(now, 'now')
        steps = list(steps)
        for i, s in enumerate(steps):
            if not isinstance(s, Footstep):
                raise ValueError('step %d must be a Footstep, got %s' % (i, type(s).__name__))
        if touchdown_times is None:
            touchdown_times = [None] * len(steps)
        touchdown_times = [None if t is None else finite_float(t, 'touchdown time of step %d' % i)
                           for i, t in enumerate(touchdown_times)]
        if len(touchdown_times) != len(steps):
            raise ValueError('touchdown_times has %d entries for %d steps'
                             % (len(touchdown_times), len(steps)))
        lifted = [side for side in SIDES if self.contact[side] is False]
        if lifted and self.has_plan and self.active(now):
            # mid-walk in single support: the new reference would start between the feet
            # while one of them is in the air
            raise ValueError('a new footstep plan while the %s foot is off the ground: send it '
                             'while both feet are down' % ' and '.join(lifted))
        initial = self.current_feet(now)
        self.limits.check(initial, steps)
        full = build_zmp_reference(initial['left'], initial['right'], steps, self.timing,
                                   t0=t0, interpolation=self.interpolation,
                                   touchdown_times=touchdown_times)
        if now >= full.t_final:
            raise ValueError('footstep plan ended at %.3f s, before now (%.3f s): stamps in '
                             'the past?' % (full.t_final, now))
        previous = self._snapshot()
        self._steps = steps
        self._initial = initial
        self._default_placed = {side for side in SIDES if self._sensed_feet[side] is None
                                and initial[side] == self.default_feet[side]}
        self._touchdown_times = touchdown_times
        self._planned_touchdowns = np.asarray(full.schedule.touchdown_times, dtype=float)
        self._planned_liftoffs = np.asarray(full.schedule.liftoff_times, dtype=float)
        self._t0 = t0
        self._t_final = full.t_final
        self._completed = 0
        self._completed_at = t0
        self._just_landed = set()
        self._lifted = {s: (t if t is not None and t >= t0 else None)
                        for s, t in self._lifted.items()}
        self.sensed_touchdowns = []
        self.last = None
        try:
            return self.replan(now, cause)
        except ValueError:
            self._restore(previous)
            raise

    def _snapshot(self):
        return (self._steps, self._initial, set(self._default_placed), self._touchdown_times,
                self._planned_touchdowns, self._planned_liftoffs, self._t0, self._t_final,
                self._completed, self._completed_at, set(self._just_landed), dict(self._lifted),
                list(self.sensed_touchdowns), self.last)

    def _restore(self, snap) -> None:
        (self._steps, self._initial, self._default_placed, self._touchdown_times,
         self._planned_touchdowns, self._planned_liftoffs, self._t0, self._t_final,
         self._completed, self._completed_at, self._just_landed, self._lifted,
         self.sensed_touchdowns, self.last) = snap
