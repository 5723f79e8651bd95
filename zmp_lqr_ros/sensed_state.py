"""
The walking session's measurements: sensed foot poses, the COM state, their ages (pure).

:class:`SensedState` is a mixin of :class:`~zmp_lqr_ros.replanning.WalkingSession`:
it records the sensed sole-centre pose of each foot and the measured COM
state, each with the stamp it was measured at, and says how old they are at
a given time (a measurement older than ``max_state_age`` is stale: a replan
does not use it).  Every validation error is a ValueError naming the problem.

The first pose of a foot that the current plan placed at its default
placement (no pose had arrived when the plan did: in ROS the start-up order
of the nodes is not guaranteed) decides once whether the plan is re-planned
from the sensed feet (:class:`FirstPose`, :meth:`SensedState.update_foot_pose`).
"""

from dataclasses import dataclass
import math
from typing import Dict, List, Optional, Sequence

import numpy as np

from zmp_lqr_ros.angles import wrap_angle
from zmp_lqr_ros.contact_schedule import Footstep, SIDES
from zmp_lqr_ros.robot.model import check_side
from zmp_lqr_ros.trajectory_samples import Replan
from zmp_lqr_ros.validation import finite_float

#: A sensed foot within this of its default placement needs no re-plan: m in x, y and in
#: height (from the plan's ground), rad in yaw.  Twice the estimation error of the first
#: sensed sole poses of 213 demo walks, standing on their default placement (up to 4.9 mm,
#: 0.5 mrad, 0.4 mm in height): a re-plan for less would chase the estimate's noise.
DEFAULT_PLACEMENT_TOLERANCE = 1e-2

#: What a first pose did to a plan made from the default placement (FirstPose.outcome).
FIRST_POSE_OUTCOMES = ('agrees', 're-planned', 'walk started', 'rejected')

#: The cause of a re-plan from the first sensed feet (Replan.cause).
SENSED_FEET_CAUSE = 'sensed initial feet'


@dataclass(frozen=True)
class FirstPose:
    """
    The first sensed pose of a foot that the current plan placed by default, and its effect.

    ``outcome`` (one of :data:`FIRST_POSE_OUTCOMES`): ``agrees`` (within
    :data:`DEFAULT_PLACEMENT_TOLERANCE`: the plan stays), ``re-planned``
    (before t0: ``replan`` is the same plan re-planned from the sensed feet),
    ``walk started`` (at or after t0: the plan stays), ``rejected`` (the
    re-plan broke a check, ``error`` says which: the plan stays).
    """

    side: str
    offset: float       # horizontal distance of the sensed sole centre from its placement (m)
    turn: float         # |yaw difference| (rad)
    rise: float         # sensed height above the plan's ground (m)
    outcome: str
    replan: Optional[Replan] = None
    error: str = ''


class SensedState:
    """
    The sensed feet and COM state of a WalkingSession, with their stamps.

    A mixin: the session's ``__init__`` creates ``sensed``, ``sensed_time``,
    ``_sensed_feet``, ``_com_record`` and ``max_state_age``; a first pose
    uses the plan's (FootstepProgress) ``_default_placed``, ``_initial``,
    ``_steps``, ``_t0``, ``_touchdown_times``, ``last`` and ``set_plan``.
    """

    def set_max_state_age(self, max_age: float) -> None:
        """Set the largest age (s) of a COM state or foot pose that a replan uses."""
        max_age = float(max_age)
        if not max_age > 0.0:  # inf allowed: never stale
            raise ValueError('max_state_age must be positive, got %r' % (max_age,))
        self.max_state_age = max_age

    def update_foot_pose(self, side: str, x: float, y: float, z: float, yaw: float,
                         stamp: Optional[float] = None,
                         now: Optional[float] = None) -> Optional[FirstPose]:
        """
        Record the sensed sole-centre pose of a foot (world frame) measured at stamp.

        Return None, except for the first pose of a foot that the current plan
        placed by default: a FirstPose saying what it did at ``now`` (default:
        the stamp; ValueError, nothing recorded, without either), see
        ``_first_pose``.
        """
        side = check_side(side, 'foot side')
        values = tuple(finite_float(v, '%s foot pose' % side) for v in (x, y, z, yaw))
        stamp = None if stamp is None else finite_float(stamp, 'pose stamp')
        first = side in self._default_placed
        if first:
            now = stamp if now is None else finite_float(now, 'now')
            if now is None:
                raise ValueError('the first %s foot pose after a plan from its default '
                                 'placement needs a stamp or a time now' % side)
        self.sensed_time[side] = stamp
        self.sensed[side] = values
        self._sensed_feet[side] = Footstep(side, values[0], values[1], values[3])  # for replans
        return self._first_pose(side, now) if first else None

    def _first_pose(self, side: str, now: float) -> FirstPose:
        """
        Decide, once per plan, what the first sensed pose of a foot placed by default does.

        Within DEFAULT_PLACEMENT_TOLERANCE of the placement (and of the plan's
        ground height) nothing; else, before the plan's t0 (nothing of it has
        been executed), re-plan the same steps, t0 and touchdown times from the
        feet sensed now, as if the plan arrived now (``set_plan``: its checks
        apply, a rejected re-plan keeps the plan); from t0 on the plan stays.
        """
        self._default_placed.discard(side)
        placed = self._initial[side]
        x, y, z, yaw = self.sensed[side]
        offset = math.hypot(x - placed.x, y - placed.y)
        turn = abs(float(wrap_angle(yaw - placed.yaw)))
        rise = z - self.last.samples.ground_z
        pose = (side, offset, turn, rise)
        if max(offset, turn, abs(rise)) <= DEFAULT_PLACEMENT_TOLERANCE:
            return FirstPose(*pose, 'agrees')
        if now >= self._t0:
            return FirstPose(*pose, 'walk started')
        try:
            replan = self.set_plan(self._steps, self._t0, now, self._touchdown_times,
                                   cause=SENSED_FEET_CAUSE)
        except ValueError as e:
            return FirstPose(*pose, 'rejected', error=str(e))
        return FirstPose(*pose, 're-planned', replan)

    @property
    def unsensed_feet(self) -> List[str]:
        """Return the feet that no pose has reached yet."""
        return [side for side in SIDES if self.sensed[side] is None]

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
