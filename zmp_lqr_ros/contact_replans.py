"""
The planner's contact replans: queued contact changes, coalesced and rate limited (pure).

The ``zmp_planner`` node queues every debounced contact change here from its
wrench callback (:meth:`ContactReplans.add`) and, holding its session lock,
applies the queue to its :class:`~zmp_lqr_ros.replanning.WalkingSession`
(:meth:`ContactReplans.apply`) and asks whether a replan is due now
(:meth:`ContactReplans.due`): at most one per ``min_replan_interval``; the
changes in between are coalesced into one replan, which the node's
deferred-replan timer asks for once the interval has passed
(doc/planner_node.md).
"""

import collections
import math
from typing import Deque, Optional, Tuple


class ContactReplans:
    """Contact changes waiting for a replan, and the counts the diagnostics report."""

    def __init__(self) -> None:
        """Start with no change queued and no replan made."""
        # (side, in_contact, time), appended by the wrench callback (a deque append needs no
        # lock) and applied to the session by whoever holds the session lock next
        self._events: Deque[Tuple[str, bool, float]] = collections.deque()
        self.pending_cause: Optional[str] = None   # the replan the applied changes ask for
        self._coalesced = 0
        self._last_replan = -math.inf
        self.contact_changes = 0      # debounced changes queued
        self.coalesced_replans = 0    # replans that covered more than one change
        self.deferred_replans = 0     # replans that the rate limit held back (the node counts)

    def add(self, side: str, in_contact: bool, t: float) -> None:
        """Queue one debounced contact change of ``side`` at time ``t``."""
        self.contact_changes += 1
        self._events.append((side, in_contact, t))

    @property
    def idle(self) -> bool:
        """Return True when no change is queued and no replan is pending."""
        return not self._events and self.pending_cause is None

    def apply(self, session, now: float, replan_on_contact: bool) -> None:
        """
        Apply the queued changes to ``session`` (at their times, none after ``now``).

        A change while a plan is active makes a replan pending if
        ``replan_on_contact``; a second one before that replan is coalesced
        into it.
        """
        while self._events:
            side, in_contact, t_event = self._events.popleft()
            active = session.contact_changed(side, in_contact, min(t_event, now))
            if active and replan_on_contact:
                if self.pending_cause is not None:
                    self._coalesced += 1
                self.pending_cause = '%s %s' % (side, 'touchdown' if in_contact else 'lift-off')

    def covered(self) -> None:
        """Mark the pending changes as covered by a replan made for another reason."""
        self.pending_cause = None
        self._coalesced = 0

    def due(self, now: float, min_interval: float) -> Optional[str]:
        """
        Return the cause of the replan due at ``now`` and clear it, or None.

        None when no replan is pending, or when the last contact replan was
        less than ``min_interval`` ago (the replan stays pending).
        """
        if self.pending_cause is None or now - self._last_replan < min_interval:
            return None
        cause = self.pending_cause
        if self._coalesced:
            cause += ' (and %d earlier changes, coalesced)' % self._coalesced
            self.coalesced_replans += 1
        self.covered()
        return cause

    def replanning(self, now: float) -> None:
        """Record that a contact replan starts at ``now`` (the rate limit counts from it)."""
        self._last_replan = now
