"""
Footstep plans: a generator for simple walks and a YAML plan format.

Generator conventions (``generate_plan``): ``start`` = (x, y, yaw) of the
initial stance midline, the initial feet at +/- step_width / 2 across it. The
walk first translates (``distance`` forward, negative = backward, and
``lateral_distance`` to the left along the start heading), then turns in place
by ``turn_angle`` (left positive), and the final step brings the feet side by
side at the goal stance: midpoint = start + R(yaw) [distance, lateral_distance],
heading = yaw + turn_angle. Feet alternate from ``first_foot``. Each step
advances the midline at most ``step_length`` (the offset between consecutive
footsteps); sideways and turning motion is made only on the steps of the
leading foot (the one on the side of the motion), which opens by at most
``max_side_step`` / ``max_step_turn`` and is followed by the other foot, so
the stance never gets narrower than ``step_width``.

Plan files (``load_plan``): a YAML mapping with ``footsteps`` (explicit list)
or ``generator`` (generate_plan's parameters), exactly one of them, and
optionally ``name``, ``description``, ``timing`` and (explicit plans only)
``initial_feet``. Angles are radians in ``yaw`` / ``turn_angle``, or degrees in
``yaw_deg`` / ``turn_angle_deg``. Per-step ``touchdown_time`` values are
seconds after the plan start. Unknown keys are errors.

Example::

    name: my_walk
    timing: {single_support: 0.8, double_support: 0.4}
    initial_feet:
      left: {x: 0.0, y: 0.13}
      right: {x: 0.0, y: -0.13}
    footsteps:
      - {side: left, x: 0.25, y: 0.13}
      - {side: right, x: 0.50, y: -0.13, touchdown_time: 3.5}
      - {side: left, x: 0.50, y: 0.13, yaw_deg: 0}
"""

from dataclasses import dataclass, field, fields
import math
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import yaml

from zmp_lqr_ros.contact_schedule import (finite_float, Footstep, other_side, placement_rows,
                                          SIDES, SoleGeometry, StepTiming)
from zmp_lqr_ros.footsteps import build_zmp_reference
from zmp_lqr_ros.sole_geometry import sole_overlap_depth
from zmp_lqr_ros.zmp_reference import ZmpReference

# The sanity limits of every plan (the planner node's max_steps and
# max_step_length parameters default to these; PlanLimits checks with them)
MAX_STEP_LENGTH = 1.0        # m, sole-centre distance swing target -> stance foot
MAX_STEPS = 200              # steps in one plan
# Soles may touch but not interpenetrate by more than this (m): rounding only
SOLE_OVERLAP_TOLERANCE = 1e-9
MAX_GENERATOR_STEP_LENGTH = 0.6   # m, generator step_length upper bound
MAX_STEP_WIDTH = 0.8              # m
MAX_SIDE_STEP = 0.3               # m, upper bound of max_side_step
MAX_STEP_TURN = math.pi / 4       # rad, upper bound of max_step_turn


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
    if len(steps) > max_steps:
        raise ValueError(f'footstep plan has {len(steps)} steps, more than max_steps = '
                         f'{max_steps}')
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
        for foot, side in ((self.initial_left, 'left'), (self.initial_right, 'right')):
            if not isinstance(foot, Footstep) or foot.side != side:
                raise ValueError(f'initial {side} foot must be a {side} Footstep, got {foot!r}')
        if not isinstance(self.timing, StepTiming):
            raise ValueError(f'timing must be a StepTiming, got {type(self.timing).__name__}')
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


def _foot_at(side: str, midline: Tuple[float, float, float], width: float) -> Footstep:
    """Foot of side placed width / 2 across the midline pose (x, y, yaw)."""
    x, y, yaw = midline
    offset = 0.5 * width if side == 'left' else -0.5 * width
    return Footstep(side, x - offset * math.sin(yaw), y + offset * math.cos(yaw), yaw)


def generate_plan(distance: float, turn_angle: float = 0.0, step_length: float = 0.25,
                  step_width: float = 0.26, first_foot: str = 'left',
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
    if first_foot not in SIDES:
        raise ValueError(f"first_foot must be 'left' or 'right', got {first_foot!r}")
    start = tuple(start)
    if len(start) != 3:
        raise ValueError(f'start must be (x, y, yaw), got {start!r}')
    x0, y0, yaw0 = (finite_float(v, f'start[{i}]') for i, v in enumerate(start))
    if not isinstance(timing, StepTiming):
        raise ValueError(f'timing must be a StepTiming, got {type(timing).__name__}')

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
        raise ValueError(f'generated plan would exceed {MAX_STEPS} steps: more than '
                         f'max_steps = {MAX_STEPS}')

    initial = (x0, y0, yaw0)
    initial_left = _foot_at('left', initial, step_width)
    initial_right = _foot_at('right', initial, step_width)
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
        steps.append(_foot_at(side, midline, step_width))
        i += 1
        done_moving = i >= translation_steps and turn_done == turn_openings
        if done_moving and i >= 2 and _same_midline(steps[-1], steps[-2], step_width):
            break
        if i > MAX_STEPS:
            raise ValueError(f'generated plan would exceed {MAX_STEPS} steps: more than '
                             f'max_steps = {MAX_STEPS}')
    return FootstepPlan(initial_left, initial_right, steps, timing, None, name)


def _same_midline(a: Footstep, b: Footstep, width: float) -> bool:
    """Tell whether a and b are opposite feet side by side at one midline pose."""
    if a.side == b.side or abs(math.remainder(a.yaw - b.yaw, 2 * math.pi)) > 1e-12:
        return False
    left, right = (a, b) if a.side == 'left' else (b, a)
    expected = _foot_at('left', (0.5 * (left.x + right.x), 0.5 * (left.y + right.y),
                                 left.yaw), width)
    return abs(expected.x - left.x) < 1e-9 and abs(expected.y - left.y) < 1e-9


_TIMING_KEYS = {f.name for f in fields(StepTiming)}
_PLAN_KEYS = {'name', 'description', 'timing', 'initial_feet', 'footsteps', 'generator'}
_GENERATOR_KEYS = {'distance', 'turn_angle', 'turn_angle_deg', 'step_length', 'step_width',
                   'first_foot', 'lateral_distance', 'start', 'max_side_step',
                   'max_step_turn', 'max_step_turn_deg'}


def _check_keys(mapping, allowed, where: str) -> dict:
    """Require a mapping with only allowed keys."""
    if not isinstance(mapping, dict):
        raise ValueError(f'{where} must be a mapping, got {type(mapping).__name__}')
    unknown = sorted(str(k) for k in set(mapping) - set(allowed))
    if unknown:
        raise ValueError(f'unknown key(s) in {where}: {", ".join(unknown)} '
                         f'(allowed: {", ".join(sorted(allowed))})')
    return mapping


def _angle(mapping: dict, key: str, where: str, default: float = 0.0) -> float:
    """Read key (radians) or key_deg (degrees), not both."""
    if key in mapping and key + '_deg' in mapping:
        raise ValueError(f'{where}: give {key} or {key}_deg, not both')
    if key + '_deg' in mapping:
        return math.radians(finite_float(mapping[key + '_deg'], f'{where} {key}_deg'))
    if key in mapping:
        return finite_float(mapping[key], f'{where} {key}')
    return default


def _foot_from_dict(data, side: Optional[str], where: str,
                    extra: Sequence[str] = ()) -> Footstep:
    """Parse {side?, x, y, yaw | yaw_deg} into a Footstep."""
    allowed = {'x', 'y', 'yaw', 'yaw_deg', 'side'} | set(extra)
    _check_keys(data, allowed, where)
    for key in ('x', 'y'):
        if key not in data:
            raise ValueError(f'{where} is missing {key}')
    foot_side = data.get('side', side)
    if side is not None and foot_side != side:
        raise ValueError(f'{where} must have side {side!r}, got {foot_side!r}')
    if foot_side not in SIDES:
        raise ValueError(f"{where}: side must be 'left' or 'right', got {foot_side!r}")
    return Footstep(foot_side, finite_float(data['x'], f'{where} x'),
                    finite_float(data['y'], f'{where} y'), _angle(data, 'yaw', where))


def plan_from_dict(data: dict, name: str = '') -> FootstepPlan:
    """Build a FootstepPlan from a plan mapping (see the module docstring)."""
    _check_keys(data, _PLAN_KEYS, 'plan')
    if ('footsteps' in data) == ('generator' in data):
        raise ValueError("plan must give exactly one of 'footsteps' or 'generator'")
    name = str(data.get('name', name) or '')
    timing = StepTiming()
    if data.get('timing') is not None:
        timing_data = _check_keys(data['timing'], _TIMING_KEYS, 'timing')
        timing = StepTiming(**{k: finite_float(v, f'timing {k}') for k, v in timing_data.items()})
    if 'generator' in data:
        if 'initial_feet' in data:
            raise ValueError("'initial_feet' cannot be combined with 'generator' "
                             '(use generator.start)')
        gen = dict(_check_keys(data['generator'], _GENERATOR_KEYS, 'generator'))
        if 'distance' not in gen:
            raise ValueError('generator is missing distance')
        kwargs = {'distance': gen['distance'],
                  'turn_angle': _angle(gen, 'turn_angle', 'generator'),
                  'max_step_turn': _angle(gen, 'max_step_turn', 'generator', math.pi / 8)}
        for key in ('step_length', 'step_width', 'first_foot', 'lateral_distance',
                    'max_side_step'):
            if key in gen:
                kwargs[key] = gen[key]
        if 'start' in gen:
            start = _check_keys(gen['start'], {'x', 'y', 'yaw', 'yaw_deg'}, 'generator start')
            kwargs['start'] = (finite_float(start.get('x', 0.0), 'generator start x'),
                               finite_float(start.get('y', 0.0), 'generator start y'),
                               _angle(start, 'yaw', 'generator start'))
        return generate_plan(timing=timing, name=name or 'generated', **kwargs)
    footsteps = data['footsteps']
    if footsteps is None:
        footsteps = []
    if not isinstance(footsteps, list):
        raise ValueError(f'footsteps must be a list, got {type(footsteps).__name__}')
    if len(footsteps) > MAX_STEPS:   # before parsing them
        raise ValueError(f'footstep plan has {len(footsteps)} steps, more than max_steps = '
                         f'{MAX_STEPS}')
    if data.get('initial_feet') is not None:
        initial = _check_keys(data['initial_feet'], {'left', 'right'}, 'initial_feet')
        for side in SIDES:
            if side not in initial:
                raise ValueError(f'initial_feet is missing {side}')
        left = _foot_from_dict(initial['left'], 'left', 'initial_feet left')
        right = _foot_from_dict(initial['right'], 'right', 'initial_feet right')
    else:
        half = 0.5 * 0.26
        left, right = Footstep('left', 0.0, half), Footstep('right', 0.0, -half)
    steps, touchdowns = [], []
    for i, entry in enumerate(footsteps):
        where = f'footstep {i}'
        if not isinstance(entry, dict) or 'side' not in entry:
            raise ValueError(f'{where} must be a mapping with side, x, y')
        steps.append(_foot_from_dict(entry, None, where, extra=('touchdown_time',)))
        value = entry.get('touchdown_time')
        touchdowns.append(None if value is None
                          else finite_float(value, f'{where} touchdown_time'))
    return FootstepPlan(left, right, steps, timing,
                        touchdowns if any(t is not None for t in touchdowns) else None, name)


def plan_to_dict(plan: FootstepPlan) -> dict:
    """Write a plan as an explicit-footsteps mapping (yaw in rad); inverse of plan_from_dict."""
    def foot(f: Footstep) -> dict:
        return {'x': f.x, 'y': f.y, 'yaw': f.yaw}

    footsteps = []
    for i, step in enumerate(plan.steps):
        entry = {'side': step.side, **foot(step)}
        if plan.touchdown_times is not None and plan.touchdown_times[i] is not None:
            entry['touchdown_time'] = float(plan.touchdown_times[i])
        footsteps.append(entry)
    timing = plan.timing
    return {'name': plan.name,
            'timing': {k: float(getattr(timing, k)) for k in sorted(_TIMING_KEYS)},
            'initial_feet': {'left': foot(plan.initial_left), 'right': foot(plan.initial_right)},
            'footsteps': footsteps}


def plan_timing_parameters(plan: FootstepPlan) -> Dict[str, float]:
    """
    Return the plan's timing as the planner's and the bridge's ``*_duration`` parameters.

    The footstep Path carries only the touchdown times; the nodes build the
    lift-offs (touchdown + double support), the initial shift and the final
    settle from these parameters, so without them a plan file's own timing
    (e.g. 0.1 s double support) would be walked with the nodes' defaults.
    ``zmp-lqr-demo`` and ``launch/walk.launch.py`` both pass them.
    """
    return {f'{name}_duration': float(getattr(plan.timing, name))
            for name in sorted(_TIMING_KEYS)}


def load_plan(path: Union[str, Path]) -> FootstepPlan:
    """Read a plan YAML file; ValueError on malformed content."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise ValueError(f'{path}: invalid YAML: {error}') from None
    if not isinstance(data, dict):
        raise ValueError(f'{path}: a plan file must hold a mapping')
    try:
        return plan_from_dict(data, name=path.stem)
    except ValueError as error:
        raise ValueError(f'{path}: {error}') from None


def save_plan(plan: FootstepPlan, path: Union[str, Path]) -> None:
    """Write plan to a YAML file in the explicit-footsteps form."""
    Path(path).write_text(yaml.safe_dump(plan_to_dict(plan), sort_keys=False))
