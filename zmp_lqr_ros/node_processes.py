"""
Start, watch and stop ROS 2 node processes: each in its own process group, logged to a file.

Used by the main job (:mod:`zmp_lqr_ros.walk_run`): a node is started from its
console script with its parameter file from config/ plus ``-p`` overrides,
on a private ROS domain with localhost-only discovery; stopping sends SIGINT,
then SIGTERM, then SIGKILL to the whole group, so nothing is left behind.
When a node dies or a run times out, the error names the log file and the
line that gives the reason (the last ERROR, FATAL or exception line).
"""

import json
import os
from pathlib import Path
import random
import re
import shutil
import signal
import subprocess
import sys
import time
from typing import List, Optional, Tuple

from zmp_lqr_ros import resources


class RunError(RuntimeError):
    """The run itself failed (process died, no plan, timeout)."""


# an rclpy log line at ERROR or FATAL, or the start of a Python traceback
_REASON = re.compile(r'\[(ERROR|FATAL)\]|^Traceback \(most recent call last\):')


def reason_in_log(text: str) -> Optional[Tuple[int, str]]:
    """
    Return (line number from 1, line) of the last line of a node log that says what went wrong.

    That is the last ERROR or FATAL log line, or for a traceback that comes
    later, its exception line (the first unindented line after the frames).
    None when the log has neither.
    """
    lines = text.splitlines()
    found = None
    for i, line in enumerate(lines):
        if _REASON.search(line):
            found = i
    if found is None:
        return None
    if lines[found].startswith('Traceback'):
        found = next((j for j in range(found + 1, len(lines))
                      if lines[j] and not lines[j][0].isspace()), found)
    return found + 1, lines[found].strip()


#: The parameter file in config/ of each node.
NODE_CONFIGS = {
    'atlas_bridge': 'atlas_bridge.yaml',
    'zmp_planner': 'planner.yaml',
    'footstep_publisher': 'footstep_publisher.yaml',
}


def executable(name: str) -> List[str]:
    """Return the command starting console script ``name`` of this venv."""
    path = Path(sys.executable).parent / name
    if path.is_file() and os.access(path, os.X_OK):
        return [str(path)]
    found = shutil.which(name)
    if found:
        return [found]
    module = {'atlas_bridge': 'atlas_bridge', 'zmp_planner': 'zmp_planner',
              'footstep_publisher': 'footstep_publisher'}[name]
    return [sys.executable, '-c',
            f'import sys; from zmp_lqr_ros.nodes.{module} import main; sys.exit(main())']


def ros_param(value) -> str:
    """Format a parameter value for ``-p name:=value`` (YAML syntax)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(ros_param(v) for v in value) + ']'
    return str(value)


def node_command(name: str, params: dict) -> List[str]:
    """Return the command line of one node: params file from config/ plus overrides."""
    cmd = executable(name) + ['--ros-args']
    config = resources.config_path(NODE_CONFIGS[name])
    if config.is_file():
        cmd += ['--params-file', str(config)]
    for key, value in params.items():
        cmd += ['-p', f'{key}:={ros_param(value)}']
    return cmd


class ManagedProcess:
    """A node process in its own process group, its output in a log file."""

    def __init__(self, name: str, cmd: List[str], env: dict, log_dir: Path):
        self.name = name
        self.cmd = cmd
        log_dir.mkdir(parents=True, exist_ok=True)
        self.log_path = log_dir / f'{name}.log'
        self._log = open(self.log_path, 'w')
        self._log.write(' '.join(cmd) + '\n')
        self._log.flush()
        self.proc = subprocess.Popen(cmd, env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True)
        self.cpu_s: Optional[float] = None   # CPU seconds used up to the stop (Linux)

    @property
    def pid(self) -> int:
        """Return the process id (also its process group id)."""
        return self.proc.pid

    def poll(self) -> Optional[int]:
        """Return the exit code, or None while running."""
        return self.proc.poll()

    def log_tail(self, lines: int = 15) -> str:
        """Return the last lines of the process log."""
        try:
            return ''.join(self.log_path.read_text(errors='replace').splitlines(True)[-lines:])
        except OSError:
            return ''

    def reason(self) -> Optional[str]:
        """Return 'log <path>, line <n>: <line>' for the line saying why it failed, or None."""
        try:
            found = reason_in_log(self.log_path.read_text(errors='replace'))
        except OSError:
            return None
        return None if found is None else f'log {self.log_path}, line {found[0]}: {found[1]}'

    def cpu_time(self) -> Optional[float]:
        """Return the user + system CPU seconds the process used so far; None if unknown."""
        try:
            stat = Path(f'/proc/{self.proc.pid}/stat').read_text()
        except OSError:
            return None
        # the fields after the command name, which is in parentheses and may hold spaces:
        # utime and stime are fields 14 and 15 of proc(5)
        fields = stat[stat.rindex(')') + 2:].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')

    def _signal_group(self, sig) -> None:
        try:
            os.killpg(self.proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            pass

    def stop(self, sigint_timeout: float = 5.0, sigterm_timeout: float = 3.0) -> Optional[int]:
        """Stop the process group: SIGINT, then SIGTERM, then SIGKILL; return the exit code."""
        steps = ((signal.SIGINT, sigint_timeout), (signal.SIGTERM, sigterm_timeout),
                 (signal.SIGKILL, 5.0))
        if self.proc.poll() is None:
            self.cpu_s = self.cpu_time()
        for sig, timeout in steps:
            if self.proc.poll() is not None:
                break
            self._signal_group(sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                continue
        # the node may have left children behind in its group: make sure none survive
        self._signal_group(signal.SIGKILL)
        try:
            self.proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            pass
        deadline = time.monotonic() + 5.0
        while self.group_alive() and time.monotonic() < deadline:
            time.sleep(0.01)
        self._log.close()
        return self.proc.returncode

    def group_alive(self) -> bool:
        """Tell whether any process of the group still exists."""
        try:
            os.killpg(self.proc.pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return True


class ProcessSet:
    """The node processes of one run; stops all of them, last started first."""

    def __init__(self, env: dict, log_dir: Path):
        self.env = env
        self.log_dir = log_dir
        self.procs: List[ManagedProcess] = []

    def start(self, name: str, params: dict) -> ManagedProcess:
        """Start node ``name`` with parameter overrides."""
        proc = ManagedProcess(name, node_command(name, params), self.env, self.log_dir)
        self.procs.append(proc)
        pids = {p.name: p.pid for p in self.procs}
        (self.log_dir / 'pids.json').write_text(json.dumps(pids) + '\n')
        return proc

    def check_alive(self) -> None:
        """Raise RunError if a node process exited."""
        for proc in self.procs:
            code = proc.poll()
            if code is not None:
                reason = proc.reason()
                if reason is None:
                    raise RunError(f'{proc.name} exited with code {code}; no ERROR, FATAL or '
                                   f'Traceback line in log {proc.log_path}, whose end is:\n'
                                   f'{proc.log_tail()}')
                raise RunError(f'{proc.name} exited with code {code}; {reason}')

    def explain(self) -> str:
        """Say, for a run that timed out, which node logs hold an error and on which line."""
        reasons = [(p.name, p.reason()) for p in self.procs]
        found = [f'{name}: {reason}' for name, reason in reasons if reason is not None]
        if not found:
            names = ', '.join(p.name for p in self.procs) or 'none started'
            return (f'no ERROR, FATAL or Traceback line in the node logs ({names}) '
                    f'in {self.log_dir}')
        return 'the last errors the nodes logged: ' + '; '.join(found)

    def stop_all(self) -> dict:
        """Stop every process; return their exit codes."""
        codes = {}
        for proc in reversed(self.procs):
            codes[proc.name] = proc.stop()
        return codes

    def cpu_seconds(self) -> dict:
        """Return each stopped process's CPU seconds up to its stop (None if unknown)."""
        return {proc.name: proc.cpu_s for proc in self.procs}


def private_environment(domain_id: Optional[int]) -> dict:
    """Return the environment of a run: private domain, localhost discovery."""
    env = dict(os.environ)
    if domain_id is None:
        domain_id = random.SystemRandom().randint(110, 200)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('MPLBACKEND', 'Agg')
    return env
