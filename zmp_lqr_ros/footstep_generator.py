"""
A generator for simple walks: ``generate_plan``.

Conventions: ``start`` = (x, y, yaw) of the initial stance midline, the
initial feet at +/- step_width / 2 across it. The walk first translates
(``distance`` forward, negative = backward, and ``lateral_distance`` to the
left along the start heading), then turns in place by ``turn_angle`` (left
positive), and the final step brings the feet side by side at the goal
stance: midpoint = start + R(yaw) [distance, lateral_distance], heading = yaw
+ turn_angle. Feet alternate from ``first_foot``. Each step advances the
midline at most ``step_length`` (the offset between consecutive footsteps);
sideways and turning motion is made only on the steps of the leading foot
(the one on the side of the motion), which opens by at most ``max_side_step``
/ ``max_step_turn`` and is followed by the other foot, so the stance never
gets narrower than ``step_width``. The result is a ``FootstepPlan``, checked
by ``validate_steps``.
"""

import math
from typing import List, Sequence, Tuple

from zmp_lqr_ros.contact_schedule import (check_timing, finite_float, Footstep, other_side,
                                          SoleGeometry, StepTiming)
from zmp_lqr_ros.footstep_plans import FootstepPlan, MAX_STEPS
from zmp_lqr_ros.robot.model import check_side, SIDE_SIGN, STANCE_WIDTH

MAX_GENERATOR_STEP_LENGTH = 0.6   # m, generator step_length upper bound
MAX_STEP_WIDTH = 0.8              # m
MAX_SIDE_STEP = 0.3               # m, upper bound of max_side_step
MAX_STEP_TURN = math.pi / 4       # rad, upper bound of max_step_turn


def foot_at(side: str, midline: Tuple[float, float, float], width: float) -> Footstep:
    """Return the foot of side (one of SIDES) placed width / 2 across the midline (x, y, yaw)."""
    x, y, yaw = midline
    offset = SIDE_SIGN[check_side(side)] * 0.5 * width
    return Footstep(side, x - offset * math.sin(yaw), y + offset * math.cos(yaw), yaw)


def generate_plan(distance: float, turn_angle: float = 0.0, step_length: float = 0.25,
                  step_width: float = STANCE_WIDTH, first_foot: str = 'left',
                  lateral_distance: float = 0.0,
                  start: Sequence[float] = (0.0, 0.0, 0.0),
                  timing: StepTiming = StepTiming(), *, max_side_step: float = 0.12,
                  max_step_turn: float = math.pi / 8, name: str = 'generated'
                  ) -> FootstepPlan:
    """
    Generate a walk: translate (distance forward, lateral_distance left), then turn.

    See the module docstring for the conventions. The paper's scenario is
    ``generate_plan(2.0, math.pi / 2)``: 8 forward steps, then 8 turning steps
    (4 openings of 22.5 degrees), 16 footsteps. Raises ValueError on
    non-finite or out-of-range parameters.
    """
    distance = finite_float(distance, 'distance')
    turn_angle = finite_float(turn_angle, 'turn_angle')
    lateral_distance = finite_float(lateral_distance, 'lateral_distance')
    step_length = finite_float(step_length, 'step_length')
    step_width = finite_float(step_width, 'step_width')
    max_side_step = finite_float(max_side_step, 'max_side_step')
    max_step_turn = finite_float(max_step_turn, 'max_step_turn')
    if not 0.0 < step_length <= MAX_GENERATOR_STEP_LENGTH:
        raise ValueError(f'step_length must be in (0, {MAX_GENERATOR_STEP_LENGTH}] m, '
                         f'got {step_length}')
    min_width = SoleGeometry().width
    if not min_width < step_width <= MAX_STEP_WIDTH:
        raise ValueError(f'step_width must be in ({min_width}, {MAX_STEP_WIDTH}] m '
                         f'(wider than a sole), got {step_width}')
    if not 0.0 < max_side_step <= MAX_SIDE_STEP:
        raise ValueError(f'max_side_step must be in (0, {MAX_SIDE_STEP}] m, got {max_side_step}')
    if not 0.0 < max_step_turn <= MAX_STEP_TURN:
        raise ValueError(f'max_step_turn must be in (0, {MAX_STEP_TURN:.4f}] rad, '
                         f'got {max_step_turn}')
    check_side(first_foot, 'first_foot')
    start = tuple(start)
    if len(start) != 3:
        raise ValueError(f'start must be (x, y, yaw), got {start!r}')
    x0, y0, yaw0 = (finite_float(v, f'start[{i}]') for i, v in enumerate(start))
    check_timing(timing)

    tiny = 1e-9
    forward_steps = math.ceil(abs(distance) / step_length - tiny) if abs(distance) > tiny else 0
    side_openings = (math.ceil(abs(lateral_distance) / max_side_step - tiny)
                     if abs(lateral_distance) > tiny else 0)
    turn_openings = (math.ceil(abs(turn_angle) / max_step_turn - tiny)
                     if abs(turn_angle) > tiny else 0)
    side_lead = 'left' if lateral_distance > 0 else 'right'
    turn_lead = 'left' if turn_angle > 0 else 'right'

    def side_of(i: int) -> str:
        return first_foot if i % 2 == 0 else other_side(first_foot)

    def leads(count: int, lead: str) -> int:
        return sum(1 for i in range(count) if side_of(i) == lead)

    translation_steps = forward_steps
    while leads(translation_steps, side_lead) < side_openings:
        translation_steps += 1
    if translation_steps + side_openings > MAX_STEPS or turn_openings * 2 > MAX_STEPS:
        raise _too_many_steps()

    initial = (x0, y0, yaw0)
    initial_left = foot_at('left', initial, step_width)
    initial_right = foot_at('right', initial, step_width)
    if translation_steps == 0 and turn_openings == 0:  # nothing to do: stand still
        return FootstepPlan(initial_left, initial_right, [], timing, None, name)
    cos0, sin0 = math.cos(yaw0), math.sin(yaw0)
    forward_step = distance / translation_steps if translation_steps else 0.0
    side_step = lateral_distance / side_openings if side_openings else 0.0
    turn_step = turn_angle / turn_openings if turn_openings else 0.0
    along, across, heading = 0.0, 0.0, yaw0
    side_done, turn_done = 0, 0
    steps: List[Footstep] = []
    i = 0
    while True:
        side = side_of(i)
        if i < translation_steps:
            along += forward_step
            if side == side_lead and side_done < side_openings:
                across += side_step
                side_done += 1
        elif side == turn_lead and turn_done < turn_openings:
            heading += turn_step
            turn_done += 1
        midline = (x0 + along * cos0 - across * sin0, y0 + along * sin0 + across * cos0,
                   heading)
        steps.append(foot_at(side, midline, step_width))
        i += 1
        done_moving = i >= translation_steps and turn_done == turn_openings
        if done_moving and i >= 2 and _same_midline(steps[-1], steps[-2], step_width):
            break
        if i > MAX_STEPS:
            raise _too_many_steps()
    return FootstepPlan(initial_left, initial_right, steps, timing, None, name)


def _too_many_steps() -> ValueError:
    """Return the error of a walk that needs more than MAX_STEPS steps."""
    return ValueError(f'generated plan would exceed {MAX_STEPS} steps: more than '
                      f'max_steps = {MAX_STEPS}')


def _same_midline(a: Footstep, b: Footstep, width: float) -> bool:
    """Tell whether a and b are opposite feet side by side at one midline pose."""
    if a.side == b.side or abs(math.remainder(a.yaw - b.yaw, 2 * math.pi)) > 1e-12:
        return False
    left, right = (a, b) if a.side == 'left' else (b, a)
    expected = foot_at('left', (0.5 * (left.x + right.x), 0.5 * (left.y + right.y),
                                left.yaw), width)
    return abs(expected.x - left.x) < 1e-9 and abs(expected.y - left.y) < 1e-9
