"""The pure core never imports rclpy or ROS messages; the docs document every parameter."""

import ast
import importlib
import importlib.util
from pathlib import Path
import re
import subprocess
import sys

import pytest

PURE_MODULES = [
    'zmp_lqr_ros.lqr',
    'zmp_lqr_ros.lqr_fast',
    'zmp_lqr_ros.lqr_kernel',
    'zmp_lqr_ros.lqr_reference',
    'zmp_lqr_ros.validation',
    'zmp_lqr_ros.polynomials',
    'zmp_lqr_ros.zmp_plan',
    'zmp_lqr_ros.plan_responses',
    'zmp_lqr_ros.footsteps',
    'zmp_lqr_ros.zmp_interpolation',
    'zmp_lqr_ros.zmp_reference',
    'zmp_lqr_ros.support_violations',
    'zmp_lqr_ros.footstep_plans',
    'zmp_lqr_ros.footstep_generator',
    'zmp_lqr_ros.plan_files',
    'zmp_lqr_ros.sole_geometry',
    'zmp_lqr_ros.contact_schedule',
    'zmp_lqr_ros.contact_detection',
    'zmp_lqr_ros.trajectory_samples',
    'zmp_lqr_ros.replan_restarts',
    'zmp_lqr_ros.sensed_state',
    'zmp_lqr_ros.footstep_progress',
    'zmp_lqr_ros.replanning',
    'zmp_lqr_ros.in_process_planner',
    'zmp_lqr_ros.trajectory_interpolation',
    'zmp_lqr_ros.angles',
    'zmp_lqr_ros.walk_recording',
    'zmp_lqr_ros.walk_contacts',
    'zmp_lqr_ros.walk_analysis',
    'zmp_lqr_ros.walk_plots',
    'zmp_lqr_ros.walk_setup',
    'zmp_lqr_ros.walk_outputs',
    'zmp_lqr_ros.rosbag_mcap',
    'zmp_lqr_ros.video',
    'zmp_lqr_ros.plotting',
    'zmp_lqr_ros.robot.model',
    'zmp_lqr_ros.robot.leg_ik',
    'zmp_lqr_ros.robot.rotations',
    'zmp_lqr_ros.robot.tuple_math',
    'zmp_lqr_ros.robot.walking_controller',
    'zmp_lqr_ros.robot.reference_sample',
    'zmp_lqr_ros.robot.stance_wrench',
    'zmp_lqr_ros.robot.swing_foot',
    'zmp_lqr_ros.robot.joint_torques',
    'zmp_lqr_ros.robot.dynamics',
    'zmp_lqr_ros.robot.contact_model',
    'zmp_lqr_ros.robot.qp_problem',
    'zmp_lqr_ros.robot.qp_controller',
    'zmp_lqr_ros.robot.simulator',
    'zmp_lqr_ros.robot.sim_backend',
    'zmp_lqr_ros.robot.sensors',
    'zmp_lqr_ros.robot.robot_state',
    'zmp_lqr_ros.estimation.kinematics',
    'zmp_lqr_ros.estimation.state_estimator',
    'zmp_lqr_ros.bench',
    'zmp_lqr_ros.latency_bench_drake',
    'zmp_lqr_ros.latency_bench_results',
    'zmp_lqr_ros.walk_bench',
    'zmp_lqr_ros.walk_bench_plans',
    'zmp_lqr_ros.walk_bench_results',
    'zmp_lqr_ros.walk_bench_loop',
    'zmp_lqr_ros.resources',
    'zmp_lqr_ros.node_processes',
    'zmp_lqr_ros.process_scheduling',
    'zmp_lqr_ros.robot.pybullet_check',
    'zmp_lqr_ros.bridge_parameters',
    'zmp_lqr_ros.bridge_statistics',
    'zmp_lqr_ros.bridge_plans',
    'zmp_lqr_ros.bridge_timing',
    'zmp_lqr_ros.planner_parameters',
    'zmp_lqr_ros.planner_statistics',
    'zmp_lqr_ros.planner_status',
    'zmp_lqr_ros.contact_replans',
]

ROS_MODULE_PREFIXES = ('rclpy', 'geometry_msgs', 'nav_msgs', 'trajectory_msgs',
                       'std_msgs', 'sensor_msgs', 'rosgraph_msgs', 'visualization_msgs',
                       'diagnostic_msgs')


@pytest.mark.parametrize('module', PURE_MODULES)
def test_pure_module_does_not_import_ros(module):
    if importlib.util.find_spec(module) is None:
        pytest.fail(f'{module} is missing from the package')
    code = (
        'import sys\n'
        f'import {module}\n'
        f'bad = sorted(m for m in sys.modules if m.split(".")[0] in {ROS_MODULE_PREFIXES!r})\n'
        'print(",".join(bad))\n'
    )
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == '', f'{module} imports ROS modules: {result.stdout}'


# The doc page where each node's parameters are documented (in backquotes).
PARAMETER_PAGES = {
    'zmp_planner': 'doc/planner_node.md',
    'footstep_publisher': 'doc/planner_node.md',
    'atlas_bridge': 'doc/bridge.md',
    'pelvis_tf_broadcaster': 'doc/demo.md',
}


@pytest.mark.parametrize('node', sorted(PARAMETER_PAGES))
def test_docs_document_every_node_parameter(node):
    declared = importlib.import_module(f'zmp_lqr_ros.nodes.{node}').PARAMETERS
    root = Path(__file__).resolve().parent.parent
    docs = ''.join(p.read_text() for p in [root / 'README.md', *sorted(root.glob('doc/*.md'))])
    assert (root / PARAMETER_PAGES[node]).is_file()
    missing = [name for name in declared if f'`{name}`' not in docs]
    assert missing == [], (f'{node} parameters not documented in README.md or doc/*.md; '
                           f'add them, in backquotes, to {PARAMETER_PAGES[node]}: {missing}')


def test_every_node_with_parameters_has_a_doc_page():
    nodes = Path(__file__).resolve().parent.parent / 'zmp_lqr_ros' / 'nodes'
    # a node declares its own table, or imports it from a pure module (bridge_parameters)
    with_parameters = sorted(p.stem for p in nodes.glob('*.py')
                             if re.search(r'\nPARAMETERS = |import \([^)]*\bPARAMETERS\b',
                                          p.read_text()))
    assert [n for n in with_parameters if n not in PARAMETER_PAGES] == []


#: The only modules that may name the simulator's truth: the bridge publishes it (at the rate
#: its parameters declare), the backend provides it, the recorder and the analysis read it back
#: after the fact.
GROUND_TRUTH_READERS = {'nodes/bridge_sensing.py', 'bridge_parameters.py',
                        'nodes/walk_recorder.py', 'walk_recording.py', 'walk_analysis.py',
                        'robot/sim_backend.py'}


def _ground_truth_uses(tree):
    """Return the code (not docstring) uses of ground_truth: names, attributes, topics."""
    docstrings = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
                docstrings.add(id(first.value))
    uses = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and 'ground_truth' in node.attr:
            uses.append(f'line {node.lineno}: .{node.attr}')
        elif isinstance(node, ast.Name) and 'ground_truth' in node.id:
            uses.append(f'line {node.lineno}: {node.id}')
        elif (isinstance(node, ast.Constant) and isinstance(node.value, str)
              and 'ground_truth' in node.value and id(node) not in docstrings):
            uses.append(f'line {node.lineno}: {node.value!r}')
    return uses


def test_no_planning_or_control_code_reads_ground_truth():
    package = Path(__file__).resolve().parent.parent / 'zmp_lqr_ros'
    offenders = []
    for path in sorted(package.rglob('*.py')):
        name = path.relative_to(package).as_posix()
        if name in GROUND_TRUTH_READERS - {'robot/sim_backend.py'}:
            continue
        # sim_backend defines ground_truth() (a FunctionDef, not a use) and never calls it
        offenders += [f'{name} {use}' for use in _ground_truth_uses(ast.parse(path.read_text()))]
    assert offenders == []


def test_the_controller_and_estimator_import_no_simulator():
    package = Path(__file__).resolve().parent.parent / 'zmp_lqr_ros'
    paths = [package / 'robot' / f'{name}.py' for name in (
        'walking_controller', 'reference_sample', 'stance_wrench', 'swing_foot', 'joint_torques',
        'qp_controller', 'qp_problem', 'contact_model', 'dynamics')]
    paths += sorted((package / 'estimation').glob('*.py'))
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [getattr(node, 'module', None) or ''] + [a.name for a in node.names]
                assert not any('simulator' in n or 'pybullet' in n for n in names), path.name
    # the controller is fed the estimate: self._estimate() or a name assigned from it
    backend = ast.parse((package / 'robot' / 'sim_backend.py').read_text())
    estimates = {target.id for node in ast.walk(backend) if isinstance(node, ast.Assign)
                 and ast.unparse(node.value) == 'self._estimate()'
                 for target in node.targets if isinstance(target, ast.Name)}
    calls = [node for node in ast.walk(backend) if isinstance(node, ast.Call)
             and ast.unparse(node.func) == 'self.controller.update']
    assert calls
    for call in calls:
        state = ast.unparse(call.args[0])
        assert state == 'self._estimate()' or state in estimates, state
