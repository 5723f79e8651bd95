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

Timing is the plan's: contact events change where the feet are, not when the
steps happen (the bridge follows the same touchdown stamps).  A touchdown of
the foot of the next step, after that foot was seen lifting off, completes
the step even before its planned touchdown time (an early touchdown), once
``EARLY_TOUCHDOWN_FRACTION`` of its swing has passed (a foot unloaded before
its lift-off flickers across the contact threshold where it stands); a step
whose planned touchdown time has passed counts as taken as well.

Times are floats in seconds on the caller's time axis (the node uses
seconds since the plan's t0, so that they stay exact to the nanosecond).
Every validation error is a ValueError with a message naming the problem.
"""

from dataclasses import dataclass
import math
import time
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from zmp_lqr_ros.contact_schedule import EARLY_TOUCHDOWN_FRACTION, Footstep, SIDES, StepTiming
from zmp_lqr_ros.footstep_plans import MAX_STEP_LENGTH, MAX_STEPS, validate_steps
from zmp_lqr_ros.footsteps import build_zmp_reference
from zmp_lqr_ros.lqr import ZmpLqr
from zmp_lqr_ros.plan_responses import PlacementResponses
from zmp_lqr_ros.replan_restarts import ReplanRestarts
from zmp_lqr_ros.trajectory_samples import PlanSampling, Replan
from zmp_lqr_ros.validation import finite_float
from zmp_lqr_ros.zmp_interpolation import check_interpolation


def _side(side: str) -> str:
    if side not in SIDES:
        raise ValueError("foot side must be 'left' or 'right', got %r" % (side,))
    return side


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


class WalkingSession(ReplanRestarts, PlanSampling):
    """
    One walk: plan, sensed feet and COM, and the held ZmpLqr (see module doc).

    Replans that need no solve are :class:`ReplanRestarts`'s, the sampling of a
    plan on its grid :class:`PlanSampling`'s.

    Configuration setters validate everything first and change nothing on a
    ValueError; so do set_plan and replan (the last valid plan stays).
    """

    def __init__(self, com_height: float = 1.0, Q=np.eye(2), R=0.1 * np.eye(2),
                 gravity: float = 9.81, timing: StepTiming = StepTiming(),
                 interpolation: str = 'linear', sample_period: float = 0.05,
                 limits: PlanLimits = PlanLimits(),
                 default_left: Footstep = Footstep('left', 0.0, 0.13),
                 default_right: Footstep = Footstep('right', 0.0, -0.13)):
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
        """Set the ZMP interpolation (one of footsteps.INTERPOLATIONS)."""
        self.interpolation = check_interpolation(interpolation)

    def set_sample_period(self, sample_period: float) -> None:
        """Set the largest spacing of sampled points (s)."""
        sample_period = finite_float(sample_period, 'sample_period')
        if sample_period <= 0.0:
            raise ValueError('sample_period must be positive, got %g' % sample_period)
        self.sample_period = sample_period

    def set_timing(self, timing: StepTiming) -> None:
        """
        Change the default timing; the current plan's schedule follows.

        ValueError (nothing changed) if the current plan is infeasible with it
        (an explicit touchdown time leaving no single support).
        """
        if not isinstance(timing, StepTiming):
            raise ValueError('timing must be a StepTiming, got %s' % type(timing).__name__)
        if self._steps:
            full = build_zmp_reference(self._initial['left'], self._initial['right'],
                                       self._steps, timing, t0=self._t0,
                                       interpolation=self.interpolation,
                                       touchdown_times=self._touchdown_times)
            self._planned_touchdowns = np.asarray(full.schedule.touchdown_times, dtype=float)
            self._planned_liftoffs = np.asarray(full.schedule.liftoff_times, dtype=float)
            self._t_final = full.t_final
        self.timing = timing

    def set_max_state_age(self, max_age: float) -> None:
        """Set the largest age (s) of a COM state or foot pose that a replan uses."""
        max_age = float(max_age)
        if not max_age > 0.0:  # inf allowed: never stale
            raise ValueError('max_state_age must be positive, got %r' % (max_age,))
        self.max_state_age = max_age

    def set_limits(self, limits: PlanLimits) -> None:
        """Set the sanity limits applied to the next plans."""
        if not isinstance(limits, PlanLimits):
            raise ValueError('limits must be a PlanLimits, got %s' % type(limits).__name__)
        self.limits = limits

    @property
    def t_final(self) -> float:
        """Return the end of the current plan (settle included), -inf without a plan."""
        return self._t_final

    # ------------------------------------------------------------------ sensing

    def update_foot_pose(self, side: str, x: float, y: float, z: float, yaw: float,
                         stamp: Optional[float] = None) -> None:
        """Record the sensed sole-centre pose of a foot (world frame) measured at stamp."""
        side = _side(side)
        values = tuple(finite_float(v, '%s foot pose' % side) for v in (x, y, z, yaw))
        self.sensed_time[side] = None if stamp is None else finite_float(stamp, 'pose stamp')
        self.sensed[side] = values
        self._sensed_feet[side] = Footstep(side, values[0], values[1], values[3])  # for replans

    def update_com_state(self, x0: Sequence[float], z: Optional[float] = None,
                         stamp: Optional[float] = None) -> None:
        """Record the measured COM state [x, y, xd, yd] (and height z) measured at stamp."""
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (4,):
            raise ValueError('COM state must have 4 entries [x, y, xd, yd], got shape %s'
                             % (x0.shape,))
        if not np.all(np.isfinite(x0)):
            raise ValueError('COM state contains NaN or inf')
        if z is not None:
            z = finite_float(z, 'COM height')
        if stamp is not None:
            stamp = finite_float(stamp, 'COM state stamp')
        self._com_record = (x0.copy(), z, stamp)

    @property
    def com_state(self) -> Optional[np.ndarray]:
        """Return the last measured COM state [x, y, xd, yd] (None before the first)."""
        return None if self._com_record is None else self._com_record[0]

    @property
    def com_state_z(self) -> Optional[float]:
        """Return the last measured COM height."""
        return None if self._com_record is None else self._com_record[1]

    def ages(self, now: float) -> Dict[str, Optional[float]]:
        """
        Age (s) at now of the COM state and of each foot pose.

        Keys 'com_state', 'left', 'right'; None when never received, 0 for an
        unstamped measurement (never stale) or one stamped after now.
        """
        out: Dict[str, Optional[float]] = {}
        com = self._com_record
        out['com_state'] = None if com is None else (
            0.0 if com[2] is None else max(0.0, now - com[2]))
        for side in SIDES:
            stamp = self.sensed_time[side]
            out[side] = None if self.sensed[side] is None else (
                0.0 if stamp is None else max(0.0, now - stamp))
        return out

    def stale(self, now: float) -> Dict[str, float]:
        """Return {name: age} of the measurements older than max_state_age at now."""
        return {k: a for k, a in self.ages(now).items()
                if a is not None and a > self.max_state_age}

    def contact_changed(self, side: str, in_contact: bool, t: float) -> bool:
        """
        Record a debounced contact change of a foot at time t.

        Returns True when a plan is active at t (the caller should replan).
        A touchdown of the next step's foot after it was seen lifting off
        completes that step (its placement becomes the sensed pose at the next
        replan).
        """
        side = _side(side)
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

    # ------------------------------------------------------------------ planning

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
                 touchdown_times: Optional[Sequence[Optional[float]]] = None) -> Replan:
        """
        Accept a new footstep plan starting at t0 and plan it at now.

        The initial feet are the current sensed feet (a foot never sensed: its
        default placement).  ValueError (nothing changed) on any invalid plan,
        including one that has already ended at now.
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
            return self.replan(now, 'new plan')
        except ValueError:
            self._restore(previous)
            raise

    def _snapshot(self):
        return (self._steps, self._initial, self._touchdown_times, self._planned_touchdowns,
                self._planned_liftoffs, self._t0, self._t_final, self._completed,
                self._completed_at, set(self._just_landed), dict(self._lifted),
                list(self.sensed_touchdowns), self.last)

    def _restore(self, snap) -> None:
        (self._steps, self._initial, self._touchdown_times, self._planned_touchdowns,
         self._planned_liftoffs, self._t0, self._t_final, self._completed, self._completed_at,
         self._just_landed, self._lifted, self.sensed_touchdowns, self.last) = snap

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

    def ground_z(self) -> float:
        """Mean sensed sole height (0 when no foot was sensed)."""
        zs = [s[2] for s in self.sensed.values() if s is not None]
        return math.fsum(zs) / len(zs) if zs else 0.0
