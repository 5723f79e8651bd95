"""
The ``zmp_planner`` node's diagnostics: bad inputs, standing warnings, the periodic status.

:class:`PlannerDiagnostics` publishes one ``diagnostics`` status named
``<node>: replanning``: every ``diagnostics_period``, after each new plan,
and at once (at most 20 per second for a repeated one) as an ERROR for a bad
input, which is also logged.  The decisions (when to report, which level,
which message) are :mod:`zmp_lqr_ros.planner_status`'s; doc/planner_node.md
lists the values.
"""

from typing import Dict, Optional, Tuple

from diagnostic_msgs.msg import DiagnosticArray

from zmp_lqr_ros.nodes.monitoring_messages import diagnostic_array
from zmp_lqr_ros.planner_statistics import last_latency_values
from zmp_lqr_ros.planner_status import (age_values, ErrorRecord, session_values, status_level,
                                        Warnings)


class PlannerDiagnostics:
    """The planner's diagnostics publisher, its error record and its warnings."""

    def __init__(self, node) -> None:
        """Create the publisher on ``node`` (a ZmpPlannerNode, whose state it reports)."""
        self.node = node
        self.pub = node.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.bad_inputs = ErrorRecord()
        self.warnings = Warnings()

    def error(self, what: str, error: Exception) -> None:
        """Log a bad input, count it, publish an ERROR diagnostic (repeats at most 20/s)."""
        report = self.bad_inputs.record(what, error, self.node.now_ns())
        self.node.get_logger().error(self.bad_inputs.last, throttle_duration_sec=1.0)
        if report:
            self.publish(level='ERROR', message=self.bad_inputs.last)

    def warn(self, key: str, text: Optional[str]) -> None:
        """Set or clear (None) a standing warning of the status; log each new text."""
        if self.warnings.update(key, text):
            self.node.get_logger().warn(text)

    def status(self) -> Tuple[str, str, Dict[str, object]]:
        """Return (level, message, values) of the current diagnostic status."""
        node = self.node
        s = node.session
        replans = node.contact_replans
        now = node.session_time(node.now_ns())
        values = {
            'replans': node.replans, 'last_replan_cause': node.last_cause,
            'errors': self.bad_inputs.count, 'last_error': self.bad_inputs.last,
            **session_values(s, now),
            'contact_left': node.detectors['left'].in_contact,
            'contact_right': node.detectors['right'].in_contact,
            'lqr_builds': s.lqr_builds,
            'solved_replans': s.solved_replans,
            'serialization': 'cdr' if node.outputs.fast_serialization else 'objects',
            'contact_changes': replans.contact_changes,
            'coalesced_replans': replans.coalesced_replans,
            'deferred_replans': replans.deferred_replans,
            **age_values(s, now),
            **last_latency_values(node.latency.last),
            **node.latency.summary(),
        }
        level, message = status_level(s, now, self.warnings.texts(), node.cfg['max_state_age'])
        return level, message, values

    def publish(self, level: Optional[str] = None, message: Optional[str] = None) -> None:
        """Publish the status (``level`` and ``message`` replace its own if given)."""
        lvl, msg, values = self.status()
        self.pub.publish(diagnostic_array(
            self.node.now_ns(), '%s: replanning' % self.node.get_name(), level or lvl,
            message or msg, values, hardware_id=self.node.get_fully_qualified_name()))
