"""
The planner's replan latency statistics for its diagnostics: the last replan's parts, medians.

Pure (no ROS): the ``zmp_planner`` node times each replan's parts (seconds,
keys :data:`LATENCY_KEYS`) and keeps the records in a :class:`LatencyRecord`;
the functions here turn them into diagnostic values in ms (doc/planner_node.md).
"""

from typing import Dict, List, Sequence

import numpy as np

#: The timed parts of a replan: the session's (spline, solve, sample), the node's, the sum.
LATENCY_KEYS = ('spline', 'solve', 'sample', 'message', 'publish', 'total', 'cpu')
#: The replans the summary covers (the most recent).
SUMMARY_REPLANS = 1000


def last_latency_values(latency: Dict[str, float]) -> Dict[str, str]:
    """Return the ``<part>_ms`` values of one replan ('' for a part it has not)."""
    return {'%s_ms' % key: '%.3f' % (1e3 * latency[key]) if key in latency else ''
            for key in LATENCY_KEYS}


def latency_summary(latencies: Sequence[Dict[str, float]]) -> Dict[str, str]:
    """Return part medians and the total's p90, p99, max (ms) over the last 1000 replans."""
    recent: List[Dict[str, float]] = list(latencies[-SUMMARY_REPLANS:])
    if not recent:
        return {}
    out = {}
    for key in LATENCY_KEYS:
        out['%s_ms_median' % key] = '%.3f' % (1e3 * float(np.median([r[key] for r in recent])))
    total = 1e3 * np.array([r['total'] for r in recent])
    for q in (90, 99):
        out['total_ms_p%d' % q] = '%.3f' % float(np.percentile(total, q))
    out['total_ms_max'] = '%.3f' % float(total.max())
    out['latency_replans'] = str(len(recent))
    return out


class LatencyRecord:
    """The timed parts of the last replans: the last one, and a bounded history."""

    #: history length at which the oldest half is dropped
    MAX_RECORDS = 10000

    def __init__(self) -> None:
        """Start with no replan."""
        self.last: Dict[str, float] = {}
        self.records: List[Dict[str, float]] = []

    def add(self, latency: Dict[str, float]) -> None:
        """Record one replan's parts (s)."""
        self.last = latency
        self.records.append(latency)
        if len(self.records) > self.MAX_RECORDS:
            del self.records[:self.MAX_RECORDS // 2]

    def summary(self) -> Dict[str, str]:
        """Return :func:`latency_summary` of the recorded replans."""
        return latency_summary(self.records)
