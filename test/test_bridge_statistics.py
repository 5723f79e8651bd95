"""The bridge's pure parts: its parameter checks and its replan statistics, without ROS."""

import math

import numpy as np
import pytest

from zmp_lqr_ros.bridge_parameters import parameter_error, PARAMETERS, SENSOR_PARAMETERS
from zmp_lqr_ros.bridge_statistics import cpu_per_sim_second, ReplanStatistics


@pytest.mark.parametrize('value', [math.nan, math.inf, -math.inf])
def test_non_finite_values_are_refused(value):
    assert parameter_error('push_force', value) == 'push_force must be finite'


@pytest.mark.parametrize('name', ['publish_rate', 'diagnostics_rate'])
def test_rates_must_be_positive(name):
    assert parameter_error(name, 0.0) == f'{name} must be > 0'
    assert parameter_error(name, -1.0) == f'{name} must be > 0'
    assert parameter_error(name, 0.5) is None


def test_other_values_pass():
    assert parameter_error('push_force', 0.0) is None
    assert parameter_error('max_steps', 0) is None          # its range is ROS's to enforce
    assert parameter_error('wait_for_replan', True) is None
    assert parameter_error('initial_pose', [0.0, 0.0, 0.0]) is None


def test_sensor_parameters_are_declared_read_only_from_zero():
    for name, (_, upper) in SENSOR_PARAMETERS.items():
        default, _, lo, hi, read_only = PARAMETERS[name]
        assert (lo, hi, read_only) == (0.0, upper, True) and 0.0 <= default <= upper, name


def test_no_events_report_nan():
    values = ReplanStatistics().values()
    assert values['contact_changes'] == '0' and values['lockstep_waits'] == '0'
    assert values['replan_lag_sim_ms_median'] == 'nan' == values['plan_switch_du_max']


def test_replan_lag_runs_from_the_change_to_the_plan_that_answers_it():
    stats = ReplanStatistics()
    stats.contact_changed(1_000_000_000, walking=True)
    stats.plan_applied(900_000_000, 1_010_000_000)      # stamped before the change: no answer
    stats.plan_applied(1_000_000_000, 1_030_000_000)    # 30 ms after the change
    stats.plan_applied(1_000_000_000, 1_050_000_000)    # nothing pending any more
    stats.contact_changed(2_000_000_000, walking=False)  # counted, no lag measured
    stats.plan_applied(2_000_000_000, 2_010_000_000)
    stats.contact_changed(3_000_000_000, walking=True)
    stats.plan_applied(3_000_000_000, 3_010_000_000)    # 10 ms
    values = stats.values()
    assert stats.lag_sim_ms == pytest.approx([30.0, 10.0])
    assert values['contact_changes'] == '3'
    assert values['replan_lag_sim_ms_median'] == '20.000'
    assert values['replan_lag_sim_ms_max'] == '30.000'


def test_lockstep_waits_and_timeouts():
    stats = ReplanStatistics()
    for wall_ms in (2.0, 4.0, 9.0):
        stats.lockstep_waited(wall_ms)
    stats.lockstep_timed_out()
    values = stats.values()
    assert values['lockstep_waits'] == '3' and values['lockstep_timeouts'] == '1'
    assert values['lockstep_wait_wall_ms_median'] == '4.000'
    assert values['lockstep_wait_wall_ms_max'] == '9.000'


class _Plan:
    """A plan whose command is a constant, over [t_start, t_final]."""

    def __init__(self, u, t_start, t_final):
        self.u, self.t_start, self.t_final = np.asarray(u, float), t_start, t_final

    def control(self, t, x):
        return self.u


def test_plan_switch_records_the_change_of_u_where_both_plans_cover_the_time():
    stats = ReplanStatistics()
    x = np.zeros(4)
    stats.plan_switched(_Plan([0.0, 0.0], 0.0, 5.0), _Plan([3.0, 4.0], 1.0, 6.0), 2.0, x)
    stats.plan_switched(_Plan([0.0, 0.0], 0.0, 1.5), _Plan([1.0, 0.0], 1.0, 6.0), 2.0, x)
    stats.plan_switched(_Plan([0.0, 0.0], 0.0, 5.0), _Plan([1.0, 0.0], 3.0, 6.0), 2.0, x)
    assert stats.switch_du == [5.0]     # the old plan ended, the new one not yet started


def test_cpu_per_sim_second():
    assert cpu_per_sim_second(0.5, 2.0) == '0.250'
    assert cpu_per_sim_second(0.5, 0.0) == 'nan'
