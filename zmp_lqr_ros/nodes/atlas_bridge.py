"""
ROS 2 node ``atlas_bridge``: the PyBullet Atlas simulation closing the planner's loop.

The node owns simulated time: a loop steps the physics at ``physics_rate``
(1 kHz) and every ``1 / publish_rate`` s publishes ``/clock`` and the sensing
(``joint_states``, ``imu/data``, ``left_foot/pose``, ``right_foot/pose``,
``left_foot/wrench``, ``right_foot/wrench``, ``com_state``, ``pelvis/pose``),
``fallen`` on change and ``diagnostics`` at ``diagnostics_rate``.
``real_time_factor`` limits the speed (0 = as fast as possible).

Sensing (``sensing``, default ``estimated``): joint_states, imu/data and the
wrenches are the sensor models' noisy readings (robot.sensors, parameters in
:mod:`zmp_lqr_ros.bridge_parameters`), and the foot poses, com_state and
pelvis/pose are the state estimator's (estimation.state_estimator), which the
walking controller uses too. ``sensing:=ideal`` gives exact readings and the
simulator's state. The simulator's truth goes to ``ground_truth/pelvis``
(Odometry, twist in the pelvis frame), ``ground_truth/left_foot/pose``,
``ground_truth/right_foot/pose`` and ``ground_truth/com`` (Odometry) at
``ground_truth_rate``, for analysis only: nothing that plans or controls
subscribes to them.

Odometry as ROS defines it: pose in header.frame_id (the world), twist in
child_frame_id. ``com_state`` and ``ground_truth/com`` use the child frame
``com`` (COM_FRAME): at the COM, axes parallel to the world's, so their
twist is the COM velocity in world axes.

It subscribes to ``com_reference``, ``lqr_gains`` and ``footsteps`` and uses
only what they carry: the reference between points is rebuilt with
:mod:`zmp_lqr_ros.trajectory_interpolation` (quintic Hermite for COM/ZMP,
linear for the gains), the contact schedule with
:func:`zmp_lqr_ros.footsteps.build_zmp_reference` and the same timing
parameters as the planner. The walking controller applies

    u = K1 (x_nom - [zmp_final; 0]) + k2(t) + feedback_gain_scale * K1 (x - x_nom)

which is eq. 20, u = K1 (x - [zmp_final; 0]) + k2(t), for the default scale 1
and the open-loop replay of the nominal COM acceleration for scale 0.

Plan switches (:mod:`zmp_lqr_ros.bridge_plans`): a new plan (com_reference
+ lqr_gains of one stamp) replaces the active one at the next physics step;
the diagnostics report |delta u| at each switch (``plan_switch_du_median`` /
``_max``, m/s^2).  Lockstep (``wait_for_replan``, default false:
free-running; :mod:`zmp_lqr_ros.bridge_timing`): on a contact change in the
published wrenches (same threshold and hysteresis as the planner) the bridge
holds simulated time until the replan arrives, at most
``replan_wait_timeout`` wall seconds.

Wrench convention: force and torque in world axes, torque about the sole
centre published on ``<side>_foot/pose`` (so the centre of pressure of one
foot is (px - tau_y / fz, py + tau_x / fz)); header.frame_id = world frame.

Bad messages (NaN, wrong names, frames or shapes, mismatched grids) are
logged, reported as an ERROR diagnostic and ignored; the last valid plan and
schedule stay in force.

The parts: the parameter table and its checks in
:mod:`zmp_lqr_ros.bridge_parameters`, the incoming plans and schedules in
:mod:`zmp_lqr_ros.bridge_plans`, the loop's timing decisions in
:mod:`zmp_lqr_ros.bridge_timing`, the replan statistics of the diagnostics in
:mod:`zmp_lqr_ros.bridge_statistics`, the sensing topics in
:mod:`zmp_lqr_ros.nodes.bridge_sensing`, the process (threads, signals,
shutdown) in :mod:`zmp_lqr_ros.nodes.bridge_process`; this module is the
node: parameters, plan subscriptions, the simulation loop, diagnostics.
"""

import sys
import threading
import time

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rcl_interfaces.msg import SetParametersResult
from std_msgs.msg import Bool, String

from zmp_lqr_ros import resources
from zmp_lqr_ros.bridge_parameters import (backend_arguments, CONTACT_PARAMETERS, is_integer,
                                           LOOP_PARAMETERS, parameter_error, PARAMETERS,
                                           step_timing)
from zmp_lqr_ros.bridge_plans import footstep_schedule, PlanInbox
from zmp_lqr_ros.bridge_statistics import ReplanStatistics
from zmp_lqr_ros.bridge_timing import Lockstep, Push, RealTimePace
from zmp_lqr_ros.contact_detection import ContactDetector
from zmp_lqr_ros.contact_schedule import SIDES
from zmp_lqr_ros.nodes.bridge_diagnostics import BridgeDiagnostics
from zmp_lqr_ros.nodes.bridge_plan_inputs import PlanSubscriptions
from zmp_lqr_ros.nodes.bridge_process import run_bridge
from zmp_lqr_ros.nodes.bridge_sensing import SensingPublisher
from zmp_lqr_ros.nodes.parameter_descriptors import parameter_descriptor
from zmp_lqr_ros.robot.pybullet_check import require_pybullet
from zmp_lqr_ros.robot.sim_backend import PyBulletBackend

NS = 1_000_000_000


class AtlasBridge(Node):
    """
    The bridge node: parameters, topics, the simulation loop.

    ``backend`` (for tests) replaces the PyBullet robot; it must provide
    ``dt``, ``joint_names``, ``torques``, ``sense()`` (a simulator RobotState),
    ``step(t, plan, schedule)``, ``push(force_xyz, duration)``,
    ``set_gains(foot_tracking_gain_scale)``, ``fall_reason()`` and ``close()``
    (see :class:`zmp_lqr_ros.robot.sim_backend.PyBulletBackend`); optionally
    ``readings`` (robot.sensors.SensorReadings, for imu/data and the measured
    efforts) and ``ground_truth()`` (for the ground_truth topics).
    """

    def __init__(self, backend=None, **node_kwargs):
        """Declare parameters, create the simulation, publishers and subscriptions."""
        super().__init__('atlas_bridge', **node_kwargs)
        for name, (default, text, lo, hi, read_only) in PARAMETERS.items():
            self.declare_parameter(name, default, parameter_descriptor(
                text, lo, hi, integer=is_integer(default), read_only=read_only))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # the parameters the loop reads every physics step, refreshed once set (get_parameter
        # costs more than the rest of the loop's step)
        self._loop_params = {name: self.get_parameter(name).value for name in LOOP_PARAMETERS}
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self.inbox = PlanInbox()
        self.active_plan = None
        self._stop = threading.Event()
        self._schedule = None
        self.schedule_t0 = None
        self.fallen = False
        self.fall_time = None
        self.fall_reason = ''
        self.replan_statistics = ReplanStatistics()
        self.lockstep = Lockstep(self.replan_statistics)
        self.push = Push()
        self.backend = backend if backend is not None else self._make_backend()
        self.dt = float(self.backend.dt)
        self._step_ns = int(round(self.dt * NS))
        self.sim_ns = 0
        self._contacts = {side: self._detector() for side in SIDES}
        self.backend.set_gains(self._p('foot_tracking_gain_scale'))

        # deep enough that a subscriber lagging under load (the recorder) catches up
        sensing = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._sensing = SensingPublisher(self, self.backend, self._p, sensing, self._contacts)
        self.pub_fallen = self.create_publisher(Bool, 'fallen', latched)
        self.diagnostics = BridgeDiagnostics(self)
        self.plan_inputs = PlanSubscriptions(self, self.inbox, latched, self._p,
                                             self.diagnostics.reject, lambda: self.sim_ns,
                                             self._contacts)
        self.pub_fallen.publish(Bool(data=False))
        # the URDF the simulator loads, latched, for RViz's RobotModel and robot_state_publisher
        self.pub_description = self.create_publisher(String, 'robot_description', latched)
        self.pub_description.publish(String(data=resources.urdf_path().read_text()))
        self.get_logger().info(
            f'atlas_bridge: controller {self._p("controller")} at '
            f'{self._p("control_rate")} Hz, physics {1.0 / self.dt:.0f} Hz, publish '
            f'{self._p("publish_rate"):.0f} Hz, real-time factor limit '
            f'{self._p("real_time_factor")} (0 = unlimited), lockstep '
            f'{self._p("wait_for_replan")}, sensing {self._p("sensing")}')

    # -- parameters
    def _p(self, name: str):
        return self.get_parameter(name).value

    def _detector(self) -> ContactDetector:
        return ContactDetector(self._p('contact_force_threshold'),
                               self._p('contact_force_hysteresis'), self._p('contact_debounce'))

    def _make_backend(self):
        require_pybullet()      # PyBulletMissing says what to install instead of a traceback
        return PyBulletBackend(**backend_arguments(self._p))

    def _on_set_parameters(self, params) -> SetParametersResult:
        for p in params:
            error = parameter_error(p.name, p.value)
            if error is not None:
                return SetParametersResult(successful=False, reason=error)
        for p in params:
            if p.name == 'foot_tracking_gain_scale' and hasattr(self, 'backend'):
                self.backend.set_gains(float(p.value))
            elif p.name == 'feedback_gain_scale' and hasattr(self, 'backend'):
                if hasattr(self.backend, 'set_feedback_gain_scale'):
                    self.backend.set_feedback_gain_scale(float(p.value))
        names = {p.name: p.value for p in params}
        if hasattr(self, '_contacts') and any(k in names for k in CONTACT_PARAMETERS):
            values = [names.get(k, self._p(k)) for k in CONTACT_PARAMETERS]
            try:
                for detector in self._contacts.values():
                    detector.configure(*values)
            except ValueError as err:
                return SetParametersResult(successful=False, reason=str(err))
        return SetParametersResult(successful=True)

    def _after_set_parameters(self, params) -> None:
        """Refresh the loop's cache once new values are set (post-set callback)."""
        self._loop_params.update({p.name: p.value for p in params if p.name in LOOP_PARAMETERS})

    # -- the loop (main thread)
    def _adopt_messages(self, sensing) -> None:
        """Take over a new plan / footstep list (sim thread)."""
        plan = self.inbox.take_plan()
        if plan is not None:
            previous = self.active_plan
            if previous is not None and sensing is not None:
                # |u_new - u_old| (eq. 20 at the measured COM state) at the switch
                x = np.concatenate([sensing.com_position[:2], sensing.com_velocity[:2]])
                self.replan_statistics.plan_switched(previous, plan, self.sim_ns * 1e-9, x)
            self.active_plan = plan
            self.replan_statistics.plan_applied(plan.stamp_ns, self.sim_ns)
        due = self.inbox.take_steps(self.active_plan) if self.active_plan else None
        if due is None:
            return
        steps, t0_ns = due
        try:
            ref = footstep_schedule(steps, t0_ns, sensing, step_timing(self._p))
        except ValueError as err:
            self.diagnostics.reject('footsteps (schedule)', err)
            return
        self._schedule = ref.schedule
        self.schedule_t0 = t0_ns * 1e-9
        self.get_logger().info(f'new footstep plan: {len(steps.sides)} steps from t0 = '
                               f'{t0_ns * 1e-9:.3f} s, ends {ref.schedule.t_final:.3f} s')

    def run(self) -> None:
        """Step the simulation until shutdown."""
        publish_every = max(1, int(round(1.0 / (self._p('publish_rate') * self.dt))))
        diag_every = max(1, int(round(1.0 / (self._p('diagnostics_rate') * self.dt))))
        # one physics step before the first /clock: use_sim_time nodes read a clock of 0
        # as "no clock yet", and a clock held at 0 (wait_for_plan) would never start them
        self.backend.step(self.sim_ns * 1e-9, self.active_plan, self._schedule)
        self.sim_ns += self._step_ns
        sensing = self.backend.sense()
        self._publish(sensing)
        self._hold_at_start(sensing)
        pace = RealTimePace(self.sim_ns)
        self.diagnostics.loop_started(self.sim_ns)
        tick = 0
        context = self.context      # context.ok() is rclpy.ok(context=...) less a call
        lockstep = self.lockstep
        while context.ok() and not self._stop.is_set():
            if lockstep.waiting and not lockstep.done(self.inbox.answered(lockstep.contact_ns),
                                                      self._p('replan_wait_timeout')):
                time.sleep(0.0002)
                continue
            self._adopt_messages(sensing)
            self._apply_push()
            self.backend.step(self.sim_ns * 1e-9, self.active_plan, self._schedule)
            self.sim_ns += self._step_ns
            tick += 1
            self.diagnostics.report_controller_errors()
            if tick % publish_every == 0:
                sensing = self.backend.sense()
                self._check_fall()
                changed = self._publish(sensing)
                if changed:
                    self._on_contact_change()
            if tick % diag_every == 0:
                self.diagnostics.measure_loop()
                self.diagnostics.publish()
            sleep = pace.sleep_s(self.sim_ns, self._loop_params['real_time_factor'], tick)
            if sleep:
                time.sleep(sleep)
        if rclpy.ok(context=self.context):
            # the final counts (plans received, lags, loop CPU) up to the stop, which the
            # periodic status (every 1 / diagnostics_rate) may predate by up to its period
            self.diagnostics.measure_loop()
            self.diagnostics.publish()

    def _hold_at_start(self, sensing) -> None:
        """
        Hold sim time at its start until the consumers are there (``wait_for_plan``).

        Until ``wait_for_subscribers`` nodes subscribe to com_state and the
        first plan has arrived, /clock and the sensing are republished every
        50 ms wall at the same time stamp, so a planner and a footstep
        publisher that start together with the bridge plan from the standing
        robot, however long their start-up and discovery take.
        """
        if not self._p('wait_for_plan') and self._p('wait_for_subscribers') <= 0:
            return
        announced = False
        context = self.context      # context.ok() is rclpy.ok(context=...) less a call
        while context.ok() and not self._stop.is_set():
            subscribers = self.count_subscribers(self._sensing.pub_com.topic_name)
            ready = subscribers >= self._p('wait_for_subscribers')
            if ready and self._p('wait_for_plan'):
                self._adopt_messages(sensing)
                ready = self.active_plan is not None
            if ready:
                return
            if not announced:
                self.get_logger().info('holding sim time until the planner is up '
                                       f'(wait_for_plan, {subscribers} subscribers)')
                announced = True
            time.sleep(0.05)
            self._publish(sensing)

    def stop(self) -> None:
        """Make :meth:`run` return (from another thread)."""
        self._stop.set()

    def _on_contact_change(self) -> None:
        plan = self.active_plan
        walking = plan is not None and self.sim_ns * 1e-9 <= plan.t_final
        self.replan_statistics.contact_changed(self.sim_ns, walking)
        if walking and self._p('wait_for_replan') and not self.fallen:
            self.lockstep.start(self.sim_ns)

    def _apply_push(self) -> None:
        """Start the configured push once, ``push_time`` s after the plan start."""
        params = self._loop_params
        force, duration = params['push_force'], params['push_duration']
        if self.push.due(self.sim_ns * 1e-9, self.schedule_t0, params['push_time'], force,
                         duration):
            self.backend.push((0.0, force, 0.0), duration)
            self.get_logger().info(f'push {force:.0f} N along y for '
                                   f'{duration:.3f} s at {self.push.start:.3f} s')

    def _check_fall(self) -> None:
        if self.fallen:
            return
        reason = self.backend.fall_reason()
        if reason:
            self.fallen = True
            self.fall_time = self.sim_ns * 1e-9
            self.backend.stop_control()
            self.fall_reason = reason
            self.lockstep.cancel()
            self.pub_fallen.publish(Bool(data=True))
            self.get_logger().error(f'robot fell at t = {self.fall_time:.3f} s: {reason}')
            self.diagnostics.publish()

    # -- publishing
    def _publish(self, s) -> bool:
        """Publish clock and sensing (bridge_sensing); return True on a contact change."""
        return self._sensing.publish(self.sim_ns, s)


def main(args=None) -> int:
    """Run the bridge (:func:`zmp_lqr_ros.nodes.bridge_process.run_bridge`)."""
    return run_bridge(AtlasBridge, args)


if __name__ == '__main__':
    sys.exit(main())
