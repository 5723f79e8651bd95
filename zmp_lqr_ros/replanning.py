"""
The planner's walking session: replans from the sensed feet (pure Python, no ROS).

:class:`WalkingSession` holds one walk: the footstep plan with absolute times
(plan start t0, touchdown times), the sensed feet, the COM state and one
:class:`~zmp_lqr_ros.lqr.ZmpLqr` for the current (com_height, Q, R, gravity).
On a new plan or a contact change it

1. replaces the placement of every foot in contact with its sensed pose
   (its current placement: the last step of that foot already taken, or its
   initial placement), and keeps those replacements;
2. rebuilds the full ZMP reference (``footsteps.build_zmp_reference``) and
   cuts it at ``now`` (``ZmpReference.truncated``): steps already taken drop
   out;
3. solves it with the held ZmpLqr (S1 is never re-solved for a replan; a new
   ZmpLqr is built only when (com_height, Q, R, gravity) change), from the COM
   state x0: the latest measured COM state, else the previous plan's nominal
   state at ``now``, else the midpoint of the current feet at rest;
4. samples the result on a time grid with a point at every ZMP break and at
   most ``sample_period`` apart (integer nanosecond offsets from the start, so
   that message stamps reproduce the sample times exactly; see
   :mod:`zmp_lqr_ros.trajectory_samples`).

Step 3 is skipped when the replan can restart the last solve of the same
reference or use the placement responses of the plan's timing
(:mod:`zmp_lqr_ros.replan_restarts`).

The plan, its schedule and the steps taken are
:class:`~zmp_lqr_ros.footstep_progress.FootstepProgress`'s, the sensed feet
and COM state :class:`~zmp_lqr_ros.sensed_state.SensedState`'s; this module
holds the session's start-up and configuration, and the replan itself.

Times are floats in seconds on the caller's time axis (the node uses
seconds since the plan's t0, so that they stay exact to the nanosecond).
Every validation error is a ValueError with a message naming the problem.
"""

from dataclasses import dataclass
import math
import time
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from zmp_lqr_ros.contact_schedule import Footstep, SIDES, StepTiming
from zmp_lqr_ros.footstep_plans import MAX_STEP_LENGTH, MAX_STEPS, validate_steps
from zmp_lqr_ros.footstep_progress import FootstepProgress
from zmp_lqr_ros.footsteps import build_zmp_reference
from zmp_lqr_ros.lqr import ZmpLqr
from zmp_lqr_ros.replan_restarts import ReplanRestarts
from zmp_lqr_ros.robot.model import STANCE_WIDTH
from zmp_lqr_ros.sensed_state import SensedState
from zmp_lqr_ros.trajectory_samples import PlanSampling, Replan
from zmp_lqr_ros.validation import finite_float
from zmp_lqr_ros.zmp_interpolation import check_interpolation


@dataclass(frozen=True)
class PlanLimits:
    """Sanity limits for footstep plans."""

    max_steps: int = MAX_STEPS
    max_step_length: float = MAX_STEP_LENGTH  # distance target <-> stance foot (m)

    def __post_init__(self):
        if int(self.max_steps) != self.max_steps or self.max_steps < 1:
            raise ValueError('max_steps must be a positive integer, got %r' % (self.max_steps,))
        if not (math.isfinite(self.max_step_length) and self.max_step_length > 0.0):
            raise ValueError('max_step_length must be positive, got %r'
                             % (self.max_step_length,))

    def check(self, initial: Dict[str, Footstep], steps: Sequence[Footstep]) -> None:
        """Raise ValueError if the steps from the ``initial`` feet break a limit."""
        if not steps:
            raise ValueError('footstep plan is empty')
        validate_steps(initial['left'], initial['right'], steps, self.max_step_length,
                       self.max_steps)


class WalkingSession(FootstepProgress, SensedState, ReplanRestarts, PlanSampling):
    """
    One walk: plan, sensed feet and COM, and the held ZmpLqr (see module doc).

    The plan and its progress are :class:`FootstepProgress`'s, the
    measurements :class:`SensedState`'s, replans that need no solve
    :class:`ReplanRestarts`'s, the sampling of a plan on its grid
    :class:`PlanSampling`'s.

    Configuration setters validate everything first and change nothing on a
    ValueError; so do set_plan and replan (the last valid plan stays).
    """

    def __init__(self, com_height: float = 1.0, Q=np.eye(2), R=0.1 * np.eye(2),
                 gravity: float = 9.81, timing: StepTiming = StepTiming(),
                 interpolation: str = 'linear', sample_period: float = 0.05,
                 limits: PlanLimits = PlanLimits(),
                 default_left: Footstep = Footstep('left', 0.0, 0.5 * STANCE_WIDTH),
                 default_right: Footstep = Footstep('right', 0.0, -0.5 * STANCE_WIDTH)):
        """Create the session and its ZmpLqr (S1 solved here, once)."""
        self.lqr: Optional[ZmpLqr] = None
        self._lqr_key = None
        self.configure_lqr(com_height, Q, R, gravity)
        self.timing = timing
        self.set_interpolation(interpolation)
        self.set_sample_period(sample_period)
        self.limits = limits
        self.default_feet = {'left': default_left, 'right': default_right}
        self.sensed: Dict[str, Optional[Tuple[float, float, float, float]]] = {
            'left': None, 'right': None}
        self.sensed_time: Dict[str, Optional[float]] = {'left': None, 'right': None}
        self._sensed_feet: Dict[str, Optional[Footstep]] = {'left': None, 'right': None}
        self.contact: Dict[str, Optional[bool]] = {'left': None, 'right': None}
        self._lifted: Dict[str, Optional[float]] = {'left': None, 'right': None}
        # (x0, z, time): one tuple, replaced whole, so that a reader on another thread
        # never sees a state with another state's time
        self._com_record: Optional[Tuple[np.ndarray, Optional[float], Optional[float]]] = None
        self.max_state_age = math.inf
        self.sensed_touchdowns: List[Tuple[str, float, float, float, float]] = []
        self._clear_plan()
        self.lqr_builds = 1
        self.solved_replans = 0
        """Replans that solved their reference (the others restarted an earlier solve)."""

    # ------------------------------------------------------------ configuration

    def configure_lqr(self, com_height: float, Q, R, gravity: float = 9.81) -> bool:
        """Build a new ZmpLqr if (com_height, Q, R, gravity) changed; return True if so."""
        Q = np.asarray(Q, dtype=float)
        R = np.asarray(R, dtype=float)
        key = (float(com_height), float(gravity), Q.tobytes(), Q.shape, R.tobytes(), R.shape)
        if key == self._lqr_key:
            return False
        self.lqr = ZmpLqr(com_height=com_height, Q=Q, R=R, gravity=gravity)  # may raise
        self._lqr_key = key
        self.lqr_builds = getattr(self, 'lqr_builds', 0) + 1
        return True

    def set_interpolation(self, interpolation: str) -> None:
        """Set the ZMP interpolation (one of zmp_interpolation.INTERPOLATIONS)."""
        self.interpolation = check_interpolation(interpolation)

    def set_sample_period(self, sample_period: float) -> None:
        """Set the largest spacing of sampled points (s)."""
        sample_period = finite_float(sample_period, 'sample_period')
        if sample_period <= 0.0:
            raise ValueError('sample_period must be positive, got %g' % sample_period)
        self.sample_period = sample_period

    def set_limits(self, limits: PlanLimits) -> None:
        """Set the sanity limits applied to the next plans."""
        if not isinstance(limits, PlanLimits):
            raise ValueError('limits must be a PlanLimits, got %s' % type(limits).__name__)
        self.limits = limits

    # ---------------------------------------------------------------- replanning

    def replan(self, now: float, cause: str = 'replan') -> Replan:
        """
        Replan the current plan from now (see the module doc).

        ValueError when there is no plan or it has ended at now (the last
        replan stays).
        """
        now = finite_float(now, 'now')
        if not self._steps:
            raise ValueError('no footstep plan to replan')
        if now >= self._t_final:
            raise ValueError('the plan has ended (t_final %.3f s <= now %.3f s)'
                             % (self._t_final, now))
        c0 = time.perf_counter()
        taken = self.steps_taken(now)
        steps = list(self._steps)
        initial = dict(self._initial)
        landed = []
        stale = self.stale(now)
        for side in SIDES:
            pose = self.sensed[side]
            if not self.contact[side] or pose is None or side in stale:
                continue  # a stale pose: the plan's own placement stays
            sensed = self._sensed_feet[side]
            j = next((i for i in range(taken - 1, -1, -1) if steps[i].side == side), None)
            if j is None:
                initial[side] = sensed
            else:
                steps[j] = sensed
                if side in self._just_landed:
                    landed.append((side, now, pose[0], pose[1], pose[3]))
        responses = self._responses
        if responses is not None and responses[0] == self._responses_key(steps):
            replan = self._replan_from_responses(responses[1], now, cause, c0, taken, steps,
                                                 initial, landed, stale)
            if replan is not None:
                return replan   # else a moved foot without a response: solve
        key = (initial['left'], initial['right'], steps, self.timing, self._t0,
               self.interpolation, self._touchdown_times)
        if self._full_cache is not None and self._full_cache[0] == key:
            full = self._full_cache[1]  # placements unchanged (e.g. a lift-off)
        else:
            full = build_zmp_reference(initial['left'], initial['right'], steps, self.timing,
                                       t0=self._t0, interpolation=self.interpolation,
                                       touchdown_times=self._touchdown_times)
            self._full_cache = (key, full)
        start = max(now, self._t0)
        start_ns = int(round(start * 1e9))
        start = start_ns * 1e-9
        base = self._restart_base(full, start_ns)
        plan = None     # on a restart: solved on first use (Replan.plan)
        if base is None:
            # the cut reference's arrays (Replan.reference builds the rest on first use)
            breaks, coefs = (full.truncated_arrays(start) if start > full.t_start
                             else (full.breaks, full.coefs))
        c1 = time.perf_counter()
        x0, source = self._initial_state(start, initial, steps, taken, stale)
        if base is None:
            # the arrays are this replan's own (or the cached full reference's, never
            # written): no copies (validated where they were built)
            plan = self.lqr.solve_trusted(breaks, coefs, x0)
            self.solved_replans += 1
            c2 = time.perf_counter()
            samples, block = self._sample(plan, full, start_ns)
        else:
            samples, block, c2 = self._restart(base, start_ns, x0)
        self._commit(cause, start, samples, taken, steps, initial, landed, x0, source, full,
                     (c0, c1, c2), stale, plan, block)
        if base is None:
            self._base = (self.last, self.sample_period)
        return self.last

    def _commit(self, cause, start, samples, taken, steps, initial, landed, x0, source, full,
                stamps, stale, plan, block) -> Replan:
        """Keep the replan's placements and make it the last replan (timed up to now)."""
        c0, c1, c2 = stamps
        c3 = time.perf_counter()
        self._steps = steps
        self._initial = initial
        self._just_landed.clear()
        self.sensed_touchdowns.extend(landed)
        self.last = Replan(cause, start, samples, taken, len(steps) - taken, x0, source, full,
                           self.lqr, {'spline': c1 - c0, 'solve': c2 - c1, 'sample': c3 - c2},
                           stale, None, plan, block)
        return self.last

    def _initial_state(self, start: float, initial, steps, taken,
                       stale: Dict[str, float]) -> Tuple[np.ndarray, str]:
        com = self._com_record
        if com is not None and 'com_state' not in stale:
            return com[0].copy(), 'com_state'
        if self.last is not None:
            return (np.asarray(self.last.plan.com_state(start), dtype=float),
                    'previous plan' if com is None else 'previous plan (com_state stale)')
        feet = dict(initial)
        for step in steps[:taken]:
            feet[step.side] = step
        mid = 0.5 * (feet['left'].position + feet['right'].position)
        return np.array([mid[0], mid[1], 0.0, 0.0]), 'feet midpoint at rest'
