"""
Feet, timing and the contact schedule of a walk (pure Python and numpy).

``Footstep`` is a foot placement (sole centre and yaw), ``SoleGeometry`` the
sole rectangle (size from ``robot/model.py``), ``StepTiming`` the default
durations. ``ContactSchedule`` says which feet are in support over time (built
by ``footsteps.build_zmp_reference``, which documents the timeline), as arrays
over the phases with the ``ContactPhase`` objects made on first use.
"""

from bisect import bisect_right
from dataclasses import dataclass, field, fields
from typing import List, Optional, Sequence, Tuple

import numpy as np

from zmp_lqr_ros.robot.model import check_side, SIDES, SOLE_LENGTH, SOLE_WIDTH
from zmp_lqr_ros.sole_geometry import sole_corners
from zmp_lqr_ros.validation import finite_float

__all__ = ['SIDES', 'finite_float', 'other_side', 'SoleGeometry', 'Footstep', 'StepTiming',
           'check_timing', 'check_initial_feet',
           'ContactPhase', 'ContactSchedule', 'placement_rows', 'EARLY_TOUCHDOWN_FRACTION']

#: A touchdown before the planned one lands the step only after this fraction of its single
#: support (swing): earlier, a contact flicker of a foot unloading before its lift-off would
#: count as the step taken where the foot still stands (the planner and the QP's contact
#: roles use this one rule).
EARLY_TOUCHDOWN_FRACTION = 0.5


def other_side(side: str) -> str:
    """Return the other foot: 'left' <-> 'right'."""
    return 'right' if check_side(side) == 'left' else 'left'


def _require_positive(instance, what: str) -> None:
    """Make every field of a frozen dataclass a finite positive float, or raise ValueError."""
    for name in (f.name for f in fields(instance)):
        value = finite_float(getattr(instance, name), f'{what} {name}')
        if value <= 0.0:
            raise ValueError(f'{what} {name} must be positive, got {value}')
        object.__setattr__(instance, name, value)


@dataclass(frozen=True)
class SoleGeometry:
    """Sole rectangle (m), centred on the sole centre, aligned with the foot yaw."""

    length: float = SOLE_LENGTH
    width: float = SOLE_WIDTH

    def __post_init__(self):
        _require_positive(self, 'sole')


@dataclass(frozen=True)
class Footstep:
    """
    A foot placement: which foot, its sole centre (x, y) in the world, yaw about z.

    Positions are the SOLE CENTRE on the ground (m), yaw in radians.
    """

    side: str
    x: float
    y: float
    yaw: float = 0.0

    def __post_init__(self):
        check_side(self.side, 'footstep side')
        for name in ('x', 'y', 'yaw'):
            object.__setattr__(self, name, finite_float(getattr(self, name),
                                                        f'footstep {name}'))

    @property
    def position(self) -> np.ndarray:
        """Sole centre (2,) in the world frame."""
        return np.array([self.x, self.y])

    @property
    def pose(self) -> np.ndarray:
        """(x, y, yaw) as a (3,) array."""
        return np.array([self.x, self.y, self.yaw])

    def corners(self, sole: SoleGeometry = SoleGeometry()) -> np.ndarray:
        """Return the 4 sole corners, counter-clockwise, in the world frame: (4, 2)."""
        return sole_corners(self.pose, sole.length, sole.width)


@dataclass(frozen=True)
class StepTiming:
    """Default walking timing (s); every duration must be finite and positive."""

    single_support: float = 0.8
    double_support: float = 0.4
    initial_shift: float = 1.0
    final_settle: float = 1.0

    def __post_init__(self):
        _require_positive(self, 'timing')


def check_timing(timing: object) -> StepTiming:
    """Return timing if it is a StepTiming, else raise ValueError."""
    if not isinstance(timing, StepTiming):
        raise ValueError(f'timing must be a StepTiming, got {type(timing).__name__}')
    return timing


def check_initial_feet(initial_left: object, initial_right: object) -> None:
    """Raise ValueError unless the initial feet are a left and a right Footstep."""
    for foot, side in ((initial_left, 'left'), (initial_right, 'right')):
        if not isinstance(foot, Footstep) or foot.side != side:
            raise ValueError(f'initial {side} foot must be a {side} Footstep, got {foot!r}')


@dataclass(frozen=True)
class ContactPhase:
    """
    One contact phase [start, end) of the schedule.

    ``support`` names the feet on the ground ('left', 'right' order in double
    support) and ``support_feet`` gives their poses in the same order. In single
    support ``swing_side`` is the swinging foot, moving from ``swing_start`` to
    ``swing_target``, and ``step_index`` is that step's index. In double support
    the swing fields are None and ``step_index`` is the index of the step that
    just touched down (None for the initial double support).
    """

    start: float
    end: float
    support: Tuple[str, ...]
    support_feet: Tuple[Footstep, ...]
    swing_side: Optional[str] = None
    swing_start: Optional[Footstep] = None
    swing_target: Optional[Footstep] = None
    step_index: Optional[int] = None

    @property
    def is_double_support(self) -> bool:
        """Tell whether both feet are on the ground."""
        return len(self.support) == 2

    @property
    def duration(self) -> float:
        """Phase length (s)."""
        return self.end - self.start


@dataclass(eq=False)
class ContactSchedule:
    """
    Which feet are in support over time, with their poses.

    Stored as arrays over the phases (built by build_zmp_reference): phase p
    is [starts[p], ends[p]); ``feet`` lists the initial left and right feet
    then the steps, and each phase names its support feet by row in that list
    (single support: the stance foot, then -1). ``phases`` builds the
    ContactPhase objects on first use. ``touchdown_times[i]`` (T_i) and
    ``liftoff_times[i]`` (L_i) are absolute times of step i over the whole
    plan (a truncated schedule keeps them, so ``phase.step_index`` always
    indexes them).
    """

    feet: Sequence[Footstep]
    poses: np.ndarray               # (F, 3) x, y, yaw of feet
    starts: np.ndarray              # (P,)
    ends: np.ndarray                # (P,)
    support_rows: np.ndarray        # (P, 2) rows of the support feet, (stance, -1) in single
    swing_rows: np.ndarray          # (P,) row the swing foot lifts off from, -1 in double
    step_index: np.ndarray          # (P,) -1 for the initial double support
    final_rows: Tuple[int, int]
    touchdown_times: np.ndarray
    liftoff_times: np.ndarray
    _phases: Optional[List[ContactPhase]] = field(default=None, init=False, repr=False)
    _start_list: Optional[list] = field(default=None, init=False, repr=False)

    initial_left = property(lambda self: self.feet[0], doc='Left foot before the first step.')
    initial_right = property(lambda self: self.feet[1], doc='Right foot before the first step.')
    final_left = property(lambda self: self.feet[self.final_rows[0]],
                          doc='Left foot after the last step.')
    final_right = property(lambda self: self.feet[self.final_rows[1]],
                           doc='Right foot after the last step.')

    @property
    def phases(self) -> List[ContactPhase]:
        """Return the ContactPhase of each phase (built once)."""
        if self._phases is None:
            self._phases = [self._phase(p) for p in range(self.starts.size)]
        return self._phases

    def _phase(self, p: int) -> ContactPhase:
        first, second = (int(r) for r in self.support_rows[p])
        step = int(self.step_index[p])
        start, end = float(self.starts[p]), float(self.ends[p])
        if second >= 0:
            return ContactPhase(start, end, SIDES, (self.feet[first], self.feet[second]),
                                step_index=None if step < 0 else step)
        stance, target = self.feet[first], self.feet[step + 2]
        return ContactPhase(start, end, (stance.side,), (stance,), target.side,
                            self.feet[int(self.swing_rows[p])], target, step)

    def support_poses(self) -> np.ndarray:
        """Poses (P, 2, 3) (x, y, yaw) of the support feet of each phase (single: twice)."""
        rows = np.where(self.support_rows < 0, self.support_rows[:, :1], self.support_rows)
        return self.poses[rows]

    @property
    def t_start(self) -> float:
        """Start of the first phase (s)."""
        return float(self.starts[0])

    @property
    def t_final(self) -> float:
        """End of the last phase (s)."""
        return float(self.ends[-1])

    def phase_at(self, t: float) -> ContactPhase:
        """Return the phase containing t (first before the start, last after the end)."""
        t = finite_float(t, 'time')
        if self._start_list is None:
            self._start_list = self.starts.tolist()
        index = bisect_right(self._start_list, t) - 1
        return self.phases[min(max(index, 0), self.starts.size - 1)]

    def phase_indices(self, t) -> np.ndarray:
        """Vectorized phase_at: indices into ``phases`` for an array of times."""
        index = np.searchsorted(self.starts, np.asarray(t, dtype=float), side='right') - 1
        return np.clip(index, 0, self.starts.size - 1)

    def truncated(self, t_start: float) -> 'ContactSchedule':
        """Return the schedule from t_start on (the phase containing it clipped)."""
        first = min(int(np.searchsorted(self.ends, t_start, side='right')),
                    self.starts.size - 1)
        starts = self.starts[first:].copy()
        ends = self.ends[first:].copy()
        starts[0] = t_start
        ends[0] = max(ends[0], t_start)
        return ContactSchedule(self.feet, self.poses, starts, ends, self.support_rows[first:],
                               self.swing_rows[first:], self.step_index[first:],
                               self.final_rows, self.touchdown_times, self.liftoff_times)


def placement_rows(is_left: np.ndarray) -> Tuple[np.ndarray, ...]:
    """
    Which placement each foot is on, by row in [initial left, initial right, *steps].

    ``is_left`` (N,): the side of each step. Returns four (N,) int arrays: the
    row of the left and of the right foot after step i, the row of the stance
    foot during step i and the row the swing foot lifts off from.
    """
    rows = np.arange(2, is_left.size + 2)
    left_after = np.maximum.accumulate(np.where(is_left, rows, 0))
    right_after = np.maximum.accumulate(np.where(is_left, 1, rows))
    left_before = np.r_[0, left_after[:-1]]
    right_before = np.r_[1, right_after[:-1]]
    return (left_after, right_after, np.where(is_left, right_before, left_before),
            np.where(is_left, left_before, right_before))
