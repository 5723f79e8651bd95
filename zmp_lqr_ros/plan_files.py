"""
Plan files: the YAML plan format (``load_plan``, ``save_plan``) and a plan's timing parameters.

A plan file is a YAML mapping with ``footsteps`` (explicit list) or
``generator`` (``footstep_generator.generate_plan``'s parameters), exactly one
of them, and optionally ``name``, ``description``, ``timing`` and (explicit
plans only) ``initial_feet``. Angles are radians in ``yaw`` / ``turn_angle``,
or degrees in ``yaw_deg`` / ``turn_angle_deg``. Per-step ``touchdown_time``
values are seconds after the plan start. Unknown keys are errors. The plan
read is a ``FootstepPlan``, checked by ``validate_steps``.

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

from dataclasses import fields
import math
from pathlib import Path
from typing import Dict, Optional, Sequence, Union

import yaml

from zmp_lqr_ros.contact_schedule import finite_float, Footstep, SIDES, StepTiming
from zmp_lqr_ros.footstep_generator import foot_at, generate_plan
from zmp_lqr_ros.footstep_plans import check_step_count, FootstepPlan
from zmp_lqr_ros.robot.model import check_side, STANCE_WIDTH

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
    check_side(foot_side, f'{where}: side')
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
        kwargs = {'distance': gen['distance']}
        for key in ('turn_angle', 'max_step_turn'):   # absent: generate_plan's defaults
            if key in gen or key + '_deg' in gen:
                kwargs[key] = _angle(gen, key, 'generator')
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
    check_step_count(len(footsteps))   # before parsing them
    if data.get('initial_feet') is not None:
        initial = _check_keys(data['initial_feet'], {'left', 'right'}, 'initial_feet')
        for side in SIDES:
            if side not in initial:
                raise ValueError(f'initial_feet is missing {side}')
        left = _foot_from_dict(initial['left'], 'left', 'initial_feet left')
        right = _foot_from_dict(initial['right'], 'right', 'initial_feet right')
    else:
        left, right = (foot_at(side, (0.0, 0.0, 0.0), STANCE_WIDTH) for side in SIDES)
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
