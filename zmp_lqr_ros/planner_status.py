"""
The planner's diagnostic status: its warnings, its bad-input record, its level and message (pure).

The ``zmp_planner`` node keeps its standing warnings in :class:`Warnings`
(logged once per new text), its bad inputs in :class:`ErrorRecord` (which
also decides when one is published at once as an ERROR diagnostic), and
builds its periodic diagnostic status with :func:`session_values`,
:func:`age_values` and :func:`status_level` (doc/planner_node.md lists the
values); :func:`first_pose_report` says what the first pose of a foot that a
plan placed by default did.
"""

import time
from typing import Callable, Dict, List, Optional, Sequence, Tuple

from zmp_lqr_ros.sensed_state import FirstPose

#: Shortest wall time (s) between two ERROR diagnostics of the same bad input (20/s).
ERROR_DIAGNOSTIC_INTERVAL_S = 0.05

_INPUT_NAMES = {'com_state': 'com_state', 'left': 'left foot pose', 'right': 'right foot pose'}
_AGE_KEYS = (('com_state', 'com_state_age_s'), ('left', 'left_pose_age_s'),
             ('right', 'right_pose_age_s'))


class Warnings:
    """The standing warnings of the node by key, in the order they were raised."""

    def __init__(self) -> None:
        """Start with none."""
        self._texts: Dict[str, str] = {}

    def update(self, key: str, text: Optional[str]) -> bool:
        """Set (or clear, for None) the warning ``key``; return True for a new text to log."""
        if text is None:
            self._texts.pop(key, None)
            return False
        new = self._texts.get(key) != text
        self._texts[key] = text
        return new

    def get(self, key: str) -> Optional[str]:
        """Return the warning ``key``, None if it is not raised."""
        return self._texts.get(key)

    def texts(self) -> List[str]:
        """Return the standing warnings."""
        return list(self._texts.values())


class ErrorRecord:
    """The node's bad inputs: their count, the last one, and when to report one at once."""

    def __init__(self, wall_clock: Callable[[], float] = time.monotonic) -> None:
        """Start with no error; ``wall_clock`` (s) spaces the immediate reports."""
        self._wall_clock = wall_clock
        self.count = 0
        self.last = ''           # 'what: error' of the last one
        self.last_ns = 0         # its node time
        self._reported_wall = -float('inf')
        self._reported_text = ''

    def record(self, what: str, error: Exception, stamp_ns: int) -> bool:
        """
        Count one bad input (``what: error`` at node time ``stamp_ns``).

        Return True when it is due as an immediate ERROR diagnostic: a new
        text, or the same one at most every :data:`ERROR_DIAGNOSTIC_INTERVAL_S`.
        """
        self.count += 1
        self.last = '%s: %s' % (what, error)
        self.last_ns = stamp_ns
        wall = self._wall_clock()
        if (wall - self._reported_wall < ERROR_DIAGNOSTIC_INTERVAL_S
                and self.last == self._reported_text):
            return False
        self._reported_wall = wall
        self._reported_text = self.last
        return True


def missing_feet_warning(missing: Sequence[str]) -> Optional[str]:
    """Return the warning for feet without a received pose (None if there are none)."""
    if not missing:
        return None
    return ('no pose received yet for the %s foot: planning from the default '
            'placement (parameters default_*_foot); re-planning from the sensed feet if they '
            'arrive before t0' % ' and '.join(missing))


def first_pose_report(first: FirstPose, unsensed: Sequence[str]) -> Tuple[str, Optional[str]]:
    """
    Return (level, text) of what the first pose of a foot placed by default did.

    INFO for a re-plan, WARN when the walk had started, ERROR for a rejected
    re-plan (the text is what was kept; the error is ``first.error``), and
    no text when the pose agrees with the default placement.  ``unsensed``:
    the feet still without a pose.
    """
    pose = ('the %s foot\'s first pose, %.1f mm, %.1f mrad and %+.1f mm in height from its '
            'default placement' % (first.side, 1e3 * first.offset, 1e3 * first.turn,
                                   1e3 * first.rise))
    if first.outcome == 're-planned':
        rest = ('; the %s foot keeps its default placement until its pose arrives'
                % ' and '.join(unsensed) if unsensed else '')
        return 'INFO', ('re-planned the footstep plan from the sensed feet: %s, arrived after '
                        'the plan%s' % (pose, rest))
    if first.outcome == 'walk started':
        return 'WARN', ('the footstep plan was made from the default placement of the %s '
                        'foot and the walk has started: %s, arrived after t0; the plan keeps '
                        'that placement until a contact change replans from the sensed feet '
                        'in contact' % (first.side, pose))
    if first.outcome == 'rejected':
        return 'ERROR', ('kept the footstep plan from the default placement (%s): the re-plan '
                         'from the sensed feet is invalid' % pose)
    return 'INFO', None


def support_warning(interpolation: str, violations: Sequence) -> Optional[str]:
    """Return the warning for a ZMP reference outside its support polygon (None if inside)."""
    if not violations:
        return None
    return ('the %s ZMP reference leaves the support polygon %d times, by up to %.1f cm: '
            'a controller that keeps the centre of pressure in the soles cannot track it '
            '(interpolations linear and cubic stay inside)'
            % (interpolation, len(violations), 100.0 * max(v.max_distance for v in violations)))


def session_values(session, now: float) -> Dict[str, object]:
    """Return the diagnostic values of a WalkingSession's plan at ``now``."""
    last = session.last
    return {
        'plan_active': session.active(now),
        'steps_taken': last.steps_taken if last else 0,
        'steps_remaining': last.steps_remaining if last else 0,
        'segments': last.reference.segment_count if last else 0,
        'points': last.samples.offsets_ns.size if last else 0,
        'x0_source': last.x0_source if last else '',
    }


def age_values(session, now: float) -> Dict[str, str]:
    """Return the ages (s, '' when never received) of the session's inputs at ``now``."""
    ages = session.ages(now)
    return {name: '' if ages[key] is None else '%.3f' % ages[key] for key, name in _AGE_KEYS}


def status_level(session, now: float, warnings: Sequence[str],
                 max_state_age: float) -> Tuple[str, str]:
    """Return (level, message): WARN with the warnings and stale inputs, else what it does."""
    warnings = list(warnings)
    stale = session.stale(now)
    if stale and session.has_plan:
        warnings.append(
            'stale input (max_state_age %g s): %s; replans use the previous plan\'s '
            'predicted COM state and the planned foot placements instead'
            % (max_state_age, ', '.join('%s %.3f s old' % (_INPUT_NAMES[k], a)
                                        for k, a in sorted(stale.items()))))
    if warnings:
        return 'WARN', '; '.join(warnings)
    if not session.has_plan:
        return 'OK', 'waiting for a footstep plan'
    return 'OK', ('walking' if session.active(now) else 'plan finished')
