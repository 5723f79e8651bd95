"""The walking benchmark without simulation: its plans, tables, push search and runner."""

import json
import math
from pathlib import Path

import numpy as np
import pytest

from zmp_lqr_ros import walk_setup
from zmp_lqr_ros import walk_bench
from zmp_lqr_ros.contact_schedule import Footstep, StepTiming
from zmp_lqr_ros.footstep_generator import generate_plan
from zmp_lqr_ros.footstep_plans import FootstepPlan
from zmp_lqr_ros.node_processes import RunError
from zmp_lqr_ros.plan_files import load_plan
from zmp_lqr_ros.walk_bench_plans import (ACCEPTANCE_RANGE, bench_plans, plan_row,
                                          range_violations, step_measures, stepping_plan,
                                          turns_while_walking, write_plans)
from zmp_lqr_ros.walk_bench_results import (aggregate, controller_totals, make_record,
                                            push_table, results_table, search_push_threshold,
                                            totals_table)

CONFIG = Path(__file__).resolve().parent.parent / 'config'
LIMITS = ACCEPTANCE_RANGE


# ----------------------------------------------------------------------------- plans

def test_every_generated_plan_is_valid_within_the_range_and_loads_back(tmp_path):
    plans = bench_plans()
    assert len({p.name for p in plans}) == len(plans)
    for plan, path in zip(plans, write_plans(plans, tmp_path)):
        assert range_violations(plan) == [], plan.name
        loaded = walk_setup.check_plan(path)     # the demo's own validation (planner limits)
        assert loaded.name == plan.name and loaded.timing == plan.timing
        np.testing.assert_allclose([s.pose for s in loaded.steps],
                                   [s.pose for s in plan.steps], atol=1e-12)
        assert [s.side for s in loaded.steps] == [s.side for s in plan.steps]
        left, right = loaded.final_feet     # ends standing, feet side by side
        assert math.isclose(left.yaw, right.yaw, abs_tol=1e-9)
        np.testing.assert_allclose(np.hypot(*(left.position - right.position)), 0.26,
                                   atol=1e-9)


def test_the_plans_together_reach_every_limit_of_the_range():
    rows = [plan_row(p) for p in bench_plans()]
    assert min(r['single_support_s'] for r in rows) == pytest.approx(LIMITS.min_single_support)
    assert min(r['double_support_s'] for r in rows) == pytest.approx(LIMITS.min_double_support)
    assert max(r['forward_max_m'] for r in rows) == pytest.approx(LIMITS.max_forward)
    assert max(r['sideways_max_m'] for r in rows) == pytest.approx(LIMITS.max_sideways)
    assert max(r['turn_max_deg'] for r in rows) == pytest.approx(22.5)
    # turning while walking, at the forward and turn limits in one step, fastest timing
    corner = [p for p in bench_plans() if turns_while_walking(p)
              and p.timing == LIMITS.fastest_timing
              and np.any(np.isclose(step_measures(p)['forward'], LIMITS.max_forward)
                         & np.isclose(step_measures(p)['turn'], LIMITS.max_turn))]
    assert corner, 'no plan turns while walking at the limits'
    inside = [r for r in rows if r['single_support_s'] > LIMITS.min_single_support
              and r['double_support_s'] > LIMITS.min_double_support
              and r['forward_max_m'] < LIMITS.max_forward
              and r['sideways_max_m'] < LIMITS.max_sideways
              and r['turn_max_deg'] < 22.5]
    assert len(inside) >= 2
    assert any(r['turns_while_walking'] for r in inside)


def test_step_measures_of_the_shipped_plans():
    # numbers from the files' own comments: side_step opens by 0.10 m, the paper
    # walk steps 0.25 m and turns 22.5 degrees in place
    side = step_measures(load_plan(CONFIG / 'side_step.yaml'))
    assert side['sideways'].max() == pytest.approx(0.10)
    assert side['forward'].max() == pytest.approx(0.0, abs=1e-12)
    assert side['turn'].max() == pytest.approx(0.0, abs=1e-12)
    paper = load_plan(CONFIG / 'paper_walk.yaml')
    measured = step_measures(paper)
    assert measured['forward'][:8] == pytest.approx([0.25] * 8)
    assert math.degrees(measured['turn'].max()) == pytest.approx(22.5)
    assert not turns_while_walking(paper)     # it walks, then turns in place
    assert range_violations(paper) == []


def test_stepping_plan_walks_an_arc():
    plan = stepping_plan('arc', 4, 0.3, turn=math.radians(20.0))
    assert plan.steps[0].side == 'left'
    left, right = plan.final_feet
    assert math.degrees(left.yaw) == pytest.approx(80.0)
    assert math.degrees(right.yaw) == pytest.approx(80.0)
    right_turn = stepping_plan('arc', 2, 0.2, turn=-0.2)
    assert right_turn.steps[0].side == 'right' and right_turn.final_feet[0].yaw == -0.4
    assert turns_while_walking(plan)


def test_range_violations_name_what_is_out_of_range():
    fast = StepTiming(single_support=0.4, double_support=0.05)
    problems = range_violations(generate_plan(1.6, step_length=0.4, timing=fast))
    assert any('single support' in p for p in problems)
    assert any('double support' in p for p in problems)
    assert any(p.startswith('forward 0.4000') for p in problems)
    wide = range_violations(generate_plan(0.0, lateral_distance=0.4, max_side_step=0.2))
    assert len(wide) == 1 and wide[0].startswith('sideways 0.2000')
    turn = range_violations(generate_plan(0.0, math.pi / 2, max_step_turn=math.pi / 6))
    assert len(turn) == 1 and turn[0].startswith('turn 0.5236')
    left, right = Footstep('left', 0.0, 0.13), Footstep('right', 0.0, -0.13)
    stamped = FootstepPlan(left, right, [Footstep('left', 0.2, 0.13)], touchdown_times=[2.0])
    assert 'explicit touchdown times' in range_violations(stamped)[0]


# ----------------------------------------------------------------------------- results

def summary(steps=7, planned=7, fell=False, final=0.02, com=0.005, placement=0.03,
            failures=0, rtf=0.8, replan=2.0, tick=1.2, controller='qp', loop_cpu=0.9):
    """Return a fabricated summary.json with the keys the benchmark reads."""
    completed = steps == planned and not fell and final <= 0.1 and com <= 0.1
    return {'plan': 'p', 'completed': completed, 'fell': fell, 'steps_completed': steps,
            'steps_planned': planned, 'final_position_error_m': final,
            'final_com_error_m': com, 'foot_placement_error_max_m': placement,
            'qp_failures': failures, 'real_time_factor': rtf,
            'replan_time_ms_median': replan, 'controller_tick_ms_median': tick,
            'controller': controller, 'loop_cpu_per_sim_second': loop_cpu, 'error': None,
            'unused': 1}


def test_aggregate_and_table_on_fabricated_summaries():
    records = [make_record(summary(rtf=0.7, replan=1.0), 'qp', 0.0, 1.0),
               make_record(summary(steps=4, fell=True, final=1.9, com=2.1, placement=0.2,
                                   failures=3, rtf=0.9, replan=4.0), 'qp', 0.0, 1.0),
               make_record(summary(final=0.03, replan=3.0, rtf=0.8, loop_cpu=1.1), 'qp', 0.0,
                           1.0),
               make_record(summary(controller='jacobian_transpose', failures=None, tick=0.5),
                           'jacobian_transpose', 0.0, 1.0),
               make_record({}, 'qp', 450.0, 0.0, error='walk timed out')]
    assert 'unused' not in records[0]
    assert records[4]['completed'] is False and records[4]['plan'] is None
    rows = aggregate(records)
    assert [(r['controller'], r['runs']) for r in rows] == [
        ('qp', 3), ('jacobian_transpose', 1), ('qp', 1)]
    qp = rows[0]
    assert (qp['completed'], qp['fell']) == (2, 1)
    assert (qp['steps_completed_min'], qp['steps_completed_max'], qp['steps_planned']) == (
        4, 7, 7)
    assert qp['final_position_error_max_m'] == 1.9 and qp['final_com_error_max_m'] == 2.1
    assert qp['foot_placement_error_max_m'] == 0.2 and qp['qp_failures'] == 3
    assert qp['replan_time_ms_median'] == 3.0 and qp['real_time_factor'] == [0.7, 0.9, 0.8]
    assert rows[2]['errors'] == ['walk timed out'] and rows[2]['steps_planned'] is None
    table = results_table(rows).splitlines()
    assert len(table) == 2 + 3
    assert table[2] == ('| p | qp | 0 | 1.0 | 2/3 (1 fell) | 4-7/7 | 190.0 / 210.0 | 200.0 | 3 '
                        '| 0.70-0.90 | 0.90-1.10 | 3.00 | 1.20 |')
    assert table[3] == ('| p | jacobian_transpose | 0 | 1.0 | 1/1 | 7/7 | 2.0 / 0.5 | 30.0 | - '
                        '| 0.80 | 0.90 | 2.00 | 0.50 |')
    assert table[4].startswith('| - | qp | 450 | 0.0 | 0/1 (1 run errors) | - | - / - |')
    totals = controller_totals(rows)
    assert [(t['controller'], t['plans'], t['plans_completed'], t['runs'], t['completed'])
            for t in totals] == [('qp', 2, 0, 4, 2), ('jacobian_transpose', 1, 1, 1, 1)]
    assert totals[0]['final_position_error_max_m'] == 0.03     # of the completed runs only
    assert totals_table(totals).splitlines()[2:] == [
        '| qp | 0/2 | 2/4 | 1 | 3.0 | 3 | 0.70-0.90 | 0.90-1.10 | 1.20 |',
        '| jacobian_transpose | 1/1 | 1/1 | 0 | 2.0 | - | 0.80 | 0.90 | 0.50 |']


def test_a_fall_before_the_push_is_flagged():
    pushed = dict(summary(steps=3, planned=16, fell=True), fall_time_s=12.0,
                  bridge_diagnostics={'push_start_s': '10.8'})
    assert not make_record(pushed, 'qp', 300.0, 1.0)['fell_before_push']
    early = dict(pushed, fall_time_s=4.9, bridge_diagnostics={'push_start_s': 'nan'})
    assert make_record(early, 'qp', 300.0, 1.0)['fell_before_push']
    assert not make_record(early, 'qp', 0.0, 1.0)['fell_before_push']      # no push asked
    assert not make_record(summary(), 'qp', 300.0, 1.0)['fell_before_push']


def test_push_search_finds_a_monotone_threshold():
    for threshold, start in ((475.0, 400.0), (475.0, 900.0), (120.0, 400.0), (1000.0, 150.0)):
        tried = []
        result = search_push_threshold(lambda f: tried.append(f) or f <= threshold, start,
                                       max_trials=20)
        expected = 50.0 * math.floor(threshold / 50.0)
        assert (result.survived, result.fell) == (expected, expected + 50.0), (threshold, start)
        assert result.runs_at(expected) == [True] * 3 and result.confirmed
        assert all(f % 50.0 == 0 for f in tried)


def test_push_search_moves_down_when_a_confirmation_falls():
    outcomes = {450.0: iter([True, True, False])}

    def attempt(force):
        if force in outcomes:
            return next(outcomes[force])
        return force < 450.0
    result = search_push_threshold(attempt, 450.0, max_trials=20)
    assert result.trials[:4] == [(450.0, True), (500.0, False), (450.0, True), (450.0, False)]
    assert (result.survived, result.fell, result.confirmed) == (400.0, 450.0, True)
    assert result.runs_at(400.0) == [True] * 3


def test_push_search_reports_what_it_could_not_find():
    short = search_push_threshold(lambda f: f <= 300.0, 100.0, max_trials=3)
    assert len(short.trials) == 3 and not short.confirmed
    nothing = search_push_threshold(lambda f: False, 200.0)
    assert nothing.survived is None and nothing.fell == 50.0 and not nothing.confirmed
    everything = search_push_threshold(lambda f: True, 200.0, max_force=400.0)
    assert everything.fell is None and everything.survived == 400.0
    assert not everything.confirmed
    table = push_table([{'controller': 'qp', 'feedback_gain_scale': 0.0, 'search': nothing,
                         'early': [1]}])
    assert table.splitlines()[2] == '| qp | off (scale 0) | - | 0/0 | 50 | 200x, 150x*, 50x | no |'
    with pytest.raises(ValueError):
        search_push_threshold(lambda f: True, 100.0, resolution=0.0)


# ----------------------------------------------------------------------------- runner

def test_bench_runs_through_a_walk_function_and_writes_its_report(tmp_path, capsys):
    calls = []

    def walk(opts):
        calls.append(opts)
        if opts.push >= 300.0:
            return summary(steps=9, planned=16, fell=True, final=1.5)
        if opts.controller == 'jacobian_transpose' and opts.plan is not None:
            raise RunError('walk timed out after 600 s wall')
        return summary(controller=opts.controller)

    argv = ['--output', str(tmp_path), '--controller', 'qp', 'jacobian_transpose',
            '--plans', 'fast_forward', 'fast_arc_left', '--max-runs', '3', '--domain-id', '43']
    bench = walk_bench.Bench(walk_bench.parse_args(argv), walk=walk)
    files = [tmp_path / 'plans' / 'fast_forward.yaml', tmp_path / 'plans' / 'fast_arc_left.yaml']
    write_plans(bench_plans()[:1] + bench_plans()[3:4], tmp_path / 'plans')
    bench.sweep(files)
    assert len(calls) == 3          # --max-runs
    assert [(c.plan.name, c.controller) for c in calls] == [
        ('fast_forward.yaml', 'qp'), ('fast_forward.yaml', 'jacobian_transpose'),
        ('fast_arc_left.yaml', 'qp')]
    assert all(c.domain_id == 43 and c.quiet and c.real_time_factor == 1.0 for c in calls)
    seeds = [c.bridge_params['sensor_seed'] for c in calls]    # fresh noise, as the demo
    assert len(set(seeds)) == 3 and all(0 <= s < 2 ** 31 for s in seeds)
    assert bench.records[1]['error'].startswith('walk timed out')
    assert not bench.records[1]['completed'] and bench.records[1]['plan'] == 'fast_forward'
    report = json.loads((tmp_path / 'walk_bench.json').read_text())
    assert len(report['runs']) == 3 and 'load average' in report['meta']['uptime_start']
    assert 'load average' in report['runs'][0]['uptime']
    assert '| fast_forward | jacobian_transpose | 0 | 1.0 | 0/1 (1 run errors) |' in (
        tmp_path / 'walk_bench.md').read_text()

    pushes = walk_bench.Bench(walk_bench.parse_args(
        ['--output', str(tmp_path / 'push'), '--push-search', '--push-start', '200',
         '--push-confirm', '2']), walk=walk)
    calls.clear()
    pushes.push_search(None)
    assert all(c.plan is None and c.feedback_gain_scale == 1.0 for c in calls)
    search = pushes.searches[0]['search']
    assert (search.survived, search.fell, search.confirmed) == (250.0, 300.0, True)
    assert '| qp | on | 250 | 2/2 | 300 |' in (tmp_path / 'push' / 'walk_bench.md').read_text()
    assert pushes.searches[0]['early'] == []
    capsys.readouterr()


def test_command_line_rejects_bad_arguments(tmp_path, capsys):
    for argv in (['--plans', 'nope'], ['--runs', '0'], ['--plan-file', str(tmp_path / 'x')],
                 ['--controller', 'pid'], ['--push-start', '1', '2']):
        with pytest.raises(SystemExit):
            walk_bench.parse_args(argv)
    assert walk_bench.main(['--list']) == 0
    assert 'fast_arc_left | 9 | 0.50 / 0.10 | 0.350' in capsys.readouterr().out
    assert walk_bench.main(['--write-plans', '--output', str(tmp_path)]) == 0
    assert len(list((tmp_path / 'plans').glob('*.yaml'))) == len(bench_plans())
