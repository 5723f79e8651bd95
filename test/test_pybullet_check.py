"""
Without PyBullet, zmp-lqr-demo and atlas_bridge say what is missing: one message, no traceback.

PyBullet is hidden from a subprocess by a ``None`` entry in sys.modules, which
makes ``import pybullet`` fail exactly as when it is not installed.
"""

import subprocess
import sys

from zmp_lqr_ros.robot import pybullet_check

HIDE_PYBULLET = "import sys; sys.modules['pybullet'] = None\n"


def _run(code: str):
    out = subprocess.run([sys.executable, '-c', HIDE_PYBULLET + code], capture_output=True,
                         text=True, timeout=120)
    return out.returncode, out.stdout + out.stderr


def test_demo_says_what_is_missing_before_starting_any_node(tmp_path):
    code, text = _run('from zmp_lqr_ros.demo import main\n'
                      f'sys.exit(main(["--output", {str(tmp_path)!r}, "--quiet"]))\n')
    assert code == 2, text
    assert 'PyBullet, the simulator, cannot be imported' in text
    assert '-m pip install pybullet' in text
    assert 'Traceback' not in text
    assert not (tmp_path / 'logs').exists()          # no node process was started
    assert (tmp_path / 'plan.png').is_file()         # the core-only part still ran


def test_plan_only_does_not_need_pybullet(tmp_path):
    code, text = _run('from zmp_lqr_ros.demo import main\n'
                      f'sys.exit(main(["--output", {str(tmp_path)!r}, "--plan-only"]))\n')
    assert code == 0, text
    assert 'PyBullet' not in text


def test_bridge_says_what_is_missing_and_exits_1():
    code, text = _run('from zmp_lqr_ros.nodes.atlas_bridge import main\nsys.exit(main())\n')
    assert code == 1, text
    assert 'cannot start: PyBullet, the simulator, cannot be imported' in text
    assert 'Traceback' not in text


def test_on_python_3_12_the_message_says_how_pip_builds_it(monkeypatch):
    monkeypatch.setattr(sys, 'version_info', (3, 12, 3, 'final', 0))
    text = pybullet_check.missing_message("No module named 'pybullet'")
    assert 'no PyBullet wheel for Python 3.12' in text
    assert 'C++ compiler' in text and 'python3.12-dev' in text
    monkeypatch.setattr(sys, 'version_info', (3, 11, 7, 'final', 0))
    assert 'C++ compiler' not in pybullet_check.missing_message('x')


def test_require_pybullet_returns_the_module_when_installed():
    assert pybullet_check.pybullet_problem() is None
    assert pybullet_check.require_pybullet().__name__ == 'pybullet'
