"""
Contact detection: debounced touchdown / lift-off events from a foot's normal force (pure).

:class:`ContactDetector` turns a stream of normal forces into debounced
touchdown / lift-off events (threshold with hysteresis, plus a minimum hold
time so that force chatter cannot cause a replan storm).  The planner, the
bridge, the state estimator and the walk analysis all use it.
"""

from typing import Optional, Tuple

from zmp_lqr_ros.validation import finite_float

# Smallest contact debounce (s) and hysteresis (N): with 0 a force chattering across the
# threshold commits a contact change on every message (issue 10.6); with 0.5 ms a change
# needs a second sample in the new state even from a 1 kHz sensor, and 1 N is far below
# any force sensor's noise on a 1.5 kN robot.
MIN_CONTACT_DEBOUNCE = 0.0005
MIN_CONTACT_HYSTERESIS = 1.0


class ContactDetector:
    """
    Debounced contact state of one foot from its normal force.

    Contact begins when the force exceeds ``threshold`` and ends when it falls
    below ``threshold - hysteresis``; a change is committed only after the new
    state has held for ``debounce`` seconds (on the times passed in), and its
    event time is when the force first crossed.  The first sample sets the
    state without an event.  So a force flickering within the hysteresis band
    never changes the state, and one flickering across it faster than
    ``debounce`` never either: at most one change per ``debounce`` seconds.
    """

    def __init__(self, threshold: float = 50.0, hysteresis: float = 20.0,
                 debounce: float = 0.01):
        """Configure; ValueError on non-finite values or values below the minimums."""
        self.configure(threshold, hysteresis, debounce)
        self.in_contact: Optional[bool] = None
        self._candidate_since: Optional[float] = None
        self.last_force = float('nan')

    def configure(self, threshold: float, hysteresis: float, debounce: float) -> None:
        """Change the thresholds (state kept)."""
        threshold = finite_float(threshold, 'contact force threshold')
        hysteresis = finite_float(hysteresis, 'contact force hysteresis')
        debounce = finite_float(debounce, 'contact debounce')
        if threshold <= 0.0:
            raise ValueError('contact force threshold must be positive, got %g' % threshold)
        if not MIN_CONTACT_HYSTERESIS <= hysteresis < threshold:
            raise ValueError('contact force hysteresis must be in [%g N, threshold), got %g'
                             % (MIN_CONTACT_HYSTERESIS, hysteresis))
        if debounce < MIN_CONTACT_DEBOUNCE:
            raise ValueError('contact debounce must be >= %g s, got %g'
                             % (MIN_CONTACT_DEBOUNCE, debounce))
        self.threshold, self.hysteresis, self.debounce = threshold, hysteresis, debounce

    def reset(self) -> None:
        """Forget the state (the next sample initializes it)."""
        self.in_contact = None
        self._candidate_since = None

    def update(self, force: float, t: float) -> Optional[Tuple[bool, float]]:
        """
        Feed one force sample at time t.

        Returns (in_contact, event_time) when the state changes, else None.
        """
        force = finite_float(force, 'normal force')
        t = finite_float(t, 'sample time')
        self.last_force = force
        if self.in_contact is None:
            self.in_contact = force > self.threshold
            return None
        if self.in_contact:
            raw = force > self.threshold - self.hysteresis
        else:
            raw = force > self.threshold
        if raw == self.in_contact:
            self._candidate_since = None
            return None
        if self._candidate_since is None or t < self._candidate_since:
            self._candidate_since = t
        if t - self._candidate_since >= self.debounce:
            since = self._candidate_since
            self.in_contact = raw
            self._candidate_since = None
            return raw, since
        return None
