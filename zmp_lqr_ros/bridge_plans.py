"""
The bridge's incoming plans: pairing com_reference with lqr_gains, footstep lists, schedules.

Pure (no ROS): the ``atlas_bridge`` node's subscriptions (executor thread)
hand their decoded messages to a :class:`PlanInbox`, and its simulation loop
takes them over between two physics steps.  A plan is one ``com_reference``
and one ``lqr_gains`` of the same stamp; an older plan than the one in force
(a late or re-delivered message) is refused.  A footstep list waits for its
start: its own stamp, or else the first plan stamped at most 1 s before it
arrived; then :func:`footstep_schedule` turns it into the contact schedule
that the walking controller follows, from the sensed soles.

Plan switches: a new plan replaces the active one at the next physics step
and is sampled at the current simulated time on its own absolute time axis.
The command is eq. 20, u = K1 (x - [zmp_final; 0]) + k2(t): at the default
feedback scale it depends on the plan only through the time-indexed value
function (k2, and K1), not on the state the plan was computed from, so a plan
computed from a slightly older state needs no re-anchoring; u changes at a
switch only by the change of k2 that the moved footholds call for.
"""

import threading
from typing import Dict, Optional, Tuple

from zmp_lqr_ros.contact_detection import ContactDetector
from zmp_lqr_ros.contact_schedule import Footstep, SIDES, StepTiming
from zmp_lqr_ros.footsteps import build_zmp_reference
from zmp_lqr_ros.robot.rotations import yaw_of
from zmp_lqr_ros.trajectory_interpolation import MessagePlan

NS = 1_000_000_000


class PlanInbox:
    """The plans and the footstep list delivered by the subscriptions (thread-safe)."""

    def __init__(self) -> None:
        """Start with nothing received."""
        self._lock = threading.Lock()
        self._reference: Optional[dict] = None
        self._gains: Optional[dict] = None
        self.plan: Optional[MessagePlan] = None   # the newest plan accepted
        self.received = 0                         # plans accepted
        self._applied = 0                         # of them, taken by the loop
        self.stale = 0                            # plans refused as older than the one in force
        self.steps = None                         # PathSteps waiting for its start
        self._steps_received_ns = 0

    def add_reference(self, reference: dict) -> Optional[Tuple[dict, dict]]:
        """Keep a com_reference; return (reference, gains) once its lqr_gains is there."""
        with self._lock:
            self._reference = reference
            return self._pair()

    def add_gains(self, gains: dict) -> Optional[Tuple[dict, dict]]:
        """Keep an lqr_gains; return (reference, gains) once its com_reference is there."""
        with self._lock:
            self._gains = gains
            return self._pair()

    def _pair(self) -> Optional[Tuple[dict, dict]]:
        reference, gains = self._reference, self._gains
        if reference is None or gains is None or reference['stamp_ns'] != gains['stamp_ns']:
            return None
        self._reference = self._gains = None
        return reference, gains

    def accept(self, plan: MessagePlan) -> Optional[MessagePlan]:
        """Make ``plan`` the newest; if the one in force is newer, keep it and return it."""
        with self._lock:
            current = self.plan
            if current is not None and plan.stamp_ns < current.stamp_ns:
                self.stale += 1
                return current
            self.plan = plan
            self.received += 1
            return None

    def take_plan(self) -> Optional[MessagePlan]:
        """Return the newest plan if the loop has not taken it yet (simulation thread)."""
        with self._lock:
            new = self.plan is not None and self._applied != self.received
            self._applied = self.received
            return self.plan if new else None

    def answered(self, contact_ns: int) -> bool:
        """Return True if an untaken plan stamped at or after ``contact_ns`` (-1 ns) is there."""
        with self._lock:
            plan, new = self.plan, self._applied != self.received
        return new and plan is not None and plan.stamp_ns >= contact_ns - 1

    def add_steps(self, steps, sim_ns: int) -> None:
        """Keep a footstep list (PathSteps) received at simulated time ``sim_ns``."""
        with self._lock:
            self.steps = steps
            self._steps_received_ns = sim_ns

    def take_steps(self, active: MessagePlan) -> Optional[Tuple[object, int]]:
        """
        Return (steps, start ns) of the waiting footstep list once it can start, else None.

        It starts at its own stamp, or else at the stamp of the active plan
        if that is at most 1 s older than the list's arrival (its first plan).
        """
        with self._lock:
            steps = self.steps
            if steps is None or not (steps.t0_ns
                                     or active.stamp_ns >= self._steps_received_ns - NS):
                return None
            self.steps = None
            return steps, steps.t0_ns or active.stamp_ns


def path_footsteps(steps) -> list:
    """Return the Footsteps of a decoded footstep Path (PathSteps)."""
    return [Footstep(s, float(p[0]), float(p[1]), float(p[3]))
            for s, p in zip(steps.sides, steps.poses)]


def lifted_feet_refusal(contacts: Dict[str, ContactDetector], plan: Optional[MessagePlan],
                        t: float) -> Optional[str]:
    """
    Return why a new footstep list is refused at time ``t`` (None if it is taken).

    While a plan runs, a new list needs both feet on the ground (the planner
    applies the same rule to the same wrenches).
    """
    lifted = [side for side in SIDES if contacts[side].in_contact is False]
    if lifted and plan is not None and t < plan.t_final:
        return ('a new footstep plan while the %s foot is off the ground: send it while '
                'both feet are down' % ' and '.join(lifted))
    return None


def footstep_schedule(steps, t0_ns: int, sensing, timing: StepTiming):
    """
    Return the ZmpReference of a footstep list from t0 and the sensed soles (its schedule).

    ``sensing`` is a RobotState (sole positions and rotations); touchdown
    stamps of zero are planned with ``timing``.  ValueError on an infeasible list.
    """
    feet = {s: Footstep(s, float(sensing.sole_positions[s][0]),
                        float(sensing.sole_positions[s][1]),
                        yaw_of(sensing.sole_rotations[s])) for s in SIDES}
    touchdowns = [ns * 1e-9 if ns else None for ns in steps.touchdown_ns]
    if all(t is None for t in touchdowns):
        touchdowns = None
    return build_zmp_reference(feet['left'], feet['right'], path_footsteps(steps), timing,
                               t0=t0_ns * 1e-9, touchdown_times=touchdowns)
