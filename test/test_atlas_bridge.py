"""
The atlas_bridge node's ROS side, over real DDS, with a scripted robot in place of PyBullet.

The closed loop with the real simulator runs in test_demo.py; here a fake
backend produces scripted sensing (contact changes, a fall) so that the
clock, the sensing topics, bad-input handling, lockstep and the control law
rebuilt from the messages can be checked exactly and quickly.
"""

import math
import os
import subprocess
import sys
import threading
import time

from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped, Transform, Twist, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool
from trajectory_msgs.msg import (JointTrajectory, JointTrajectoryPoint, MultiDOFJointTrajectory,
                                 MultiDOFJointTrajectoryPoint)

from zmp_lqr_ros.nodes.atlas_bridge import AtlasBridge
from zmp_lqr_ros.nodes.plan_messages import (com_reference_from_msg, GAIN_JOINT_NAMES,
                                             lqr_gains_from_msg)
from zmp_lqr_ros.nodes.sensing_messages import COM_FRAME
from zmp_lqr_ros.nodes.stamps_and_quaternions import ns_to_time, time_to_ns
from zmp_lqr_ros.robot.simulator import FootContact, RobotState
from zmp_lqr_ros.trajectory_interpolation import MessagePlan

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
K1 = np.array([[-3.0, 0.0, -1.5, 0.0], [0.0, -3.0, 0.0, -1.5]])


class FakeBackend:
    """Scripted robot: left foot lifts at ``lift_at`` s; falls at ``fall_at`` s."""

    def __init__(self, lift_at=None, fall_at=None):
        self.dt = 0.001
        self.t = 0.0
        self.joint_names = ['j%d' % i for i in range(16)]
        self.torques = np.zeros(16)
        self.lift_at, self.fall_at = lift_at, fall_at
        self.plans_seen = []
        self.pushes = []
        self.gain_scale = None
        self.control_stopped_at = None

    def sense(self):
        lifted = self.lift_at is not None and self.t >= self.lift_at
        contacts = {
            'left': FootContact(np.array([0.0, 0.0, 0.0 if lifted else 850.0]),
                                np.array([1.0, 2.0, 0.0])),
            'right': FootContact(np.array([0.0, 0.0, 1700.0 if lifted else 850.0]),
                                 np.zeros(3))}
        return RobotState(
            time=self.t, q=np.zeros(16), qd=np.zeros(16),
            pelvis_position=np.array([0.0, 0.0, 0.84]), pelvis_rotation=np.eye(3),
            pelvis_velocity=np.zeros(3), pelvis_angular_velocity=np.zeros(3),
            com_position=np.array([0.01 * self.t, 0.0, 1.1]),
            com_velocity=np.array([0.01, 0.0, 0.0]),
            sole_positions={'left': np.array([0.0, 0.13, 0.0]),
                            'right': np.array([0.0, -0.13, 0.0])},
            sole_rotations={'left': np.eye(3), 'right': np.eye(3)}, contacts=contacts)

    def step(self, t, plan, schedule):
        if plan is not None and (not self.plans_seen or self.plans_seen[-1] is not plan):
            self.plans_seen.append(plan)
        self.t += self.dt

    def push(self, force, duration):
        self.pushes.append((self.t, tuple(force), duration))

    def set_gains(self, scale):
        self.gain_scale = scale

    def fall_reason(self):
        if self.fall_at is not None and self.t >= self.fall_at:
            return 'scripted fall'
        return None

    def stop_control(self):
        self.control_stopped_at = self.t

    def close(self):
        pass


def reference_msgs(stamp_ns, n=11, horizon=2.0, bad=None):
    """Return a consistent (com_reference, lqr_gains) pair: COM x = 0.1 t^2, ZMP fixed."""
    ref = MultiDOFJointTrajectory()
    ref.header.frame_id = 'world'
    ref.header.stamp = ns_to_time(stamp_ns)
    ref.joint_names = ['com', 'zmp']
    gains = JointTrajectory()
    gains.header = ref.header
    gains.joint_names = list(GAIN_JOINT_NAMES)
    for i, tau in enumerate(np.linspace(0.0, horizon, n)):
        offset = Duration(sec=int(tau), nanosec=int(round((tau % 1.0) * 1e9)))
        p = MultiDOFJointTrajectoryPoint()
        com, zmp = Transform(), Transform()
        com.translation.x, com.translation.z = 0.1 * tau * tau, 1.1
        zmp.translation.x = 0.05
        vel, acc, zero = Twist(), Twist(), Twist()
        vel.linear.x = 0.2 * tau
        acc.linear.x = 0.2
        p.transforms, p.velocities, p.accelerations = [com, zmp], [vel, zero], [acc, zero]
        p.time_from_start = offset
        ref.points.append(p)
        g = JointTrajectoryPoint()
        values = np.zeros(len(GAIN_JOINT_NAMES))
        # k2_x = u - K1 xbar (eq. 20) for this COM and zmp_final (0.05, 0)
        values[0] = 0.05 + 0.3 * tau + 0.3 * tau * tau
        values[6:14] = K1.ravel()
        values[30:32] = (0.05, 0.0)
        g.positions = values.tolist()
        g.time_from_start = offset
        gains.points.append(g)
    if bad == 'nan':
        ref.points[3].transforms[0].translation.y = float('nan')
    elif bad == 'names':
        gains.joint_names = ['k2_x'] + gains.joint_names[1:-1] + ['oops']
    elif bad == 'frame':
        ref.header.frame_id = 'map'
    elif bad == 'order':
        ref.points[4].time_from_start = ref.points[2].time_from_start
    return ref, gains


def test_message_plan_control_is_eq20():
    ref, gains = reference_msgs(2_000_000_000)
    plan = MessagePlan(com_reference_from_msg(ref), lqr_gains_from_msg(gains))
    t = 2.7
    x = np.array([0.3, -0.02, 0.1, 0.05])
    k2 = np.array([0.05 + 0.3 * 0.7 + 0.3 * 0.49, 0.0])
    expected = K1 @ (x - np.array([0.05, 0.0, 0.0, 0.0])) + k2
    assert plan.control(t, x) == pytest.approx(expected, abs=1e-12)
    assert plan.com(t)[0] == pytest.approx(0.1 * 0.7 ** 2, abs=1e-12)   # quintic exact
    assert plan.com_acceleration(t)[0] == pytest.approx(0.2, abs=1e-9)
    # feedback off: the nominal control (K1 at the nominal state + k2), whatever x is
    plan.feedback_gain_scale = 0.0
    x_nom = np.array([0.1 * 0.49, 0.0, 0.2 * 0.7, 0.0])
    nominal = K1 @ (x_nom - np.array([0.05, 0.0, 0.0, 0.0])) + k2
    assert plan.control(t, x) == pytest.approx(nominal, abs=1e-12)
    assert plan.t_start == pytest.approx(2.0) and plan.t_final == pytest.approx(4.0)


def test_message_plan_rejects_mismatched_stamps():
    ref, _ = reference_msgs(1_000_000_000)
    _, gains = reference_msgs(2_000_000_000)
    with pytest.raises(ValueError, match='stamps'):
        MessagePlan(com_reference_from_msg(ref), lqr_gains_from_msg(gains))


class Harness:
    """Bridge (fake backend) + a probe node in one private context."""

    def __init__(self, backend, **params):
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        overrides = [rclpy.parameter.Parameter(k, value=v) for k, v in params.items()]
        self.bridge = AtlasBridge(backend=backend, context=self.context,
                                  parameter_overrides=overrides)
        self.probe = rclpy.create_node('probe', context=self.context)
        self.clock, self.wrench, self.com, self.fallen, self.diag = [], [], [], [], []
        p = self.probe
        p.create_subscription(Clock, '/clock', lambda m: self.clock.append(
            time_to_ns(m.clock)), 100)
        p.create_subscription(WrenchStamped, 'left_foot/wrench', self.wrench.append, 100)
        p.create_subscription(Odometry, 'com_state', self.com.append, 100)
        p.create_subscription(Bool, 'fallen', lambda m: self.fallen.append(m.data), LATCHED)
        p.create_subscription(DiagnosticArray, 'diagnostics', self.diag.append, 100)
        self.pub_ref = p.create_publisher(MultiDOFJointTrajectory, 'com_reference', LATCHED)
        self.pub_gains = p.create_publisher(JointTrajectory, 'lqr_gains', LATCHED)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.bridge)
        self.executor.add_node(p)
        self.spin_thread = threading.Thread(target=self._spin, daemon=True)
        self.spin_thread.start()
        self.sim_thread = threading.Thread(target=self.bridge.run, daemon=True)

    def _spin(self):
        try:
            self.executor.spin()
        except Exception:  # noqa: B902 - executor stopping at shutdown
            pass

    def start(self):
        self.sim_thread.start()

    def wait(self, condition, timeout=10.0):
        deadline = time.monotonic() + timeout
        while not condition():
            assert time.monotonic() < deadline, 'timed out'
            time.sleep(0.005)

    def publish_plan(self, stamp_ns, bad=None):
        ref, gains = reference_msgs(stamp_ns, bad=bad)
        self.pub_ref.publish(ref)
        self.pub_gains.publish(gains)

    def close(self):
        self.bridge.stop()
        if self.sim_thread.is_alive():
            self.sim_thread.join(timeout=5.0)
        self.executor.shutdown(timeout_sec=1.0)
        self.bridge.destroy_node()
        self.probe.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def harness_factory():
    made = []

    def make(backend, **params):
        h = Harness(backend, **params)
        made.append(h)
        return h
    yield make
    for h in made:
        h.close()


def test_publishes_clock_and_sensing_on_sim_time(harness_factory):
    h = harness_factory(FakeBackend(), real_time_factor=1.0, publish_rate=250.0)
    h.start()
    h.wait(lambda: len(h.clock) > 50 and len(h.wrench) > 20 and len(h.com) > 20)
    clock = np.array(h.clock)
    assert np.all(np.diff(clock) > 0)
    assert set(np.diff(clock)) == {4_000_000}        # 250 Hz in sim time, 1 kHz physics
    stamps = [time_to_ns(m.header.stamp) for m in h.wrench]
    assert set(stamps) <= set(h.clock)              # sensing stamped with the sim time
    w = h.wrench[0]
    assert w.header.frame_id == 'world'
    assert (w.wrench.force.z, w.wrench.torque.x, w.wrench.torque.y) == (850.0, 1.0, 2.0)
    odom = h.com[-1]
    t = time_to_ns(odom.header.stamp) * 1e-9
    assert odom.pose.pose.position.x == pytest.approx(0.01 * t, abs=1e-9)
    # real-time factor 1: sim time advances, but not faster than the wall clock (a loaded
    # machine may make it slower: no lower bound)
    sim0, wall0 = h.clock[-1], time.monotonic()
    time.sleep(0.5)
    rate = (h.clock[-1] - sim0) * 1e-9 / (time.monotonic() - wall0)
    assert 0.0 < rate < 1.5
    assert h.fallen and h.fallen[-1] is False


def test_bad_messages_are_logged_and_ignored(harness_factory):
    backend = FakeBackend()
    h = harness_factory(backend, real_time_factor=2.0)
    h.start()
    h.wait(lambda: len(h.clock) > 10)
    h.publish_plan(100_000_000)
    h.wait(lambda: len(backend.plans_seen) == 1)
    good = backend.plans_seen[0]
    for i, bad in enumerate(('nan', 'names', 'frame', 'order')):
        errors_before = int(h.bridge.diagnostics.values()['errors'])
        h.publish_plan(200_000_000 + i * 10_000_000, bad=bad)
        h.wait(lambda: int(h.bridge.diagnostics.values()['errors']) > errors_before)
    time.sleep(0.1)
    assert backend.plans_seen == [good]          # last valid plan kept
    assert h.bridge.active_plan is good
    errors = [s for m in h.diag for s in m.status if s.level == DiagnosticStatus.ERROR]
    assert errors and any('NaN' in s.message for s in errors)
    assert any('joint_names' in s.message for s in errors)
    assert any('frame' in s.message for s in errors)
    # the next valid input is accepted
    h.publish_plan(500_000_000)
    h.wait(lambda: len(backend.plans_seen) == 2)
    assert backend.plans_seen[1].stamp_ns == 500_000_000


def test_footsteps_in_single_support_are_rejected_like_the_planner_does(harness_factory):
    from zmp_lqr_ros.footstep_generator import generate_plan
    from zmp_lqr_ros.nodes.footstep_publisher import plan_to_path
    path = plan_to_path(generate_plan(1.0, 0.0), 2_000_000_000)
    before = harness_factory(FakeBackend(lift_at=0.1), real_time_factor=2.0)
    before.start()
    before.wait(lambda: before.bridge._contacts['left'].in_contact is False)
    before.bridge.plan_inputs.on_footsteps(path)       # no plan yet (standing up, start-up): taken
    assert before.bridge.inbox.steps is not None
    standing = harness_factory(FakeBackend(), real_time_factor=2.0, wait_for_plan=True)
    standing.publish_plan(0)
    standing.start()
    standing.wait(lambda: standing.bridge.active_plan is not None)
    standing.bridge.plan_inputs.on_footsteps(path)     # walking, both feet down: taken
    assert standing.bridge.inbox.steps is not None
    lifted = harness_factory(FakeBackend(lift_at=0.1), real_time_factor=2.0,
                             wait_for_plan=True)
    lifted.publish_plan(0)
    lifted.start()
    lifted.wait(lambda: lifted.bridge._contacts['left'].in_contact is False)
    lifted.bridge.plan_inputs.on_footsteps(path)       # walking, left foot in the air: rejected
    assert lifted.bridge.inbox.steps is None
    values = lifted.bridge.diagnostics.values()
    assert values['errors'] == '1' and 'left foot is off the ground' in values['last_error']


def test_lockstep_holds_sim_time_until_the_replan(harness_factory):
    backend = FakeBackend(lift_at=0.4)
    # wait_for_plan: the sim must not reach the lift-off before the first plan is matched
    h = harness_factory(backend, real_time_factor=0.0, wait_for_replan=True,
                        replan_wait_timeout=5.0, wait_for_plan=True)
    h.publish_plan(0)
    h.start()
    h.wait(lambda: len(backend.plans_seen) == 1)
    # the contact change is committed after the debounce; then sim time stops
    h.wait(lambda: h.bridge.lockstep.waiting)
    held = h.bridge.sim_ns
    time.sleep(0.5)
    assert h.bridge.sim_ns == held
    assert 0.4e9 <= held <= 0.43e9
    h.publish_plan(held)                        # the planner's replan, stamped "now"
    h.wait(lambda: h.bridge.sim_ns > held + 50_000_000)
    values = h.bridge.diagnostics.values()
    assert values['lockstep_waits'] == '1' and values['lockstep_timeouts'] == '0'
    assert float(values['replan_lag_sim_ms_median']) == pytest.approx(0.0)
    assert float(values['lockstep_wait_wall_ms_median']) >= 400.0


def test_wait_for_plan_holds_sim_time_at_its_start(harness_factory):
    h = harness_factory(FakeBackend(), real_time_factor=0.0, wait_for_plan=True)
    h.start()
    h.wait(lambda: len(h.clock) >= 2)
    time.sleep(0.3)
    # the held clock is republished, one physics step in (0 reads as "no clock" to
    # use_sim_time nodes), and nothing is simulated until a plan arrives
    assert set(h.clock) == {1_000_000}
    assert h.bridge.sim_ns == 1_000_000
    h.publish_plan(0)
    h.wait(lambda: h.bridge.sim_ns > 100_000_000)


def test_an_older_plan_arriving_late_is_ignored(harness_factory):
    backend = FakeBackend()
    h = harness_factory(backend, real_time_factor=2.0, wait_for_plan=True)
    h.publish_plan(200_000_000)
    h.start()
    h.wait(lambda: len(backend.plans_seen) == 1)
    h.publish_plan(100_000_000)                  # e.g. re-delivered history
    h.wait(lambda: h.bridge.diagnostics.values()['stale_plans_ignored'] == '1')
    time.sleep(0.05)
    assert [p.stamp_ns for p in backend.plans_seen] == [200_000_000]
    h.publish_plan(300_000_000)                  # a newer one is taken
    h.wait(lambda: len(backend.plans_seen) == 2)
    assert backend.plans_seen[-1].stamp_ns == 300_000_000


def test_without_lockstep_the_lag_is_measured(harness_factory):
    backend = FakeBackend(lift_at=0.2)
    h = harness_factory(backend, real_time_factor=1.0, wait_for_replan=False,
                        wait_for_plan=True)
    h.publish_plan(0)
    h.start()
    h.wait(lambda: h.bridge.diagnostics.values()['contact_changes'] == '1')
    changed_at = h.bridge.sim_ns
    time.sleep(0.1)
    h.publish_plan(changed_at)
    h.wait(lambda: h.bridge.diagnostics.values()['replan_lag_sim_ms_median'] != 'nan')
    lag = float(h.bridge.diagnostics.values()['replan_lag_sim_ms_median'])
    assert 50.0 < lag < 1000.0


def test_fall_is_reported(harness_factory):
    backend = FakeBackend(fall_at=0.3)
    h = harness_factory(backend, real_time_factor=2.0)
    h.start()
    h.wait(lambda: True in h.fallen)
    h.wait(lambda: any(s.level == DiagnosticStatus.ERROR and 'fell' in s.message
                       for m in h.diag for s in m.status))
    assert h.bridge.diagnostics.values()['fall_reason'] == 'scripted fall'
    assert float(h.bridge.diagnostics.values()['fall_time_s']) == pytest.approx(0.3, abs=0.01)
    # the controller stops at the fall (the backend then only damps the joints)
    assert backend.control_stopped_at == pytest.approx(0.3, abs=0.01)


def test_invalid_parameter_is_rejected(harness_factory):
    h = harness_factory(FakeBackend())
    result = h.bridge.set_parameters([rclpy.parameter.Parameter('publish_rate', value=0.0)])
    assert not result[0].successful
    result = h.bridge.set_parameters([rclpy.parameter.Parameter(
        'contact_force_hysteresis', value=80.0)])
    assert not result[0].successful               # hysteresis must stay below the threshold
    result = h.bridge.set_parameters([rclpy.parameter.Parameter(
        'foot_tracking_gain_scale', value=0.1)])
    assert result[0].successful and h.bridge.backend.gain_scale == 0.1


def test_config_file_declares_every_parameter_with_its_type():
    import yaml
    from zmp_lqr_ros.bridge_parameters import PARAMETERS
    from zmp_lqr_ros.resources import config_path
    params = yaml.safe_load(config_path('atlas_bridge.yaml').read_text())
    params = params['atlas_bridge']['ros__parameters']
    assert set(params) == set(PARAMETERS)
    for name, value in params.items():
        assert type(value) is type(PARAMETERS[name][0]), name
        assert value == PARAMETERS[name][0], name     # node defaults = shipped config


@pytest.mark.sim
def test_pybullet_backend_stands_until_a_future_stamped_plan_starts():
    from zmp_lqr_ros.robot.sim_backend import PyBulletBackend
    ref, gains = reference_msgs(1_000_000_000)      # starts at 1 s; k2_x = 0.05 at its start
    plan = MessagePlan(com_reference_from_msg(ref), lqr_gains_from_msg(gains))
    # the robot stands over the plan's first ZMP (0.05, 0)
    backend = PyBulletBackend(initial_pose=(0.05, 0.0, 0.0))
    try:
        schedule = backend._stand_schedule
        before = backend._sample(0.5, plan)
        assert np.all(before.k2 == 0.0) and np.all(before.com_velocity == 0.0)
        assert before.com == pytest.approx(plan.zmp(plan.t_start))
        assert before.zmp_final == pytest.approx(plan.zmp(plan.t_start))
        started = backend._sample(1.2, plan)
        assert started.k2 == pytest.approx(plan.k2(1.2))
        assert started.k2[0] == pytest.approx(0.05 + 0.3 * 0.2 + 0.3 * 0.04)
        com0 = backend.sense().com_position.copy()
        t = 0.0
        while t < 0.9:                              # the plan is known but not started
            backend.step(t, plan, schedule)
            t += backend.dt
        state = backend.sense()
        # the first k2 alone would push the COM about 6 cm forward in this time
        assert np.hypot(*(state.com_position[:2] - com0[:2])) < 0.01
        assert np.hypot(*state.com_velocity[:2]) < 0.03
        assert backend.fall_reason() is None
    finally:
        backend.close()


@pytest.mark.sim
def test_a_controller_that_raises_gets_joint_damping_and_is_counted():
    """
    A tick whose controller raises (the leg IK of a fallen robot) does not stop the bridge.

    The backend applies -FALLBACK_JOINT_DAMPING * qd for that tick (checked against the
    torques it sent), counts the error and keeps its text for the diagnostics; a backend
    that let the exception through fails at the first step.
    """
    from zmp_lqr_ros.robot import sim_backend
    backend = sim_backend.PyBulletBackend()
    try:
        def no_leg_solution(state, sample, schedule):
            raise ValueError('ankle too close to the hip axis: no leg solution')
        backend.controller.update = no_leg_solution
        t = 0.0
        for _ in range(2 * backend.control_every):
            backend.step(t, None, None)
            t += backend.dt
        qd = np.asarray(backend.sense().qd, float)      # the state of the last control tick
        assert backend.controller_errors == 2
        assert backend.last_controller_error.startswith('ValueError: ankle too close')
        assert backend.controller_stats()['controller_errors'] == 2
        expected = backend.sim.set_torques(-sim_backend.FALLBACK_JOINT_DAMPING * qd)
        assert np.allclose(backend.torques, expected)
    finally:
        backend.close()


@pytest.mark.sim
def test_after_stop_control_the_controller_never_runs_and_the_joints_are_damped():
    """A fallen robot: no more controller calls, -FALLBACK_JOINT_DAMPING * qd every tick."""
    from zmp_lqr_ros.robot import sim_backend
    backend = sim_backend.PyBulletBackend()
    try:
        calls = []
        update = backend.controller.update
        backend.controller.update = lambda *args: calls.append(1) or update(*args)
        t = 0.0
        backend.step(t, None, None)                 # a control tick: the controller runs
        assert calls == [1]
        backend.stop_control()
        for _ in range(3 * backend.control_every):
            t += backend.dt
            backend.step(t, None, None)
        assert calls == [1]
        assert backend.controller_errors == 0
        qd = np.asarray(backend.sense().qd, float)      # the state of the last control tick
        expected = backend.sim.set_torques(-sim_backend.FALLBACK_JOINT_DAMPING * qd)
        assert np.allclose(backend.torques, expected)
        assert np.any(expected != 0.0)
    finally:
        backend.close()


@pytest.mark.sim
def test_real_backend_publishes_noisy_sensing_the_estimate_and_the_ground_truth(
        harness_factory):
    """Standing PyBullet robot: imu/data, joint_states, estimate vs ground_truth topics."""
    from zmp_lqr_ros.robot.sim_backend import PyBulletBackend
    h = harness_factory(PyBulletBackend(), publish_rate=250.0, ground_truth_rate=50.0)
    got = {name: [] for name in ('imu', 'joints', 'truth_pelvis', 'truth_com', 'truth_left',
                                 'left')}
    p = h.probe
    p.create_subscription(Imu, 'imu/data', got['imu'].append, 100)
    p.create_subscription(JointState, 'joint_states', got['joints'].append, 100)
    p.create_subscription(Odometry, 'ground_truth/pelvis', got['truth_pelvis'].append, 100)
    p.create_subscription(Odometry, 'ground_truth/com', got['truth_com'].append, 100)
    p.create_subscription(PoseStamped, 'ground_truth/left_foot/pose', got['truth_left'].append,
                          100)
    p.create_subscription(PoseStamped, 'left_foot/pose', got['left'].append, 100)
    h.start()
    h.wait(lambda: len(got['truth_com']) > 10 and len(got['joints']) > 5, timeout=60.0)
    imu = got['imu'][-1]
    assert imu.header.frame_id == 'pelvis'
    # standing: the specific force is -g (the median: contact impulses make single samples
    # of the differentiated velocity spike)
    accel_z = np.median([m.linear_acceleration.z for m in got['imu']])
    assert accel_z == pytest.approx(9.81, abs=0.3)
    assert imu.orientation.w == pytest.approx(1.0, abs=1e-3)
    for cov in (imu.orientation_covariance, imu.angular_velocity_covariance,
                imu.linear_acceleration_covariance):
        assert cov[0] > 0.0 and cov[4] > 0.0 and cov[8] > 0.0 and cov[1] == 0.0
    truth = got['truth_pelvis'][-1]
    assert truth.header.frame_id == 'world' and truth.child_frame_id == 'pelvis'
    assert truth.pose.pose.position.z == pytest.approx(0.84, abs=0.02)
    assert h.com[-1].child_frame_id == COM_FRAME == got['truth_com'][-1].child_frame_id
    # the estimate is close to the truth but not equal (noisy sensors)
    stamps = {time_to_ns(m.header.stamp): m for m in got['left']}
    pairs = [(stamps[time_to_ns(m.header.stamp)], m) for m in got['truth_left']
             if time_to_ns(m.header.stamp) in stamps]
    assert pairs
    errors = [math.hypot(e.pose.position.x - t.pose.position.x,
                         e.pose.position.y - t.pose.position.y) for e, t in pairs]
    assert 0.0 < max(errors) < 0.01
    joints = got['joints'][-1]
    assert len(set(joints.position)) > 1 and np.all(np.isfinite(joints.velocity))


@pytest.mark.parametrize('parameter', ['physics_rate:=-3', 'sensing:=perfect',
                                       'gyro_noise:=-0.1'])
def test_invalid_parameter_stops_the_console_script_with_the_reason(parameter):
    script = os.path.join(os.path.dirname(sys.executable), 'atlas_bridge')
    out = subprocess.run([script, '--ros-args', '-p', parameter],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 1
    assert 'cannot start' in out.stderr + out.stdout
    assert parameter.split(':=')[0] in out.stderr + out.stdout
    assert 'Traceback' not in out.stderr + out.stdout
