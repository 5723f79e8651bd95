"""The planner node's pure parts without ROS: contact replans, status, latencies, reconfiguring."""

import numpy as np
import pytest

from zmp_lqr_ros.contact_detection import ContactDetector
from zmp_lqr_ros.contact_replans import ContactReplans
from zmp_lqr_ros.contact_schedule import Footstep
from zmp_lqr_ros.planner_parameters import (make_detectors, make_session, normalized, PARAMETERS,
                                            reconfigure)
from zmp_lqr_ros.planner_statistics import LatencyRecord
from zmp_lqr_ros.planner_status import (age_values, ErrorRecord, missing_feet_warning,
                                        session_values, status_level, support_warning, Warnings)


def _defaults():
    return {name: normalized(name, default) for name, (default, _, _) in PARAMETERS.items()}


class _Session:
    """Records the contact changes it is given; a plan is active while ``plan_active``."""

    def __init__(self, active=True):
        self.plan_active, self.changes = active, []
        self.contact = {'left': None, 'right': None}

    def contact_changed(self, side, in_contact, t):
        self.changes.append((side, in_contact, t))
        return self.plan_active

    def active(self, now):
        return self.plan_active


def test_changes_within_the_interval_are_coalesced_into_one_later_replan():
    replans, session = ContactReplans(), _Session()
    replans.add('left', False, 1.000)
    assert replans.take(session, 1.000, True, 0.02) == 'left lift-off'
    replans.add('right', True, 1.005)
    assert replans.take(session, 1.006, True, 0.02) is None   # held by the rate limit
    assert not replans.idle
    replans.add('left', True, 1.012)
    assert replans.take(session, 1.019, True, 0.02) is None
    assert replans.take(session, 1.020, True, 0.02) == ('left touchdown (and 1 earlier '
                                                        'changes, coalesced)')
    assert replans.idle and replans.take(session, 1.5, True, 0.02) is None
    assert (replans.contact_changes, replans.coalesced_replans) == (3, 1)
    assert session.changes == [('left', False, 1.0), ('right', True, 1.005),
                               ('left', True, 1.012)]


def test_a_replan_due_after_the_plan_ended_is_dropped_and_does_not_restart_the_limit():
    replans, session = ContactReplans(), _Session()
    replans.add('left', False, 1.0)
    assert replans.take(session, 1.0, True, 0.02) == 'left lift-off'
    replans.add('right', False, 1.021)
    replans.apply(session, 1.021, True)     # asks for a replan while the plan runs
    session.plan_active = False             # ... which has ended when the replan is due
    assert replans.take(session, 1.030, True, 0.02) is None and replans.idle
    session.plan_active = True
    replans.add('right', True, 1.031)       # the last replan made was at 1.0 s: due
    assert replans.take(session, 1.041, True, 0.02) == 'right touchdown'


def test_forces_queue_debounced_changes_and_the_first_one_sets_the_contact():
    replans, session, detector = ContactReplans(), _Session(), ContactDetector(50.0, 20.0, 0.01)
    assert not replans.force_sample(session, 'left', detector, 800.0, 0.0)
    assert session.contact['left'] is True and replans.idle      # first sample: no change
    assert not replans.force_sample(session, 'left', detector, 10.0, 0.100)
    assert replans.force_sample(session, 'left', detector, 10.0, 0.111)   # held 11 ms
    assert replans.contact_changes == 1
    assert replans.take(session, 0.111, True, 0.02) == 'left lift-off'
    assert session.changes == [('left', False, 0.100)]           # at the first crossing


def test_a_change_stamped_after_now_is_applied_at_now():
    replans, session = ContactReplans(), _Session()
    replans.add('right', False, 2.5)
    replans.apply(session, 2.0, True)
    assert session.changes == [('right', False, 2.0)]


def test_changes_without_an_active_plan_or_with_replanning_off_ask_for_no_replan():
    for session, replan_on_contact in ((_Session(active=False), True), (_Session(), False)):
        replans = ContactReplans()
        replans.add('left', True, 1.0)
        replans.apply(session, 1.0, replan_on_contact)
        assert replans.idle and replans.due(1.0, 0.02) is None
        assert session.changes == [('left', True, 1.0)]     # the session still tracks them


def test_a_replan_for_another_reason_covers_the_pending_changes():
    replans = ContactReplans()
    for t in (1.0, 1.001):
        replans.add('left', t == 1.0, t)
    replans.apply(_Session(), 1.001, True)
    replans.covered()
    assert replans.idle and replans.due(2.0, 0.02) is None and replans.coalesced_replans == 0


def test_error_record_reports_a_repeated_error_at_most_every_50_ms():
    wall = [10.0]
    record = ErrorRecord(wall_clock=lambda: wall[0])
    assert record.record('ignored com_state', ValueError('NaN'), 7)
    wall[0] = 10.03
    assert not record.record('ignored com_state', ValueError('NaN'), 8)
    assert record.record('ignored left foot pose', ValueError('NaN'), 9)   # a new text
    wall[0] = 10.06
    assert not record.record('ignored left foot pose', ValueError('NaN'), 10)
    wall[0] = 10.081
    assert record.record('ignored left foot pose', ValueError('NaN'), 11)
    assert (record.count, record.last, record.last_ns) == (5, 'ignored left foot pose: NaN', 11)


def test_warnings_are_new_once_per_text_and_cleared_by_none():
    warnings = Warnings()
    assert warnings.update('feet', 'a') and not warnings.update('feet', 'a')
    assert warnings.update('zmp_support', 'b') and warnings.update('feet', 'c')
    assert warnings.texts() == ['c', 'b'] and warnings.get('feet') == 'c'
    assert not warnings.update('feet', None)
    assert warnings.texts() == ['b'] and warnings.get('feet') is None


class _Violation:
    def __init__(self, max_distance):
        self.max_distance = max_distance


def test_warning_texts():
    assert missing_feet_warning([]) is None and support_warning('cubic', []) is None
    assert missing_feet_warning(['left', 'right']).startswith(
        'no pose received yet for the left and right foot')
    text = support_warning('cubic_clamped', [_Violation(0.01), _Violation(0.034)])
    assert text.startswith('the cubic_clamped ZMP reference leaves the support polygon 2 '
                           'times, by up to 3.4 cm')


def test_status_of_a_session_waiting_walking_finished_and_stale():
    session = make_session(_defaults())
    assert status_level(session, 0.0, [], 0.1) == ('OK', 'waiting for a footstep plan')
    assert status_level(session, 0.0, ['x', 'y'], 0.1) == ('WARN', 'x; y')
    assert age_values(session, 0.0) == {'com_state_age_s': '', 'left_pose_age_s': '',
                                        'right_pose_age_s': ''}
    assert session_values(session, 0.0)['points'] == 0
    session.update_com_state([0.0, 0.0, 0.0, 0.0], stamp=0.0)
    for side, y in (('left', 0.13), ('right', -0.13)):
        session.update_foot_pose(side, 0.0, y, 0.0, 0.0, stamp=0.0)
    session.set_plan([Footstep('left', 0.3, 0.13, 0.0)], t0=0.0, now=0.0)
    assert status_level(session, 0.05, [], 0.1) == ('OK', 'walking')
    values = session_values(session, 0.05)
    assert values['plan_active'] and values['steps_remaining'] == 1 and values['points'] > 2
    assert age_values(session, 0.05)['com_state_age_s'] == '0.050'
    level, message = status_level(session, 0.5, [], 0.1)
    assert level == 'WARN' and message.startswith(
        'stale input (max_state_age 0.1 s): com_state 0.500 s old, left foot pose 0.500 s old, '
        'right foot pose 0.500 s old')
    end = session.t_final
    session.update_com_state([0.3, 0.0, 0.0, 0.0], stamp=end)
    for side, y in (('left', 0.13), ('right', -0.13)):
        session.update_foot_pose(side, 0.3 if side == 'left' else 0.0, y, 0.0, 0.0, stamp=end)
    assert status_level(session, end, [], 0.1) == ('OK', 'plan finished')


def test_latency_record_keeps_the_newest_half_and_summarises_in_ms():
    record = LatencyRecord()
    parts = ('spline', 'solve', 'sample', 'message', 'publish', 'cpu')
    for i in range(LatencyRecord.MAX_RECORDS + 1):
        record.add(dict({k: 0.0 for k in parts}, total=1e-3 * (i % 3 + 1), i=i))
    assert len(record.records) == LatencyRecord.MAX_RECORDS // 2 + 1
    assert record.records[0]['i'] == LatencyRecord.MAX_RECORDS // 2
    assert record.last['i'] == LatencyRecord.MAX_RECORDS
    summary = record.summary()          # the last 1000: totals 1, 2, 3 ms in turn
    assert summary['total_ms_median'] == '2.000' and summary['total_ms_max'] == '3.000'
    assert summary['latency_replans'] == '1000'


def test_reconfigure_rebuilds_only_what_changed():
    cfg = _defaults()
    session, detectors = make_session(cfg), make_detectors(cfg)
    builds = session.lqr_builds
    new = dict(cfg, max_state_age=0.5, contact_force_threshold=80.0,
               default_left_foot=[0.1, 0.2, 0.3])
    assert not reconfigure(session, detectors, new, {'max_state_age', 'contact_force_threshold',
                                                     'default_left_foot'})
    assert session.lqr_builds == builds and session.max_state_age == 0.5
    assert all(d.threshold == 80.0 for d in detectors.values())
    assert session.default_feet['left'] == Footstep('left', 0.1, 0.2, 0.3)
    assert reconfigure(session, detectors, dict(new, com_height=0.9), {'com_height'})
    assert session.lqr_builds == builds + 1
    assert reconfigure(session, detectors, dict(new, interpolation='cubic'), {'interpolation'})
    assert session.interpolation == 'cubic'


def test_reconfigure_with_an_invalid_timing_changes_nothing():
    cfg = _defaults()
    session, detectors = make_session(cfg), make_detectors(cfg)
    bad = dict(cfg, single_support_duration=0.0, max_state_age=0.5)
    with pytest.raises(ValueError):
        reconfigure(session, detectors, bad, {'single_support_duration', 'max_state_age'})
    assert session.max_state_age == cfg['max_state_age']
    assert np.isclose(session.timing.single_support, cfg['single_support_duration'])
