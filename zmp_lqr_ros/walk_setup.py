"""
What one ``zmp-lqr-demo`` walk runs with: its options, its footstep plan and the nodes' config.

:class:`WalkOptions` (the walk's settings), the plan helpers (load, the push time,
the planner's sanity check before any node starts, the core-only plan of
``--plan-only``) and :func:`configured_params`, the parameters the shipped
config YAML gives each node. Pure: no ROS import.
"""

from dataclasses import dataclass, field
import json
from pathlib import Path
import time
from typing import Optional

import numpy as np

from zmp_lqr_ros import resources
from zmp_lqr_ros.node_processes import NODE_CONFIGS

PAPER_PLAN = 'paper_walk.yaml'
POOR_TRACKING_SCALE = 0.1
#: the planner's SCHED_FIFO priority (doc/demo.md#scheduling-the-planner); 0 = not real time
PLANNER_PRIORITY = 10
RECORDING_FILE = 'walk.mcap'
VIDEO_FILE = 'walk.mp4'


@dataclass
class WalkOptions:
    """What one closed-loop walk runs with."""

    output: Path
    plan: Optional[Path] = None
    gui: bool = False
    push: float = 0.0
    poor_foot_tracking: bool = False
    replan: bool = True
    timeout: float = 600.0           # wall seconds for the whole walk
    plan_timeout: float = 120.0      # wall seconds until the first plan arrives
    settle: float = 1.0              # sim seconds after the plan's end
    real_time_factor: float = 1.0    # bridge limit, 0 = as fast as possible
    lockstep: bool = False           # hold sim time after a contact change until the replan
    feedback_gain_scale: float = 1.0
    controller: Optional[str] = None    # bridge default when None
    domain_id: Optional[int] = None
    bridge_params: dict = field(default_factory=dict)
    planner_params: dict = field(default_factory=dict)
    quiet: bool = False
    video: bool = False
    planner_priority: int = PLANNER_PRIORITY    # SCHED_FIFO priority, 0 = default scheduling


def say(opts: WalkOptions, text: str, end: str = '\n') -> None:
    """Print progress text unless the walk is quiet."""
    if not opts.quiet:
        print(text, end=end, flush=True)


def load_plan_file(path: Optional[Path]):
    """Load a footstep plan YAML (default: the paper's walk)."""
    from zmp_lqr_ros.plan_files import load_plan
    return load_plan(path if path is not None else resources.config_path(PAPER_PLAN))


def push_time_for(plan) -> float:
    """Return a push time (s after the plan start): mid single support of the middle step."""
    timing = plan.timing
    i = max(0, len(plan.steps) // 2 - 1)
    return float(timing.initial_shift + i * (timing.single_support + timing.double_support)
                 + 0.5 * timing.single_support)


def configured_params(name: str) -> dict:
    """Return the ros__parameters of ``name`` in its config YAML (empty if missing)."""
    import yaml
    path = resources.config_path(NODE_CONFIGS[name])
    if not path.is_file():
        return {}
    data = yaml.safe_load(path.read_text()) or {}
    for key, value in data.items():
        if key.strip('/').split('/')[-1] in (name, '**') and isinstance(value, dict):
            return dict(value.get('ros__parameters', {}))
    return {}


def check_plan(path: Optional[Path], planner_params: Optional[dict] = None):
    """
    Load the plan, check it against the planner's sanity limits and return it.

    ValueError (with the reason) for a plan the planner would reject, so the
    demo stops at once with the reason instead of waiting for a plan that
    never comes.
    """
    from zmp_lqr_ros.replanning import PlanLimits
    plan = load_plan_file(path)
    params = dict(configured_params('zmp_planner'))
    params.update(planner_params or {})
    limits = PlanLimits(max_steps=int(params.get('max_steps', PlanLimits.max_steps)),
                        max_step_length=float(params.get('max_step_length',
                                                         PlanLimits.max_step_length)))
    limits.check({'left': plan.initial_left, 'right': plan.initial_right}, plan.steps)
    return plan


def plan_only(output: Path, plan, quiet: bool = False) -> dict:
    """
    Plan the walk (a FootstepPlan) with the core only (no simulation); write plan.png, plan.json.

    Returns the timing numbers (solve time of the linear and cubic references).
    """
    from zmp_lqr_ros.lqr import ZmpLqr
    output.mkdir(parents=True, exist_ok=True)
    params = configured_params('zmp_planner')
    height = float(params.get('com_height', 1.0))
    gravity = float(params.get('gravity', 9.81))
    q = np.asarray(params.get('zmp_weight', [1.0, 0.0, 0.0, 1.0]), float).reshape(2, 2)
    r = np.asarray(params.get('input_weight', [0.1, 0.0, 0.0, 0.1]), float).reshape(2, 2)
    lqr = ZmpLqr(com_height=height, Q=q, R=r, gravity=gravity)
    mid = 0.5 * (plan.initial_left.position + plan.initial_right.position)
    x0 = np.array([mid[0], mid[1], 0.0, 0.0])
    result = {'plan': plan.name, 'steps': len(plan.steps), 'com_height': height}
    solved = {}
    for interpolation in ('linear', 'cubic'):
        ref = plan.zmp_reference(interpolation)
        lqr.solve(ref.breaks, ref.coefs, x0)   # warm-up
        times = []
        for _ in range(20):
            start = time.perf_counter()
            sol = lqr.solve(ref.breaks, ref.coefs, x0)
            times.append(time.perf_counter() - start)
        solved[interpolation] = (ref, sol)
        result[f'{interpolation}_segments'] = int(len(ref.breaks) - 1)
        result[f'{interpolation}_solve_ms_median'] = 1e3 * float(np.median(times))
    try:
        from zmp_lqr_ros import plotting
        plotting.plot_zmp_plan(plan, solved, output / 'plan.png')
        result['figure'] = 'plan.png'
    except (ImportError, AttributeError, TypeError) as err:
        result['figure_error'] = f'plan figure not written: {err}'
    (output / 'plan.json').write_text(json.dumps(result, indent=2) + '\n')
    if not quiet:
        print(f"plan '{plan.name}': {result['steps']} footsteps, "
              f"{result['linear_segments']} linear ZMP segments; "
              f"ZmpLqr.solve median {result['linear_solve_ms_median']:.3f} ms (linear), "
              f"{result['cubic_solve_ms_median']:.3f} ms (cubic)")
    return result
