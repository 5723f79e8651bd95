"""
Benchmark ``zmp-lqr-walk-bench``: walk the benchmark's plans, or search the largest push, by demo.

Every walk is one ``zmp-lqr-demo`` run (``walk_run.run_walk``: the three node
processes, free-running on the estimated state unless told otherwise), so
the numbers are the demo's ``summary.json``. Two modes:

* sweep (default): the plans of :mod:`zmp_lqr_ros.walk_bench_plans` (issue
  8's range: its corners and a few inside), any ``--plan-file`` added, for
  each ``--controller``, ``--runs`` times each; a table per (plan,
  controller): runs completed k/N, steps, worst final error, worst
  placement, QP failures, real-time factor, replan median;
* ``--push-search``: for each controller and ``--feedback-gain-scale`` (1 =
  with K1, 0 = without), the largest 0.1 s lateral push in mid single support
  that the walk survives (``search_push_threshold``: steps from a start
  force until the outcome changes, bisection to the resolution, then the
  threshold repeated until it survived ``--push-confirm`` runs; a fall there
  moves it one resolution down).

Output: ``walk_bench.md`` (the tables) and ``walk_bench.json`` (every run's
record, the load, the command), rewritten after each run; each walk's demo
outputs in ``runs/``. The tables and the search are in
:mod:`zmp_lqr_ros.walk_bench_results`; only ``walk_run.run_walk`` starts ROS
(it imports rclpy when a walk starts), so importing this module loads no ROS.
"""

import argparse
from dataclasses import asdict
from datetime import datetime, timezone
import json
import os
from pathlib import Path
import secrets
import subprocess
import sys
from typing import Callable, List, Optional, Sequence

from zmp_lqr_ros import walk_run, walk_setup
from zmp_lqr_ros import walk_bench_plans as bp
from zmp_lqr_ros.node_processes import RunError
from zmp_lqr_ros.robot.pybullet_check import pybullet_problem
from zmp_lqr_ros.robot.sim_backend import CONTROLLERS
from zmp_lqr_ros.walk_bench_results import (aggregate, controller_totals, fmt, make_record,
                                            plan_table, push_table, results_table,
                                            search_push_threshold, totals_table)

PAPER_NAME = Path(walk_setup.PAPER_PLAN).stem   # the demo's default plan


def now_utc() -> str:
    """Return the time as 'YYYY-MM-DD HH:MM:SS UTC'."""
    return datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M:%S UTC')


def uptime() -> str:
    """Return the `uptime` line (the load averages if the command is missing)."""
    try:
        return subprocess.run(['uptime'], capture_output=True, text=True,
                              timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return 'load average: ' + ', '.join(f'{v:.2f}' for v in os.getloadavg())


# ----------------------------------------------------------------------------- runs

class Bench:
    """Runs walks through the demo, keeps every record, rewrites the report after each run."""

    def __init__(self, args: argparse.Namespace, walk: Optional[Callable] = None):
        self.args = args
        self.out: Path = args.output
        self.walk = walk if walk is not None else walk_run.run_walk
        self.records: List[dict] = []
        self.searches: List[dict] = []
        self.plans: List[dict] = []
        self.meta = {'command': ' '.join(['zmp-lqr-walk-bench'] + list(args.argv)),
                     'started_utc': now_utc(), 'uptime_start': uptime(),
                     'range': asdict(bp.ACCEPTANCE_RANGE)}

    def budget_left(self) -> bool:
        """Tell whether another run fits in ``--max-runs``."""
        return len(self.records) < self.args.max_runs

    def run(self, plan: Optional[Path], controller: str, push: float = 0.0,
            feedback_gain_scale: float = 1.0) -> dict:
        """Walk once; record and return the run's record (a run error is a failed run)."""
        index = len(self.records)
        name = plan.stem if plan is not None else PAPER_NAME
        label = f'{index:03d}_{name}_{controller}' + (f'_push{push:.0f}' if push else '') \
            + ('' if feedback_gain_scale == 1.0 else f'_k{feedback_gain_scale:g}')
        # as zmp-lqr-demo does: free-running, each run its own sensor noise; lockstep, the
        # config's seed (the same walk every time)
        seed = {} if self.args.lockstep else {'sensor_seed': secrets.randbelow(2 ** 31)}
        opts = walk_setup.WalkOptions(output=self.out / 'runs' / label, plan=plan, push=push,
                                      feedback_gain_scale=feedback_gain_scale,
                                      controller=controller, domain_id=self.args.domain_id,
                                      timeout=self.args.timeout, lockstep=self.args.lockstep,
                                      real_time_factor=0.0 if self.args.lockstep else 1.0,
                                      bridge_params=seed, quiet=True)
        load, started = uptime(), now_utc()
        error, summary = None, {}
        try:
            summary = self.walk(opts)
        except RunError as err:
            error = str(err)
        record = make_record(summary, controller, push, feedback_gain_scale, error,
                             output=str(opts.output), started_utc=started, uptime=load)
        record['plan'] = record['plan'] or name
        self.records.append(record)
        print(f"[{index + 1}] {label}: {'completed' if record['completed'] else 'NOT completed'}"
              f" steps {record['steps_completed']}/{record['steps_planned']}, final "
              f"{fmt(record['final_position_error_m'], 100)} cm, RTF "
              f"{fmt(record['real_time_factor'], digits=2)}"
              + (f', error: {error}' if error else '') + f'  ({load})', flush=True)
        self.write()
        return record

    def write(self) -> None:
        """Rewrite walk_bench.json and walk_bench.md with everything so far."""
        self.out.mkdir(parents=True, exist_ok=True)
        meta = {**self.meta, 'updated_utc': now_utc(), 'uptime_end': uptime()}
        rows = aggregate(self.records)
        searches = [{**{k: v for k, v in s.items() if k != 'search'},
                     **asdict(s['search'])} for s in self.searches]
        (self.out / 'walk_bench.json').write_text(json.dumps(
            {'meta': meta, 'plans': self.plans, 'table': rows, 'push_search': searches,
             'runs': self.records}, indent=2, default=str) + '\n')
        parts = [f"# zmp-lqr-walk-bench\n\n`{meta['command']}`, {meta['started_utc']} to "
                 f"{meta['updated_utc']}; load at the start: `{meta['uptime_start']}`, "
                 f"at the end: `{meta['uptime_end']}`; {len(self.records)} runs."]
        if self.plans:
            parts.append(plan_table(self.plans))
        if rows:
            parts.append(results_table(rows))
            if not self.searches:
                parts.append(totals_table(controller_totals(rows)))
        if self.searches:
            parts.append(push_table(self.searches))
        (self.out / 'walk_bench.md').write_text('\n\n'.join(parts) + '\n')

    def sweep(self, plan_files: Sequence[Path]) -> None:
        """Walk each plan with each controller ``--runs`` times (plan-major)."""
        for plan in plan_files:
            for controller in self.args.controller:
                for _ in range(self.args.runs):
                    if not self.budget_left():
                        print(f'--max-runs {self.args.max_runs} reached')
                        return
                    self.run(plan, controller)

    def push_search(self, plan: Optional[Path]) -> None:
        """Search the push threshold of each controller and feedback scale."""
        combos = [(c, s) for c in self.args.controller for s in self.args.feedback_gain_scale]
        starts = self.args.push_start
        for i, (controller, scale) in enumerate(combos):
            trials = min(self.args.push_max_trials, self.args.max_runs - len(self.records))
            if trials < 1:
                print(f'--max-runs {self.args.max_runs} reached')
                return
            first = len(self.records)
            search = search_push_threshold(
                lambda force, c=controller, s=scale: self.run(plan, c, force, s)['completed'],
                starts[i % len(starts)], self.args.push_step, self.args.push_resolution,
                self.args.push_confirm, max_trials=trials)
            early = [k for k, r in enumerate(self.records[first:]) if r['fell_before_push']]
            self.searches.append({'controller': controller, 'feedback_gain_scale': scale,
                                  'plan': plan.stem if plan else PAPER_NAME,
                                  'search': search, 'early': early})
            self.write()


# ----------------------------------------------------------------------------- CLI

def parse_args(argv: Optional[Sequence[str]] = None) -> argparse.Namespace:
    """Parse the command line."""
    p = argparse.ArgumentParser(
        prog='zmp-lqr-walk-bench',
        description='Walk generated plans over the whole-body controller\'s acceptance range '
                    '(or search the largest survived push) through zmp-lqr-demo; write '
                    'walk_bench.md and walk_bench.json.')
    p.add_argument('--output', type=Path, default=Path('walk_bench_output'))
    p.add_argument('--controller', nargs='+', choices=CONTROLLERS, default=['qp'])
    p.add_argument('--runs', type=int, default=1, help='runs per plan and controller')
    p.add_argument('--plans', nargs='*', default=None, metavar='NAME',
                   help='generated plans to walk (default: all; --list names them)')
    p.add_argument('--plan-file', nargs='+', type=Path, default=[], metavar='YAML',
                   help='plan files to walk as well (the push search: the one plan to push)')
    p.add_argument('--list', action='store_true', help='print the plans and exit')
    p.add_argument('--write-plans', action='store_true',
                   help='only write the generated plans to OUTPUT/plans/')
    p.add_argument('--push-search', action='store_true',
                   help='search the largest survived push instead of the sweep')
    p.add_argument('--feedback-gain-scale', nargs='+', type=float, default=[1.0],
                   help='push search: K1 scales to search (1 = with K1, 0 = without)')
    p.add_argument('--push-start', nargs='+', type=float, default=[400.0], metavar='N',
                   help='push search start force: one, or one per (controller, scale) '
                        'in the order given')
    p.add_argument('--push-step', type=float, default=50.0)
    p.add_argument('--push-resolution', type=float, default=50.0)
    p.add_argument('--push-confirm', type=int, default=3)
    p.add_argument('--push-max-trials', type=int, default=8, help='trials per search')
    p.add_argument('--max-runs', type=int, default=40, help='demo runs at most, in all')
    p.add_argument('--lockstep', action='store_true', help='the demo\'s --lockstep')
    p.add_argument('--timeout', type=float, default=600.0, help='wall seconds per walk')
    p.add_argument('--domain-id', type=int, default=None, help='ROS_DOMAIN_ID of the runs')
    args = p.parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)
    names = [plan.name for plan in bp.bench_plans()]
    for name in args.plans or ():
        if name not in names:
            p.error(f'--plans {name}: not a generated plan ({", ".join(names)})')
    for path in args.plan_file:
        if not path.is_file():
            p.error(f'--plan-file {path}: no such file')
    if args.runs < 1 or args.max_runs < 1:
        p.error('--runs and --max-runs must be >= 1')
    if args.push_search and len(args.plan_file) > 1:
        p.error('--push-search pushes one plan: give at most one --plan-file')
    combos = len(args.controller) * len(args.feedback_gain_scale)
    if len(args.push_start) not in (1, combos):
        p.error(f'--push-start needs 1 or {combos} values (one per controller and '
                f'feedback scale), got {len(args.push_start)}')
    return args


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the benchmark; 0 when every run completed (push search: every search confirmed)."""
    args = parse_args(argv)
    plans = [plan for plan in bp.bench_plans()
             if args.plans is None or plan.name in args.plans]
    rows = [bp.plan_row(plan) for plan in plans]
    if args.list:
        print(plan_table(rows))
        return 0
    files = []
    if args.write_plans or not args.push_search:
        files = bp.write_plans(plans, args.output / 'plans')
    if args.write_plans:
        print('\n'.join(str(f) for f in files))
        return 0
    try:
        extra = [walk_setup.check_plan(path) for path in args.plan_file]
        for path in files:
            walk_setup.check_plan(path)     # the demo's validation: the planner's limits
    except (ValueError, OSError) as err:
        print(f'zmp-lqr-walk-bench: bad plan: {err}', file=sys.stderr)
        return 2
    missing = pybullet_problem()
    if missing:
        print(f'zmp-lqr-walk-bench: {missing}', file=sys.stderr)
        return 2
    bench = Bench(args)
    try:
        if args.push_search:
            bench.push_search(args.plan_file[0] if args.plan_file else None)
            ok = all(s['search'].confirmed for s in bench.searches)
        else:
            bench.plans = rows + [bp.plan_row(plan) for plan in extra]
            bench.sweep(list(files) + list(args.plan_file))
            ok = all(r['completed'] for r in bench.records)
    except KeyboardInterrupt:
        bench.write()
        print('interrupted', file=sys.stderr)
        return 130
    bench.write()
    print((args.output / 'walk_bench.md').read_text())
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
