"""
Main job ``zmp-lqr-demo``: walk the paper's plan closed loop through three ROS 2 processes.

Starts ``atlas_bridge`` (PyBullet Atlas, publishes /clock), ``zmp_planner`` and
``footstep_publisher`` as separate processes (their console scripts, each in its
own process group) on a private ROS domain with localhost-only discovery, runs
an in-process recorder node, prints progress, stops when the plan is done (plus
a settle time), on a fall or on a timeout, shuts every process down (SIGINT,
then SIGTERM, then SIGKILL), and writes summary.json, the recording
(``walk.mcap``, rosbag2 MCAP), the plots and, with ``--video``, ``walk.mp4`` to
``--output``. The analysis itself lives in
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
from dataclasses import dataclass, field
import json
import math
import os
from pathlib import Path
import secrets
import signal
import sys
import time
from typing import Optional

import numpy as np

from zmp_lqr_ros import process_scheduling, resources
from zmp_lqr_ros import walk_analysis as wa, walk_plots
from zmp_lqr_ros.walk_recording import read_mcap, WalkRecording
from zmp_lqr_ros.footstep_plans import plan_timing_parameters
from zmp_lqr_ros.node_processes import NODE_CONFIGS, private_environment, ProcessSet, RunError
from zmp_lqr_ros.robot.pybullet_check import pybullet_problem
from zmp_lqr_ros.robot.sim_backend import CONTROLLERS

PAPER_PLAN = 'paper_walk.yaml'
EXPERIMENT_RUNS = (
    ('nominal', dict(poor_foot_tracking=False, replan=True)),
    ('poor tracking, replanning', dict(poor_foot_tracking=True, replan=True)),
    ('poor tracking, no replanning', dict(poor_foot_tracking=True, replan=False)),
)
POOR_TRACKING_SCALE = 0.1
#: the planner's SCHED_FIFO priority (doc/demo.md#scheduling-the-planner); 0 = not real time
PLANNER_PRIORITY = 10
RECORDING_FILE = 'walk.mcap'
VIDEO_FILE = 'walk.mp4'
#: Wall seconds the walk waits after a fall for the bridge to report it in its diagnostics
#: (published at the fall and at diagnostics_rate: a missed one is followed by the next).
FALL_REPORT_WAIT_S = 3.0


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


# ----------------------------------------------------------------------------- plan helpers

def load_plan_file(path: Optional[Path]):
    """Load a footstep plan YAML (default: the paper's walk)."""
    from zmp_lqr_ros.footstep_plans import load_plan
    return load_plan(path if path is not None else resources.config_path(PAPER_PLAN))


def push_time_for(plan) -> float:
    """Return a push time (s after the plan start): mid single support of the middle step."""
    timing = plan.timing
    i = max(0, len(plan.steps) // 2 - 1)
    return float(timing.initial_shift + i * (timing.single_support + timing.double_support)
                 + 0.5 * timing.single_support)


def _yaml_params(name: str) -> dict:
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
    params = dict(_yaml_params('zmp_planner'))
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
    params = _yaml_params('zmp_planner')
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


# ----------------------------------------------------------------------------- one walk

def _say(opts: WalkOptions, text: str, end: str = '\n') -> None:
    if not opts.quiet:
        print(text, end=end, flush=True)


def run_walk(opts: WalkOptions) -> dict:
    """
    Run one closed-loop walk; write its outputs; return the summary.

    Raises RunError when the run itself fails (outputs still written with an
    ``error`` entry when anything was recorded).
    """
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from zmp_lqr_ros.nodes.executors import make_executor

    out = opts.output
    out.mkdir(parents=True, exist_ok=True)
    plan = load_plan_file(opts.plan)
    env = private_environment(opts.domain_id)
    push_time = push_time_for(plan) if opts.push else None
    bridge = {'use_sim_time': False, 'gui': bool(opts.gui),
              'real_time_factor': float(opts.real_time_factor),
              'foot_tracking_gain_scale': POOR_TRACKING_SCALE if opts.poor_foot_tracking
              else 1.0,
              'feedback_gain_scale': float(opts.feedback_gain_scale),
              'wait_for_replan': bool(opts.replan and opts.lockstep),
              'wait_for_plan': True, 'wait_for_subscribers': 2}   # planner + recorder
    if opts.controller is not None:
        bridge['controller'] = opts.controller
    if opts.push:
        bridge.update(push_force=float(opts.push), push_time=push_time, push_duration=0.1)
    planner_cfg = _yaml_params('zmp_planner')
    for key in ('contact_force_threshold', 'contact_force_hysteresis',
                'contact_debounce', 'world_frame', 'left_foot_frame', 'right_foot_frame'):
        if key in planner_cfg:
            bridge[key] = planner_cfg[key]
    planner = {'use_sim_time': True, 'replan_on_contact': bool(opts.replan),
               **plan_timing_parameters(plan)}
    planner.update(opts.planner_params)
    bridge.update({key: planner[key] for key in plan_timing_parameters(plan)})
    bridge.update(opts.bridge_params)
    publisher = {'use_sim_time': True,
                 'plan_file': str(opts.plan or resources.config_path(PAPER_PLAN))}

    procs = ProcessSet(env, out / 'logs')
    # the recorder joins the same private domain: rclpy reads the environment at init
    saved_env = {k: os.environ.get(k) for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')}
    os.environ['ROS_DOMAIN_ID'] = env['ROS_DOMAIN_ID']
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    context = rclpy.Context()
    rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
    recorder = None
    executor = None
    error = None
    wall_start = time.monotonic()
    summary = {}
    scheduling = {}
    interrupted = False
    stop = _StopRequest()
    try:
        recorder = _make_recorder(context, out)
        executor = make_executor(context)
        executor.add_node(recorder.node)
        _say(opts, f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}; logs in {out / 'logs'}")
        state = _Loop(opts, recorder, executor, procs, plan, wall_start, stop)
        # The planner first: its plans are latched with depth 1, so the recorder must be
        # matched to it before the first plan goes out, or it would miss the early ones.
        procs.start('zmp_planner', planner)
        state.wait_for(lambda: all(recorder.node.count_publishers(topic) >= 1
                                   for topic in ('com_reference', 'lqr_gains')),
                       opts.plan_timeout, 'the planner')
        scheduling = {'zmp_planner': _schedule_planner(procs.procs[-1].pid, opts)}
        # the bridge holds sim time at its start until the planner and this recorder
        # subscribe and the first plan arrived (wait_for_plan): the walk starts from the
        # standing robot, however long start-up and discovery take
        procs.start('atlas_bridge', bridge)
        procs.start('footstep_publisher', publisher)
        state.wait_for(lambda: bool(recorder.plans), opts.plan_timeout, 'the first plan')
        state.walk()
        recorder.mark_walk_end()
        _catch_up(state, recorder)
    except KeyboardInterrupt:
        interrupted = True
        error = 'interrupted'
        _say(opts, '\ninterrupted: stopping the nodes')
    except RunError as err:
        error = str(err)
        _say(opts, f'\nrun failed: {err}')
    finally:
        wall = time.monotonic() - wall_start
        codes = procs.stop_all()
        cpu = {**procs.cpu_seconds(), 'zmp-lqr-demo (recorder)': time.process_time()}
        if recorder is not None and executor is not None:
            recorder.drain(executor)
        if recorder is not None:
            try:
                rec = _finish_recording(recorder, wall, push_time, opts)
                summary = _write_outputs(out, rec, recorder, opts, plan, codes, cpu, error,
                                         scheduling)
            except Exception as err:    # noqa: B902 - outputs are best effort on failure
                if error is None:
                    raise
                summary = {'error': error, 'output_error': repr(err)}
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        if recorder is not None:
            recorder.node.destroy_node()
        rclpy.try_shutdown(context=context)
        for key, value in saved_env.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        stop.restore()
    if interrupted or stop.requested:
        raise KeyboardInterrupt
    if error is not None:
        raise RunError(error)
    return summary


def _schedule_planner(pid: int, opts: WalkOptions) -> str:
    """Put the planner's threads on SCHED_FIFO (if asked and allowed); say how they run."""
    if opts.planner_priority and process_scheduling.is_linux():
        _, problem = process_scheduling.set_fifo(pid, opts.planner_priority)
        if problem:
            _say(opts, f'zmp_planner stays on the default scheduler: {problem}')
            return (f'{process_scheduling.describe(pid)}; SCHED_FIFO '
                    f'{opts.planner_priority} asked: {problem}')
    return process_scheduling.describe(pid)


def _make_recorder(context, out: Path):
    """Start the recorder node on walk.mcap; RunError if it cannot record."""
    from zmp_lqr_ros.nodes.walk_recorder import WalkRecorder
    try:
        return WalkRecorder(context, out / RECORDING_FILE, contact_threshold=float(
            _yaml_params('zmp_planner').get('contact_force_threshold', 50.0)))
    except (OSError, ValueError) as err:
        raise RunError(f'cannot record {out / RECORDING_FILE}: {err}') from err


class _StopRequest:
    """
    SIGINT / SIGTERM during a walk set a flag that the walk loop turns into KeyboardInterrupt.

    Raising from the signal handler itself is not reliable: the handler often
    runs inside a recorder callback called from the C++ executor, which may
    swallow the exception, and the walk would then run to its end.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.requested = False
        self._previous = {}
        for sig in self.SIGNALS:
            try:
                self._previous[sig] = signal.signal(sig, self._on_signal)
            except ValueError:      # not the main thread: default handling stays
                pass

    def _on_signal(self, signum, frame) -> None:
        self.requested = True

    def check(self) -> None:
        """Raise KeyboardInterrupt once a stop was requested."""
        if self.requested:
            raise KeyboardInterrupt

    def restore(self) -> None:
        """Put the previous signal handlers back."""
        for sig, handler in self._previous.items():
            signal.signal(sig, handler if handler is not None else signal.SIG_DFL)
        self._previous = {}


class _Loop:
    """Spin the recorder, watch the nodes, print progress, decide when the walk ends."""

    def __init__(self, opts, recorder, executor, procs, plan, wall_start, stop=None):
        self.stop = stop if stop is not None else _StopRequest()
        self.opts = opts
        self.rec = recorder
        self.executor = executor
        self.procs = procs
        self.plan = plan
        self.wall_start = wall_start
        self._last_print = 0.0

    def spin(self) -> None:
        self.stop.check()
        self.executor.spin_once(timeout_sec=0.02)
        for _ in range(200):   # drain what is ready without blocking
            before = self.rec.sim_time, len(self.rec.plans)
            self.executor.spin_once(timeout_sec=0.0)
            if (self.rec.sim_time, len(self.rec.plans)) == before:
                break
        self.stop.check()
        self.procs.check_alive()
        self.progress()

    def wait_for(self, condition, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                raise RunError(f'timed out after {timeout:.0f} s waiting for {what}; '
                               f'{self.procs.explain()}')
            self.spin()

    def walk(self) -> None:
        rec = self.rec
        deadline = self.wall_start + self.opts.timeout
        fall_seen = None
        while True:
            self.spin()
            now = rec.sim_time or 0.0
            if rec.fallen:
                if fall_seen is None:
                    fall_seen, fall_wall = now, time.monotonic()
                # and the bridge's diagnostics from after the fall (the summary's controller
                # fields), which come at diagnostics_rate: wait for them a little
                reported = rec.bridge_diag.get('fallen') == 'True'
                if now >= fall_seen + 0.5 and (reported or
                                               time.monotonic() > fall_wall + FALL_REPORT_WAIT_S):
                    break
            t_end = rec.plan_end() + self.opts.settle
            steps = len(rec.footsteps) if rec.footsteps else len(self.plan.steps)
            if now >= t_end and rec.touchdowns >= steps:
                break
            if now >= t_end + 5.0:       # plan over but steps missing: give up waiting
                break
            if time.monotonic() > deadline:
                raise RunError(f'walk timed out after {self.opts.timeout:.0f} s wall; '
                               f'{self.procs.explain()}')
        self.progress(final=True)

    def progress(self, final: bool = False) -> None:
        if self.opts.quiet:
            return
        wall = time.monotonic()
        if not final and wall - self._last_print < 1.0:
            return
        self._last_print = wall
        rec = self.rec
        sim = rec.sim_time or 0.0
        rtf = 0.0
        if rec.advance_wall is not None and wall > rec.advance_wall:
            rtf = (sim - rec.first_clock_sim) / (wall - rec.advance_wall)
        steps = len(rec.footsteps) if rec.footsteps else len(self.plan.steps)
        if rec.plans:
            text = (f'  steps {min(rec.touchdowns, steps)}/{steps}  sim {sim:6.2f} s  '
                    f'RTF {rtf:4.2f}  replans {max(0, len(rec.plans) - 1)}'
                    + ('  FALLEN' if rec.fallen else ''))
        else:
            text = (f'  starting: {len(self.procs.procs)}/3 nodes started, waiting for the '
                    f'first plan ({wall - self.wall_start:4.1f} s wall)')
        end = '\n' if final or not sys.stdout.isatty() else '\r'
        print(text, end=end, flush=True)


def _catch_up(state, recorder, timeout: float = 30.0) -> None:
    """Keep spinning until the recorder has every sensing topic up to the walk's end."""
    end = recorder.sim_time or 0.0
    deadline = time.monotonic() + timeout
    while not recorder.caught_up(end) and time.monotonic() < deadline:
        state.spin()
    if not recorder.caught_up(end):
        _say(state.opts, f'recorder behind the walk: last stamps {recorder.last_stamp}')


def _finish_recording(recorder, wall: float, push_time: Optional[float],
                      opts: WalkOptions) -> WalkRecording:
    """Close walk.mcap (with the run's metadata) and read the walk back from it."""
    start = recorder.plans[0][0] if recorder.plans else None
    recorder.close(wall, push_time=None if push_time is None or start is None
                   else start + push_time, push_duration=0.1 if opts.push else 0.0)
    return read_mcap(recorder.path)


def _write_video(out: Path, rec: WalkRecording, opts: WalkOptions) -> dict:
    """Render walk.mp4 from the recording (after the walk: the physics never sees it)."""
    from zmp_lqr_ros import video
    try:
        stats = video.render_walk(rec, out / VIDEO_FILE)
    except (ImportError, RuntimeError, ValueError, OSError) as err:
        _say(opts, f'video not written: {err}')
        return {'error': str(err)}
    _say(opts, f"video: {stats['frames']} frames, {stats['render_ms_per_frame']:.0f} ms "
               f"per frame -> {out / VIDEO_FILE}")
    return stats


def _write_outputs(out: Path, rec: WalkRecording, recorder, opts: WalkOptions,
                   plan, codes: dict, cpu: dict, error: Optional[str],
                   scheduling: Optional[dict] = None) -> dict:
    summary = wa.summarize(rec, recorder.threshold)
    summary['plan'] = plan.name
    summary['options'] = {
        'plan': str(opts.plan or resources.config_path(PAPER_PLAN)),
        'push_newtons': opts.push, 'poor_foot_tracking': opts.poor_foot_tracking,
        'foot_tracking_gain_scale': POOR_TRACKING_SCALE if opts.poor_foot_tracking else 1.0,
        'replan_on_contact': opts.replan, 'feedback_gain_scale': opts.feedback_gain_scale,
        'real_time_factor_limit': opts.real_time_factor, 'controller': opts.controller,
        'planner_priority': opts.planner_priority}
    summary['sensing'] = str(opts.bridge_params.get('sensing', 'estimated'))
    configured_seed = _yaml_params('atlas_bridge').get('sensor_seed')
    summary['sensor_seed'] = opts.bridge_params.get('sensor_seed', configured_seed)
    summary['lockstep'] = bool(opts.replan and opts.lockstep)
    summary['completed'] = bool(summary['completed'] and error is None)
    summary.update(wa.controller_summary(recorder.bridge_diag))
    summary['bridge_diagnostics'] = recorder.bridge_diag
    summary['planner_diagnostics'] = recorder.planner_diag
    summary['exit_codes'] = codes
    # whole processes, start-up included: what the walk cost the machine's cores
    summary['process_cpu_s'] = cpu
    summary['scheduling'] = scheduling or {}
    summary['error'] = error
    steps = summary.pop('steps')
    (out / 'summary.json').write_text(json.dumps(_jsonable(summary), indent=2) + '\n')
    (out / 'steps.json').write_text(json.dumps(_jsonable(steps), indent=2) + '\n')
    summary['steps'] = steps
    if rec.plans:
        walk_plots.plot_walk(rec, summary, out / 'walk.png')
        walk_plots.plot_foot_tracking(rec, summary, out / 'foot_tracking.png')
    if opts.video:
        summary['video'] = _write_video(out, rec, opts)
    return summary


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return None if not math.isfinite(float(value)) else float(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    return value


def print_summary(summary: dict) -> None:
    """Print the headline numbers of one walk."""
    keys = ('steps_planned', 'steps_completed', 'fell', 'final_position_error_m',
            'final_com_error_m', 'final_yaw_error_deg', 'foot_placement_error_mean_m',
            'foot_placement_error_max_m', 'foot_placement_within_limit',
            'replans', 'replan_time_ms_median', 'replan_cpu_ms_median',
            'replan_lag_sim_ms_median', 'real_time_factor',
            'sensing', 'sensor_seed', 'lockstep', 'replan_lag_ms_median', 'replan_lag_ms_max',
            'estimated_foot_error_mean_m', 'estimated_foot_error_max_m',
            'estimated_com_error_rms_m', 'estimator_drift_final_m',
            'controller', 'controller_tick_ms_median', 'qp_failures', 'loop_cpu_per_sim_second')
    for key in keys:
        value = summary.get(key)
        if isinstance(value, float):
            value = f'{value:.4g}'
        print(f'  {key:30s} {value}')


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
        _say(base, f'== {name} -> {sub}')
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
    (out / 'experiment.json').write_text(json.dumps(_jsonable(report), indent=2) + '\n')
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
