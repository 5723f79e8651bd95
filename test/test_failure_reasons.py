"""
When a node dies or a run times out, zmp-lqr-demo names the log file and the line with the reason.

The end-to-end cases start the real node processes through the demo: a planner
with an invalid parameter (it exits 1 at start-up) and a planner that rejects
every plan (the demo times out waiting for the first one).
"""

import subprocess
import sys

import pytest

from zmp_lqr_ros import walk_run, walk_setup
from zmp_lqr_ros.node_processes import ManagedProcess, ProcessSet, reason_in_log, RunError

INFO = '[INFO] [1.0] [zmp_planner]: started'
ERROR = '[ERROR] [2.0] [zmp_planner]: rejected footstep plan: footstep 2 contains NaN or inf'
TRACEBACK = ['Traceback (most recent call last):', '  File "x.py", line 3, in <module>',
             '    main()', 'ModuleNotFoundError: No module named numpy', 'exit']


@pytest.mark.parametrize('lines, expected', [
    ([INFO, ERROR, INFO], (2, ERROR)),
    ([INFO, '[FATAL] [3.0] [n]: out of memory', INFO], (2, '[FATAL] [3.0] [n]: out of memory')),
    ([ERROR] + TRACEBACK, (5, 'ModuleNotFoundError: No module named numpy')),   # the later
    (TRACEBACK + [ERROR], (6, ERROR)),
    ([INFO, 'plain output'], None),
])
def test_the_reason_is_the_last_error_fatal_or_exception_line(lines, expected):
    assert reason_in_log('\n'.join(lines) + '\n') == expected


def test_a_dead_node_is_reported_with_its_log_file_and_reason_line(tmp_path):
    procs = ProcessSet({}, tmp_path)
    script = "echo '[INFO] up'; echo '[ERROR] [1.0] [n]: cannot start: bad value'; exit 1"
    proc = ManagedProcess('crasher', ['sh', '-c', script], {}, tmp_path)
    procs.procs.append(proc)
    proc.proc.wait(timeout=10)
    with pytest.raises(RunError) as err:
        procs.check_alive()
    # line 1 of every log is the command line, so the node's second line is line 3
    assert str(err.value) == (f'crasher exited with code 1; log {tmp_path / "crasher.log"}, '
                              'line 3: [ERROR] [1.0] [n]: cannot start: bad value')
    assert 'crasher: log' in procs.explain() and 'line 3' in procs.explain()
    procs.stop_all()


def test_a_planner_with_an_invalid_parameter_is_named_with_its_cannot_start_line(tmp_path):
    out = subprocess.run(
        [sys.executable, '-m', 'zmp_lqr_ros.demo', '--output', str(tmp_path), '--quiet',
         '--timeout', '120', '--planner-param', 'sample_period:=5.0'],
        capture_output=True, text=True, timeout=180)
    assert out.returncode == 2, out.stdout + out.stderr
    log = tmp_path / 'logs' / 'zmp_planner.log'
    found = reason_in_log(log.read_text())
    assert found is not None and 'cannot start: ' in found[1] and 'sample_period' in found[1]
    assert f'zmp_planner exited with code 1; log {log}, line {found[0]}: ' in out.stderr
    assert 'Traceback' not in out.stderr


def test_no_plan_arriving_names_the_planners_rejection(tmp_path):
    # the planner expects plans in frame 'map'; the footstep publisher sends 'world'
    opts = walk_setup.WalkOptions(output=tmp_path, quiet=True, plan_timeout=20.0,
                                  planner_params={'world_frame': 'map'})
    with pytest.raises(RunError) as err:
        walk_run.run_walk(opts)
    text = str(err.value)
    assert text.startswith('timed out after 20 s waiting for the first plan; ')
    log = tmp_path / 'logs' / 'zmp_planner.log'
    assert f'zmp_planner: log {log}, line ' in text
    assert "expected the world frame 'map'" in text
