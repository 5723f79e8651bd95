"""
ROS 2 node ``atlas_bridge``: the PyBullet Atlas simulation closing the planner's loop.

The node owns simulated time: a loop steps the physics at ``physics_rate``
(1 kHz) and every ``1 / publish_rate`` s publishes ``/clock`` and the sensing
(``joint_states``, ``imu/data``, ``left_foot/pose``, ``right_foot/pose``,
``left_foot/wrench``, ``right_foot/wrench``, ``com_state``, ``pelvis/pose``),
``fallen`` on change and ``diagnostics`` at ``diagnostics_rate``.
``real_time_factor`` limits the speed (0 = as fast as possible).

Sensing (``sensing``, default ``estimated``): joint_states, imu/data and the
wrenches are the sensor models' noisy readings (robot.sensors, parameters
below), and the foot poses, com_state and pelvis/pose are the state
estimator's (estimation.state_estimator), which the walking controller uses
too. ``sensing:=ideal`` gives exact readings and the simulator's state. The
simulator's truth goes to ``ground_truth/pelvis`` (Odometry, twist in the
pelvis frame), ``ground_truth/left_foot/pose``, ``ground_truth/right_foot/pose``
and ``ground_truth/com`` (Odometry) at ``ground_truth_rate``, for analysis
only: nothing that plans or controls subscribes to them.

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
"""

import math
import signal
import sys
import threading
import time
from typing import Dict, Optional

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped, WrenchStamped
from nav_msgs.msg import Odometry, Path
import numpy as np
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Bool, String
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from zmp_lqr_ros import resources
from zmp_lqr_ros.footsteps import build_zmp_reference, Footstep, SIDES, StepTiming
from zmp_lqr_ros.nodes.cdr_templates import (CdrTemplate, COM_STATE_FIELDS, IMU_FIELDS,
                                             POSE_FIELDS, WRENCH_FIELDS)
from zmp_lqr_ros.nodes.footstep_path_messages import path_to_steps
from zmp_lqr_ros.nodes.plan_messages import com_reference_from_msg, lqr_gains_from_msg
from zmp_lqr_ros.nodes.sensing_messages import COM_FRAME
from zmp_lqr_ros.nodes.stamps_and_quaternions import ns_to_time
from zmp_lqr_ros.contact_detection import (ContactDetector, MIN_CONTACT_DEBOUNCE,
                                           MIN_CONTACT_HYSTERESIS)
from zmp_lqr_ros.robot.leg_ik import matrix_to_quat, yaw_of
from zmp_lqr_ros.robot.pybullet_check import PyBulletMissing, require_pybullet
from zmp_lqr_ros.robot.sensors import SensorParameters
from zmp_lqr_ros.robot.sim_backend import CONTROLLERS, PyBulletBackend, SENSING_MODES
from zmp_lqr_ros.trajectory_interpolation import MessagePlan

NS = 1_000_000_000


# ----------------------------------------------------------------------------- helpers

def _descriptor(description: str, lo=None, hi=None, read_only=False, integer=False):
    d = ParameterDescriptor(description=description, read_only=read_only)
    if lo is not None:
        if integer:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                         to_value=float(hi), step=0.0)]
    return d


PARAMETERS = {
    # name: (default, description, lo, hi, read_only)
    'physics_rate': (1000, 'physics steps per simulated second (Hz)', 100, 5000, True),
    'control_rate': (500, 'whole-body controller rate (Hz, torques held between ticks)', 50,
                     5000, True),
    'controller': ('qp', 'whole-body controller: ' + ' or '.join(CONTROLLERS)
                   + ' (doc/qp_controller.md)', None, None, True),
    'publish_rate': (250.0, '/clock and sensing publication rate in sim time (Hz)',
                     10.0, 1000.0, False),
    'joint_state_rate': (50.0, 'joint_states rate in sim time (Hz, at most publish_rate)',
                         1.0, 1000.0, True),
    'diagnostics_rate': (2.0, 'diagnostics rate in sim time (Hz)', 0.1, 100.0, False),
    'real_time_factor': (1.0, 'speed limit as a multiple of real time (0 = as fast as '
                              'possible)', 0.0, 100.0, False),
    'gui': (False, 'open the PyBullet GUI window', None, None, True),
    'foot_tracking_gain_scale': (1.0, 'scale of the swing-foot position tracking gains '
                                      '(0.1 = the paper\'s poor tracking)', 0.0, 10.0, False),
    'feedback_gain_scale': (1.0, 'scale of the LQR feedback K1 (x - x_nom); 0 = replay the '
                                 'nominal COM acceleration open loop', 0.0, 10.0, False),
    'push_force': (0.0, 'lateral push force along world +y (N, negative = -y)', -5000.0,
                   5000.0, False),
    'push_time': (-1.0, 'push start, s after the plan start (negative = no push)', -1.0,
                  1e6, False),
    'push_duration': (0.1, 'push duration (s)', 0.0, 10.0, False),
    'wait_for_replan': (False, 'lockstep: hold sim time after a contact change until the '
                               'replan arrives', None, None, False),
    'wait_for_plan': (False, 'hold sim time at the start until the first plan arrives', None,
                      None, False),
    'wait_for_subscribers': (0, 'hold sim time at the start until this many com_state '
                                'subscribers', 0, 100, False),
    'replan_wait_timeout': (0.5, 'longest wall-clock wait for a replan in lockstep (s)', 0.0,
                            10.0, False),
    'contact_force_threshold': (50.0, 'contact when the normal force exceeds this (N)', 0.0,
                                5000.0, False),
    'contact_force_hysteresis': (20.0, 'contact ends below threshold - hysteresis (N)',
                                 MIN_CONTACT_HYSTERESIS, 5000.0, False),
    'contact_debounce': (0.01, 'a contact change counts once held this long (s)',
                         MIN_CONTACT_DEBOUNCE, 1.0, False),
    'fall_height': (0.55, 'fallen when the pelvis is below this height (m)', 0.0, 2.0, True),
    'fall_tilt_deg': (40.0, 'fallen when the pelvis tilts more than this (deg)', 0.0, 180.0,
                      True),
    'stance_width': (0.26, 'distance between the sole centres when standing (m)', 0.1, 0.6,
                     True),
    'single_support_duration': (0.8, 'default single support (s), as the planner', 0.01,
                                100.0, False),
    'double_support_duration': (0.4, 'default double support (s), as the planner', 0.01,
                                100.0, False),
    'initial_shift_duration': (1.0, 'initial weight shift (s), as the planner', 0.01, 100.0,
                               False),
    'final_settle_duration': (1.0, 'final settle (s), as the planner', 0.01, 100.0, False),
    'initial_pose': ([0.0, 0.0, 0.0], 'spawn pose of the stance midline [x, y, yaw]', None,
                     None, True),
    'world_frame': ('world', 'world frame id', None, None, False),
    'left_foot_frame': ('l_foot', 'frame id naming the left foot in footsteps', None, None,
                        False),
    'right_foot_frame': ('r_foot', 'frame id naming the right foot in footsteps', None, None,
                         False),
    'max_steps': (1000, 'largest footstep plan accepted', 1, 100000, False),
    'sensing': ('estimated', "'estimated': sensor models and the state estimator feed the "
                             "controller and the published state; 'ideal': the simulator's "
                             'exact state', None, None, True),
    'ground_truth_rate': (50.0, 'ground_truth/* rate in sim time (Hz, at most publish_rate)',
                          1.0, 1000.0, True),
    'imu_frame': ('pelvis', 'frame id of imu/data (the IMU sits at the pelvis frame origin)',
                  None, None, True),
    'sensor_seed': (0, 'seed of the sensor noise and biases', 0, 2 ** 31 - 1, True),
}
#: Read by the simulation loop at every physics step (from a cache, see AtlasBridge.__init__).
LOOP_PARAMETERS = ('real_time_factor', 'push_time', 'push_force', 'push_duration')
#: Sensor model parameters (robot.sensors.SensorParameters): description, upper bound.
SENSOR_PARAMETERS = {
    'joint_position_resolution': ('encoder quantization step (rad)', 0.1),
    'joint_position_noise': ('encoder white noise std (rad)', 0.1),
    'joint_velocity_cutoff_hz': ('cut-off of the filter on the differentiated encoder '
                                 'positions (Hz, 0 = unfiltered)', 1000.0),
    'joint_effort_noise': ('joint torque white noise std (N m)', 100.0),
    'imu_orientation_noise': ('roll/pitch noise std of the IMU attitude filter (rad)', 0.1),
    'imu_yaw_drift_rate': ('yaw drift of the IMU attitude filter (rad/s)', 0.1),
    'imu_yaw_random_walk': ('yaw random walk of the IMU attitude filter (rad/sqrt(s))', 0.1),
    'gyro_noise': ('gyro white noise std (rad/s)', 1.0),
    'gyro_bias': ('gyro bias std per axis, drawn once (rad/s)', 1.0),
    'accelerometer_noise': ('accelerometer white noise std (m/s^2)', 10.0),
    'accelerometer_bias': ('accelerometer bias std per axis, drawn once (m/s^2)', 10.0),
    'force_noise': ('foot F/T force white noise std per axis (N)', 1000.0),
    'torque_noise': ('foot F/T torque white noise std per axis (N m)', 100.0),
    'joint_delay': ('encoder to controller delay (s, whole control periods)', 0.05),
    'imu_delay': ('IMU to controller delay (s, whole control periods)', 0.05),
    'force_torque_delay': ('foot F/T to controller delay (s, whole control periods)', 0.05),
}
_SENSOR_DEFAULTS = SensorParameters()
for _name, (_text, _upper) in SENSOR_PARAMETERS.items():
    PARAMETERS[_name] = (float(getattr(_SENSOR_DEFAULTS, _name)), _text, 0.0, _upper, True)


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
            integer = isinstance(default, int) and not isinstance(default, bool)
            self.declare_parameter(name, default, _descriptor(text, lo, hi, read_only,
                                                              integer))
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
        self._wait_timeouts = 0
        self._wait_wall_ms = []
        self._lag_pending_ns = None     # contact change not yet answered by a plan
        self._lag_sim_ms = []
        self._switch_du = []            # |change of u| at each plan switch (m/s^2)
        self._rejected_reported = 0
        self._stale_plans = 0
        self._loop_start = None          # (thread CPU s, sim ns) when the clock starts
        self._loop_cpu_s = 0.0
        self._contact_changes = 0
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
        self.pub_clock = self.create_publisher(Clock, '/clock', sensing)
        self.pub_joints = self.create_publisher(JointState, 'joint_states', sensing)
        self.pub_pose = {s: self.create_publisher(PoseStamped, f'{s}_foot/pose', sensing)
                         for s in SIDES}
        self.pub_wrench = {s: self.create_publisher(WrenchStamped, f'{s}_foot/wrench', sensing)
                           for s in SIDES}
        self.pub_com = self.create_publisher(Odometry, 'com_state', sensing)
        self.pub_pelvis = self.create_publisher(PoseStamped, 'pelvis/pose', sensing)
        self.pub_imu = self.create_publisher(Imu, 'imu/data', sensing)
        self.pub_truth_pelvis = self.create_publisher(Odometry, 'ground_truth/pelvis', sensing)
        self.pub_truth_com = self.create_publisher(Odometry, 'ground_truth/com', sensing)
        self.pub_truth_pose = {s: self.create_publisher(PoseStamped, f'ground_truth/{s}_foot/pose',
                                                        sensing) for s in SIDES}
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
        self._joint_msg = JointState()
        self._joint_msg.name = list(self.backend.joint_names)
        self._make_messages()
        self._joint_state_every = max(1, int(round(self._p('publish_rate')
                                                   / self._p('joint_state_rate'))))
        self._ground_truth_every = max(1, int(round(self._p('publish_rate')
                                                    / self._p('ground_truth_rate'))))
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
        sensors = SensorParameters(seed=self._p('sensor_seed'),
                                   **{name: self._p(name) for name in SENSOR_PARAMETERS})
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
            if p.type_ == Parameter.Type.DOUBLE and not math.isfinite(p.value):
                return SetParametersResult(successful=False, reason=f'{p.name} must be finite')
            if p.name in ('publish_rate', 'diagnostics_rate') and p.value <= 0:
                return SetParametersResult(successful=False, reason=f'{p.name} must be > 0')
        for p in params:
            if p.name == 'foot_tracking_gain_scale' and hasattr(self, 'backend'):
                self.backend.set_gains(float(p.value))
            elif p.name == 'feedback_gain_scale' and hasattr(self, 'backend'):
                if hasattr(self.backend, 'set_feedback_gain_scale'):
                    self.backend.set_feedback_gain_scale(float(p.value))
        names = {p.name: p.value for p in params}
        keys = ('contact_force_threshold', 'contact_force_hysteresis', 'contact_debounce')
        if hasattr(self, '_contacts') and any(k in names for k in keys):
            values = [names.get(k, self._p(k)) for k in keys]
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
        return StepTiming(single_support=self._p('single_support_duration'),
                          double_support=self._p('double_support_duration'),
                          initial_shift=self._p('initial_shift_duration'),
                          final_settle=self._p('final_settle_duration'))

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
            if self._lag_pending_ns is not None and plan.stamp_ns >= self._lag_pending_ns - 1:
                self._lag_sim_ms.append((self.sim_ns - self._lag_pending_ns) * 1e-6)
                self._lag_pending_ns = None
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
        t = self.sim_ns * 1e-9
        if not (plan.t_start <= t <= min(plan.t_final, previous.t_final)):
            return
        x = np.concatenate([sensing.com_position[:2], sensing.com_velocity[:2]])
        self._switch_du.append(float(np.linalg.norm(plan.control(t, x)
                                                    - previous.control(t, x))))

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
            subscribers = self.count_subscribers(self.pub_com.topic_name)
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
        self._contact_changes += 1
        plan = self._active_plan
        if plan is None or self.sim_ns * 1e-9 > plan.t_final:
            return
        self._lag_pending_ns = self.sim_ns
        if self._p('wait_for_replan') and not self._fallen:
            self._waiting_since = time.monotonic()
            self._wait_contact_ns = self.sim_ns

    def _lockstep_done(self) -> bool:
        with self._lock:
            plan = self._plan
            new = self._plans_applied != self._plans_received
        if new and plan is not None and plan.stamp_ns >= self._wait_contact_ns - 1:
            self._wait_wall_ms.append((time.monotonic() - self._waiting_since) * 1e3)
            self._waiting_since = None
            return True
        if time.monotonic() - self._waiting_since > self._p('replan_wait_timeout'):
            self._wait_timeouts += 1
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
            self._fall_reason = reason
            self._waiting_since = None
            self.pub_fallen.publish(Bool(data=True))
            self.get_logger().error(f'robot fell at t = {self._fall_time:.3f} s: {reason}')
            self._publish_diagnostics()

    # -- publishing
    def _make_messages(self) -> None:
        """Pre-build the sensing messages (fields are overwritten at every publication)."""
        world = self._p('world_frame')
        self._m_pelvis = PoseStamped()
        self._m_pelvis.header.frame_id = world
        self._m_com = Odometry()
        self._m_com.header.frame_id = world
        self._m_com.child_frame_id = COM_FRAME
        self._m_com.pose.pose.orientation.w = 1.0
        self._m_truth_com = Odometry()
        self._m_truth_com.header.frame_id = world
        self._m_truth_com.child_frame_id = COM_FRAME
        self._m_truth_com.pose.pose.orientation.w = 1.0
        self._m_truth_pelvis = Odometry()
        self._m_truth_pelvis.header.frame_id = world
        self._m_truth_pelvis.child_frame_id = self._p('imu_frame')
        self._m_truth_pose = {s: PoseStamped() for s in SIDES}
        self._m_imu = Imu()
        self._m_imu.header.frame_id = self._p('imu_frame')
        self._imu_covariances()
        self._m_pose = {s: PoseStamped() for s in SIDES}
        self._m_wrench = {s: WrenchStamped() for s in SIDES}
        for side in SIDES:
            self._m_pose[side].header.frame_id = world
            self._m_wrench[side].header.frame_id = world
            self._m_truth_pose[side].header.frame_id = world
        self._publish_count = 0
        # the 250 Hz messages go out as CDR bytes patched in place (cdr_templates)
        self._cdr_clock = CdrTemplate(Clock(), (), stamp='clock')
        self._cdr_pelvis = CdrTemplate(self._m_pelvis, POSE_FIELDS)
        self._cdr_com = CdrTemplate(self._m_com, COM_STATE_FIELDS)
        self._cdr_imu = CdrTemplate(self._m_imu, IMU_FIELDS)
        self._cdr_pose = {s: CdrTemplate(self._m_pose[s], POSE_FIELDS) for s in SIDES}
        self._cdr_wrench = {s: CdrTemplate(self._m_wrench[s], WRENCH_FIELDS) for s in SIDES}

    def _imu_covariances(self) -> None:
        """Fill the imu/data covariances (diagonal) from the sensor parameters."""
        exact = self._p('sensing') == 'ideal'
        tiny = 1e-12      # an all-zero covariance would mean "unknown" in sensor_msgs/Imu
        tilt = self._p('imu_orientation_noise') ** 2
        yaw = self._p('imu_yaw_random_walk') ** 2 + self._p('imu_yaw_drift_rate') ** 2
        gyro = self._p('gyro_noise') ** 2 + self._p('gyro_bias') ** 2
        accel = self._p('accelerometer_noise') ** 2 + self._p('accelerometer_bias') ** 2
        m = self._m_imu
        m.orientation_covariance = _diagonal(*([tiny] * 3 if exact else (tilt, tilt, yaw)))
        m.angular_velocity_covariance = _diagonal(*([tiny if exact else gyro] * 3))
        m.linear_acceleration_covariance = _diagonal(*([tiny if exact else accel] * 3))

    def _publish(self, s) -> bool:
        """Publish clock and sensing; wrenches last, so a contact change sees fresh state."""
        ns = self.sim_ns
        self.pub_clock.publish(self._cdr_clock.serialize(ns, ()))
        self._publish_count += 1
        if self._publish_count % self._joint_state_every == 0:
            js = self._joint_msg
            js.header.stamp = ns_to_time(ns)
            js.position = s.q.tolist()
            js.velocity = s.qd.tolist()
            readings = getattr(self.backend, 'readings', None)
            effort = readings.effort if readings is not None else self.backend.torques
            js.effort = np.asarray(effort, float).tolist()
            self.pub_joints.publish(js)
        self._publish_imu(ns)
        if self._publish_count % self._ground_truth_every == 0:
            self._publish_ground_truth(ns_to_time(ns))
        self.pub_pelvis.publish(self._cdr_pelvis.serialize(
            ns, _pose_values(s.pelvis_position, s.pelvis_rotation)))
        self.pub_com.publish(self._cdr_com.serialize(
            ns, s.com_position.tolist() + s.com_velocity.tolist()))
        for side in SIDES:
            self.pub_pose[side].publish(self._cdr_pose[side].serialize(
                ns, _pose_values(s.sole_positions[side], s.sole_rotations[side])))
        changed = False
        t = ns * 1e-9
        for side in SIDES:
            contact = s.contacts[side]
            wrench = contact.force.tolist() + contact.torque.tolist()
            self.pub_wrench[side].publish(self._cdr_wrench[side].serialize(ns, wrench))
            if self._contacts[side].update(wrench[2], t) is not None:
                changed = True
        return changed

    def _publish_imu(self, ns: int) -> None:
        readings = getattr(self.backend, 'readings', None)
        if readings is None:
            return
        values = (list(matrix_to_quat(readings.imu_orientation))
                  + readings.imu_angular_velocity.tolist()
                  + readings.imu_linear_acceleration.tolist())
        self.pub_imu.publish(self._cdr_imu.serialize(ns, values))

    def _publish_ground_truth(self, stamp) -> None:
        """Publish the simulator's truth (analysis only; nothing that controls reads it)."""
        ground_truth = getattr(self.backend, 'ground_truth', None)
        if ground_truth is None:
            return
        truth = ground_truth()
        rot = truth.pelvis_rotation
        pelvis = self._m_truth_pelvis
        pelvis.header.stamp = stamp
        _fill_pose(pelvis.pose.pose, truth.pelvis_position, rot)
        # twist in the child (pelvis) frame, of the pelvis frame origin
        velocity = self.backend.sensors.imu_velocity(truth)
        linear, angular = pelvis.twist.twist.linear, pelvis.twist.twist.angular
        linear.x, linear.y, linear.z = (rot.T @ velocity).tolist()
        angular.x, angular.y, angular.z = (rot.T @ truth.pelvis_angular_velocity).tolist()
        self.pub_truth_pelvis.publish(pelvis)
        com = self._m_truth_com
        com.header.stamp = stamp
        position, linear = com.pose.pose.position, com.twist.twist.linear
        position.x, position.y, position.z = truth.com_position.tolist()
        linear.x, linear.y, linear.z = truth.com_velocity.tolist()
        self.pub_truth_com.publish(com)
        for side in SIDES:
            pose = self._m_truth_pose[side]
            pose.header.stamp = stamp
            _fill_pose(pose.pose, truth.sole_positions[side], truth.sole_rotations[side])
            self.pub_truth_pose[side].publish(pose)

    def diagnostic_values(self) -> Dict[str, str]:
        """Return the diagnostic key/values (also for tests)."""
        lag = np.asarray(self._lag_sim_ms, float)
        du = np.asarray(self._switch_du, float)
        wait = np.asarray(self._wait_wall_ms, float)

        def stat(a, f):
            return f'{f(a):.3f}' if len(a) else 'nan'
        return {
            'sim_time_s': f'{self.sim_ns * 1e-9:.3f}',
            'fallen': str(self._fallen),
            'fall_time_s': 'nan' if self._fall_time is None else f'{self._fall_time:.3f}',
            'fall_reason': self._fall_reason,
            'plans_received': str(self._plans_received),
            'contact_changes': str(self._contact_changes),
            'replan_lag_sim_ms_median': stat(lag, np.median),
            'replan_lag_sim_ms_max': stat(lag, np.max),
            'lockstep_wait_wall_ms_median': stat(wait, np.median),
            'lockstep_wait_wall_ms_max': stat(wait, np.max),
            'lockstep_waits': str(len(wait)),
            'plan_switch_du_median': stat(du, np.median),
            'plan_switch_du_max': stat(du, np.max),
            'lockstep_timeouts': str(self._wait_timeouts),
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
        return f'{self._loop_cpu_s / sim_s:.3f}' if sim_s > 0 else 'nan'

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


def _diagonal(a: float, b: float, c: float) -> list:
    """Return a row-major 3x3 diagonal covariance as the 9 floats of a ROS message."""
    return [float(a), 0.0, 0.0, 0.0, float(b), 0.0, 0.0, 0.0, float(c)]


def _pose_values(position, rotation) -> list:
    """Return the 7 values of a geometry_msgs/Pose: position, then quaternion x y z w."""
    return position.tolist() + [float(v) for v in matrix_to_quat(rotation)]


def _fill_pose(pose, position, rotation) -> None:
    p, q = pose.position, pose.orientation
    p.x, p.y, p.z = position.tolist()
    q.x, q.y, q.z, q.w = (float(v) for v in matrix_to_quat(rotation))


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
