"""
The bridge loop's timing decisions: lockstep waits, the real-time pace, the push (pure).

The ``atlas_bridge`` node's simulation loop asks these between physics steps
(doc/bridge.md).  Wall-clock readings come from ``wall_clock`` (s, default
``time.monotonic``), so that tests can drive them.

Lockstep (``wait_for_replan``): on a contact change while walking the bridge
publishes the sensing and then holds simulated time until the planner's
replan (a plan stamped at or after the change) arrives, at most
``replan_wait_timeout`` wall seconds; the planner's latency in simulated time
is then zero and runs are repeatable.  Without lockstep the simulation keeps
stepping and the measured lag is reported in the diagnostics.
"""

import time
from typing import Callable, Optional

from zmp_lqr_ros.bridge_statistics import ReplanStatistics

#: Smallest lead (s) over the real-time pace worth a sleep.
MIN_SLEEP_S = 0.0005
#: The pace is checked every this many physics steps.
PACE_EVERY_STEPS = 10


class Lockstep:
    """One lockstep wait at a time: from a contact change to its replan or the timeout."""

    def __init__(self, statistics: ReplanStatistics,
                 wall_clock: Callable[[], float] = time.monotonic) -> None:
        """Record the waits in ``statistics``."""
        self._statistics = statistics
        self._wall_clock = wall_clock
        self.since: Optional[float] = None     # wall time the wait began, None: not waiting
        self.contact_ns = 0                    # simulated time of the contact change

    @property
    def waiting(self) -> bool:
        """Return True while simulated time is held."""
        return self.since is not None

    def start(self, contact_ns: int) -> None:
        """Hold simulated time for the replan of the contact change at ``contact_ns``."""
        self.since = self._wall_clock()
        self.contact_ns = contact_ns

    def cancel(self) -> None:
        """Stop waiting (the robot fell)."""
        self.since = None

    def done(self, answered: bool, timeout: float) -> bool:
        """
        Return True (and stop waiting) when the wait ends.

        It ends when ``answered`` (the replan arrived) or after ``timeout``
        wall seconds; both are recorded in the statistics.
        """
        elapsed = self._wall_clock() - self.since
        if answered:
            self._statistics.lockstep_waited(elapsed * 1e3)
        elif elapsed > timeout:
            self._statistics.lockstep_timed_out()
        else:
            return False
        self.since = None
        return True


class RealTimePace:
    """Keeps simulated time from running ahead of ``real_time_factor`` x wall time."""

    def __init__(self, sim_ns: int, wall_clock: Callable[[], float] = time.monotonic) -> None:
        """Start pacing from simulated time ``sim_ns`` now."""
        self._wall_clock = wall_clock
        self._wall0, self._sim0 = wall_clock(), sim_ns

    def sleep_s(self, sim_ns: int, real_time_factor: float, step: int) -> float:
        """
        Return how long to sleep (s, 0 for none) after physics step number ``step``.

        A factor of 0 (or less) runs as fast as possible; the pace restarts
        from where it is when a limit is set again.
        """
        if real_time_factor <= 0:
            self._wall0, self._sim0 = self._wall_clock(), sim_ns
            return 0.0
        if step % PACE_EVERY_STEPS:
            return 0.0
        ahead = ((sim_ns - self._sim0) * 1e-9 / real_time_factor
                 - (self._wall_clock() - self._wall0))
        return ahead if ahead > MIN_SLEEP_S else 0.0


class Push:
    """The configured lateral push: started once, ``push_time`` s after the plan start."""

    def __init__(self) -> None:
        """Not started."""
        self.start: Optional[float] = None      # simulated time it started

    def due(self, t: float, schedule_t0: Optional[float], push_time: float, force: float,
            duration: float) -> bool:
        """Return True once, at the first ``t`` at or after the push time of a real push."""
        if self.start is not None or schedule_t0 is None:
            return False
        if push_time < 0.0 or force == 0.0 or duration <= 0.0:
            return False
        if t < schedule_t0 + push_time:
            return False
        self.start = t
        return True
