"""
The main job zmp-lqr-demo: orchestration, clean shutdown, plan-only output, launch file.

The closed-loop walks start the real node processes (atlas_bridge, zmp_planner,
footstep_publisher) through the demo on a private ROS domain.
"""

import ast
import json
import os
from pathlib import Path
import py_compile
import signal
import subprocess
import sys
import time

import pytest

from zmp_lqr_ros import demo, node_processes, process_scheduling, resources
from zmp_lqr_ros import walk_run, walk_setup

ROOT = Path(__file__).resolve().parent.parent
LAUNCH = ROOT / 'launch' / 'walk.launch.py'


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def test_launch_file_compiles_and_names_existing_nodes_and_configs(tmp_path):
    py_compile.compile(str(LAUNCH), cfile=str(tmp_path / 'walk.pyc'), doraise=True)
    tree = ast.parse(LAUNCH.read_text())
    strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
               and isinstance(n.value, str)}
    setup = (ROOT / 'setup.py').read_text()
    for exe in ('atlas_bridge', 'zmp_planner', 'footstep_publisher', 'pelvis_tf_broadcaster'):
        assert exe in strings
        assert f"'{exe} = zmp_lqr_ros.nodes." in setup
    for config in ('atlas_bridge.yaml', 'planner.yaml', 'footstep_publisher.yaml',
                   'paper_walk.yaml'):
        assert config in strings
        assert (ROOT / 'config' / config).is_file(), config
    # the launch file and the demo start the same nodes with the same parameter files
    assert set(node_processes.NODE_CONFIGS.values()) <= strings
    assert "('share/' + package_name + '/launch', glob('launch/*.py'))" in setup
    assert "('share/' + package_name + '/rviz', glob('rviz/*.rviz'))" in setup
    assert 'walk.rviz' in strings and (ROOT / 'rviz' / 'walk.rviz').is_file()


def _run_launch_file(monkeypatch, tmp_path, launch_args=None):
    """Run generate_launch_description against stand-ins of launch / launch_ros."""
    import types

    class Recorded:
        def __init__(self, *args, **kwargs):
            self.args, self.kwargs = args, kwargs

    class Configuration(Recorded):
        def perform(self, context):          # the launch argument's value at launch time
            return context[self.args[0]]

    class Opaque(Recorded):
        pass

    # the installed share layout (setup.py data_files) built from the source tree
    share = tmp_path / 'share'
    share.mkdir()
    for name in ('config', 'rviz'):
        (share / name).symlink_to(ROOT / name)
    (share / 'urdf').mkdir()
    (share / 'urdf' / 'atlas_like.urdf').symlink_to(resources.urdf_path())
    stubs = {
        'ament_index_python.packages': {'get_package_share_directory':
                                        lambda name: str(share)},
        'launch': {'LaunchDescription': Recorded},
        'launch.actions': {'DeclareLaunchArgument': Recorded, 'OpaqueFunction': Opaque},
        'launch.conditions': {'IfCondition': Recorded},
        'launch.substitutions': {'LaunchConfiguration': Configuration},
        'launch_ros.actions': {'Node': Recorded},
        'launch_ros.parameter_descriptions': {'ParameterValue': Recorded},
    }
    for name, attrs in stubs.items():
        module = types.ModuleType(name)
        module.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, module)
    scope = {'__name__': 'walk_launch'}
    exec(compile(LAUNCH.read_text(), str(LAUNCH), 'exec'), scope)
    actions = scope['generate_launch_description']().args[0]
    declared = {a.args[0]: a.kwargs['default_value'] for a in actions
                if 'default_value' in a.kwargs}
    context = {**declared, **(launch_args or {})}
    actions = [b for a in actions
               for b in (a.kwargs['function'](context) if isinstance(a, Opaque) else [a])]
    nodes = {a.kwargs['executable']: a.kwargs for a in actions if 'executable' in a.kwargs}
    return Recorded, share, declared, nodes


def test_launch_file_sets_only_declared_parameters_from_existing_files(monkeypatch, tmp_path):
    from zmp_lqr_ros import bridge_parameters
    from zmp_lqr_ros.nodes import footstep_publisher, zmp_planner

    Recorded, share, declared_args, nodes = _run_launch_file(monkeypatch, tmp_path)
    known = {'atlas_bridge': bridge_parameters.PARAMETERS, 'zmp_planner': zmp_planner.PARAMETERS,
             'footstep_publisher': footstep_publisher.PARAMETERS}
    walk = {exe: kwargs for exe, kwargs in nodes.items() if 'condition' not in kwargs}
    assert set(walk) == set(known)
    for exe, kwargs in walk.items():
        assert kwargs['package'] == 'zmp_lqr_ros' and kwargs['name'] == exe
        files, overrides = kwargs['parameters']
        assert Path(files).is_file() and Path(files).name == node_processes.NODE_CONFIGS[exe]
        for key, value in overrides.items():
            assert key == 'use_sim_time' or key in known[exe], f'{exe}: {key} not declared'
            if isinstance(value, Recorded):          # a launch argument: declared above
                inner = value.args[0]                # ParameterValue(LaunchConfiguration)
                name = inner.args[0] if isinstance(inner, Recorded) else inner
                assert name in declared_args, key


def test_launch_file_passes_the_plan_files_timing_to_the_planner_and_the_bridge(
        monkeypatch, tmp_path):
    # The footstep Path carries only touchdown times: without the plan's own timing the
    # planner and the bridge would build its lift-offs from their 0.4 s double support.
    from zmp_lqr_ros.contact_schedule import StepTiming
    from zmp_lqr_ros.footstep_generator import generate_plan
    from zmp_lqr_ros.plan_files import save_plan

    timing = StepTiming(single_support=0.5, double_support=0.1, initial_shift=0.7,
                        final_settle=0.6)
    plan_file = tmp_path / 'fast.yaml'
    save_plan(generate_plan(0.75, timing=timing), plan_file)
    expected = {'single_support_duration': 0.5, 'double_support_duration': 0.1,
                'initial_shift_duration': 0.7, 'final_settle_duration': 0.6}
    _, _, _, nodes = _run_launch_file(monkeypatch, tmp_path, {'plan_file': str(plan_file)})
    for exe in ('zmp_planner', 'atlas_bridge'):
        overrides = nodes[exe]['parameters'][1]
        assert {k: overrides.get(k) for k in expected} == expected, exe
    assert nodes['footstep_publisher']['parameters'][1]['plan_file'] == str(plan_file)
    # the default, the paper walk, carries the nodes' default timing
    (tmp_path / 'default').mkdir()
    _, _, _, nodes = _run_launch_file(monkeypatch, tmp_path / 'default')
    overrides = nodes['zmp_planner']['parameters'][1]
    assert overrides['double_support_duration'] == 0.4
    # off by default (chrt needs privileges); planner_priority:=N runs it under chrt -f N
    assert 'prefix' not in nodes['zmp_planner']
    (tmp_path / 'fifo').mkdir()
    _, _, _, nodes = _run_launch_file(monkeypatch, tmp_path / 'fifo', {'planner_priority': '10'})
    assert nodes['zmp_planner']['prefix'] == 'chrt -f 10'
    assert all('prefix' not in nodes[exe] for exe in ('atlas_bridge', 'footstep_publisher'))


def test_launch_file_rviz_argument_starts_rviz_and_the_transforms(monkeypatch, tmp_path):
    from zmp_lqr_ros.nodes import pelvis_tf_broadcaster

    Recorded, share, declared_args, nodes = _run_launch_file(monkeypatch, tmp_path)
    assert declared_args['rviz'] == 'false'             # off unless asked for
    optional = {exe: kwargs for exe, kwargs in nodes.items() if 'condition' in kwargs}
    assert set(optional) == {'rviz2', 'robot_state_publisher', 'pelvis_tf_broadcaster'}
    for exe, kwargs in optional.items():
        condition = kwargs['condition']                 # IfCondition(LaunchConfiguration)
        assert isinstance(condition, Recorded)
        assert condition.args[0].args == ('rviz',), exe
        assert kwargs['parameters'][0]['use_sim_time'] is True, exe   # the bridge's /clock
    rviz = optional['rviz2']
    assert rviz['package'] == 'rviz2'
    assert rviz['arguments'] == ['-d', str(share / 'rviz' / 'walk.rviz')]
    assert (share / 'rviz' / 'walk.rviz').is_file()
    state_publisher = optional['robot_state_publisher']['parameters'][0]
    assert state_publisher['robot_description'] == resources.urdf_path().read_text()
    tf = optional['pelvis_tf_broadcaster']
    assert tf['package'] == 'zmp_lqr_ros'
    assert set(tf['parameters'][0]) - {'use_sim_time'} <= set(pelvis_tf_broadcaster.PARAMETERS)


def test_stop_kills_the_whole_process_group(tmp_path):
    """
    A node that ignores SIGINT ends by SIGTERM (exit code -15) with its grandchild.

    A stop that skipped SIGTERM would report -9 (SIGKILL); one that did not wait, None.
    """
    script = tmp_path / 'stubborn.sh'
    script.write_text('#!/bin/sh\ntrap "" INT\nsleep 600 &\nwhile true; do sleep 0.1; done\n')
    script.chmod(0o755)
    proc = node_processes.ManagedProcess('stubborn', [str(script)], dict(os.environ), tmp_path)
    time.sleep(0.3)
    assert _group_alive(proc.pid)
    start = time.monotonic()
    code = proc.stop(sigint_timeout=0.5, sigterm_timeout=0.5)
    assert code == -signal.SIGTERM
    assert time.monotonic() - start < 5.0
    assert not _group_alive(proc.pid)


def test_process_cpu_seconds_count_work_not_waiting(tmp_path):
    """A process that computes for 0.6 s shows about 0.6 CPU s at its stop; one that sleeps, ~0."""
    procs = node_processes.ProcessSet(dict(os.environ), tmp_path)
    busy = ('import time\nt = time.process_time()\nwhile time.process_time() - t < 0.6: pass\n'
            'time.sleep(60)\n')
    for name, code in (('busy', busy), ('idle', 'import time\ntime.sleep(60)\n')):
        procs.procs.append(node_processes.ManagedProcess(name, [sys.executable, '-c', code],
                                                         dict(os.environ), tmp_path))
    deadline = time.monotonic() + 20.0
    while procs.procs[0].cpu_time() < 0.6 and time.monotonic() < deadline:
        time.sleep(0.05)
    procs.stop_all()
    cpu = procs.cpu_seconds()
    assert 0.6 <= cpu['busy'] < 1.5      # interpreter start-up adds a little
    assert cpu['idle'] < 0.3


def test_process_set_reports_a_dead_node(tmp_path):
    procs = node_processes.ProcessSet(dict(os.environ), tmp_path)
    crasher = ['sh', '-c', 'echo boom; exit 3']
    procs.procs.append(node_processes.ManagedProcess('crasher', crasher, dict(os.environ),
                                                     tmp_path))
    time.sleep(0.3)
    with pytest.raises(node_processes.RunError, match='crasher exited with code 3'):
        procs.check_alive()
    assert 'boom' in (tmp_path / 'crasher.log').read_text()
    procs.stop_all()


def test_node_command_uses_config_and_overrides():
    cmd = node_processes.node_command('atlas_bridge', {'gui': False, 'push_force': 150.0,
                                                       'initial_pose': [0.0, 1.0, 0.5]})
    assert cmd[0].endswith('atlas_bridge') or cmd[0] == sys.executable
    i = cmd.index('--ros-args')
    assert cmd[i + 1:i + 3] == ['--params-file', str(resources.config_path(
        'atlas_bridge.yaml'))]
    assert 'gui:=false' in cmd and 'push_force:=150.0' in cmd
    assert 'initial_pose:=[0.0,1.0,0.5]' in cmd


def test_private_environment():
    env = node_processes.private_environment(None)
    assert 110 <= int(env['ROS_DOMAIN_ID']) <= 200
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert node_processes.private_environment(7)['ROS_DOMAIN_ID'] == '7'


def _fifo_permitted() -> bool:
    """Tell whether this user may put a process on SCHED_FIFO (tried on a throwaway child)."""
    child = subprocess.Popen(['sleep', '30'])
    try:
        return process_scheduling.set_fifo(child.pid, 1)[1] is None
    finally:
        child.kill()
        child.wait()


THREADS_CHILD = (
    'import threading, time\n'
    'for _ in range(3):\n'
    '    threading.Thread(target=time.sleep, args=(30,), daemon=True).start()\n'
    'print("ready", flush=True)\n'
    'time.sleep(30)\n')


def test_set_fifo_reaches_every_thread_or_says_why_not():
    child = subprocess.Popen([sys.executable, '-c', THREADS_CHILD], stdout=subprocess.PIPE,
                             text=True)
    try:
        assert child.stdout.readline().strip() == 'ready'
        tids = process_scheduling.thread_ids(child.pid)
        assert len(tids) >= 4 and child.pid in tids
        assert 'SCHED_OTHER' in process_scheduling.describe(child.pid)
        changed, problem = process_scheduling.set_fifo(child.pid, 7)
        policies = {(os.sched_getscheduler(t), os.sched_getparam(t).sched_priority)
                    for t in tids}
        if problem is None:
            assert changed == len(tids)
            assert policies == {(os.SCHED_FIFO, 7)}
            assert process_scheduling.describe(child.pid) == f'SCHED_FIFO 7 ({len(tids)} threads)'
        else:
            assert 'ulimit -r' in problem and changed == 0
            assert policies == {(os.SCHED_OTHER, 0)}
    finally:
        child.kill()
        child.wait()
    assert process_scheduling.thread_ids(child.pid) == []
    gone = f'process {child.pid} has no threads (exited?)'
    assert process_scheduling.set_fifo(child.pid, 7) == (0, gone)
    with pytest.raises(ValueError, match=r'\[1, 99\]'):
        process_scheduling.set_fifo(os.getpid(), 0)


def test_without_permission_the_planner_keeps_the_default_scheduler(monkeypatch, tmp_path):
    def refuse(tid, policy, param):
        raise PermissionError(1, 'Operation not permitted')
    monkeypatch.setattr(os, 'sched_setscheduler', refuse)
    child = subprocess.Popen(['sleep', '30'])
    try:
        opts = walk_setup.WalkOptions(output=tmp_path, quiet=True)
        assert opts.planner_priority == walk_setup.PLANNER_PRIORITY > 0
        text = walk_run._schedule_planner(child.pid, opts)
        assert text.startswith('SCHED_OTHER (1 threads); SCHED_FIFO 10 asked: SCHED_FIFO not '
                               'permitted (Operation not permitted)')
        assert walk_run._schedule_planner(child.pid, walk_setup.WalkOptions(
            output=tmp_path, planner_priority=0)) == 'SCHED_OTHER (1 threads)'
    finally:
        child.kill()
        child.wait()


def test_bad_arguments_exit_with_usage(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        demo.main(['--push', '-5', '--output', str(tmp_path)])
    assert exc.value.code == 2
    with pytest.raises(SystemExit):
        demo.main(['--plan', str(tmp_path / 'missing.yaml')])
    assert 'no such file' in capsys.readouterr().err
    for priority in ('100', '-1'):
        with pytest.raises(SystemExit):
            demo.main(['--planner-priority', priority, '--output', str(tmp_path)])
        assert '--planner-priority must be 0 or in [1, 99]' in capsys.readouterr().err
    assert demo.parse_args(['--planner-priority', '0']).planner_priority == 0


def test_plan_only_prints_solve_time_and_writes_the_figure(tmp_path, capsys):
    """
    The reported solve time agrees with the test's own timing of the same solve.

    Within a factor 10 either way (the machine is shared): a time in seconds
    reported as ms (x 1e-3), or a constant, would fail.
    """
    import numpy as np
    from zmp_lqr_ros.lqr import ZmpLqr
    assert demo.main(['--plan-only', '--output', str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert '16 footsteps' in out and 'solve median' in out
    result = json.loads((tmp_path / 'plan.json').read_text())
    assert result['steps'] == 16
    plan = walk_setup.load_plan_file(None)
    ref = plan.zmp_reference('linear')
    params = walk_setup.configured_params('zmp_planner')
    lqr = ZmpLqr(com_height=float(params.get('com_height', 1.0)),
                 Q=np.reshape(params.get('zmp_weight', [1.0, 0.0, 0.0, 1.0]), (2, 2)),
                 R=np.reshape(params.get('input_weight', [0.1, 0.0, 0.0, 0.1]), (2, 2)))
    mid = 0.5 * (plan.initial_left.position + plan.initial_right.position)
    x0 = np.array([mid[0], mid[1], 0.0, 0.0])
    lqr.solve(ref.breaks, ref.coefs, x0)
    times = []
    for _ in range(20):
        start = time.perf_counter()
        lqr.solve(ref.breaks, ref.coefs, x0)
        times.append(1e3 * (time.perf_counter() - start))
    assert 0.1 < result['linear_solve_ms_median'] / float(np.median(times)) < 10.0
    assert (tmp_path / 'plan.png').read_bytes()[:4] == b'\x89PNG'
    assert not (tmp_path / 'summary.json').exists()     # no simulation


@pytest.mark.parametrize('text, reason', [
    ('footsteps: [1, 2\n', 'invalid YAML'),
    ('generator:\n  distance: .nan\n', 'distance must be finite'),
    ('generator:\n  distance: 1000\n', 'more than max_steps = 200'),
])
def test_a_bad_plan_stops_the_demo_with_the_reason(tmp_path, capsys, text, reason):
    path = tmp_path / 'plan.yaml'
    path.write_text(text)
    assert demo.main(['--plan', str(path), '--output', str(tmp_path / 'out')]) == 2
    err = capsys.readouterr().err
    assert 'bad plan' in err and reason in err
    assert not (tmp_path / 'out' / 'logs').exists()     # no node was started


def test_push_time_is_mid_single_support():
    plan = walk_setup.load_plan_file(None)
    t = walk_setup.push_time_for(plan)
    timing = plan.timing
    phase = (t - timing.initial_shift) % (timing.single_support + timing.double_support)
    assert phase == pytest.approx(0.5 * timing.single_support)


# ----------------------------------------------------------------------------- closed loop

def _four_step_plan(directory: Path) -> Path:
    from zmp_lqr_ros.footstep_generator import generate_plan
    from zmp_lqr_ros.plan_files import save_plan
    plan = generate_plan(0.75, 0.0)
    plan.name = 'four_steps'
    path = directory / 'four_steps.yaml'
    save_plan(plan, path)
    return path


@pytest.fixture(scope='module')
def walks(tmp_path_factory):
    """Run the closed-loop walks lazily, once each: name -> (exit code, summary, directory)."""
    base = tmp_path_factory.mktemp('walks')
    plan = _four_step_plan(base)
    variants = {
        'nominal_push': ['--push', '150'],
        # the feedback contrast in lockstep, so that both runs see the same timing
        'feedback_push': ['--push', '150', '--lockstep'],
        'no_feedback_push': ['--push', '150', '--feedback-gain-scale', '0', '--lockstep'],
        'big_push': ['--push', '3000'],
        # the poor-tracking contrast in lockstep: free-running at real-time pace on this
        # machine it completes only part of the time (doc/state_estimation.md, acceptance)
        'poor_replan': ['--poor-foot-tracking', '--lockstep'],
        'poor_no_replan': ['--poor-foot-tracking', '--no-replan', '--lockstep'],
    }
    done = {}

    def run(name):
        if name not in done:
            out = base / name
            code = demo.main(['--plan', str(plan), '--output', str(out), '--quiet',
                              '--timeout', '300'] + variants[name])
            summary = json.loads((out / 'summary.json').read_text())
            done[name] = (code, summary, out)
        return done[name]
    return run


def _assert_no_process_left(out: Path):
    pids = json.loads((out / 'logs' / 'pids.json').read_text())
    assert set(pids) == {'atlas_bridge', 'zmp_planner', 'footstep_publisher'}
    for name, pid in pids.items():
        assert not _group_alive(pid), f'{name} (process group {pid}) still running'


def test_four_step_walk_with_a_push_completes(walks):
    code, s, out = walks('nominal_push')
    assert code == 0, s.get('error')
    assert s['completed'] is True and s['fell'] is False
    assert s['steps_planned'] == 4 and s['steps_completed'] == 4
    assert s['final_position_error_m'] <= 0.10 and s['final_com_error_m'] <= 0.10
    assert s['final_yaw_error_deg'] <= 10.0
    assert s['foot_placement_error_mean_m'] < 0.05
    assert s['replans'] >= 4                     # at least one per touchdown
    # the push is felt and the COM error decays back toward the reference
    assert s['push_com_error_after_m'] < s['push_com_error_peak_m']
    # by default free-running, on the estimated state, its errors measured against the truth
    assert s['sensing'] == 'estimated' and s['lockstep'] is False
    assert s['bridge_diagnostics']['lockstep_waits'] == '0'
    assert 0.0 < s['estimated_foot_error_max_m'] < 0.02
    assert 0.0 < s['estimated_com_error_rms_m'] < 0.01
    assert s['estimator_drift_final_m'] < 0.03
    assert s['replan_lag_ms_median'] is not None and s['replan_lag_ms_max'] >= 0.0
    # the planner on SCHED_FIFO where allowed, else the reason (doc/demo.md)
    planner = s['scheduling']['zmp_planner']
    if _fifo_permitted():
        assert planner.startswith('SCHED_FIFO %d (' % walk_setup.PLANNER_PRIORITY), planner
    else:
        assert 'SCHED_FIFO not permitted' in planner, planner
    diag = s['planner_diagnostics']
    assert 0.0 < float(diag['cpu_ms_median']) <= float(diag['total_ms_median'])
    for name in ('summary.json', 'steps.json', 'walk.mcap', 'walk.png',
                 'foot_tracking.png', 'plan.png'):
        assert (out / name).is_file(), name
    _assert_recording_complete(out / 'walk.mcap', s)
    _assert_no_process_left(out)                 # clean shutdown, no orphans


def _assert_recording_complete(path: Path, summary: dict):
    """
    walk.mcap decodes (mcap_ros2) with every topic, its type and every message published.

    Reference: the bridge publishes sensing every 1/publish_rate of simulated
    time (250 Hz) and joint_states every 1/joint_state_rate (50 Hz;
    config/atlas_bridge.yaml), so the recorded stamps must step by exactly that
    from the first to the last: a recorder that dropped one message fails
    (under load it did, with the bridge's publisher history at 10). Plans
    against the bridge's own count of received plans.
    """
    import numpy as np
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from zmp_lqr_ros.nodes.walk_recorder import TOPICS
    stamps, types = {}, {}
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for schema, channel, _, msg in reader.iter_decoded_messages():
            types[channel.topic] = schema.name
            stamp = msg.clock if channel.topic == '/clock' else getattr(msg, 'header', None)
            stamp = getattr(stamp, 'stamp', stamp)
            stamps.setdefault(channel.topic, []).append(
                None if stamp is None else stamp.sec * 10**9 + stamp.nanosec)
    expected = {('/' + t).replace('//', '/'): name for t, name, _ in TOPICS}
    assert types == expected
    bridge = walk_setup.configured_params('atlas_bridge')
    period_ns = round(1e9 / float(bridge.get('publish_rate', 250.0)))
    joint_period_ns = round(1e9 / float(bridge.get('joint_state_rate', 50.0)))
    for topic in ('/clock', '/left_foot/pose', '/right_foot/pose', '/left_foot/wrench',
                  '/right_foot/wrench', '/com_state', '/pelvis/pose', '/joint_states'):
        # the first step may be shorter: the bridge publishes while it holds sim time at
        # its start, and the joint_states decimation keeps counting through the hold
        steps = np.diff(np.unique(stamps[topic]))[1:]
        period = joint_period_ns if topic == '/joint_states' else period_ns
        assert len(steps) >= summary['sim_time_s'] * 1e9 / period - 3, topic
        assert np.all(steps == period), (topic, steps[steps != period][:5])
    plans = int(summary['bridge_diagnostics']['plans_received'])    # the bridge's count
    assert len(stamps['/com_reference']) == len(stamps['/lqr_gains']) == plans
    assert len(stamps['/footsteps']) == 1


def test_the_push_needs_the_lqr_feedback(walks):
    _, with_feedback, _ = walks('feedback_push')
    _, without, out = walks('no_feedback_push')
    assert with_feedback['lockstep'] is True and with_feedback['completed'] is True
    assert without['options']['feedback_gain_scale'] == 0.0
    peak = with_feedback['push_com_error_peak_m']
    assert without['fell'] or without['push_com_error_peak_m'] >= 2.0 * peak
    _assert_no_process_left(out)


def test_a_fall_is_detected_reported_and_ends_the_run(walks):
    code, s, out = walks('big_push')
    assert code == 1
    assert s['fell'] is True
    assert s['completed'] is False
    bridge = s['bridge_diagnostics']
    assert bridge['fallen'] == 'True'
    _assert_fall_in_recording(out, s['fall_time_s'], bridge)
    assert s['sim_time_s'] < s['fall_time_s'] + 3.0       # stopped soon after the fall
    _assert_no_process_left(out)


def _assert_fall_in_recording(out: Path, fall_time: float, bridge: dict):
    """
    Check the fall time against the recorded pelvis: upright until then, past a limit at it.

    Reference: the simulator's true pelvis (ground_truth/pelvis in walk.mcap, which the
    fall detector also reads; pelvis/pose is the state estimate) and the bridge's limits
    (config/atlas_bridge.yaml). A fall time taken when the flag was received (it lagged
    by 1.1 s under load) fails: the pelvis is long past the limit.
    """
    import numpy as np
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from scipy.spatial.transform import Rotation
    rows = []
    with open(out / 'walk.mcap', 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, _, _, msg in reader.iter_decoded_messages(
                topics=['/ground_truth/pelvis']):
            p, q = msg.pose.pose.position, msg.pose.pose.orientation
            rows.append((msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec, p.z,
                         q.x, q.y, q.z, q.w))
    rows = np.array(rows)
    assert len(rows) > 10
    pelvis_t, z = rows[:, 0], rows[:, 1]
    params = walk_setup.configured_params('atlas_bridge')
    height_limit = float(params.get('fall_height', 0.55))
    tilt_limit = float(params.get('fall_tilt_deg', 40.0))
    tilt = np.degrees(np.arccos(np.clip(
        Rotation.from_quat(rows[:, 2:]).as_matrix()[:, 2, 2], -1.0, 1.0)))
    beyond = (z < height_limit) | (tilt > tilt_limit)
    assert fall_time > float(bridge['push_start_s'])
    before = pelvis_t < fall_time - 0.01
    assert not np.any(beyond[before])
    if bridge['fall_reason'].startswith(('pelvis height', 'trunk tilt')):
        # within one ground-truth sample period of the reported time
        period = 1.0 / float(params.get('ground_truth_rate', 50.0))
        near = (pelvis_t >= fall_time - 0.005) & (pelvis_t <= fall_time + period + 0.005)
        assert np.any(beyond[near]), (fall_time, bridge['fall_reason'])


def test_poor_foot_tracking_needs_replanning(walks):
    _, replan, _ = walks('poor_replan')
    _, no_replan, out = walks('poor_no_replan')
    assert replan['completed'] is True and replan['fell'] is False
    assert replan['foot_placement_error_mean_m'] >= 0.05
    assert no_replan['fell'] is True
    # replanning keeps the desired ZMP inside the SENSED support polygon; the plan without
    # replanning puts it where the feet should have been
    assert replan['desired_zmp_outside_support_max_m_after_replanning'] < 0.01
    assert replan['desired_zmp_outside_support_max_m_before_replanning'] > 0.02
    _assert_no_process_left(out)


def test_ctrl_c_stops_every_node(tmp_path):
    plan = _four_step_plan(tmp_path)
    out = tmp_path / 'interrupted'
    proc = subprocess.Popen([sys.executable, '-m', 'zmp_lqr_ros.demo', '--plan', str(plan),
                             '--output', str(out), '--quiet'],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    pids_file = out / 'logs' / 'pids.json'
    deadline = time.monotonic() + 120
    while not (pids_file.is_file() and 'footstep_publisher' in pids_file.read_text()):
        assert proc.poll() is None, proc.stdout.read()
        assert time.monotonic() < deadline
        time.sleep(0.1)
    time.sleep(2.0)
    proc.send_signal(signal.SIGINT)
    output, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130, output
    assert 'interrupted' in output
    _assert_no_process_left(out)
