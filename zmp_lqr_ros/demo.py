"""
Command line of the main job ``zmp-lqr-demo``: the arguments, one walk or the experiment.

The concept here is the command line and the paper's three-run experiment
(``--experiment``). One walk (:func:`zmp_lqr_ros.walk_run.run_walk`) starts
``atlas_bridge`` (PyBullet Atlas, publishes /clock), ``zmp_planner`` and
``footstep_publisher`` as separate processes on a private ROS domain, records
the walk in process, stops when the plan is done, on a fall or on a timeout,
and writes summary.json, ``walk.mcap`` (rosbag2 MCAP), the plots and, with
``--video``, ``walk.mp4`` to ``--output`` (:mod:`zmp_lqr_ros.walk_outputs`);
its options and plan are :mod:`zmp_lqr_ros.walk_setup`, the analysis
:mod:`zmp_lqr_ros.walk_analysis` (pure).

Free-running by default: the bridge steps the simulation at real-time pace
(``--real-time-factor F`` changes it) and the planner's replans arrive when
they are ready; ``--lockstep`` gives the deterministic reproduction instead
(the bridge holds simulated time after each contact change until the replan
arrives, and runs as fast as possible).

Exit status: 0 = walk completed without a fall (experiment: all three outcomes
as the paper reports), 1 = fell or incomplete, 2 = the run itself failed
(a process died, no plan arrived, timeout, bad arguments).
"""

import argparse
import json
import math
import secrets
import sys
from pathlib import Path

from zmp_lqr_ros import process_scheduling, walk_plots
from zmp_lqr_ros.node_processes import RunError
from zmp_lqr_ros.robot.pybullet_check import pybullet_problem
from zmp_lqr_ros.robot.sim_backend import CONTROLLERS
from zmp_lqr_ros.walk_outputs import jsonable, print_summary
from zmp_lqr_ros.walk_recording import read_mcap
from zmp_lqr_ros.walk_run import run_walk
from zmp_lqr_ros.walk_setup import (check_plan, PLANNER_PRIORITY, plan_only, RECORDING_FILE, say,
                                    WalkOptions)

EXPERIMENT_RUNS = (
    ('nominal', dict(poor_foot_tracking=False, replan=True)),
    ('poor tracking, replanning', dict(poor_foot_tracking=True, replan=True)),
    ('poor tracking, no replanning', dict(poor_foot_tracking=True, replan=False)),
)


# ----------------------------------------------------------------------------- experiment

def run_experiment(base: WalkOptions) -> dict:
    """Run nominal, poor tracking with and without replanning; write the report."""
    out = base.output
    runs = []
    results = {}
    for name, variant in EXPERIMENT_RUNS:
        sub = out / name.replace(', ', '_').replace(' ', '_')
        opts = WalkOptions(**{**base.__dict__, 'output': sub,
                              'poor_foot_tracking': variant['poor_foot_tracking'],
                              'replan': variant['replan']})
        say(base, f'== {name} -> {sub}')
        try:
            summary = run_walk(opts)
        except RunError as err:
            summary = {'error': str(err)}
        results[name] = {k: v for k, v in summary.items() if k != 'steps'}
        if (sub / RECORDING_FILE).is_file() and 'steps_planned' in summary:
            runs.append((name, read_mcap(sub / RECORDING_FILE), summary))
        if not base.quiet and 'steps_planned' in summary:
            print_summary(summary)
    nominal = results.get('nominal', {})
    replan = results.get('poor tracking, replanning', {})
    no_replan = results.get('poor tracking, no replanning', {})
    checks = {
        'nominal_completed_no_fall': bool(nominal.get('completed')),
        'poor_tracking_replanning_completed_no_fall': bool(replan.get('completed')),
        'poor_tracking_replanning_foot_error_ge_5cm':
            (replan.get('foot_placement_error_mean_m') or 0.0) >= 0.05,
        'poor_tracking_no_replanning_fell': bool(no_replan.get('fell')),
    }
    report = {'runs': results, 'checks': checks, 'reproduced': all(checks.values())}
    out.mkdir(parents=True, exist_ok=True)
    (out / 'experiment.json').write_text(json.dumps(jsonable(report), indent=2) + '\n')
    if runs:
        walk_plots.plot_experiment(runs, out / 'experiment.png')
    return report


# ----------------------------------------------------------------------------- CLI

def parse_args(argv=None) -> argparse.Namespace:
    """Parse the command line."""
    p = argparse.ArgumentParser(
        prog='zmp-lqr-demo',
        description='Walk a footstep plan (default: the paper\'s 16 steps, 2 m, 90 deg left) '
                    'with the ZMP LQR planner and the PyBullet Atlas bridge, closed loop over '
                    'ROS 2, and write summary.json and plots.')
    p.add_argument('--output', type=Path, default=Path('demo_output'),
                   help='output directory (default: demo_output)')
    p.add_argument('--plan', type=Path, default=None,
                   help='footstep plan YAML (footstep_publisher format; default: the paper walk)')
    p.add_argument('--gui', action='store_true', help='open the PyBullet window')
    p.add_argument('--push', type=float, default=0.0, metavar='NEWTONS',
                   help='lateral push (+y) of this force for 0.1 s in mid single support')
    p.add_argument('--poor-foot-tracking', action='store_true',
                   help='foot tracking gains x0.1 (the paper\'s Fig. 4 experiment)')
    p.add_argument('--no-replan', action='store_true',
                   help='planner does not replan on contact changes')
    p.add_argument('--feedback-gain-scale', type=float, default=1.0,
                   help='scale of the LQR feedback K1 in the bridge (0 = open loop replay)')
    p.add_argument('--controller', choices=CONTROLLERS, default=None,
                   help='whole-body controller of the bridge (default: the bridge\'s, '
                        'qp); see doc/qp_controller.md')
    p.add_argument('--experiment', action='store_true',
                   help='run nominal, poor tracking with and without replanning; write '
                        'experiment.json and experiment.png')
    p.add_argument('--plan-only', action='store_true',
                   help='plan with the core only (no simulation): solve time and plan.png')
    p.add_argument('--real-time-factor', type=float, default=None,
                   help='bridge real-time limit (0 = as fast as possible; default 1, '
                        'or 0 with --lockstep)')
    p.add_argument('--lockstep', action='store_true',
                   help='deterministic reproduction: hold sim time after each contact change '
                        'until the replan arrives (default: free-running)')
    p.add_argument('--bridge-param', action='append', default=[], metavar='NAME:=VALUE',
                   help='extra atlas_bridge parameter (repeatable), e.g. publish_rate:=100.0')
    p.add_argument('--planner-param', action='append', default=[], metavar='NAME:=VALUE',
                   help='extra zmp_planner parameter (repeatable), e.g. interpolation:=cubic')
    p.add_argument('--timeout', type=float, default=600.0, help='wall seconds per walk')
    p.add_argument('--domain-id', type=int, default=None,
                   help='ROS_DOMAIN_ID of the run (default: a random private one)')
    p.add_argument('--planner-priority', type=int, default=PLANNER_PRIORITY, metavar='N',
                   help='run the planner\'s threads on SCHED_FIFO at priority N (1-99; '
                        f'default {PLANNER_PRIORITY}; needs CAP_SYS_NICE or ulimit -r >= N, '
                        'else the planner stays on the default scheduler); 0 = never')
    p.add_argument('--quiet', action='store_true', help='no progress output')
    p.add_argument('--video', action='store_true',
                   help='after the walk, render walk.mp4 offscreen from walk.mcap')
    args = p.parse_args(argv)
    if args.push < 0 or not math.isfinite(args.push):
        p.error('--push must be a finite force >= 0')
    if args.timeout <= 0:
        p.error('--timeout must be > 0')
    low, high = process_scheduling.FIFO_PRIORITY_RANGE
    if args.planner_priority != 0 and not low <= args.planner_priority <= high:
        p.error(f'--planner-priority must be 0 or in [{low}, {high}]')
    if args.plan is not None and not args.plan.is_file():
        p.error(f'--plan {args.plan}: no such file')
    for flag in ('bridge_param', 'planner_param'):
        parsed = {}
        for item in getattr(args, flag):
            name, sep, value = item.partition(':=')
            if not sep or not name:
                p.error(f"--{flag.replace('_', '-')} {item!r}: expected NAME:=VALUE")
            parsed[name] = _yaml_value(value)
        setattr(args, flag, parsed)
    return args


def _yaml_value(text: str):
    """Parse a parameter value as ROS does (YAML), e.g. '100.0' -> 100.0, 'true' -> True."""
    import yaml
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def main(argv=None) -> int:
    """Run the demo; see the module docstring for the exit status."""
    args = parse_args(argv)
    out = args.output
    try:
        plan = check_plan(args.plan, args.planner_param)
    except (ValueError, OSError) as err:
        print(f'zmp-lqr-demo: bad plan: {err}', file=sys.stderr)
        return 2
    try:
        plan_result = plan_only(out, plan, quiet=args.quiet)
    except (ImportError, ValueError, OSError) as err:
        print(f'plan-only step failed: {err}', file=sys.stderr)
        if args.plan_only:
            return 2
        plan_result = None
    if args.plan_only:
        return 0 if plan_result else 2
    missing = pybullet_problem()    # the bridge would die on it: say so before starting nodes
    if missing:
        print(f'zmp-lqr-demo: {missing}', file=sys.stderr)
        return 2
    rtf = args.real_time_factor
    if rtf is None:
        rtf = 0.0 if args.lockstep and not args.gui else 1.0
    if not args.lockstep and 'sensor_seed' not in args.bridge_param:
        # a free-running run is not repeatable anyway: draw fresh sensor noise (the
        # experiment's three walks share it); --lockstep keeps the config's seed
        args.bridge_param['sensor_seed'] = secrets.randbelow(2 ** 31)
        print(f"sensor_seed {args.bridge_param['sensor_seed']} (drawn for this run; "
              f"--bridge-param sensor_seed:=N repeats it)", flush=True)
    opts = WalkOptions(output=out, plan=args.plan, gui=args.gui, push=args.push,
                       poor_foot_tracking=args.poor_foot_tracking, replan=not args.no_replan,
                       timeout=args.timeout, real_time_factor=rtf, lockstep=args.lockstep,
                       feedback_gain_scale=args.feedback_gain_scale,
                       controller=args.controller, domain_id=args.domain_id,
                       quiet=args.quiet, video=args.video,
                       planner_priority=args.planner_priority,
                       bridge_params=args.bridge_param, planner_params=args.planner_param)
    try:
        if args.experiment:
            report = run_experiment(opts)
            print(f"experiment: reproduced={report['reproduced']} {report['checks']}; "
                  f"{out / 'experiment.json'}, {out / 'experiment.png'}")
            return 0 if report['reproduced'] else 1
        summary = run_walk(opts)
    except KeyboardInterrupt:
        print('interrupted; every node stopped', file=sys.stderr)
        return 130
    except RunError as err:
        print(f'zmp-lqr-demo: {err}', file=sys.stderr)
        return 2
    print(f'walk finished; outputs in {out}:')
    print_summary(summary)
    return 0 if summary.get('completed') else 1


if __name__ == '__main__':
    sys.exit(main())
