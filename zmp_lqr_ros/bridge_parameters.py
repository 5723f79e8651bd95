"""
The ``atlas_bridge`` node's parameters: the table, and the checks done when they are set.

Pure (no ROS): the node declares :data:`PARAMETERS` with descriptors built
from the ranges given here, and its set-parameters callback refuses what
:func:`parameter_error` names. The ranges are enforced by ROS from the
descriptors; the checks here are the ones a range cannot express.
:func:`backend_arguments` turns the parameters into the simulator's.
"""

import math
from typing import Callable, Dict, Optional

from zmp_lqr_ros.contact_detection import MIN_CONTACT_DEBOUNCE, MIN_CONTACT_HYSTERESIS
from zmp_lqr_ros.contact_schedule import StepTiming
from zmp_lqr_ros.robot.model import STANCE_WIDTH
from zmp_lqr_ros.robot.sensors import SensorParameters
from zmp_lqr_ros.robot.sim_backend import CONTROLLERS, SENSING_MODES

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
    'stance_width': (STANCE_WIDTH, 'distance between the sole centres when standing (m)', 0.1, 0.6,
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

#: The contact detector's parameters, applied together (ContactDetector.configure order).
CONTACT_PARAMETERS = ('contact_force_threshold', 'contact_force_hysteresis', 'contact_debounce')
#: Rates that divide: zero would make a period infinite.
POSITIVE_PARAMETERS = ('publish_rate', 'diagnostics_rate')


def is_integer(default) -> bool:
    """Return True if a parameter of this default is declared as an integer (not a bool)."""
    return isinstance(default, int) and not isinstance(default, bool)


def parameter_error(name: str, value) -> Optional[str]:
    """Return why ``value`` cannot be set for ``name`` (None if it can), beyond its range."""
    if isinstance(value, float) and not math.isfinite(value):
        return f'{name} must be finite'
    if name in POSITIVE_PARAMETERS and value <= 0:
        return f'{name} must be > 0'
    return None


def sensor_parameters(value: Callable[[str], object]) -> SensorParameters:
    """Return the sensor models' parameters from the node's (``value(name)`` reads one)."""
    return SensorParameters(seed=value('sensor_seed'),
                            **{name: value(name) for name in SENSOR_PARAMETERS})


def step_timing(value: Callable[[str], object]) -> StepTiming:
    """Return the default step timing (the planner's) from the node's parameters."""
    return StepTiming(single_support=value('single_support_duration'),
                      double_support=value('double_support_duration'),
                      initial_shift=value('initial_shift_duration'),
                      final_settle=value('final_settle_duration'))


def backend_arguments(value: Callable[[str], object]) -> Dict[str, object]:
    """Return PyBulletBackend's keyword arguments from the node's parameters (SI units)."""
    if value('sensing') not in SENSING_MODES:
        raise ValueError(f"sensing must be one of {SENSING_MODES}, got {value('sensing')!r}")
    return dict(gui=value('gui'), rate=value('physics_rate'), sensing=value('sensing'),
                sensor_parameters=sensor_parameters(value),
                initial_pose=list(value('initial_pose')), stance_width=value('stance_width'),
                fall_height=value('fall_height'), fall_tilt=math.radians(value('fall_tilt_deg')),
                control_period=1.0 / value('control_rate'),
                foot_tracking_gain_scale=value('foot_tracking_gain_scale'),
                feedback_gain_scale=value('feedback_gain_scale'), controller=value('controller'))
