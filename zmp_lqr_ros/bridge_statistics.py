"""
The bridge's replan statistics: contact changes, replan lag, lockstep waits, plan switches.

Pure (no ROS): the ``atlas_bridge`` node records the events here as they
happen in its simulation loop and reports :meth:`ReplanStatistics.values` in
its diagnostics (doc/bridge.md).
"""

from typing import Callable, Dict, List, Optional

import numpy as np


def _stat(values: List[float], reduce: Callable) -> str:
    """Return ``reduce(values)`` as a diagnostic value, 'nan' if there are none."""
    return f'{reduce(np.asarray(values, float)):.3f}' if len(values) else 'nan'


class ReplanStatistics:
    """What the bridge measured of the planner's replans, in simulated and wall time."""

    def __init__(self) -> None:
        """Start with no events."""
        self.contact_changes = 0
        self.lag_pending_ns: Optional[int] = None   # contact change not yet answered by a plan
        self.lag_sim_ms: List[float] = []
        self.wait_wall_ms: List[float] = []
        self.wait_timeouts = 0
        self.switch_du: List[float] = []            # |change of u| at each plan switch (m/s^2)

    def contact_changed(self, sim_ns: int, walking: bool) -> None:
        """Count a contact change; while walking, the next plan's lag is measured from it."""
        self.contact_changes += 1
        if walking:
            self.lag_pending_ns = sim_ns

    def plan_applied(self, stamp_ns: int, sim_ns: int) -> None:
        """Record the lag if this plan (stamped at or after the change) answers a change."""
        if self.lag_pending_ns is not None and stamp_ns >= self.lag_pending_ns - 1:
            self.lag_sim_ms.append((sim_ns - self.lag_pending_ns) * 1e-6)
            self.lag_pending_ns = None

    def plan_switched(self, previous, plan, t: float, x: np.ndarray) -> None:
        """Record |u_new - u_old| (eq. 20 at the COM state x) if both plans cover time t."""
        if not (plan.t_start <= t <= min(plan.t_final, previous.t_final)):
            return
        self.switch_du.append(float(np.linalg.norm(plan.control(t, x) - previous.control(t, x))))

    def lockstep_waited(self, wall_ms: float) -> None:
        """Record a lockstep wait that the replan ended."""
        self.wait_wall_ms.append(wall_ms)

    def lockstep_timed_out(self) -> None:
        """Count a lockstep wait that ``replan_wait_timeout`` ended."""
        self.wait_timeouts += 1

    def values(self) -> Dict[str, str]:
        """Return the diagnostic key/values of these statistics (doc/bridge.md)."""
        lag, wait, du = self.lag_sim_ms, self.wait_wall_ms, self.switch_du
        return {
            'contact_changes': str(self.contact_changes),
            'replan_lag_sim_ms_median': _stat(lag, np.median),
            'replan_lag_sim_ms_max': _stat(lag, np.max),
            'lockstep_wait_wall_ms_median': _stat(wait, np.median),
            'lockstep_wait_wall_ms_max': _stat(wait, np.max),
            'lockstep_waits': str(len(wait)),
            'plan_switch_du_median': _stat(du, np.median),
            'plan_switch_du_max': _stat(du, np.max),
            'lockstep_timeouts': str(self.wait_timeouts),
        }


def cpu_per_sim_second(cpu_s: float, sim_s: float) -> str:
    """CPU seconds per simulated second as a diagnostic value (< 1 for real time)."""
    return f'{cpu_s / sim_s:.3f}' if sim_s > 0 else 'nan'
