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

Plan switches: a new plan (com_reference + lqr_gains of one stamp) replaces
the active one at the next physics step, and is sampled at the current
simulated time on its own absolute time axis. The command is eq. 20,
u = K1 (x - [zmp_final; 0]) + k2(t): at the default feedback scale it depends
on the plan only through the time-indexed value function (k2, and K1), not on
the state the plan was computed from, so a plan computed from a slightly
older state needs no re-anchoring; u changes at a switch only by the change
of k2 that the moved footholds call for. The diagnostics report |delta u| at
each switch (``plan_switch_du_median`` / ``_max``, m/s^2).

Lockstep (``wait_for_replan``, default false: free-running): on a contact change in the
published wrenches (same threshold and hysteresis as the planner) the bridge
publishes the sensing and then holds simulated time until the planner's
replan (a plan stamped at or after the change) arrives, at most
``replan_wait_timeout`` wall seconds; the planner's latency in simulated time
is then zero and runs are repeatable. Without lockstep the sim keeps stepping
and the measured lag (sim time between the contact change and the new plan
taking effect) is reported in diagnostics.

Wrench convention: force and torque in world axes, torque about the sole
centre published on ``<side>_foot/pose`` (so the centre of pressure of one
foot is (px - tau_y / fz, py + tau_x / fz)); header.frame_id = world frame.

Bad messages (NaN, wrong names, frames or shapes, mismatched grids) are
logged, reported as an ERROR diagnostic and ignored; the last valid plan and
schedule stay in force.

The parts: the parameter table and its checks in
:mod:`zmp_lqr_ros.bridge_parameters`, the replan statistics of the
diagnostics in :mod:`zmp_lqr_ros.bridge_statistics`, the sensing topics in
:mod:`zmp_lqr_ros.nodes.bridge_sensing`; this module is the node and main().
"""

import math
import signal
import sys
import threading
import time
from typing import Dict, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Path
import numpy as np
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from std_msgs.msg import Bool, String
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from zmp_lqr_ros import resources
from zmp_lqr_ros.bridge_parameters import (CONTACT_PARAMETERS, is_integer, LOOP_PARAMETERS,
                                           parameter_error, PARAMETERS, sensor_parameters,
                                           step_timing)
from zmp_lqr_ros.bridge_statistics import cpu_per_sim_second, ReplanStatistics
from zmp_lqr_ros.contact_detection import ContactDetector
from zmp_lqr_ros.contact_schedule import Footstep, SIDES, StepTiming
from zmp_lqr_ros.footsteps import build_zmp_reference
from zmp_lqr_ros.nodes.footstep_path_messages import path_to_steps
from zmp_lqr_ros.nodes.plan_messages import com_reference_from_msg, lqr_gains_from_msg
from zmp_lqr_ros.nodes.stamps_and_quaternions import ns_to_time
from zmp_lqr_ros.nodes.bridge_sensing import SensingPublisher
from zmp_lqr_ros.robot.pybullet_check import PyBulletMissing, require_pybullet
from zmp_lqr_ros.robot.rotations import yaw_of
from zmp_lqr_ros.robot.sim_backend import PyBulletBackend, SENSING_MODES
from zmp_lqr_ros.trajectory_interpolation import MessagePlan

NS = 1_000_000_000


# ----------------------------------------------------------------------------- helpers

def _descriptor(description: str, lo=None, hi=None, read_only=False, integer=False):
    """Return the ROS descriptor of one row of :data:`PARAMETERS` (its range, if any)."""
    d = ParameterDescriptor(description=description, read_only=read_only)
    if lo is not None:
        if integer:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                         to_value=float(hi), step=0.0)]
    return d


# ----------------------------------------------------------------------------- node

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
            self.declare_parameter(name, default, _descriptor(text, lo, hi, read_only,
                                                              is_integer(default)))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        # the parameters the loop reads every physics step, refreshed once set (get_parameter
        # costs more than the rest of the loop's step)
        self._loop_params = {name: self.get_parameter(name).value for name in LOOP_PARAMETERS}
        self.add_post_set_parameters_callback(self._after_set_parameters)
        self._lock = threading.Lock()
        self._errors = 0
        self._controller_errors_reported = 0
        self._last_error = ''
        self._last_error_stamp = 0.0
        self._plan: Optional[MessagePlan] = None
        self._pending_ref = None
        self._pending_gains = None
        self._steps = None              # PathSteps waiting for its plan start
        self._steps_received_ns = 0
        self._active_plan = None
        self._stop = threading.Event()
        self._schedule = None
        self._schedule_t0 = None
        self._plans_received = 0
        self._plans_applied = 0
        self._fallen = False
        self._fall_time = None
        self._fall_reason = ''
        self._waiting_since = None      # wall time the lockstep wait began
        self._wait_contact_ns = 0
        self._replans = ReplanStatistics()
        self._rejected_reported = 0
        self._stale_plans = 0
        self._loop_start = None          # (thread CPU s, sim ns) when the clock starts
        self._loop_cpu_s = 0.0
        self._push_done = False
        self._push_start = None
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
        self.pub_diag = self.create_publisher(DiagnosticArray, 'diagnostics', 10)
        self.create_subscription(MultiDOFJointTrajectory, 'com_reference',
                                 self._on_reference, latched)
        self.create_subscription(JointTrajectory, 'lqr_gains', self._on_gains, latched)
        self.create_subscription(Path, 'footsteps', self._on_footsteps, latched)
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
        if self._p('sensing') not in SENSING_MODES:
            raise ValueError(f"sensing must be one of {SENSING_MODES}, got "
                             f"{self._p('sensing')!r}")
        sensors = sensor_parameters(self._p)
        return PyBulletBackend(gui=self._p('gui'), rate=self._p('physics_rate'),
                               sensing=self._p('sensing'), sensor_parameters=sensors,
                               initial_pose=list(self._p('initial_pose')),
                               stance_width=self._p('stance_width'),
                               fall_height=self._p('fall_height'),
                               fall_tilt=math.radians(self._p('fall_tilt_deg')),
                               control_period=1.0 / self._p('control_rate'),
                               foot_tracking_gain_scale=self._p('foot_tracking_gain_scale'),
                               feedback_gain_scale=self._p('feedback_gain_scale'),
                               controller=self._p('controller'))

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

    # -- errors
    def _report_controller_errors(self) -> None:
        """Log (at most once a second) the ticks whose controller raised; the bridge goes on."""
        count = getattr(self.backend, 'controller_errors', 0)
        if count != self._controller_errors_reported:
            self._controller_errors_reported = count
            self.get_logger().error(
                f'controller failed on {count} ticks so far (joint damping instead): '
                f'{self.backend.last_controller_error}', throttle_duration_sec=1.0)

    def _reject(self, what: str, err: Exception) -> None:
        self._errors += 1
        self._last_error = f'{what}: {err}'
        self.get_logger().error(f'ignored {what}: {err}')
        self._publish_diagnostics(force_error=True)

    # -- subscriptions (executor thread)
    def _on_reference(self, msg) -> None:
        try:
            if msg.header.frame_id != self._p('world_frame'):
                raise ValueError(f'frame_id {msg.header.frame_id!r} is not the world frame '
                                 f'{self._p("world_frame")!r}')
            ref = com_reference_from_msg(msg)
            if len(ref['offsets_ns']) < 2:
                raise ValueError('needs at least 2 points')
        except (ValueError, IndexError, AttributeError) as err:
            self._reject('com_reference', err)
            return
        with self._lock:
            self._pending_ref = ref
        self._try_pair()

    def _on_gains(self, msg) -> None:
        try:
            gains = lqr_gains_from_msg(msg)
        except (ValueError, IndexError, AttributeError) as err:
            self._reject('lqr_gains', err)
            return
        with self._lock:
            self._pending_gains = gains
        self._try_pair()

    def _try_pair(self) -> None:
        with self._lock:
            ref, gains = self._pending_ref, self._pending_gains
            if ref is None or gains is None or ref['stamp_ns'] != gains['stamp_ns']:
                return
            self._pending_ref = self._pending_gains = None
        try:
            plan = MessagePlan(ref, gains, self._p('feedback_gain_scale'))
        except ValueError as err:
            self._reject('plan (com_reference + lqr_gains)', err)
            return
        with self._lock:
            current = self._plan
            if current is not None and plan.stamp_ns < current.stamp_ns:
                # a late or re-delivered older plan (e.g. transient-local history after a
                # DDS rematch): the newer one stays in force
                self._stale_plans += 1
                stale = True
            else:
                self._plan = plan
                self._plans_received += 1
                stale = False
        if stale:
            self.get_logger().warning(
                f'ignored a plan stamped {plan.stamp_ns * 1e-9:.3f} s, older than the one in '
                f'force ({current.stamp_ns * 1e-9:.3f} s)')

    def _on_footsteps(self, msg) -> None:
        try:
            steps = path_to_steps(msg, self._p('world_frame'), self._p('left_foot_frame'),
                                  self._p('right_foot_frame'), self._p('max_steps'))
            [Footstep(s, float(p[0]), float(p[1]), float(p[3]))
             for s, p in zip(steps.sides, steps.poses)]
        except (ValueError, IndexError, AttributeError) as err:
            self._reject('footsteps', err)
            return
        lifted = [side for side in SIDES if self._contacts[side].in_contact is False]
        walking = self._plan is not None and self.sim_ns * 1e-9 < self._plan.t_final
        if lifted and walking:      # the planner refuses it too (same rule, same wrenches)
            self._reject('footsteps', ValueError(
                'a new footstep plan while the %s foot is off the ground: send it while '
                'both feet are down' % ' and '.join(lifted)))
            return
        with self._lock:
            self._steps = steps
            self._steps_received_ns = self.sim_ns

    # -- schedule
    def _timing(self) -> StepTiming:
        return step_timing(self._p)

    def _build_schedule(self, steps, t0_ns: int, sensing) -> None:
        feet = {s: Footstep(s, float(sensing.sole_positions[s][0]),
                            float(sensing.sole_positions[s][1]),
                            yaw_of(sensing.sole_rotations[s])) for s in SIDES}
        footsteps = [Footstep(s, float(p[0]), float(p[1]), float(p[3]))
                     for s, p in zip(steps.sides, steps.poses)]
        touchdowns = [ns * 1e-9 if ns else None for ns in steps.touchdown_ns]
        if all(t is None for t in touchdowns):
            touchdowns = None
        try:
            ref = build_zmp_reference(feet['left'], feet['right'], footsteps, self._timing(),
                                      t0=t0_ns * 1e-9, touchdown_times=touchdowns)
        except ValueError as err:
            self._reject('footsteps (schedule)', err)
            return
        self._schedule = ref.schedule
        self._schedule_t0 = t0_ns * 1e-9
        self.get_logger().info(f'new footstep plan: {len(footsteps)} steps from t0 = '
                               f'{t0_ns * 1e-9:.3f} s, ends {ref.schedule.t_final:.3f} s')

    def _adopt_messages(self, sensing) -> bool:
        """Take over a new plan / footstep list (sim thread); return True if a plan arrived."""
        with self._lock:
            plan, steps = self._plan, self._steps
            new_plan = plan is not None and self._plans_applied != self._plans_received
            self._plans_applied = self._plans_received
            steps_received_ns = self._steps_received_ns
        if new_plan:
            previous = self._active_plan
            if previous is not None and sensing is not None:
                self._record_switch(previous, plan, sensing)
            self._active_plan = plan
            self._replans.plan_applied(plan.stamp_ns, self.sim_ns)
        active = self._active_plan
        if steps is not None and active is not None:
            # a new footstep list starts at its stamp, or else at its first plan's stamp
            if steps.t0_ns or active.stamp_ns >= steps_received_ns - NS:
                with self._lock:
                    if self._steps is steps:
                        self._steps = None
                self._build_schedule(steps, steps.t0_ns or active.stamp_ns, sensing)
        return new_plan

    def _record_switch(self, previous, plan, sensing) -> None:
        """Record |u_new - u_old| (eq. 20 at the measured COM state) at a plan switch."""
        x = np.concatenate([sensing.com_position[:2], sensing.com_velocity[:2]])
        self._replans.plan_switched(previous, plan, self.sim_ns * 1e-9, x)

    # -- the loop (main thread)
    def run(self) -> None:
        """Step the simulation until shutdown."""
        publish_every = max(1, int(round(1.0 / (self._p('publish_rate') * self.dt))))
        diag_every = max(1, int(round(1.0 / (self._p('diagnostics_rate') * self.dt))))
        # one physics step before the first /clock: use_sim_time nodes read a clock of 0
        # as "no clock yet", and a clock held at 0 (wait_for_plan) would never start them
        self.backend.step(self.sim_ns * 1e-9, self._active_plan, self._schedule)
        self.sim_ns += self._step_ns
        sensing = self.backend.sense()
        self._publish(sensing)
        self._hold_at_start(sensing)
        wall0 = time.monotonic()
        sim0 = self.sim_ns
        self._loop_start = (time.thread_time(), self.sim_ns)
        tick = 0
        context = self.context      # context.ok() is rclpy.ok(context=...) less a call
        while context.ok() and not self._stop.is_set():
            if self._waiting_since is not None and not self._lockstep_done():
                time.sleep(0.0002)
                continue
            self._adopt_messages(sensing)
            self._apply_push()
            self.backend.step(self.sim_ns * 1e-9, self._active_plan, self._schedule)
            self.sim_ns += self._step_ns
            tick += 1
            self._report_controller_errors()
            if tick % publish_every == 0:
                sensing = self.backend.sense()
                self._check_fall()
                changed = self._publish(sensing)
                if changed:
                    self._on_contact_change()
            if tick % diag_every == 0:
                self._loop_cpu_s = time.thread_time() - self._loop_start[0]
                self._publish_diagnostics()
            rtf = self._loop_params['real_time_factor']
            if rtf > 0 and tick % 10 == 0:
                ahead = (self.sim_ns - sim0) * 1e-9 / rtf - (time.monotonic() - wall0)
                if ahead > 0.0005:
                    time.sleep(ahead)
            if rtf <= 0:
                wall0, sim0 = time.monotonic(), self.sim_ns
        if rclpy.ok(context=self.context):
            # the final counts (plans received, lags, loop CPU) up to the stop, which the
            # periodic status (every 1 / diagnostics_rate) may predate by up to its period
            self._loop_cpu_s = time.thread_time() - self._loop_start[0]
            self._publish_diagnostics()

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
                ready = self._active_plan is not None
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
        plan = self._active_plan
        walking = plan is not None and self.sim_ns * 1e-9 <= plan.t_final
        self._replans.contact_changed(self.sim_ns, walking)
        if not walking:
            return
        if self._p('wait_for_replan') and not self._fallen:
            self._waiting_since = time.monotonic()
            self._wait_contact_ns = self.sim_ns

    def _lockstep_done(self) -> bool:
        with self._lock:
            plan = self._plan
            new = self._plans_applied != self._plans_received
        if new and plan is not None and plan.stamp_ns >= self._wait_contact_ns - 1:
            self._replans.lockstep_waited((time.monotonic() - self._waiting_since) * 1e3)
            self._waiting_since = None
            return True
        if time.monotonic() - self._waiting_since > self._p('replan_wait_timeout'):
            self._replans.lockstep_timed_out()
            self._waiting_since = None
            return True
        return False

    def _apply_push(self) -> None:
        """Start the configured push once, ``push_time`` s after the plan start."""
        if self._push_done or self._schedule_t0 is None:
            return
        params = self._loop_params
        t_push, force = params['push_time'], params['push_force']
        duration = params['push_duration']
        if t_push < 0.0 or force == 0.0 or duration <= 0.0:
            return
        if self.sim_ns * 1e-9 >= self._schedule_t0 + t_push:
            self._push_done = True
            self.backend.push((0.0, force, 0.0), duration)
            self._push_start = self.sim_ns * 1e-9
            self.get_logger().info(f'push {force:.0f} N along y for '
                                   f'{duration:.3f} s at {self._push_start:.3f} s')

    def _check_fall(self) -> None:
        if self._fallen:
            return
        reason = self.backend.fall_reason()
        if reason:
            self._fallen = True
            self._fall_time = self.sim_ns * 1e-9
            self.backend.stop_control()
            self._fall_reason = reason
            self._waiting_since = None
            self.pub_fallen.publish(Bool(data=True))
            self.get_logger().error(f'robot fell at t = {self._fall_time:.3f} s: {reason}')
            self._publish_diagnostics()

    # -- publishing
    def _publish(self, s) -> bool:
        """Publish clock and sensing (bridge_sensing); return True on a contact change."""
        return self._sensing.publish(self.sim_ns, s)

    def diagnostic_values(self) -> Dict[str, str]:
        """Return the diagnostic key/values (also for tests)."""
        return {
            'sim_time_s': f'{self.sim_ns * 1e-9:.3f}',
            'fallen': str(self._fallen),
            'fall_time_s': 'nan' if self._fall_time is None else f'{self._fall_time:.3f}',
            'fall_reason': self._fall_reason,
            'plans_received': str(self._plans_received),
            **self._replans.values(),
            'push_start_s': 'nan' if self._push_start is None else f'{self._push_start:.3f}',
            'schedule_t0_s': 'nan' if self._schedule_t0 is None else f'{self._schedule_t0:.3f}',
            'errors': str(self._errors),
            'last_error': self._last_error,
            'estimator_rejected_samples': str(self._estimator_rejected()),
            'stale_plans_ignored': str(self._stale_plans),
            'loop_cpu_per_sim_second': self._loop_cpu_per_sim_second(),
            **self._controller_values(),
        }

    def _loop_cpu_per_sim_second(self) -> str:
        """CPU seconds of the simulation loop's thread per simulated second (< 1 for real time)."""
        sim_s = (self.sim_ns - self._loop_start[1]) * 1e-9 if self._loop_start else 0.0
        return cpu_per_sim_second(self._loop_cpu_s, sim_s)

    def _estimator_rejected(self) -> int:
        estimator = getattr(self.backend, 'estimator', None)
        return int(getattr(estimator, 'rejected', 0))

    def _controller_values(self) -> Dict[str, str]:
        stats = getattr(self.backend, 'controller_stats', None)
        if stats is None:
            return {}
        return {k: (f'{v:.3f}' if isinstance(v, float) else str(v)) for k, v in stats().items()}

    def _publish_diagnostics(self, force_error: bool = False) -> None:
        rejected = self._estimator_rejected()
        if rejected > self._rejected_reported:     # the estimator kept its last estimate
            self._rejected_reported = rejected
            self._reject('sensor sample (state estimator)',
                         ValueError(self.backend.estimator.last_error))
            return
        msg = DiagnosticArray()
        msg.header.stamp = ns_to_time(self.sim_ns)
        status = DiagnosticStatus()
        status.name = 'atlas_bridge: simulation'
        status.hardware_id = 'pybullet_atlas'
        if self._fallen:
            status.level, status.message = DiagnosticStatus.ERROR, 'robot fell'
        elif force_error:
            status.level, status.message = DiagnosticStatus.ERROR, self._last_error
        else:
            status.level = DiagnosticStatus.OK
            status.message = 'walking' if self._active_plan is not None else 'standing'
        status.values = [KeyValue(key=k, value=v) for k, v in self.diagnostic_values().items()]
        msg.status = [status]
        self.pub_diag.publish(msg)


# ----------------------------------------------------------------------------- main

#: Python's GIL switch interval in the bridge process (default 5 ms)
GIL_SWITCH_INTERVAL_S = 0.0002


def main(args=None) -> int:
    """
    Run the bridge: executor in a thread, the simulation loop in the main thread.

    SIGINT / SIGTERM stop the loop; then the executor, the node, PyBullet and
    rclpy are shut down in order (rclpy's own signal handler is not used, so
    nothing is published on a context being torn down).
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    # The simulation loop keeps the GIL busy; each time the executor thread gives the GIL
    # up in a C call (wait, take) it waits up to one switch interval to get it back. With
    # Python's 5 ms default the plans reached the QP walk's controller up to 274-488 ms
    # after a contact change, against 28-54 ms at 0.2 ms (doc/bridge.md, GIL switch interval).
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    node = None
    executor = None
    spin_thread = None
    stop_requested = threading.Event()
    code = 0

    def on_signal(signum, frame):
        stop_requested.set()
        if node is not None:
            node.stop()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        node = AtlasBridge()
        if stop_requested.is_set():
            node.stop()
        # not the events executor: at the bridge's low message rates it saves little, and
        # it was measured to leave latched plan messages untaken (doc/bridge.md#executors)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        spin_thread = threading.Thread(target=_spin, args=(executor,), daemon=True)
        spin_thread.start()
        node.run()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, ParameterException, PyBulletMissing) as err:  # bad parameters, no sim
        rclpy.logging.get_logger('atlas_bridge').error(f'cannot start: {err}')
        code = 1
    finally:
        if node is not None:
            node.stop()
        if executor is not None:
            executor.shutdown(timeout_sec=2.0)
        if spin_thread is not None:
            spin_thread.join(timeout=2.0)
        if node is not None:
            try:
                node.backend.close()
            except Exception:  # noqa: B902 - best effort at exit
                pass
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return code


def _spin(executor) -> None:
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:  # noqa: B902 - executor stopping during shutdown
        if rclpy.ok():
            raise


if __name__ == '__main__':
    sys.exit(main())
