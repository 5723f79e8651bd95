"""
The walking session's measurements: sensed foot poses, the COM state, their ages (pure).

:class:`SensedState` is a mixin of :class:`~zmp_lqr_ros.replanning.WalkingSession`:
it records the sensed sole-centre pose of each foot and the measured COM
state, each with the stamp it was measured at, and says how old they are at
a given time (a measurement older than ``max_state_age`` is stale: a replan
does not use it).  Every validation error is a ValueError naming the problem.
"""

import math
from typing import Dict, Optional, Sequence

import numpy as np

from zmp_lqr_ros.contact_schedule import Footstep, SIDES
from zmp_lqr_ros.robot.model import check_side
from zmp_lqr_ros.validation import finite_float


class SensedState:
    """
    The sensed feet and COM state of a WalkingSession, with their stamps.

    A mixin: the session's ``__init__`` creates ``sensed``, ``sensed_time``,
    ``_sensed_feet``, ``_com_record`` and ``max_state_age``.
    """

    def set_max_state_age(self, max_age: float) -> None:
        """Set the largest age (s) of a COM state or foot pose that a replan uses."""
        max_age = float(max_age)
        if not max_age > 0.0:  # inf allowed: never stale
            raise ValueError('max_state_age must be positive, got %r' % (max_age,))
        self.max_state_age = max_age

    def update_foot_pose(self, side: str, x: float, y: float, z: float, yaw: float,
                         stamp: Optional[float] = None) -> None:
        """Record the sensed sole-centre pose of a foot (world frame) measured at stamp."""
        side = check_side(side, 'foot side')
        values = tuple(finite_float(v, '%s foot pose' % side) for v in (x, y, z, yaw))
        self.sensed_time[side] = None if stamp is None else finite_float(stamp, 'pose stamp')
        self.sensed[side] = values
        self._sensed_feet[side] = Footstep(side, values[0], values[1], values[3])  # for replans

    def update_com_state(self, x0: Sequence[float], z: Optional[float] = None,
                         stamp: Optional[float] = None) -> None:
        """Record the measured COM state [x, y, xd, yd] (and height z) measured at stamp."""
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (4,):
            raise ValueError('COM state must have 4 entries [x, y, xd, yd], got shape %s'
                             % (x0.shape,))
        if not np.all(np.isfinite(x0)):
            raise ValueError('COM state contains NaN or inf')
        if z is not None:
            z = finite_float(z, 'COM height')
        if stamp is not None:
            stamp = finite_float(stamp, 'COM state stamp')
        self._com_record = (x0.copy(), z, stamp)

    @property
    def com_state(self) -> Optional[np.ndarray]:
        """Return the last measured COM state [x, y, xd, yd] (None before the first)."""
        return None if self._com_record is None else self._com_record[0]

    @property
    def com_state_z(self) -> Optional[float]:
        """Return the last measured COM height."""
        return None if self._com_record is None else self._com_record[1]

    def ages(self, now: float) -> Dict[str, Optional[float]]:
        """
        Age (s) at now of the COM state and of each foot pose.

        Keys 'com_state', 'left', 'right'; None when never received, 0 for an
        unstamped measurement (never stale) or one stamped after now.
        """
        out: Dict[str, Optional[float]] = {}
        com = self._com_record
        out['com_state'] = None if com is None else (
            0.0 if com[2] is None else max(0.0, now - com[2]))
        for side in SIDES:
            stamp = self.sensed_time[side]
            out[side] = None if self.sensed[side] is None else (
                0.0 if stamp is None else max(0.0, now - stamp))
        return out

    def stale(self, now: float) -> Dict[str, float]:
        """Return {name: age} of the measurements older than max_state_age at now."""
        return {k: a for k, a in self.ages(now).items()
                if a is not None and a > self.max_state_age}

    def ground_z(self) -> float:
        """Mean sensed sole height (0 when no foot was sensed)."""
        zs = [s[2] for s in self.sensed.values() if s is not None]
        return math.fsum(zs) / len(zs) if zs else 0.0
