"""
The planner's contact replans: queued contact changes, coalesced and rate limited (pure).

The ``zmp_planner`` node feeds each foot's normal force through here from its
wrench callback (:meth:`ContactReplans.force_sample`, which queues every
debounced contact change) and, holding its session lock, applies the queue
to its :class:`~zmp_lqr_ros.replanning.WalkingSession` and takes the replan
due now, if any (:meth:`ContactReplans.take`): at most one per ``min_replan_interval``; the
changes in between are coalesced into one replan, which the node's
deferred-replan timer asks for once the interval has passed
(doc/planner_node.md).
"""

import collections
import math
from typing import Deque, Optional, Tuple

from zmp_lqr_ros.contact_detection import ContactDetector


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

    def force_sample(self, session, side: str, detector: ContactDetector, force: float,
                     t: float) -> bool:
        """
        Feed one normal force of ``side`` at time ``t``; return True if a change was queued.

        The first sample of a foot only sets the session's contact state (no change).
        """
        event = detector.update(force, t)
        if event is None:
            if session.contact[side] is None:
                session.contact[side] = detector.in_contact
            return False
        self.add(side, *event)
        return True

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

    def take(self, session, now: float, replan_on_contact: bool,
             min_interval: float) -> Optional[str]:
        """
        Apply the queue to ``session``; return the cause of the contact replan to make now.

        None when none is due (see :meth:`due`) or no plan is active at ``now``;
        otherwise the rate limit counts from ``now``.
        """
        self.apply(session, now, replan_on_contact)
        cause = self.due(now, min_interval)
        if cause is None or not session.active(now):
            return None
        self._last_replan = now
        return cause
