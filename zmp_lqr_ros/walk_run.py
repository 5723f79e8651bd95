"""
One closed-loop walk of ``zmp-lqr-demo``: the node processes, the recorder, the walk loop.

:func:`run_walk` starts ``zmp_planner``, ``atlas_bridge`` and
``footstep_publisher`` (:mod:`zmp_lqr_ros.node_processes`) on a private ROS
domain, spins an in-process recorder node, prints progress, decides when the walk
ends (the plan done plus a settle time, a fall, a timeout, SIGINT/SIGTERM), shuts
every process down and hands the recording to :mod:`zmp_lqr_ros.walk_outputs`.
rclpy is imported only inside :func:`run_walk`.
"""

import os
from pathlib import Path
import signal
import sys
import time
from typing import Optional

from zmp_lqr_ros import process_scheduling, resources
from zmp_lqr_ros.node_processes import private_environment, ProcessSet, RunError
from zmp_lqr_ros.plan_files import plan_timing_parameters
from zmp_lqr_ros.walk_outputs import write_outputs
from zmp_lqr_ros.walk_recording import read_mcap, WalkRecording
from zmp_lqr_ros.walk_setup import (configured_params, load_plan_file, PAPER_PLAN,
                                    POOR_TRACKING_SCALE, push_time_for, RECORDING_FILE, say,
                                    WalkOptions)

#: Wall seconds the walk waits after a fall for the bridge to report it in its diagnostics
#: (published at the fall and at diagnostics_rate: a missed one is followed by the next).
FALL_REPORT_WAIT_S = 3.0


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
    planner_cfg = configured_params('zmp_planner')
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
        say(opts, f"ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}; logs in {out / 'logs'}")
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
        say(opts, '\ninterrupted: stopping the nodes')
    except RunError as err:
        error = str(err)
        say(opts, f'\nrun failed: {err}')
    finally:
        wall = time.monotonic() - wall_start
        codes = procs.stop_all()
        cpu = {**procs.cpu_seconds(), 'zmp-lqr-demo (recorder)': time.process_time()}
        if recorder is not None and executor is not None:
            recorder.drain(executor)
        if recorder is not None:
            try:
                rec = _finish_recording(recorder, wall, push_time, opts)
                summary = write_outputs(out, rec, recorder, opts, plan, codes, cpu, error,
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
            say(opts, f'zmp_planner stays on the default scheduler: {problem}')
            return (f'{process_scheduling.describe(pid)}; SCHED_FIFO '
                    f'{opts.planner_priority} asked: {problem}')
    return process_scheduling.describe(pid)


def _make_recorder(context, out: Path):
    """Start the recorder node on walk.mcap; RunError if it cannot record."""
    from zmp_lqr_ros.nodes.walk_recorder import WalkRecorder
    try:
        return WalkRecorder(context, out / RECORDING_FILE, contact_threshold=float(
            configured_params('zmp_planner').get('contact_force_threshold', 50.0)))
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
        say(state.opts, f'recorder behind the walk: last stamps {recorder.last_stamp}')


def _finish_recording(recorder, wall: float, push_time: Optional[float],
                      opts: WalkOptions) -> WalkRecording:
    """Close walk.mcap (with the run's metadata) and read the walk back from it."""
    start = recorder.plans[0][0] if recorder.plans else None
    recorder.close(wall, push_time=None if push_time is None or start is None
                   else start + push_time, push_duration=0.1 if opts.push else 0.0)
    return read_mcap(recorder.path)
