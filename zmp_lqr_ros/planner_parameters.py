"""
The ``zmp_planner`` node's parameters: the table, and the checks done when they are set.

Pure (no ROS): the node declares :data:`PARAMETERS` with descriptors built
from the ranges given here (``(lo, hi)``, integer for an integer default),
and its set-parameters callback refuses what :func:`validate_config` names.
The functions below turn a validated parameter set into the session's
objects (LQR weights, step timing, plan limits, default feet), build the
session and its contact detectors from one (:func:`make_session`,
:func:`make_detectors`) and apply a changed one to them (:func:`reconfigure`).
"""

import math
from typing import Dict, Set

import numpy as np

from zmp_lqr_ros.contact_detection import (ContactDetector, MIN_CONTACT_DEBOUNCE,
                                           MIN_CONTACT_HYSTERESIS)
from zmp_lqr_ros.contact_schedule import Footstep, SIDES, StepTiming
from zmp_lqr_ros.footstep_plans import MAX_STEPS
from zmp_lqr_ros.replanning import PlanLimits, WalkingSession
from zmp_lqr_ros.robot.model import STANCE_WIDTH
from zmp_lqr_ros.validation import finite_array, spd_matrix
from zmp_lqr_ros.zmp_interpolation import check_interpolation, INTERPOLATION_HELP

# name: (default, description, (lo, hi) or None); ranges are also checked by rclpy
PARAMETERS = {
    'com_height': (1.14, 'COM height above the ground (m) of the LIPM; changing it '
                         'recomputes S1 once and replans', (0.05, 5.0)),
    'gravity': (9.81, 'Gravitational acceleration (m/s^2)', (0.1, 100.0)),
    'zmp_weight': ([1.0, 0.0, 0.0, 1.0],
                   'Q: ZMP tracking weight, 2x2 row-major, symmetric positive definite', None),
    'input_weight': ([1e-3, 0.0, 0.0, 1e-3],
                     'R: COM acceleration weight, 2x2 row-major, symmetric positive definite',
                     None),
    'single_support_duration': (0.8, 'Default single support duration (s), used for steps '
                                     'whose pose stamp is zero', (0.01, 30.0)),
    'double_support_duration': (0.4, 'Double support duration after each touchdown (s)',
                                (0.01, 30.0)),
    'initial_shift_duration': (1.0, 'Initial double support shifting the ZMP onto the first '
                                    'stance foot (s)', (0.01, 30.0)),
    'final_settle_duration': (1.0, 'Hold at the final feet midpoint at the end of a plan (s)',
                              (0.01, 30.0)),
    'interpolation': ('linear', 'ZMP reference through the sole centres: '
                      + INTERPOLATION_HELP, None),
    'sample_period': (0.2, 'Largest spacing (s) of published trajectory points (a point is '
                           'also put at every ZMP break and 1 us before it); see '
                           'doc/planner_node.md for the reconstruction error', (0.001, 1.0)),
    'world_frame': ('world', 'Frame of the footstep plan, foot poses, COM state and outputs',
                    None),
    'left_foot_frame': ('l_foot', "Pose frame_id naming the left foot in a footstep Path",
                        None),
    'right_foot_frame': ('r_foot', "Pose frame_id naming the right foot in a footstep Path",
                         None),
    'contact_force_threshold': (50.0, 'Normal force (N) above which a foot is in contact',
                                (0.1, 1.0e5)),
    'contact_force_hysteresis': (20.0, 'Contact ends below threshold - hysteresis (N)',
                                 (MIN_CONTACT_HYSTERESIS, 1.0e5)),
    'contact_debounce': (0.01, 'A contact change must hold this long (s) before it counts',
                         (MIN_CONTACT_DEBOUNCE, 1.0)),
    'replan_on_contact': (True, 'Replan on every touchdown and lift-off', None),
    'min_replan_interval': (0.02, 'Smallest time (s, node clock) between two replans on '
                                  'contact changes; changes in between are coalesced into '
                                  'one replan at most one interval later', (0.001, 10.0)),
    'max_state_age': (0.1, 'Largest age (s, node clock minus stamp) of com_state and of a '
                           'foot pose that a replan uses; older: the previous plan\'s '
                           'predicted state and the planned foot placement, with a WARN',
                      (0.001, 3600.0)),
    'max_steps': (MAX_STEPS, 'Largest number of footsteps accepted in a plan', (1, 100000)),
    'max_step_length': (1.0, 'Largest distance (m) of a step target from the stance foot',
                        (0.01, 10.0)),
    'default_left_foot': ([0.0, 0.5 * STANCE_WIDTH, 0.0],
                          'Left sole x, y, yaw used until a left foot pose is received', None),
    'default_right_foot': ([0.0, -0.5 * STANCE_WIDTH, 0.0],
                           'Right sole x, y, yaw used until a right foot pose is received',
                           None),
    'diagnostics_period': (1.0, 'Period (s) of the diagnostics status', (0.01, 60.0)),
    'markers_period': (0.5, 'Smallest period (s) between footstep_markers updates',
                       (0.01, 60.0)),
}

# checked by validate_config (rclpy cannot express these); shown by `ros2 param describe`
CONSTRAINTS = {
    'zmp_weight': '4 finite numbers: a symmetric positive definite 2x2 matrix, row-major',
    'input_weight': '4 finite numbers: a symmetric positive definite 2x2 matrix, row-major',
    'interpolation': INTERPOLATION_HELP,
    'world_frame': 'not empty',
    'left_foot_frame': 'not empty, differs from right_foot_frame',
    'right_foot_frame': 'not empty, differs from left_foot_frame',
    'contact_force_hysteresis': 'below contact_force_threshold',
    'contact_force_threshold': 'above contact_force_hysteresis',
    'default_left_foot': '3 finite numbers [x, y, yaw]',
    'default_right_foot': '3 finite numbers [x, y, yaw]',
}

LQR_PARAMETERS = ('com_height', 'gravity', 'zmp_weight', 'input_weight')
TIMING_PARAMETERS = ('single_support_duration', 'double_support_duration',
                     'initial_shift_duration', 'final_settle_duration')


def has_integer_range(name: str) -> bool:
    """Return True if ``name`` is declared with an integer range (a float range otherwise)."""
    default, _, rng = PARAMETERS[name]
    return rng is not None and isinstance(default, int) and not isinstance(default, bool)


def weight_matrix(values, name: str) -> np.ndarray:
    """Return a 2x2 row-major parameter as a symmetric positive definite matrix."""
    values = list(values)
    if len(values) != 4:
        raise ValueError('%s must have 4 entries (2x2 row-major), got %d' % (name, len(values)))
    return spd_matrix(np.reshape(finite_array(values, name), (2, 2)), name)


def validate_config(cfg: Dict[str, object]) -> None:
    """Check one full parameter set; ValueError naming the first problem."""
    for name, (_, _, rng) in PARAMETERS.items():
        value = cfg[name]
        if rng and not has_integer_range(name):
            lo, hi = float(rng[0]), float(rng[1])
            if not (math.isfinite(value) and lo <= value <= hi):
                raise ValueError('%s = %r outside [%g, %g]' % (name, value, lo, hi))
    weight_matrix(cfg['zmp_weight'], 'zmp_weight')
    weight_matrix(cfg['input_weight'], 'input_weight')
    check_interpolation(cfg['interpolation'])
    for name in ('world_frame', 'left_foot_frame', 'right_foot_frame'):
        if not cfg[name]:
            raise ValueError('%s must not be empty' % name)
    if cfg['left_foot_frame'] == cfg['right_foot_frame']:
        raise ValueError('left_foot_frame and right_foot_frame must differ')
    if cfg['contact_force_hysteresis'] >= cfg['contact_force_threshold']:
        raise ValueError('contact_force_hysteresis (%g) must be below contact_force_threshold '
                         '(%g)' % (cfg['contact_force_hysteresis'],
                                   cfg['contact_force_threshold']))
    for name in ('default_left_foot', 'default_right_foot'):
        v = [float(x) for x in cfg[name]]
        if len(v) != 3 or not all(math.isfinite(x) for x in v):
            raise ValueError('%s must be 3 finite numbers [x, y, yaw], got %r' % (name, v))


def normalized(name: str, value):
    """Return a parameter value in the form the node keeps (arrays as lists of floats)."""
    if isinstance(PARAMETERS[name][0], list) and value is not None:
        return [float(v) for v in value]
    return value


def step_timing(cfg: Dict[str, object]) -> StepTiming:
    """Return the default step timing of a parameter set."""
    return StepTiming(single_support=cfg['single_support_duration'],
                      double_support=cfg['double_support_duration'],
                      initial_shift=cfg['initial_shift_duration'],
                      final_settle=cfg['final_settle_duration'])


def plan_limits(cfg: Dict[str, object]) -> PlanLimits:
    """Return the footstep plan limits of a parameter set."""
    return PlanLimits(max_steps=int(cfg['max_steps']),
                      max_step_length=float(cfg['max_step_length']))


def default_feet(cfg: Dict[str, object]) -> Dict[str, Footstep]:
    """Return the feet planned from until a pose is received (WalkingSession's keywords)."""
    left = [float(v) for v in cfg['default_left_foot']]
    right = [float(v) for v in cfg['default_right_foot']]
    return {'default_left': Footstep('left', left[0], left[1], left[2]),
            'default_right': Footstep('right', right[0], right[1], right[2])}


def make_session(cfg: Dict[str, object]) -> WalkingSession:
    """Return the WalkingSession of a validated parameter set."""
    session = WalkingSession(
        com_height=cfg['com_height'], Q=weight_matrix(cfg['zmp_weight'], 'zmp_weight'),
        R=weight_matrix(cfg['input_weight'], 'input_weight'), gravity=cfg['gravity'],
        timing=step_timing(cfg), interpolation=cfg['interpolation'],
        sample_period=cfg['sample_period'], limits=plan_limits(cfg), **default_feet(cfg))
    session.set_max_state_age(cfg['max_state_age'])
    return session


def make_detectors(cfg: Dict[str, object]) -> Dict[str, ContactDetector]:
    """Return each foot's ContactDetector of a validated parameter set."""
    return {side: ContactDetector(cfg['contact_force_threshold'],
                                  cfg['contact_force_hysteresis'], cfg['contact_debounce'])
            for side in SIDES}


def reconfigure(session: WalkingSession, detectors: Dict[str, ContactDetector],
                cfg: Dict[str, object], changed: Set[str]) -> bool:
    """
    Apply a validated parameter set whose ``changed`` names differ; True if it needs a replan.

    S1 is re-solved only when an LQR parameter changed.  ValueError (from the
    step timing, checked first) leaves everything unchanged.
    """
    replan_needed = False
    if changed & set(TIMING_PARAMETERS):
        session.set_timing(step_timing(cfg))  # the only step that can still fail
        replan_needed = True
    if changed & set(LQR_PARAMETERS):
        session.configure_lqr(cfg['com_height'], weight_matrix(cfg['zmp_weight'], 'zmp_weight'),
                              weight_matrix(cfg['input_weight'], 'input_weight'), cfg['gravity'])
        replan_needed = True
    if 'interpolation' in changed:
        session.set_interpolation(cfg['interpolation'])
        replan_needed = True
    if 'sample_period' in changed:
        session.set_sample_period(cfg['sample_period'])
        replan_needed = True
    session.set_limits(plan_limits(cfg))
    session.set_max_state_age(cfg['max_state_age'])
    feet = default_feet(cfg)
    session.default_feet = {'left': feet['default_left'], 'right': feet['default_right']}
    for detector in detectors.values():
        detector.configure(cfg['contact_force_threshold'], cfg['contact_force_hysteresis'],
                           cfg['contact_debounce'])
    return replan_needed
