"""Tests of the footstep plan generator and the YAML plan format."""

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from zmp_lqr_ros.contact_schedule import Footstep, SoleGeometry, StepTiming
from zmp_lqr_ros.footstep_generator import generate_plan
from zmp_lqr_ros.footstep_plans import FootstepPlan, validate_steps
from zmp_lqr_ros.footsteps import build_zmp_reference
from zmp_lqr_ros.plan_files import (load_plan, plan_from_dict, plan_timing_parameters,
                                    plan_to_dict, save_plan)
from zmp_lqr_ros.replanning import PlanLimits
from zmp_lqr_ros.sole_geometry import sole_overlap_depth
from zmp_lqr_ros.support_violations import support_polygon_violations

CONFIG = Path(__file__).resolve().parent.parent / 'config'
SOLE = SoleGeometry()
PLAN_FILES = ['paper_walk.yaml', 'straight_3m.yaml', 'turn_right.yaml', 'side_step.yaml',
              'backward.yaml']


def local_offset(stance: Footstep, foot: Footstep) -> np.ndarray:
    """Position of foot in the stance foot's frame (x forward, y left)."""
    c, s = math.cos(stance.yaw), math.sin(stance.yaw)
    d = foot.position - stance.position
    return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])


def check_walkable(plan: FootstepPlan, step_length: float, width: float) -> None:
    """Check alternation, step lengths and stance width of every step."""
    feet = {'left': plan.initial_left, 'right': plan.initial_right}
    for i, step in enumerate(plan.steps):
        if i:
            assert step.side != plan.steps[i - 1].side
        stance = feet['right' if step.side == 'left' else 'left']
        offset = local_offset(stance, step)
        assert abs(offset[0]) <= step_length + 1e-9, f'step {i} too long'
        lateral = offset[1] if step.side == 'left' else -offset[1]
        assert lateral >= width - 0.05 - 1e-9, f'step {i} too narrow'
        assert lateral <= width + 0.12 + 1e-9, f'step {i} too wide'
        assert abs(math.remainder(step.yaw - stance.yaw, 2 * math.pi)) <= math.pi / 8 + 1e-9
        feet[step.side] = step
    left, right = feet['left'], feet['right']
    assert math.isclose(left.yaw, right.yaw, abs_tol=1e-12)
    np.testing.assert_allclose(local_offset(right, left), [0.0, width], atol=1e-9)


def test_paper_plan_geometry():
    plan = load_plan(CONFIG / 'paper_walk.yaml')
    assert plan.name == 'paper_walk'
    assert len(plan.steps) == 16
    assert plan.steps[0].side == 'left'
    np.testing.assert_allclose(plan.final_midpoint, [2.0, 0.0], atol=1e-9)
    assert math.isclose(math.degrees(plan.final_heading), 90.0, abs_tol=1e-9)
    assert plan.timing == StepTiming()
    check_walkable(plan, 0.25, 0.26)
    assert plan == generate_plan(2.0, math.pi / 2, name='paper_walk')
    linear = plan.zmp_reference('linear')
    assert linear.segment_count == 34
    np.testing.assert_allclose(linear.value(0.0), [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(linear.zmp_final, [2.0, 0.0], atol=1e-9)
    assert support_polygon_violations(linear) == []
    assert support_polygon_violations(plan.zmp_reference('cubic')) == []
    assert support_polygon_violations(plan.zmp_reference('cubic_clamped'))


@pytest.mark.parametrize('name', PLAN_FILES)
def test_shipped_plans_load_and_stay_on_the_feet(name):
    plan = load_plan(CONFIG / name)
    assert plan.name == Path(name).stem
    assert plan.steps
    linear = plan.zmp_reference('linear')
    assert support_polygon_violations(linear) == []


def test_straight_backward_side_and_right_turn():
    straight = load_plan(CONFIG / 'straight_3m.yaml')
    np.testing.assert_allclose(straight.final_midpoint, [3.0, 0.0], atol=1e-9)
    assert len(straight.steps) == 13
    check_walkable(straight, 0.25, 0.26)

    backward = load_plan(CONFIG / 'backward.yaml')
    np.testing.assert_allclose(backward.final_midpoint, [-1.0, 0.0], atol=1e-9)
    assert all(s.x <= 1e-12 for s in backward.steps)
    assert len(backward.steps) == 8  # ceil(1 / 0.15) = 7, plus the closing step
    check_walkable(backward, 0.15, 0.26)

    side = load_plan(CONFIG / 'side_step.yaml')
    np.testing.assert_allclose(side.final_midpoint, [0.0, 0.5], atol=1e-9)
    check_walkable(side, 0.25, 0.26)
    generated = generate_plan(0.0, 0.0, lateral_distance=0.5)
    assert [(s.side, round(s.x, 9), round(s.y, 9)) for s in generated.steps] == \
        [(s.side, round(s.x, 9), round(s.y, 9)) for s in side.steps]

    right = load_plan(CONFIG / 'turn_right.yaml')
    np.testing.assert_allclose(right.final_midpoint, [1.0, 0.0], atol=1e-9)
    assert math.isclose(math.degrees(right.final_heading), -90.0, abs_tol=1e-9)
    check_walkable(right, 0.25, 0.26)
    turning = [s for s in right.steps if s.yaw != 0.0]
    assert turning[0].side == 'right'  # the right foot leads a right turn


def test_generator_from_a_rotated_start_and_combined_motion():
    start = (1.0, 2.0, math.pi / 2)
    plan = generate_plan(1.0, -math.pi / 4, step_length=0.2, step_width=0.3,
                         first_foot='right', lateral_distance=-0.3, start=start)
    # goal = start + R(yaw) [distance, lateral]: forward is +y, left is -x
    np.testing.assert_allclose(plan.final_midpoint, [1.0 + 0.3, 3.0], atol=1e-9)
    assert math.isclose(plan.final_heading, math.pi / 4, abs_tol=1e-9)
    assert plan.steps[0].side == 'right'
    np.testing.assert_allclose(plan.initial_left.position, [0.85, 2.0], atol=1e-12)
    np.testing.assert_allclose(plan.initial_right.position, [1.15, 2.0], atol=1e-12)
    check_walkable(plan, 0.2, 0.3)
    assert generate_plan(0.0, 0.0).steps == []
    turn_only = generate_plan(0.0, math.pi)
    assert math.isclose(abs(turn_only.final_heading), math.pi, abs_tol=1e-9)
    np.testing.assert_allclose(turn_only.final_midpoint, [0.0, 0.0], atol=1e-9)


def test_yaml_round_trip(tmp_path):
    plan = load_plan(CONFIG / 'paper_walk.yaml')
    touchdowns = [None] * len(plan.steps)
    touchdowns[3] = 7.0
    plan = FootstepPlan(plan.initial_left, plan.initial_right, plan.steps,
                        StepTiming(0.7, 0.5, 1.2, 0.8), touchdowns, 'with_times')
    path = tmp_path / 'plan.yaml'
    save_plan(plan, path)
    again = load_plan(path)
    assert again == plan
    assert plan_from_dict(plan_to_dict(plan)) == plan
    assert yaml.safe_load(path.read_text())['footsteps'][3]['touchdown_time'] == 7.0
    ref = again.zmp_reference('linear', t0=10.0)
    assert ref.schedule.touchdown_times[3] == 17.0
    assert ref.t_start == 10.0


def test_explicit_plan_defaults_and_degrees():
    plan = plan_from_dict({'footsteps': [{'side': 'left', 'x': 0.2, 'y': 0.13,
                                          'yaw_deg': 10.0}]}, name='one')
    assert plan.name == 'one'
    assert plan.initial_left == Footstep('left', 0.0, 0.13)
    assert plan.initial_right == Footstep('right', 0.0, -0.13)
    assert math.isclose(plan.steps[0].yaw, math.radians(10.0))
    assert plan.touchdown_times is None and plan.timing == StepTiming()
    assert plan_from_dict({'footsteps': []}).steps == []
    gen = plan_from_dict({'generator': {'distance': 1.0, 'turn_angle': 0.5,
                                        'start': {'x': 1.0, 'yaw_deg': 90.0}},
                          'timing': {'single_support': 0.6}})
    assert gen.timing == StepTiming(single_support=0.6)
    assert gen == generate_plan(1.0, 0.5, start=(1.0, 0.0, math.pi / 2),
                                timing=StepTiming(single_support=0.6))


BAD_PLANS = [
    ({'footsteps': [], 'speed': 1.0}, 'unknown key.*speed'),
    ({'footsteps': [], 'generator': {'distance': 1.0}}, 'exactly one'),
    ({}, 'exactly one'),
    ({'generator': {'distance': 1.0, 'turn': 1.0}}, 'unknown key.*turn'),
    ({'generator': {'turn_angle': 1.0}}, 'missing distance'),
    ({'generator': {'distance': float('nan')}}, 'distance must be finite'),
    ({'generator': {'distance': 1.0, 'step_length': 2.0}}, 'step_length'),
    ({'generator': {'distance': 1.0}, 'initial_feet': {}}, 'initial_feet'),
    ({'generator': {'distance': 1.0, 'turn_angle': 1, 'turn_angle_deg': 1}}, 'not both'),
    ({'footsteps': [{'side': 'left', 'x': 0.2, 'y': 0.1, 'z': 0.0}]}, 'unknown key.*z'),
    ({'footsteps': [{'side': 'left', 'x': 0.2}]}, 'missing y'),
    ({'footsteps': [{'side': 'up', 'x': 0.2, 'y': 0.1}]}, 'side'),
    ({'footsteps': [{'x': 0.2, 'y': 0.1}]}, 'footstep 0'),
    ({'footsteps': [{'side': 'left', 'x': '.nan', 'y': 0.1}]}, 'number'),
    ({'footsteps': [{'side': 'left', 'x': float('inf'), 'y': 0.1}]}, 'finite'),
    ({'footsteps': [{'side': 'left', 'x': 5.0, 'y': 0.1}]}, 'step 0.*max_step_length'),
    ({'footsteps': [{'side': 'left', 'x': 0.2, 'y': 0.1, 'touchdown_time': float('nan')}]},
     'touchdown_time'),
    ({'footsteps': {'side': 'left'}}, 'must be a list'),
    ({'footsteps': [], 'timing': {'single_support': -1.0}}, 'single_support'),
    ({'footsteps': [], 'timing': {'swing': 1.0}}, 'unknown key.*swing'),
    ({'footsteps': [], 'initial_feet': {'left': {'x': 0.0, 'y': 0.1}}}, 'missing right'),
    ({'footsteps': [], 'initial_feet': {'left': {'x': 0, 'y': 0.1, 'side': 'right'},
                                        'right': {'x': 0, 'y': -0.1}}}, 'side'),
]


@pytest.mark.parametrize('data,message', BAD_PLANS)
def test_bad_plan_dicts(data, message):
    with pytest.raises(ValueError, match=message):
        plan_from_dict(data)


def test_bad_plan_files(tmp_path):
    bad_yaml = tmp_path / 'bad.yaml'
    bad_yaml.write_text('footsteps: [\n')
    with pytest.raises(ValueError, match='invalid YAML'):
        load_plan(bad_yaml)
    scalar = tmp_path / 'scalar.yaml'
    scalar.write_text('42\n')
    with pytest.raises(ValueError, match='mapping'):
        load_plan(scalar)
    unknown = tmp_path / 'unknown.yaml'
    unknown.write_text('generator: {distance: 1.0, colour: red}\n')
    with pytest.raises(ValueError, match='unknown.yaml.*colour'):
        load_plan(unknown)


@pytest.mark.parametrize('kwargs,message', [
    ({'distance': float('inf')}, 'distance'),
    ({'distance': 1.0, 'turn_angle': float('nan')}, 'turn_angle'),
    ({'distance': 1.0, 'step_length': 0.0}, 'step_length'),
    ({'distance': 1.0, 'step_length': 0.61}, 'step_length'),
    ({'distance': 1.0, 'step_width': 0.1}, 'step_width'),
    ({'distance': 1.0, 'step_width': 5.0}, 'step_width'),
    ({'distance': 1.0, 'first_foot': 'both'}, 'first_foot'),
    ({'distance': 1.0, 'start': (0.0, 0.0)}, 'start'),
    ({'distance': 1.0, 'start': (0.0, float('nan'), 0.0)}, 'start'),
    ({'distance': 1.0, 'max_side_step': 0.0}, 'max_side_step'),
    ({'distance': 1.0, 'max_step_turn': 1.0}, 'max_step_turn'),
    ({'distance': 1.0, 'timing': 0.8}, 'timing'),
    ({'distance': 1e6}, 'exceed'),
    ({'distance': True}, 'number'),
])
def test_generator_validation(kwargs, message):
    with pytest.raises(ValueError, match=message):
        generate_plan(**kwargs)


def test_plan_validation():
    left, right = Footstep('left', 0.0, 0.13), Footstep('right', 0.0, -0.13)
    with pytest.raises(ValueError, match='initial left'):
        FootstepPlan(right, right, [])
    with pytest.raises(ValueError, match='entries'):
        FootstepPlan(left, right, [Footstep('left', 0.2, 0.13)], touchdown_times=[1.0, 2.0])
    with pytest.raises(ValueError, match='max_steps = 3'):
        validate_steps(left, right, [Footstep('left', 0.2, 0.13)] * 4, max_steps=3)
    with pytest.raises(ValueError, match='step 1'):
        validate_steps(left, right, [Footstep('left', 0.2, 0.13),
                                     Footstep('right', 0.6, -0.13)], max_step_length=0.4)
    with pytest.raises(ValueError, match='timing'):
        FootstepPlan(left, right, [], timing=None)


def stance_gaps(plan: FootstepPlan) -> np.ndarray:
    """Gap (m, < 0: overlap depth negated) between each target and the stance sole."""
    feet = {'left': plan.initial_left, 'right': plan.initial_right}
    gaps = [-sole_overlap_depth(plan.initial_left.pose, plan.initial_right.pose,
                                SOLE.length, SOLE.width)]
    for step in plan.steps:
        stance = feet['right' if step.side == 'left' else 'left']
        gaps.append(-sole_overlap_depth(step.pose, stance.pose, SOLE.length, SOLE.width))
        feet[step.side] = step
    return np.array(gaps)


@pytest.mark.parametrize('name', PLAN_FILES)
def test_shipped_plans_keep_the_soles_apart(name):
    plan = load_plan(CONFIG / name)      # validate_steps accepted it
    assert np.min(stance_gaps(plan)) > 0.05   # the turns too: at least 5 cm between soles


LEFT0, RIGHT0 = Footstep('left', 0.0, 0.13), Footstep('right', 0.0, -0.13)


@pytest.mark.parametrize('steps, message', [
    # the right foot lands on the left sole that step 0 placed
    ([Footstep('left', 0.25, 0.13), Footstep('right', 0.30, 0.05)],
     r'step 1 \(right foot.*overlaps the left sole.*placed by step 0\) by 4\.9 cm'),
    # the left foot crosses onto the initial right sole
    ([Footstep('left', 0.1, -0.05)], r'step 0 \(left foot.*its initial placement'),
    # in place but turned 70 degrees: its corners reach the right sole
    ([Footstep('left', 0.0, 0.0, math.radians(70.0))], 'step 0.*overlaps the right sole'),
    # the same foot twice: checked against the other foot's placement, not its own
    ([Footstep('left', 0.1, 0.13), Footstep('left', 0.2, 0.13),
      Footstep('right', 0.2, 0.05)], 'step 2.*overlaps the left sole.*placed by step 1'),
])
def test_overlapping_soles_are_rejected_everywhere(steps, message):
    with pytest.raises(ValueError, match=message):
        validate_steps(LEFT0, RIGHT0, steps)
    with pytest.raises(ValueError, match=message):        # plan files, footstep_publisher
        FootstepPlan(LEFT0, RIGHT0, steps)
    with pytest.raises(ValueError, match=message):        # the planner node and the demo
        PlanLimits().check({'left': LEFT0, 'right': RIGHT0}, steps)
    with pytest.raises(ValueError, match='initial feet overlap'):
        FootstepPlan(LEFT0, Footstep('right', 0.05, 0.05), [])
    # touching is allowed: side by side at exactly one sole width
    validate_steps(LEFT0, RIGHT0, [Footstep('left', 0.25, 0.13),
                                   Footstep('right', 0.25, 0.13 - SOLE.width)])


def test_zmp_reference_figure(tmp_path):
    from matplotlib.image import imread

    from zmp_lqr_ros.lqr import ZmpLqr
    from zmp_lqr_ros.plotting import (build_zmp_reference_figure, plot_zmp_plan,
                                      plot_zmp_reference_figure)
    plan = load_plan(CONFIG / 'paper_walk.yaml')
    lqr = ZmpLqr(com_height=1.0, Q=np.eye(2), R=0.1 * np.eye(2))
    figure = build_zmp_reference_figure(plan, lqr=lqr)
    linear, cubic = figure.axes[:2]
    assert 'linear' in linear.get_title().lower() and 'cubic' in cubic.get_title().lower()
    for ax in (linear, cubic):
        assert len(ax.patches) == len(plan.steps) + 2  # sole rectangles
        labels = [line.get_label() for line in ax.get_lines()]
        assert 'ZMP reference' in labels and 'COM (LQR plan)' in labels
        com = [line for line in ax.get_lines() if line.get_label() == 'COM (LQR plan)'][0]
        np.testing.assert_allclose(com.get_xydata()[-1], [2.0, 0.0], atol=0.02)
    red = [line for line in cubic.get_lines() if line.get_linewidth() == 3.0]
    assert len(red) == len(support_polygon_violations(plan.zmp_reference('cubic')))
    assert not [line for line in linear.get_lines() if line.get_linewidth() == 3.0]
    # the demo's form: {'linear'|'cubic': (reference, lqr plan)}
    solved = {}
    for interpolation in ('linear', 'cubic'):
        ref = plan.zmp_reference(interpolation)
        solved[interpolation] = (ref, lqr.solve(ref.breaks, ref.coefs,
                                                np.zeros(4)))
    for path in (plot_zmp_plan(plan, solved, tmp_path / 'a.png'),
                 plot_zmp_reference_figure(load_plan(CONFIG / 'side_step.yaml'),
                                           tmp_path / 'sub' / 'b.png')):
        assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
        image = imread(path)
        assert image.shape[0] > 300 and image.shape[1] > 300


def test_plan_timing_parameters_let_the_nodes_rebuild_the_plans_schedule(tmp_path):
    # The footstep Path carries only the touchdown times; the planner and the bridge
    # build the lift-offs from their *_duration parameters. With the plan file's
    # timing they rebuild its own schedule; with the nodes' defaults they would not.
    fast = StepTiming(single_support=0.5, double_support=0.1, initial_shift=0.7,
                      final_settle=0.6)
    path = tmp_path / 'fast.yaml'
    save_plan(generate_plan(0.75, timing=fast), path)
    plan = load_plan(path)
    params = plan_timing_parameters(plan)
    assert params == {'single_support_duration': 0.5, 'double_support_duration': 0.1,
                      'initial_shift_duration': 0.7, 'final_settle_duration': 0.6}
    for node, config in (('zmp_planner', 'planner.yaml'), ('atlas_bridge', 'atlas_bridge.yaml')):
        declared = yaml.safe_load((CONFIG / config).read_text())[node]['ros__parameters']
        assert set(params) <= set(declared), f'{node} has no parameter for a timing field'
    stamps = list(plan.zmp_reference(t0=5.0).schedule.touchdown_times)   # what the Path has
    timing = StepTiming(**{k[:-len('_duration')]: v for k, v in params.items()})
    rebuilt = build_zmp_reference(plan.initial_left, plan.initial_right, plan.steps, timing,
                                  t0=5.0, touchdown_times=stamps)
    expected = plan.zmp_reference(t0=5.0)
    np.testing.assert_allclose(rebuilt.breaks, expected.breaks, atol=1e-12)
    np.testing.assert_allclose(rebuilt.schedule.liftoff_times, expected.schedule.liftoff_times,
                               atol=1e-12)
    default = build_zmp_reference(plan.initial_left, plan.initial_right, plan.steps,
                                  StepTiming(), t0=5.0, touchdown_times=stamps)
    single = default.schedule.touchdown_times[1:] - default.schedule.liftoff_times[1:]
    assert single.max() == pytest.approx(0.2)     # 0.5 s planned: 0.3 s eaten by 0.4 s DS
