r"""
Profile of the bridge's simulation loop in one process: thread CPU per part, per control tick.

No ROS: :class:`zmp_lqr_ros.robot.sim_backend.PyBulletBackend` (QP or J^T,
estimated sensing) walks a plan of :mod:`zmp_lqr_ros.walk_bench_plans`
with the bridge's call pattern (a physics step per loop, the sensing and the
fall check every ``PUBLISH_EVERY`` steps), replanned at every debounced
contact change by the planner's own ``WalkingSession`` and sampled through
``MessagePlan`` as the bridge samples the published plans. The planner's
work is left out of the loop's CPU (in the demo it is another process); the
publishing (rclpy) is not in it either, so the numbers are the bridge
loop's less its ~0.1 CPU s per simulated second of publishing.

Each part is wrapped and charged its thread CPU (``time.thread_time``):
sensors, estimator, controller, physics, robot state (the simulator's
sensed state), fall check, plan sampling; ``rest`` is the loop's remainder.

``--compare OLD_ROOT`` runs the same walks alternately on another checkout
of the package (a subprocess each, old and new interleaved, so both see the
same load) and prints the ratio new / old per part. Usage (package root)::

    python -m zmp_lqr_ros.walk_bench_loop --plans fast_side_left fast_forward \
        --repeats 2 --compare /path/to/old/checkout
"""

import argparse
import json
import os
from pathlib import Path
import subprocess
import sys
import time
from typing import Dict, List, Sequence

import numpy as np

#: Physics steps between two publications of the sensing (1 kHz physics, 250 Hz sensing).
PUBLISH_EVERY = 4
PARTS = ('sensors', 'estimator', 'controller', 'physics', 'robot_state', 'fall_check',
         'plan_sampling', 'rest')


def _message_plan(samples):
    """Return the bridge's MessagePlan of a replan's samples (what the two messages carry)."""
    from zmp_lqr_ros.trajectory_interpolation import MessagePlan

    def xyz(a, z):
        return np.column_stack([a, np.full(len(a), z)])
    ref = {'stamp_ns': samples.start_ns, 'offsets_ns': samples.offsets_ns,
           'com': xyz(samples.com, samples.com_z),
           'com_velocity': xyz(samples.com_velocity, 0.0),
           'com_acceleration': xyz(samples.com_acceleration, 0.0),
           'zmp': xyz(samples.zmp, samples.ground_z),
           'zmp_velocity': xyz(samples.zmp_velocity, 0.0),
           'zmp_acceleration': xyz(samples.zmp_acceleration, 0.0)}
    g = samples.gains
    gains = {'stamp_ns': samples.start_ns, 'offsets_ns': samples.offsets_ns, 'values': g,
             'k2': g[:, 0:2], 's2': g[:, 2:6], 'K1': g[0, 6:14].reshape(2, 4),
             'S1': g[0, 14:30].reshape(4, 4), 'zmp_final': g[0, 30:32]}
    return MessagePlan(ref, gains)


class _Meter:
    """Thread CPU charged to named parts by wrapping callables (nested calls subtracted)."""

    def __init__(self):
        self.cpu = {part: 0.0 for part in PARTS}
        self._stack: List[float] = []

    def wrap(self, part: str, function):
        def timed(*args, **kwargs):
            start = time.thread_time()
            self._stack.append(0.0)
            try:
                return function(*args, **kwargs)
            finally:
                inner = self._stack.pop()
                used = time.thread_time() - start
                self.cpu[part] += used - inner
                if self._stack:
                    self._stack[-1] += used
        return timed


def profile_walk(plan_name: str, controller: str = 'qp', t0: float = 1.0) -> Dict:
    """Walk one benchmark plan in-process; return the CPU per part and the walk's outcome."""
    from zmp_lqr_ros import walk_bench_plans as bp
    from zmp_lqr_ros.in_process_planner import InProcessPlanner
    from zmp_lqr_ros.robot.sim_backend import PyBulletBackend

    plans = {p.name: p for p in bp.bench_plans()}
    if plan_name not in plans:
        raise SystemExit(f'no plan {plan_name!r}: one of {sorted(plans)}')
    steps = plans[plan_name]
    left, right = steps.initial_left, steps.initial_right
    backend = PyBulletBackend(initial_pose=(0.5 * (left.x + right.x), 0.5 * (left.y + right.y),
                                            left.yaw), controller=controller)
    meter = _Meter()
    backend.sensors.sample = meter.wrap('sensors', backend.sensors.sample)
    backend.estimator.update = meter.wrap('estimator', backend.estimator.update)
    backend.controller.update = meter.wrap('controller', backend.controller.update)
    backend.sim.step = meter.wrap('physics', backend.sim.step)
    backend.sim.state = meter.wrap('robot_state', backend.sim.state)
    backend._sample = meter.wrap('plan_sampling', backend._sample)
    fall_reason = meter.wrap('fall_check', backend.fall_reason)
    planner = InProcessPlanner(steps, t0)
    schedule = steps.zmp_reference(t0=t0).schedule
    t_end = schedule.t_final + 0.5
    plan, t, tick, fell = None, 0.0, 0, None
    loop_cpu = 0.0
    try:
        while t < t_end and fell is None:
            start = time.thread_time()
            backend.step(t, plan, schedule if plan is not None else None)
            tick += 1
            t = round(tick * backend.dt, 9)
            publish = tick % PUBLISH_EVERY == 0
            if publish:
                state = backend.sense()
                fell = fall_reason()
            loop_cpu += time.thread_time() - start
            if not publish:
                continue
            # the planner (another process in the demo): not charged to the loop
            replan = planner.update(state, t)
            if replan is not None:
                plan = _message_plan(replan.samples)
        final_state = backend.sense()
        stats = backend.controller_stats()
        ticks = backend._tick_count
        final = planner.session.steps[-1] if planner.session.steps else None
    finally:
        backend.close()
    parts = dict(meter.cpu)
    parts['rest'] = loop_cpu - sum(v for k, v in parts.items() if k != 'rest')
    return {'plan': plan_name, 'controller': controller, 'sim_s': t, 'fell': fell,
            'touchdowns': len(getattr(backend.controller, 'touchdowns', [])),
            'qp_failures': stats['qp_failures'], 'control_ticks': ticks,
            'cpu_per_sim_s': loop_cpu / t,
            'us_per_tick': {k: 1e6 * v / ticks for k, v in parts.items()},
            'final_pelvis_xy': final_state.pelvis_position[:2].tolist(),    # estimated
            'final_step_xy': [final.x, final.y] if final is not None else None}


def _run_subprocess(root: str, plan: str, controller: str) -> Dict:
    env = dict(os.environ, PYTHONPATH=root)
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), '--json', '--plans',
                          plan, '--controller', controller], env=env, capture_output=True,
                         text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def _table(rows: Sequence[Dict]) -> str:
    head = '| plan | run | CPU s / sim s | ' + ' | '.join(PARTS) + ' | total us/tick |'
    lines = [head, '|' + '---|' * (len(PARTS) + 4)]
    for r in rows:
        per = r['us_per_tick']
        lines.append(f"| {r['plan']} | {r.get('label', '')} | {r['cpu_per_sim_s']:.3f} | "
                     + ' | '.join(f'{per[p]:.0f}' for p in PARTS)
                     + f' | {sum(per.values()):.0f} |')
    return '\n'.join(lines)


def main(argv=None) -> int:
    """Profile the walks (or compare two checkouts); print a table (or one JSON line)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--plans', nargs='+', default=['fast_side_left'])
    parser.add_argument('--controller', default='qp')
    parser.add_argument('--repeats', type=int, default=1)
    parser.add_argument('--compare', metavar='OLD_ROOT',
                        help='another checkout of the package to compare with (interleaved)')
    parser.add_argument('--json', action='store_true', help='print one JSON line per walk')
    args = parser.parse_args(argv)
    if args.json:
        for plan in args.plans:
            print(json.dumps(profile_walk(plan, args.controller)))
        return 0
    new_root = str(Path(__file__).resolve().parents[1])
    roots = [('new', new_root)] + ([('old', args.compare)] if args.compare else [])
    rows = []
    for _ in range(args.repeats):
        for plan in args.plans:
            for label, root in (roots if len(rows) % 4 < 2 else roots[::-1]):
                row = _run_subprocess(root, plan, args.controller)
                row['label'] = label
                rows.append(row)
                print(_table([row]).splitlines()[-1], flush=True)
    print(_table(rows))
    if args.compare:
        for plan in args.plans:
            mean = {label: {p: np.mean([r['us_per_tick'][p] for r in rows
                                        if r['plan'] == plan and r['label'] == label])
                            for p in PARTS} for label, _ in roots}
            cpu = {label: np.mean([r['cpu_per_sim_s'] for r in rows
                                   if r['plan'] == plan and r['label'] == label])
                   for label, _ in roots}
            print(f'{plan}: CPU s / sim s old {cpu["old"]:.3f}, new {cpu["new"]:.3f}, '
                  f'new / old {cpu["new"] / cpu["old"]:.2f}; per part new / old: '
                  + ', '.join(f'{p} {mean["new"][p] / mean["old"][p]:.2f}'
                              for p in PARTS if mean['old'][p] > 1.0))
    return 0


if __name__ == '__main__':
    sys.exit(main())
