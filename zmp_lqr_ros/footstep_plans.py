"""
A footstep plan and its sanity check: ``FootstepPlan`` and ``validate_steps``.

A plan is the initial feet, a step sequence, its ``StepTiming`` and optional
per-step touchdown times (seconds after the plan start);
``FootstepPlan.zmp_reference(interpolation, t0)`` builds its ZMP reference
(``footsteps.build_zmp_reference``). ``validate_steps`` is the one plan check
of the package, with the limits every plan must respect (``MAX_STEPS``,
``MAX_STEP_LENGTH``, soles that do not overlap). Plans are made by
``footstep_generator.generate_plan`` or read from YAML by
``plan_files.load_plan``.
"""

from dataclasses import dataclass, field
import math
from typing import List, Optional, Sequence, Tuple

import numpy as np

from zmp_lqr_ros.contact_schedule import (check_initial_feet, check_timing, finite_float,
                                          Footstep, placement_rows, SoleGeometry, StepTiming)
from zmp_lqr_ros.footsteps import build_zmp_reference
from zmp_lqr_ros.sole_geometry import sole_overlap_depth
from zmp_lqr_ros.zmp_reference import ZmpReference

# The sanity limits of every plan (the planner node's max_steps and
# max_step_length parameters default to these; PlanLimits checks with them)
MAX_STEP_LENGTH = 1.0        # m, sole-centre distance swing target -> stance foot
MAX_STEPS = 200              # steps in one plan
# Soles may touch but not interpenetrate by more than this (m): rounding only
SOLE_OVERLAP_TOLERANCE = 1e-9


def check_step_count(count: int, max_steps: int = MAX_STEPS) -> None:
    """Raise ValueError if a plan of ``count`` steps has more than ``max_steps``."""
    if count > max_steps:
        raise ValueError(f'footstep plan has {count} steps, more than max_steps = {max_steps}')


def validate_steps(initial_left: Footstep, initial_right: Footstep,
                   steps: Sequence[Footstep], max_step_length: float = MAX_STEP_LENGTH,
                   max_steps: int = MAX_STEPS, sole: SoleGeometry = SoleGeometry()) -> None:
    """
    Check a step sequence for sanity; raise ValueError naming the first problem.

    The one plan check of the package (FootstepPlan, so footstep_publisher and
    the demo's plan files; the planner through PlanLimits.check): at most
    ``max_steps`` steps; each swing target within ``max_step_length`` of the
    stance foot's sole centre; and no sole overlapping the other foot's: the
    initial feet, and each target against the other foot's placement during
    that step (so every pair of placements on the ground together is checked,
    including a target against the other foot's next placement). Soles are
    rectangles with yaw; the overlap test is exact (separating axes,
    ``sole_geometry.sole_overlap_depth``); touching is allowed.
    """
    check_step_count(len(steps), max_steps)
    for i, step in enumerate(steps):
        if not isinstance(step, Footstep):
            raise ValueError(f'step {i} must be a Footstep, got {type(step).__name__}')
    feet = [initial_left, initial_right] + list(steps)
    poses = np.array([(foot.x, foot.y, foot.yaw) for foot in feet])
    depth = sole_overlap_depth(poses[0], poses[1], sole.length, sole.width)
    if depth > SOLE_OVERLAP_TOLERANCE:
        raise ValueError(f'the initial feet overlap: the soles interpenetrate by '
                         f'{100.0 * depth:.1f} cm')
    if not steps:
        return
    is_left = np.array([step.side == 'left' for step in steps])
    stance = placement_rows(is_left)[2]
    length = np.hypot(*(poses[2:, :2] - poses[stance, :2]).T)
    depth = sole_overlap_depth(poses[2:], poses[stance], sole.length, sole.width)
    too_long = length > max_step_length
    overlapping = depth > SOLE_OVERLAP_TOLERANCE
    for i in np.flatnonzero(too_long | overlapping)[:1]:
        step, other = steps[i], feet[stance[i]]
        where = 'its initial placement' if stance[i] < 2 else f'placed by step {stance[i] - 2}'
        target = (f'step {i} ({step.side} foot to ({step.x:.3f}, {step.y:.3f}), yaw '
                  f'{math.degrees(step.yaw):.1f} deg)')
        if too_long[i]:
            raise ValueError(f'{target} is {length[i]:.3f} m from the stance foot, more than '
                             f'max_step_length = {max_step_length} m')
        raise ValueError(f'{target}: its sole overlaps the {other.side} sole (at '
                         f'({other.x:.3f}, {other.y:.3f}), {where}) by {100.0 * depth[i]:.1f} '
                         'cm')


@dataclass
class FootstepPlan:
    """
    Initial feet, a step sequence and its timing.

    ``touchdown_times`` (None, or one entry per step: None = default timing)
    are seconds after the plan start; ``zmp_reference(t0)`` makes them absolute.
    """

    initial_left: Footstep
    initial_right: Footstep
    steps: List[Footstep]
    timing: StepTiming = field(default_factory=StepTiming)
    touchdown_times: Optional[List[Optional[float]]] = None
    name: str = ''

    def __post_init__(self):
        check_initial_feet(self.initial_left, self.initial_right)
        check_timing(self.timing)
        self.steps = list(self.steps)
        validate_steps(self.initial_left, self.initial_right, self.steps)
        if self.touchdown_times is not None:
            times = list(self.touchdown_times)
            if len(times) != len(self.steps):
                raise ValueError(f'touchdown_times has {len(times)} entries for '
                                 f'{len(self.steps)} steps')
            self.touchdown_times = [None if t is None else finite_float(t, f'touchdown time {i}')
                                    for i, t in enumerate(times)]
            if all(t is None for t in self.touchdown_times):
                self.touchdown_times = None
        self.name = str(self.name)

    @property
    def final_feet(self) -> Tuple[Footstep, Footstep]:
        """(left, right) poses after the last step."""
        feet = {'left': self.initial_left, 'right': self.initial_right}
        for step in self.steps:
            feet[step.side] = step
        return feet['left'], feet['right']

    @property
    def final_midpoint(self) -> np.ndarray:
        """Midpoint (2,) of the final sole centres (the held final ZMP)."""
        left, right = self.final_feet
        return 0.5 * (left.position + right.position)

    @property
    def final_heading(self) -> float:
        """Mean yaw (rad) of the final feet."""
        left, right = self.final_feet
        return float(math.atan2(math.sin(left.yaw) + math.sin(right.yaw),
                                math.cos(left.yaw) + math.cos(right.yaw)))

    def zmp_reference(self, interpolation: str = 'linear', t0: float = 0.0) -> ZmpReference:
        """Build this plan's ZMP reference starting at t0."""
        touchdowns = None
        if self.touchdown_times is not None:
            touchdowns = [None if t is None else t0 + t for t in self.touchdown_times]
        return build_zmp_reference(self.initial_left, self.initial_right, self.steps,
                                   self.timing, t0=t0, interpolation=interpolation,
                                   touchdown_times=touchdowns)
