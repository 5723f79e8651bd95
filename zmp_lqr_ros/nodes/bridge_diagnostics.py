"""
The ``atlas_bridge`` node's diagnostics: bad inputs, controller errors, the simulation status.

:class:`BridgeDiagnostics` publishes one ``diagnostics`` status named
``atlas_bridge: simulation`` (hardware id ``pybullet_atlas``) at
``diagnostics_rate``, at a fall and at once as an ERROR for each rejected
input, which is also logged; doc/bridge.md lists its values.
"""

import time
from typing import Dict, Optional

from diagnostic_msgs.msg import DiagnosticArray

from zmp_lqr_ros.bridge_statistics import cpu_per_sim_second
from zmp_lqr_ros.nodes.monitoring_messages import diagnostic_array


def _seconds(t: Optional[float]) -> str:
    """Return a time (s) as a diagnostic value, 'nan' for none."""
    return 'nan' if t is None else f'{t:.3f}'


class BridgeDiagnostics:
    """The bridge's diagnostics publisher and the error counts it reports."""

    def __init__(self, node) -> None:
        """Create the publisher on ``node`` (an AtlasBridge, whose state it reports)."""
        self.node = node
        self.pub = node.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.errors = 0
        self.last_error = ''
        self._controller_errors_reported = 0
        self._rejected_reported = 0
        self._loop_start = None          # (thread CPU s, sim ns) when the clock starts
        self._loop_cpu_s = 0.0

    def reject(self, what: str, err: Exception) -> None:
        """Count and log a bad input (ignored), publish an ERROR status at once."""
        self.errors += 1
        self.last_error = f'{what}: {err}'
        self.node.get_logger().error(f'ignored {what}: {err}')
        self.publish(force_error=True)

    def report_controller_errors(self) -> None:
        """Log (at most once a second) the ticks whose controller raised; the bridge goes on."""
        backend = self.node.backend
        count = getattr(backend, 'controller_errors', 0)
        if count != self._controller_errors_reported:
            self._controller_errors_reported = count
            self.node.get_logger().error(
                f'controller failed on {count} ticks so far (joint damping instead): '
                f'{backend.last_controller_error}', throttle_duration_sec=1.0)

    def loop_started(self, sim_ns: int) -> None:
        """Start measuring the loop thread's CPU time from simulated time ``sim_ns``."""
        self._loop_start = (time.thread_time(), sim_ns)

    def measure_loop(self) -> None:
        """Take the loop thread's CPU time so far (call from the loop's thread)."""
        self._loop_cpu_s = time.thread_time() - self._loop_start[0]

    def _estimator_rejected(self) -> int:
        estimator = getattr(self.node.backend, 'estimator', None)
        return int(getattr(estimator, 'rejected', 0))

    def values(self) -> Dict[str, str]:
        """Return the diagnostic key/values of the bridge now (also for tests)."""
        node = self.node
        sim_ns = node.sim_ns
        sim_s = (sim_ns - self._loop_start[1]) * 1e-9 if self._loop_start else 0.0
        stats = getattr(node.backend, 'controller_stats', None)
        return {
            'sim_time_s': f'{sim_ns * 1e-9:.3f}',
            'fallen': str(node.fallen),
            'fall_time_s': _seconds(node.fall_time),
            'fall_reason': node.fall_reason,
            'plans_received': str(node.inbox.received),
            **node.replan_statistics.values(),
            'push_start_s': _seconds(node.push.start),
            'schedule_t0_s': _seconds(node.schedule_t0),
            'errors': str(self.errors),
            'last_error': self.last_error,
            'estimator_rejected_samples': str(self._estimator_rejected()),
            'stale_plans_ignored': str(node.inbox.stale),
            # CPU seconds of the loop's thread per simulated second (< 1 for real time)
            'loop_cpu_per_sim_second': cpu_per_sim_second(self._loop_cpu_s, sim_s),
            **({} if stats is None else {k: (f'{v:.3f}' if isinstance(v, float) else str(v))
                                         for k, v in stats().items()}),
        }

    def publish(self, force_error: bool = False) -> None:
        """Publish the status; first report samples the state estimator rejected."""
        node = self.node
        rejected = self._estimator_rejected()
        if rejected > self._rejected_reported:     # the estimator kept its last estimate
            self._rejected_reported = rejected
            self.reject('sensor sample (state estimator)',
                        ValueError(node.backend.estimator.last_error))
            return
        if node.fallen:
            level, message = 'ERROR', 'robot fell'
        elif force_error:
            level, message = 'ERROR', self.last_error
        else:
            level, message = 'OK', 'walking' if node.active_plan is not None else 'standing'
        self.pub.publish(diagnostic_array(node.sim_ns, 'atlas_bridge: simulation', level,
                                          message, self.values(), hardware_id='pybullet_atlas'))
