"""
The plans of the walking benchmark: issue 8's acceptance range, its corners and a few inside.

Pure Python (no ROS, no simulator). ``PlanRange`` holds the range a
whole-body controller must walk: single support >= 0.5 s, double support
>= 0.1 s, steps up to 0.35 m forward, 0.15 m sideways and 22.5 degrees of
turn, turning while walking included. ``step_measures`` measures what a plan
asks of each step from its footsteps alone (so a test can check any plan,
however made, against the range); ``bench_plans`` builds the benchmark's
set; ``write_plans`` writes them as plan YAML files for ``zmp-lqr-demo
--plan``.

What a step measures (the swing target against the stance foot, in the stance
foot's frame): ``forward`` |dx|; ``sideways`` how far the target lies beyond
(or inside) the plan's stance width, | +-dy - width | (+ for a left step);
``turn`` the larger of the target's yaw against the stance foot and against
the swing foot's own previous placement (an opening step turns against the
stance foot, the following step turns against its own placement).
"""

from dataclasses import dataclass
import math
from pathlib import Path
from typing import Dict, List, Sequence, Union

import numpy as np

from zmp_lqr_ros.angles import wrap_angle
from zmp_lqr_ros.contact_schedule import Footstep, other_side, placement_rows, StepTiming
from zmp_lqr_ros.footstep_generator import foot_at, generate_plan
from zmp_lqr_ros.footstep_plans import FootstepPlan
from zmp_lqr_ros.plan_files import save_plan
from zmp_lqr_ros.robot.model import STANCE_WIDTH


@dataclass(frozen=True)
class PlanRange:
    """The walks a controller must handle (issue 8's acceptance): timing floors, step ceilings."""

    min_single_support: float = 0.5    # s
    min_double_support: float = 0.1    # s
    max_forward: float = 0.35          # m, along the stance foot's heading
    max_sideways: float = 0.15         # m, beyond the stance width
    max_turn: float = math.radians(22.5)   # rad, per step

    @property
    def fastest_timing(self) -> StepTiming:
        """Return the timing corner: the shortest single and double support."""
        return StepTiming(single_support=self.min_single_support,
                          double_support=self.min_double_support)


ACCEPTANCE_RANGE = PlanRange()
MEASURES = ('forward', 'sideways', 'turn')
# A step turns while it walks when it does both by more than this
WALKING_TURN_MIN_FORWARD = 0.05    # m
WALKING_TURN_MIN_TURN = math.radians(5.0)


def step_measures(plan: FootstepPlan) -> Dict[str, np.ndarray]:
    """Return forward (m), sideways (m), turn (rad) of each step, (N,) each (module doc)."""
    feet = [plan.initial_left, plan.initial_right] + list(plan.steps)
    poses = np.array([(f.x, f.y, f.yaw) for f in feet])
    width = float(np.hypot(*(poses[0, :2] - poses[1, :2])))
    if not plan.steps:
        return {name: np.zeros(0) for name in MEASURES}
    is_left = np.array([s.side == 'left' for s in plan.steps])
    _, _, stance, previous = placement_rows(is_left)
    target, support = poses[2:], poses[stance]
    delta = target[:, :2] - support[:, :2]
    cos, sin = np.cos(support[:, 2]), np.sin(support[:, 2])
    along = cos * delta[:, 0] + sin * delta[:, 1]
    across = -sin * delta[:, 0] + cos * delta[:, 1]
    outward = np.where(is_left, across, -across)
    turn = np.maximum(np.abs(wrap_angle(target[:, 2] - support[:, 2])),
                      np.abs(wrap_angle(target[:, 2] - poses[previous, 2])))
    return {'forward': np.abs(along), 'sideways': np.abs(outward - width), 'turn': turn}


def turns_while_walking(plan: FootstepPlan) -> bool:
    """Tell whether some step both advances and turns (more than the module's minimums)."""
    m = step_measures(plan)
    return bool(np.any((m['forward'] > WALKING_TURN_MIN_FORWARD)
                       & (m['turn'] > WALKING_TURN_MIN_TURN)))


def range_violations(plan: FootstepPlan, limits: PlanRange = ACCEPTANCE_RANGE,
                     tolerance: float = 1e-9) -> List[str]:
    """Name every way the plan leaves the range (empty: within it)."""
    problems = []
    timing = plan.timing
    if plan.touchdown_times is not None:
        problems.append('explicit touchdown times (the timing is not the plan timing alone)')
    if timing.single_support < limits.min_single_support - tolerance:
        problems.append(f'single support {timing.single_support} s < '
                        f'{limits.min_single_support} s')
    if timing.double_support < limits.min_double_support - tolerance:
        problems.append(f'double support {timing.double_support} s < '
                        f'{limits.min_double_support} s')
    m = step_measures(plan)
    for name, limit in (('forward', limits.max_forward), ('sideways', limits.max_sideways),
                        ('turn', limits.max_turn)):
        worst = float(m[name].max(initial=0.0))
        if worst > limit + tolerance:
            problems.append(f'{name} {worst:.4f} > {limit:.4f}')
    return problems


def stepping_plan(name: str, strides: int, forward: float, sideways: float = 0.0,
                  turn: float = 0.0, timing: StepTiming = StepTiming(),
                  step_width: float = STANCE_WIDTH) -> FootstepPlan:
    """
    Walk ``strides`` pairs of steps, each step ``forward`` along the heading, turning as it goes.

    ``sideways`` (m, + = left) is added on the steps of the foot on that side,
    ``turn`` (rad, + = left) on the steps of the foot on its side (the leading
    foot opens, the other follows), as ``generate_plan`` does, but here
    together with the forward motion: an arc when ``turn`` is non-zero. The
    first foot is the one leading the turn (else the sideways motion, else
    left); a last step brings the feet side by side. Validated by FootstepPlan.
    """
    sign = turn if turn else sideways
    first = 'left' if sign >= 0.0 else 'right'
    turn_lead = 'left' if turn >= 0.0 else 'right'
    side_lead = 'left' if sideways >= 0.0 else 'right'
    x, y, heading = 0.0, 0.0, 0.0

    def foot(side: str) -> Footstep:
        return foot_at(side, (x, y, heading), step_width)

    initial_left, initial_right = foot('left'), foot('right')
    steps = []
    side = first
    for _ in range(2 * int(strides)):
        lateral = sideways if side == side_lead else 0.0
        x += forward * math.cos(heading) - lateral * math.sin(heading)
        y += forward * math.sin(heading) + lateral * math.cos(heading)
        if side == turn_lead:
            heading += turn
        steps.append(foot(side))
        side = other_side(side)
    steps.append(foot(side))    # side by side at the last midline
    return FootstepPlan(initial_left, initial_right, steps, timing, None, name)


def bench_plans(limits: PlanRange = ACCEPTANCE_RANGE) -> List[FootstepPlan]:
    """
    Return the benchmark's plans: the corners of ``limits`` a walk meets, and three inside.

    The ``fast_*`` plans use the fastest timing (shortest single and double
    support) and one step limit each at its maximum; ``fast_arc_left`` walks
    and turns at the forward and turn limits at once, ``fast_all_limits`` adds
    the sideways limit. The last three sit inside the range.
    """
    fast = limits.fastest_timing
    fwd, side, turn = limits.max_forward, limits.max_sideways, limits.max_turn
    inside = StepTiming(single_support=0.5 * (limits.min_single_support + 0.8),
                        double_support=0.5 * (limits.min_double_support + 0.4))
    return [
        generate_plan(6 * fwd, step_length=fwd, timing=fast, name='fast_forward'),
        generate_plan(0.0, lateral_distance=4 * side, max_side_step=side, timing=fast,
                      name='fast_side_left'),
        generate_plan(0.0, -4 * turn, max_step_turn=turn, timing=fast, name='fast_turn_right'),
        stepping_plan('fast_arc_left', 4, fwd, turn=turn, timing=fast),
        stepping_plan('fast_all_limits', 3, fwd, sideways=side, turn=turn, timing=fast),
        stepping_plan('arc_right_inside', 4, 0.6 * fwd, turn=-0.6 * turn, timing=inside),
        stepping_plan('diagonal_right_inside', 3, 0.6 * fwd, sideways=-0.5 * side,
                      timing=inside),
        generate_plan(-1.0, step_length=0.6 * fwd, timing=inside, name='backward_inside'),
    ]


def plan_row(plan: FootstepPlan) -> dict:
    """Return what a plan asks for: steps, timing, largest step measures, turning walk."""
    m = step_measures(plan)
    return {'plan': plan.name, 'steps': len(plan.steps),
            'single_support_s': plan.timing.single_support,
            'double_support_s': plan.timing.double_support,
            'forward_max_m': float(m['forward'].max(initial=0.0)),
            'sideways_max_m': float(m['sideways'].max(initial=0.0)),
            'turn_max_deg': math.degrees(float(m['turn'].max(initial=0.0))),
            'turns_while_walking': turns_while_walking(plan),
            'duration_s': float(plan.zmp_reference().t_final)}


def write_plans(plans: Sequence[FootstepPlan], directory: Union[str, Path]) -> List[Path]:
    """Write each plan to ``directory/<name>.yaml`` (the demo's ``--plan`` format)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for plan in plans:
        path = directory / f'{plan.name}.yaml'
        save_plan(plan, path)
        paths.append(path)
    return paths
