"""Summary metrics and plots of a recorded walk, on synthetic arrays (no ROS, no sim)."""

import math

import numpy as np
import pytest

from zmp_lqr_ros import walk_analysis as wa
from zmp_lqr_ros.robot.model import SIDES, SOLE_WIDTH
from zmp_lqr_ros.walk_contacts import (
    active_reference, contact_intervals, desired_zmp_outside_support, measured_zmp,
    MIN_STANCE_DURATION_S, sensed_touchdowns)
from zmp_lqr_ros.walk_plots import plot_experiment, plot_foot_tracking, plot_walk
from zmp_lqr_ros.walk_recording import PlanRecord, read_mcap, WalkRecording

DT = 0.005
WEIGHT = 1700.0


def synthetic_walk(n_steps=4, offset=(0.0, 0.0), fall_after=None, length=0.25, width=0.26):
    """
    Walk forward: step i lands at +offset from its plan; the ZMP sits on the stance foot.

    Timeline: plan start 1.0 s, each step 0.8 s swing then 0.4 s double support.
    """
    rec = WalkRecording()
    feet = {'left': [0.0, width / 2], 'right': [0.0, -width / 2]}
    sides = ['left' if i % 2 == 0 else 'right' for i in range(n_steps)]
    planned = [((i + 1) * length if i < n_steps - 1 else (i) * length,
                width / 2 if s == 'left' else -width / 2) for i, s in enumerate(sides)]
    rec.planned_sides = sides
    rec.planned_xy = np.array(planned)
    rec.planned_yaw = np.zeros(n_steps)
    t0 = 1.0
    t_end = t0 + 1.0 + 1.2 * n_steps + 1.5
    t = np.arange(0.0, t_end, DT)
    pose = {s: np.zeros((len(t), 4)) for s in SIDES}
    wrench = {s: np.zeros((len(t), 6)) for s in SIDES}
    swing = []
    for i, side in enumerate(sides):
        lift = t0 + 1.0 + 1.2 * i
        swing.append((lift, lift + 0.8, side, i))
    current = {s: list(feet[s]) for s in SIDES}
    for k, tk in enumerate(t):
        in_air = None
        for lift, land, side, i in swing:
            if lift <= tk < land:
                in_air = side
            if tk >= land:
                current[side] = [planned[i][0] + offset[0], planned[i][1] + offset[1]]
        for side in SIDES:
            pose[side][k, :2] = current[side]
            if side == in_air:
                pose[side][k, 2] = 0.05
        stance = [s for s in SIDES if s != in_air]
        for side in stance:
            wrench[side][k, 2] = WEIGHT / len(stance)
    fall_time = None
    if fall_after is not None:
        fall_time = swing[fall_after][1] + 0.3
    for side in SIDES:
        rec.foot_t[side] = t
        rec.wrench_t[side] = t
        rec.foot_pose[side] = pose[side]
        rec.wrench[side] = wrench[side]
    rec.com_t = t
    com = np.zeros((len(t), 6))
    com[:, 0] = np.interp(t, [t0, t_end - 1.0], [0.0, planned[-1][0]])
    rec.com = com
    rec.pelvis_t = t
    rec.pelvis = np.zeros((len(t), 4))
    rec.pelvis[:, 0] = com[:, 0] + 0.01
    plan_t = np.linspace(t0, t_end - 1.0, 50)
    rec.plans = [PlanRecord(t0, t0, plan_t, np.column_stack([np.interp(
        plan_t, [t0, t_end - 1.0], [0.0, planned[-1][0]]), np.zeros(50)]),
        np.zeros((50, 2)))]
    rec.plans.append(PlanRecord(t0 + 2.0, t0 + 2.0, plan_t[10:], rec.plans[0].com[10:],
                                np.zeros((40, 2)) + 0.01))
    rec.fall_time = fall_time
    rec.sim_time_elapsed = t_end
    rec.wall_time_elapsed = t_end / 2.0
    rec.replan_times_ms = [1.0, 2.0, 3.0]
    rec.replan_stats_ms = {'total_ms_p90': 2.5, 'cpu_ms_median': 0.5}
    return rec


def test_contact_intervals_use_hysteresis():
    t = np.arange(11.0)
    fz = np.array([0, 60, 40, 30, 60, 20, 45, 60, 10, 0, 100], float)
    assert contact_intervals(t, fz, 50.0) == [(1.0, 5.0), (7.0, 8.0), (10.0, math.inf)]
    with pytest.raises(ValueError, match='off_threshold'):
        contact_intervals(t, fz, 50.0, 60.0)


def test_perfect_walk_summary():
    rec = synthetic_walk()
    s = wa.summarize(rec)
    assert s['steps_planned'] == 4
    assert s['steps_completed'] == 4
    assert s['fell'] is False
    assert s['foot_placement_error_mean_m'] == pytest.approx(0.0, abs=1e-12)
    assert s['foot_placement_error_max_m'] == pytest.approx(0.0, abs=1e-12)
    # final stance midpoint (0.75, 0) against the pelvis at 0.76
    assert s['final_position_error_m'] == pytest.approx(0.01, abs=1e-9)
    assert s['final_yaw_error_deg'] == pytest.approx(0.0, abs=1e-9)
    assert s['replans'] == 1
    assert s['replan_time_ms_median'] == pytest.approx(2.0)
    assert s['replan_time_ms_p90'] == 2.5 and s['replan_cpu_ms_median'] == 0.5
    assert s['real_time_factor'] == pytest.approx(2.0)    # whole run, no clock timing
    rec.sim_wall_elapsed = rec.sim_time_elapsed / 4.0       # the sim clock ran this long
    s = wa.summarize(rec)
    assert s['real_time_factor'] == pytest.approx(4.0)
    assert s['wall_time_s'] == pytest.approx(rec.sim_time_elapsed / 2.0)
    assert [step['side'] for step in s['steps']] == ['left', 'right', 'left', 'right']


def test_foot_placement_error_is_the_sensed_offset():
    rec = synthetic_walk(offset=(0.06, -0.08))
    s = wa.summarize(rec)
    assert s['steps_completed'] == 4
    assert s['foot_placement_error_mean_m'] == pytest.approx(0.1, abs=1e-9)
    assert s['foot_placement_error_max_m'] == pytest.approx(0.1, abs=1e-9)


def test_fall_stops_the_step_count():
    rec = synthetic_walk(fall_after=1)
    s = wa.summarize(rec)
    assert s['fell'] is True
    assert s['steps_completed'] == 2
    assert s['fall_time_s'] == pytest.approx(rec.fall_time)


def test_no_plan_gives_empty_metrics():
    rec = synthetic_walk()
    rec.plans = []
    s = wa.summarize(rec)
    assert s['steps_completed'] == 0
    assert s['foot_placement_error_mean_m'] is None
    assert s['replans'] == 0


def test_centre_of_pressure_from_wrenches():
    rec = WalkRecording()
    t = np.array([0.0, 1.0])
    for side, y in (('left', 0.1), ('right', -0.1)):
        rec.foot_t[side] = t
        rec.wrench_t[side] = t
        rec.foot_pose[side] = np.array([[0.0, y, 0.0, 0.0]] * 2)
    # left foot: 400 N, torque about its centre moving the CoP by (+0.02, +0.01)
    rec.wrench['left'] = np.array([[0, 0, 400.0, 0.01 * 400.0, -0.02 * 400.0, 0]] * 2)
    rec.wrench['right'] = np.array([[0, 0, 400.0, 0, 0, 0], [0, 0, 0.0, 0, 0, 0]])
    _, zmp = measured_zmp(rec)
    assert zmp[0] == pytest.approx([0.01, 0.005])
    assert zmp[1] == pytest.approx([0.02, 0.11])


def test_active_reference_switches_at_arrival():
    rec = synthetic_walk()
    ref = active_reference(rec.plans, np.array([0.5, 2.0, 3.5]))
    assert np.isnan(ref[0]).all()
    assert ref[1] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert ref[2][1] == pytest.approx(0.01)


def _time(t):
    ns = int(round(t * 1e9))
    return {'sec': ns // 1_000_000_000, 'nanosec': ns % 1_000_000_000}


def _header(t):
    return {'stamp': _time(t), 'frame_id': 'world'}


def _pose(x, y, z, yaw):
    return {'position': {'x': x, 'y': y, 'z': z},
            'orientation': {'x': 0.0, 'y': 0.0, 'z': math.sin(yaw / 2), 'w': math.cos(yaw / 2)}}


def write_walk_mcap(rec, path, wall_offset_s=1.7e9):
    """
    Encode a synthetic recording as the demo's topics with mcap_ros2's own CDR encoder.

    Independent of the recorder (which writes rclpy's bytes): log time = sim time
    + ``wall_offset_s``, i.e. real time factor 1.
    """
    from mcap_ros2.writer import Writer
    from zmp_lqr_ros.rosbag_mcap import message_definition
    types = {'/clock': 'rosgraph_msgs/msg/Clock',
             '/left_foot/pose': 'geometry_msgs/msg/PoseStamped',
             '/right_foot/pose': 'geometry_msgs/msg/PoseStamped',
             '/left_foot/wrench': 'geometry_msgs/msg/WrenchStamped',
             '/right_foot/wrench': 'geometry_msgs/msg/WrenchStamped',
             '/com_state': 'nav_msgs/msg/Odometry',
             '/pelvis/pose': 'geometry_msgs/msg/PoseStamped',
             '/fallen': 'std_msgs/msg/Bool', '/footsteps': 'nav_msgs/msg/Path',
             '/com_reference': 'trajectory_msgs/msg/MultiDOFJointTrajectory',
             '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray'}
    with open(path, 'wb') as stream:
        writer = Writer(stream)
        schemas = {t: writer.register_msgdef(n, message_definition(n)) for t, n in types.items()}

        def put(topic, msg, t):
            ns = int(round((t + wall_offset_s) * 1e9))
            writer.write_message(topic, schemas[topic], msg, log_time=ns, publish_time=ns)
        t0 = rec.com_t[0]
        frames = {'left': 'l_foot', 'right': 'r_foot'}
        put('/footsteps', {'header': _header(t0), 'poses': [
            {'header': {'stamp': _time(t0), 'frame_id': frames[side]},
             'pose': _pose(rec.planned_xy[i, 0], rec.planned_xy[i, 1], 0.0, rec.planned_yaw[i])}
            for i, side in enumerate(rec.planned_sides)]}, t0)
        for plan in rec.plans:
            put('/com_reference', {'header': _header(plan.stamp), 'joint_names': ['com', 'zmp'],
                                   'points': [{'transforms': [
                                       {'translation': {'x': c[0], 'y': c[1], 'z': 1.0},
                                        'rotation': {'w': 1.0}},
                                       {'translation': {'x': z[0], 'y': z[1], 'z': 0.0},
                                        'rotation': {'w': 1.0}}],
                                       'time_from_start': _time(t - plan.stamp)}
                                       for t, c, z in zip(plan.t, plan.com, plan.zmp)]},
                plan.received)
        for k, t in enumerate(rec.com_t):
            put('/clock', {'clock': _time(t)}, t)
            for side in SIDES:
                x, y, z, yaw = rec.foot_pose[side][k]
                put(f'/{side}_foot/pose', {'header': _header(t), 'pose': _pose(x, y, z, yaw)}, t)
                w = rec.wrench[side][k]
                put(f'/{side}_foot/wrench', {'header': _header(t), 'wrench': {
                    'force': dict(zip('xyz', w[:3])), 'torque': dict(zip('xyz', w[3:]))}}, t)
            c = rec.com[k]
            put('/com_state', {'header': _header(t), 'child_frame_id': 'com',
                               'pose': {'pose': _pose(c[0], c[1], c[2], 0.0)},
                               'twist': {'twist': {'linear': dict(zip('xyz', c[3:]))}}}, t)
            x, y, z, yaw = rec.pelvis[k]
            put('/pelvis/pose', {'header': _header(t), 'pose': _pose(x, y, z, yaw)}, t)
        if rec.fall_time is not None:
            # received late (the recorder's clock queue lagging): the bridge's time counts
            put('/fallen', {'data': True}, rec.fall_time + 0.5)
        fall = 'nan' if rec.fall_time is None else f'{rec.fall_time:.3f}'
        put('/diagnostics', {'header': _header(rec.com_t[-1]), 'status': [
            {'name': 'zmp_planner', 'message': 'ok',
             'values': [{'key': 'total_ms_median', 'value': '2.0'},
                        {'key': 'total_ms_p90', 'value': '2.5'},
                        {'key': 'cpu_ms_median', 'value': '0.5'}]},
            {'name': 'atlas_bridge', 'message': 'fallen',
             'values': [{'key': 'fall_time_s', 'value': fall}]}]}, rec.com_t[-1])
        writer.add_metadata('zmp_lqr_demo', {'wall_time_elapsed': repr(rec.wall_time_elapsed),
                                             'push_time': 'none', 'push_duration': '0.0'})
        writer.finish()


def test_summary_from_the_mcap_file_equals_the_summary_of_the_arrays(tmp_path):
    """The recording read back from MCAP gives the same metrics (a fall included)."""
    rec = synthetic_walk(fall_after=2)
    rec.sim_time_elapsed = rec.com_t[-1] - rec.com_t[0]
    # real time factor 1 in the file; the wall time counts from the clock's first advance
    rec.sim_wall_elapsed = rec.sim_time_elapsed - DT
    rec.replan_times_ms = [2.0]
    write_walk_mcap(rec, tmp_path / 'walk.mcap')
    back = read_mcap(tmp_path / 'walk.mcap')
    # the fall time is the bridge's, not the sim time the flag was received at
    assert back.fall_time == pytest.approx(rec.fall_time, abs=1e-9)
    expected, got = wa.summarize(rec), wa.summarize(back)
    _assert_same_summary(got, expected)
    assert got['steps_completed'] == 3 and got['fell'] is True


def _assert_same_summary(got, expected):
    """Two summaries agree (to 1e-6: the file holds ns times since the epoch)."""
    assert set(got) == set(expected)
    for key, value in expected.items():
        if isinstance(value, float):
            assert got[key] == pytest.approx(value, rel=1e-6, abs=1e-9), key
        elif key != 'steps':
            assert got[key] == value, key
    assert len(got['steps']) == len(expected['steps'])


def test_plots_are_written(tmp_path):
    runs = []
    for name, kw in (('nominal', {}), ('poor', {'offset': (0.05, 0.05)}),
                     ('fall', {'fall_after': 1})):
        rec = synthetic_walk(**kw)
        runs.append((name, rec, wa.summarize(rec)))
    rec, summary = runs[0][1], runs[0][2]
    rec.push_time, rec.push_duration = 3.0, 0.1
    plot_walk(rec, summary, tmp_path / 'walk.png')
    plot_foot_tracking(runs[1][1], runs[1][2], tmp_path / 'feet.png')
    plot_experiment(runs, tmp_path / 'experiment.png')
    import imageio.v2 as imageio
    dpi = 110       # walk_analysis figures
    for name, inches in (('walk.png', (13, 6)), ('feet.png', (13, 6)),
                         ('experiment.png', (5.2 * 3, 8.5))):
        image = imageio.imread(tmp_path / name)
        assert image.shape[:2] == (round(inches[1] * dpi), round(inches[0] * dpi)), name
        # drawn on: a blank (all-white) canvas of the right size would fail here
        ink = np.any(image[:, :, :3] < 200, axis=2)
        assert ink.mean() > 0.02, name


def test_push_metrics_are_the_injected_com_error():
    """
    The COM is pushed 5 cm sideways off the plan for 1 s, then is 1 cm off.

    Independent reference: the injected offsets. A metric taken on the wrong
    window (e.g. 'after' = the peak window) or against the wrong reference
    (the measured COM itself, error 0) breaks the equalities.
    """
    rec = synthetic_walk()
    push = 3.0
    rec.push_time, rec.push_duration = push, 0.1
    t = rec.com_t
    rec.com[(t >= push) & (t < push + 1.0), 1] += 0.05
    rec.com[(t >= push + 1.0) & (t < push + 2.0), 1] += 0.01
    s = wa.summarize(rec)
    assert s['push_com_error_before_m'] == pytest.approx(0.0, abs=1e-12)
    assert s['push_com_error_peak_m'] == pytest.approx(0.05)
    assert s['push_com_error_after_m'] == pytest.approx(0.01)
    # the second plan follows the first one's COM: the active reference gives the same
    assert s['push_com_error_active_peak_m'] == pytest.approx(0.05)
    assert s['push_com_error_active_after_m'] == pytest.approx(0.01)


def test_replan_lag_per_touchdown():
    rec = synthetic_walk()
    base = rec.plans[0]
    tds = sensed_touchdowns(rec, base.stamp)
    rec.plans = [base] + [PlanRecord(td.time + 0.01, td.time + 0.014, base.t, base.com,
                                     base.zmp) for td in tds]
    s = wa.summarize(rec)
    assert s['replans'] == 4
    assert s['replan_lag_sim_ms_median'] == pytest.approx(14.0)
    assert s['replan_lag_sim_ms_max'] == pytest.approx(14.0)
    rec.plans = [base]
    assert wa.summarize(rec)['replan_lag_sim_ms_median'] is None


def test_desired_zmp_against_the_sensed_support_polygon():
    # 0-1 s both feet down, 1-2 s right foot only (sensed at y = -0.13, yawed 90 deg)
    rec = WalkRecording()
    t = np.arange(0.0, 2.0, 0.01)
    for side, y in (('left', 0.13), ('right', -0.13)):
        rec.foot_t[side] = rec.wrench_t[side] = t
        rec.foot_pose[side] = np.tile([0.0, y, 0.0, math.pi / 2 if side == 'right' else 0.0],
                                      (len(t), 1))
        w = np.zeros((len(t), 6))
        w[:, 2] = 800.0 if side == 'right' else np.where(t < 1.0, 800.0, 0.0)
        rec.wrench[side] = w
    grid = np.array([0.0, 0.99, 1.0, 2.0])
    on_sensed = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, -0.13], [0.0, -0.13]])
    planned = on_sensed + [0.2, 0.0]          # the foot landed 20 cm behind its plan
    after = PlanRecord(0.0, 0.0, grid, on_sensed, on_sensed)
    before = PlanRecord(0.0, 0.0, grid, planned, planned)
    rec.plans = [after]
    ts, d_after = desired_zmp_outside_support(rec, plans=[after])
    _, d_before = desired_zmp_outside_support(rec, plans=[before])
    assert np.nanmax(d_after) == 0.0
    single = ts >= 1.0
    # the right sole is yawed 90 deg: its length runs along y, its width along x
    assert d_before[single] == pytest.approx(0.2 - SOLE_WIDTH / 2, abs=1e-9)
    # double support: (0.2, 0) is outside the hull of both soles too
    assert np.all(d_before[ts < 0.95] > 0.05)


def test_a_bounce_at_touchdown_is_one_contact():
    t = np.arange(0.0, 1.0, 0.01)
    fz = np.where((t > 0.3) & ~((t > 0.33) & (t < 0.36)), 800.0, 0.0)   # 30 ms bounce
    assert contact_intervals(t, fz) == [(pytest.approx(0.31), math.inf)]
    assert len(contact_intervals(t, fz, min_gap=0.0)) == 2


def _with_truth(rec, foot_offset=(0.003, -0.004), com_offset=0.002, drift=(0.006, 0.008)):
    """Give a synthetic walk a ground truth: the estimate is off by known amounts."""
    t = rec.com_t[::4]                                       # the truth at a lower rate
    for side in SIDES:
        rec.truth[f'{side}_foot_t'] = t
        pose = rec.foot_pose[side][::4].copy()
        pose[:, :2] -= foot_offset
        rec.truth[f'{side}_foot_pose'] = pose
    com = rec.com[::4].copy()
    com[:, 0] += com_offset
    rec.truth['com_t'], rec.truth['com'] = t, com
    pelvis = rec.pelvis[::4].copy()
    pelvis[:, :2] -= np.outer(t / t[-1], drift)               # the estimate drifts linearly
    rec.truth['pelvis_t'], rec.truth['pelvis'] = t, pelvis
    return rec


def test_estimator_errors_against_the_recorded_truth():
    rec = _with_truth(synthetic_walk())
    s = wa.summarize(rec)
    assert s['estimated_foot_error_mean_m'] == pytest.approx(0.005, abs=1e-9)
    assert s['estimated_foot_error_max_m'] == pytest.approx(0.005, abs=1e-9)
    assert s['estimated_com_error_rms_m'] == pytest.approx(0.002, abs=1e-9)
    assert s['estimator_drift_final_m'] == pytest.approx(0.01, abs=1e-9)
    without = wa.summarize(synthetic_walk())
    assert without['estimated_foot_error_mean_m'] is None
    assert without['estimator_drift_final_m'] is None


def test_replan_lag_from_each_contact_change_to_its_plan():
    rec = synthetic_walk()
    changes = []
    for side in SIDES:
        fz = rec.wrench[side][:, 2]
        changes += [t for interval in contact_intervals(rec.wrench_t[side], fz)
                    for t in interval if 1.0 < t < math.inf]
    changes.sort()
    assert len(changes) == 8                                  # 4 lift-offs, 4 touchdowns
    lags = np.linspace(0.004, 0.032, len(changes))            # s
    first = rec.plans[0]
    rec.plans = [first] + [PlanRecord(t, t + lag, first.t, first.com, first.zmp)
                           for t, lag in zip(changes, lags)]
    s = wa.summarize(rec)
    assert s['replan_lag_ms_median'] == pytest.approx(1e3 * np.median(lags))
    assert s['replan_lag_ms_max'] == pytest.approx(32.0)


def test_a_late_or_missing_replan_shows_as_a_long_lag():
    """
    One change replanned 0.3 s late, the last one never: both count, not dropped.

    (The matching before 2026-12-16 took only plans stamped within 50 ms of a change and
    reported the largest lag of such a walk as 32 ms.)
    """
    rec = synthetic_walk()
    changes = sorted(t for side in SIDES
                     for interval in contact_intervals(rec.wrench_t[side],
                                                       rec.wrench[side][:, 2])
                     for t in interval if 1.0 < t < math.inf)
    first = rec.plans[0]
    late = changes[3]
    plans = [PlanRecord(t + 0.01, t + 0.02, first.t, first.com, first.zmp)
             for t in changes[:-1] if t != late]
    plans.append(PlanRecord(late + 0.3, late + 0.304, first.t, first.com, first.zmp))
    rec.plans = [first] + sorted(plans, key=lambda p: p.stamp)
    s = wa.summarize(rec)
    end = max(float(t[-1]) for t in rec.wrench_t.values())
    # the last change got no plan: its lag runs to the end of the recording
    assert s['replan_lag_ms_max'] == pytest.approx(1e3 * (end - changes[-1]))
    lags = wa.lags_to_plans(rec, changes)
    assert lags[3] == pytest.approx(304.0)
    assert [lag for i, lag in enumerate(lags) if i not in (3, 7)] == pytest.approx([20.0] * 6)


def test_real_time_factor_ends_with_the_walk_not_with_the_shutdown():
    """A drained tail after the walk (clock span 2 s longer in wall time) does not count."""
    rec = synthetic_walk()
    rec.sim_time_elapsed, rec.sim_wall_elapsed = 8.0, 10.0     # clock span incl. shutdown
    assert wa.summarize(rec)['real_time_factor'] == pytest.approx(0.8)
    rec.walk_sim_elapsed, rec.walk_wall_elapsed = 7.5, 7.5
    assert wa.summarize(rec)['real_time_factor'] == pytest.approx(1.0)


def test_no_lag_without_replanning():
    rec = synthetic_walk()
    rec.plans = rec.plans[:1]
    s = wa.summarize(rec)
    assert s['replan_lag_ms_median'] is None and s['replan_lag_ms_max'] is None


def _touch(rec, side, t_on, duration, xy):
    """Put ``side`` on the ground at ``xy`` carrying weight over [t_on, t_on + duration)."""
    sel = (rec.wrench_t[side] >= t_on) & (rec.wrench_t[side] < t_on + duration)
    rec.wrench[side][sel, 2] = WEIGHT / 2
    rec.foot_pose[side][sel, :2] = xy
    rec.foot_pose[side][sel, 2] = 0.0


@pytest.mark.parametrize('contact', ['tap', 'bounce'])
def test_a_tap_or_bounce_does_not_use_up_a_planned_step(contact):
    """
    Mid-swing, the right foot touches down 10 cm short for 60 ms and lifts again.

    A tap is alone in the swing; a bounce is followed, 150 ms later (more than
    the 0.1 s bounce merge), by the real landing. With the minimum stance time
    set to zero (the deliberately wrong counter) each uses up a planned step
    and the foot placement error shows it.
    """
    clean = wa.summarize(synthetic_walk())
    rec = synthetic_walk()
    lift, land = 1.0 + 1.0 + 1.2 * 1, 1.0 + 1.0 + 1.2 * 1 + 0.8     # step 1 (right) swing
    t_on = lift + 0.3 if contact == 'tap' else land - 0.21
    _touch(rec, 'right', t_on, 0.06, (0.4, -0.13))
    s = wa.summarize(rec)
    assert s['steps_completed'] == 4
    assert s['foot_placement_error_max_m'] == pytest.approx(0.0, abs=1e-12)
    assert [step['touchdown_time_s'] for step in s['steps']] == [
        step['touchdown_time_s'] for step in clean['steps']]
    tds = sensed_touchdowns(rec, rec.plans[0].stamp, min_stance=0.0)
    wrong = [td for td in tds if td.side == 'right']
    assert len(wrong) == 3 and wrong[0].x == pytest.approx(0.4)   # the tap took step 1


def test_min_stance_drops_short_contacts_only():
    t = np.arange(0.0, 2.0, 0.01)
    fz = np.zeros(len(t))
    fz[(t >= 0.2) & (t < 0.35)] = 800.0     # 0.15 s: below the minimum
    fz[(t >= 0.8) & (t < 1.05)] = 800.0     # 0.25 s: above it
    fz[t >= 1.9] = 800.0                    # open at the end, 0.09 s long so far
    intervals = contact_intervals(t, fz, min_duration=MIN_STANCE_DURATION_S)
    assert intervals == [(pytest.approx(0.8), pytest.approx(1.05))]
    assert len(contact_intervals(t, fz)) == 3


def test_final_errors_name_pelvis_and_com_and_gate_completed():
    rec = synthetic_walk()
    rec.com[-1, :2] = (0.75 + 0.03, 0.04)          # COM 5 cm off the final midpoint
    s = wa.summarize(rec)
    assert s['final_com_error_m'] == pytest.approx(0.05)
    assert s['final_position_error_m'] == pytest.approx(0.01)   # the pelvis, 1 cm ahead
    assert 'pelvis' in s['definitions']['final_position_error_m']
    assert 'centre of mass' in s['definitions']['final_com_error_m']
    assert s['completed'] is True
    rec.com[-1, :2] = (0.75, wa.FINAL_ERROR_LIMIT_M + 0.001)     # just past the limit
    s = wa.summarize(rec)
    assert s['steps_completed'] == s['steps_planned'] and not s['fell']
    assert s['completed'] is False
    rec = synthetic_walk()
    rec.pelvis[-1, 1] = 0.2                         # the pelvis past the limit
    assert wa.summarize(rec)['completed'] is False


def test_foot_placement_limit_is_half_the_sole_width():
    limit = SOLE_WIDTH / 2
    inside = wa.summarize(synthetic_walk(offset=(0.0, limit - 0.001)))
    outside = wa.summarize(synthetic_walk(offset=(0.0, limit + 0.001)))
    assert inside['foot_placement_error_limit_m'] == pytest.approx(limit)
    assert inside['foot_placement_within_limit'] is True
    assert outside['foot_placement_within_limit'] is False
    assert outside['completed'] is True         # reported, not a completion criterion
