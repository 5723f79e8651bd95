"""
Whole-body walking controller: ZMP-LQR COM feedback, swing feet, leg IK, joint torques.

At every control tick the controller takes what the ROS messages carry (a
``ReferenceSample`` of the published COM reference and LQR gains, and the
``ContactSchedule`` of the footstep plan) plus the measured robot state, and
returns joint torques (a torque-level stand-in for the paper's QP on the
cost-to-go):

1. COM feedback: u = K1 (x - [y_f; 0]) + k2(t) (eq. 20) from the MEASURED COM
   state x. ``feedback_gain_scale`` s scales the feedback about the nominal
   state, u = K1 (x_nom + s (x - x_nom) - [y_f; 0]) + k2, which is eq. 20 at
   s = 1 and the nominal COM acceleration (K1 replaced by zero in the
   feedback) at s = 0.
2. COM motion to a ground reaction: the centre of pressure that gives the
   measured COM the acceleration u is p = x - z/g u (eq. 2), limited to the
   soles in support (a real foot cannot push outside its sole); the ground
   force passes from p through the whole-body COM (so it accelerates the COM,
   not the trunk's rotation), its vertical part holds the pelvis height, and
   a moment keeps the pelvis upright with the feet's mean yaw. In double
   support the force is split between the feet by where p lies between them.
3. Stance legs: joint torques tau = -J^T w of the foot wrench w (plus the
   gravity of the leg links), i.e. the legs push the pelvis with exactly
   that wrench; the whole-body COM, not the pelvis, is what is controlled.
4. Swing foot: the stance feet hold the pose sensed at touchdown; the swing
   foot follows a second-order task-space tracker (gains Kp, Kd on x and y,
   scaled by ``foot_tracking_gain_scale``; z and yaw unscaled) of a
   reference that lifts, travels (minimum jerk, with yaw) and touches down on
   the planned foothold at the scheduled touchdown time. The tracker works
   on the foot position relative to the measured pelvis, like a leg servo: at
   low gain the foot lags, overshoots and lands away from its foothold.
   The commanded foot goes through the analytic leg IK (from the measured
   pelvis pose) to joint PD torques with gravity compensation.
5. Trunk joints: PD to upright plus gravity compensation. All torques are
   clipped to the URDF effort limits.

The steps live in their modules: the reference (robot.reference_sample),
the COP and stance wrench (robot.stance_wrench), the swing foot
(robot.swing_foot) and the torques (robot.joint_torques); this module holds
the gains, the contact events and the tick that chains them.
"""

from dataclasses import dataclass, field
import math
from typing import Dict, List, Optional

import numpy as np

from zmp_lqr_ros.robot.contact_model import Touchdown
from zmp_lqr_ros.robot.joint_torques import JointTorques
from zmp_lqr_ros.robot.leg_ik import BodyKinematics
from zmp_lqr_ros.robot.model import (
    ACTUATED_JOINTS, GRAVITY, LEG_SLICE, load_model, RobotModel, SIDES, WALK_COM_HEIGHT,
    WALK_PELVIS_HEIGHT)
from zmp_lqr_ros.robot.reference_sample import ReferenceSample
from zmp_lqr_ros.robot.rotations import rot_z, yaw_of
from zmp_lqr_ros.robot.stance_wrench import (
    distribute_cop, sole_half_extents, stance_wrench)
from zmp_lqr_ros.robot.swing_foot import start_swing_tracker, swing_sole_target, SwingTracker


@dataclass
class ControllerGains:
    """
    Joint PD gains, stance wrench gains and task-space swing-foot gains.

    The damping gains on light bodies (the pelvis, 0.1 kg m^2, between the
    trunk and the legs; the swing foot about the ankle, about 0.01 kg m^2)
    are sized for the loop's lag: the 2 ms sensor delay, the 2 ms torque
    hold and the 3 ms of the encoder velocity filter. The earlier gains
    (tilt_kd 200, yaw_kd 100, trunk_kd 30/120/120, swing_kd 10/25/25/20/2/1.5,
    swing ankle kp 300/200) made 80-100 Hz modes of those bodies whose
    damping turned negative with that lag: the robot fell standing with 2 ms
    on the encoders and the IMU (doc/state_estimation.md, sensor delays).
    """

    # back_bkz, back_bky, back_bkx, neck_ay (N m/rad, N m s/rad)
    trunk_kp: np.ndarray = field(default_factory=lambda: np.array([1000., 4000., 4000., 60.]))
    trunk_kd: np.ndarray = field(default_factory=lambda: np.array([15., 60., 60., 0.5]))
    # swing leg hpz, hpx, hpy, kny, aky, akx
    swing_kp: np.ndarray = field(
        default_factory=lambda: np.array([800., 1500., 1500., 1500., 75., 50.]))
    swing_kd: np.ndarray = field(
        default_factory=lambda: np.array([5., 12., 12., 10., 1., 0.75]))
    # joint damping added on the force-controlled stance legs
    stance_kd: np.ndarray = field(
        default_factory=lambda: np.array([5., 5., 5., 5., 2., 2.]))
    # pelvis height (1/s^2, 1/s) and orientation (N m/rad, N m s/rad) of the stance wrench
    height_kp: float = 100.0
    height_kd: float = 20.0
    tilt_kp: float = 2000.0
    tilt_kd: float = 100.0
    yaw_kp: float = 1000.0
    yaw_kd: float = 50.0
    # swing foot task-space tracker on x, y (1/s^2, 1/s)
    foot_kp: float = 400.0
    foot_kd: float = 40.0


@dataclass
class ControllerOutput:
    """What the controller commanded at the last tick (for logging and plots)."""

    t: float = 0.0
    u: np.ndarray = field(default_factory=lambda: np.zeros(2))             # eq. 20
    com_state: np.ndarray = field(default_factory=lambda: np.zeros(4))     # measured x
    zmp_desired: np.ndarray = field(default_factory=lambda: np.zeros(2))   # x - z/g u
    zmp_command: np.ndarray = field(default_factory=lambda: np.zeros(2))   # within the soles
    ground_force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    pelvis_yaw: float = 0.0
    foot_targets: Dict[str, np.ndarray] = field(default_factory=dict)   # (x, y, z, yaw)
    q_desired: np.ndarray = field(default_factory=lambda: np.zeros(len(ACTUATED_JOINTS)))
    torques: np.ndarray = field(default_factory=lambda: np.zeros(len(ACTUATED_JOINTS)))
    support: tuple = ()
    ik_exact: bool = True


class WalkingController:
    """The pure whole-body walking controller (no ROS, no PyBullet)."""

    def __init__(self, model: Optional[RobotModel] = None, control_period: float = 0.002,
                 com_height: float = WALK_COM_HEIGHT,
                 pelvis_height: float = WALK_PELVIS_HEIGHT,
                 feedback_gain_scale: float = 1.0, foot_tracking_gain_scale: float = 1.0,
                 step_height: float = 0.07, gains: Optional[ControllerGains] = None,
                 cop_margin: float = 0.015):
        """Set the control period (s), heights (m), gain scales and gains."""
        for name, value in (('control_period', control_period), ('com_height', com_height),
                            ('pelvis_height', pelvis_height), ('step_height', step_height)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be positive, got {value}')
        for name, value in (('feedback_gain_scale', feedback_gain_scale),
                            ('foot_tracking_gain_scale', foot_tracking_gain_scale),
                            ('cop_margin', cop_margin)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be >= 0, got {value}')
        self.model = model or load_model()
        self.kinematics = BodyKinematics(self.model)
        self.legs = self.kinematics.legs
        self.dt = float(control_period)
        self.com_height = float(com_height)
        self.pelvis_height = float(pelvis_height)
        self.feedback_gain_scale = float(feedback_gain_scale)
        self.foot_tracking_gain_scale = float(foot_tracking_gain_scale)
        self.step_height = float(step_height)
        self.gains = gains or ControllerGains()
        self.efforts = self.model.efforts()
        self.mass = self.model.total_mass
        self._lower = self.model.lower_limits()
        self._upper = self.model.upper_limits()
        self._joint_torques = JointTorques(self.model, self.legs, self.gains, self.efforts)
        self._half_length, self._half_width = sole_half_extents(cop_margin)
        self.touchdowns: List[Touchdown] = []
        self.output = ControllerOutput()
        self._initialised = False

    def _set_gain_lists(self) -> None:
        """Cache the joint gains of ``self.gains`` for the scalar torque code."""
        self._joint_torques.set_gains(self.gains)

    # ---- state -----------------------------------------------------------------
    def reset(self, state) -> None:
        """Start from a sensed state: both feet held where they are."""
        self._holds = {}
        for side in SIDES:
            pos = state.sole_positions[side]
            self._holds[side] = np.array([pos[0], pos[1], 0.0,
                                          yaw_of(state.sole_rotations[side])])
        self._trackers: Dict[str, SwingTracker] = {}
        self._swing_phase = None
        self._last_support = ('left', 'right')
        self._q_des_prev = np.asarray(state.q, dtype=float).copy()
        self.touchdowns = []
        self._initialised = True

    @property
    def foot_holds(self) -> Dict[str, np.ndarray]:
        """Return the held (x, y, z, yaw) of each foot (stance or last lift-off)."""
        return {side: hold.copy() for side, hold in self._holds.items()}

    # ---- the control tick ----------------------------------------------------------
    def update(self, state, reference: ReferenceSample, schedule) -> np.ndarray:
        """Return the joint torques (ACTUATED_JOINTS order) for this tick."""
        if not self._initialised:
            self.reset(state)
        t = reference.t
        phase = schedule.phase_at(t)
        self._contact_events(state, phase)
        support = tuple(phase.support)
        # 1. LQR feedback from the measured COM (eq. 20), scaled about the nominal
        x_meas = np.array([state.com_position[0], state.com_position[1],
                           state.com_velocity[0], state.com_velocity[1]])
        x_nom = np.concatenate([reference.com, reference.com_velocity])
        u = reference.control(x_nom + self.feedback_gain_scale * (x_meas - x_nom))
        # 2. the COP that gives the measured COM the acceleration u (LIPM, eq. 2),
        #    limited to the soles in support
        zmp_des = x_meas[:2] - self.com_height / GRAVITY * u
        points, shares, zmp = distribute_cop(zmp_des, support, self._holds,
                                             self._half_length, self._half_width)
        # 3. stance wrench: vertical force for the pelvis height, horizontal force
        #    through the COM from the achieved COP, orientation moment on the trunk
        targets = {side: (self._swing_target(side, phase, t, state) if side == phase.swing_side
                          else self._holds[side]) for side in SIDES}
        yaw = math.atan2(math.sin(targets['left'][3]) + math.sin(targets['right'][3]),
                         math.cos(targets['left'][3]) + math.cos(targets['right'][3]))
        force, moment = stance_wrench(state, zmp, yaw, self.gains, self.mass,
                                      self.pelvis_height)
        # 4. swing leg IK from the measured pelvis pose, joint PD; stance legs J^T
        q_des = np.array(state.q, dtype=float)
        q_des[:4] = 0.0
        exact = True
        for side in SIDES:
            if side in support:
                continue
            x, y, z, foot_yaw = targets[side]
            q_leg, ok = self.legs[side].ik(state.pelvis_position, state.pelvis_rotation,
                                           np.array([x, y, z]), rot_z(foot_yaw))
            exact = exact and ok
            q_des[LEG_SLICE[side]] = q_leg
        q_des = np.clip(q_des, self._lower, self._upper)
        qd_des = (q_des - self._q_des_prev) / self.dt
        self._q_des_prev = q_des
        tau = self._joint_torques(state, q_des, qd_des, support, points, shares, force, moment)
        self.output = ControllerOutput(
            t=t, u=u, com_state=x_meas, zmp_desired=zmp_des, zmp_command=zmp,
            ground_force=force, pelvis_yaw=yaw,
            foot_targets={s: np.array(targets[s]) for s in SIDES},
            q_desired=q_des, torques=tau, support=support, ik_exact=exact)
        return tau

    def _contact_events(self, state, phase) -> None:
        """Record touchdowns (hold the sensed pose) and lift-offs (start a tracker)."""
        support = tuple(phase.support)
        for side in SIDES:
            was, now = side in self._last_support, side in support
            if now and not was:            # touchdown: hold the sensed sole pose
                pos = state.sole_positions[side]
                sensed = np.array([pos[0], pos[1], yaw_of(state.sole_rotations[side])])
                self._holds[side] = np.array([sensed[0], sensed[1], 0.0, sensed[2]])
                self._trackers.pop(side, None)
                swing = self._swing_phase
                if swing is not None and swing.swing_side == side:
                    planned = swing.swing_target
                    self.touchdowns.append(Touchdown(
                        swing.step_index, side, state.time,
                        np.array([planned.x, planned.y, planned.yaw]), sensed))
            elif was and not now:          # lift-off: track from the held pose
                self._trackers[side] = self._new_tracker(side, state)
        if phase.swing_side is not None:
            self._swing_phase = phase
        self._last_support = support

    def _new_tracker(self, side: str, state) -> SwingTracker:
        """Start a swing tracker at the held foot, at rest in the world."""
        scale = self.foot_tracking_gain_scale
        return start_swing_tracker(self._holds[side], state, scale * self.gains.foot_kp,
                                   scale * self.gains.foot_kd)

    def _swing_target(self, side: str, phase, t: float, state) -> np.ndarray:
        """Return the commanded swing sole (x, y, z, yaw) at time t (robot.swing_foot)."""
        tracker = self._trackers.get(side)
        if tracker is None:
            tracker = self._trackers[side] = self._new_tracker(side, state)
        return swing_sole_target(self._holds[side], phase, t, state, tracker, self.dt,
                                 self.step_height)
