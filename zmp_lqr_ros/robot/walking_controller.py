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
"""

from dataclasses import dataclass, field
import math
from typing import Dict, List, Optional

import numpy as np

from zmp_lqr_ros.robot.contact_model import Touchdown
from zmp_lqr_ros.robot.leg_ik import BodyKinematics, rot_z, wrap_angle, yaw_of
from zmp_lqr_ros.robot.model import (
    ACTUATED_JOINTS, LEG_SLICE, load_model, RobotModel, SIDES, SOLE_X_RANGE,
    SOLE_Y_RANGE_LEFT, TRUNK_JOINTS, WALK_COM_HEIGHT, WALK_PELVIS_HEIGHT)

GRAVITY = 9.81
#: COM hold gain (about K1 of ZmpLqr(1.14, I, 1e-3 I)) for ReferenceSample.hold.
HOLD_K1 = np.array([[-8.3, 0.0, -5.7, 0.0], [0.0, -8.3, 0.0, -5.7]])


@dataclass
class ReferenceSample:
    """
    The planner's outputs at time t, as the ROS messages carry them.

    com/com_velocity/com_acceleration: nominal COM (2,) each (com_reference);
    zmp: desired ZMP y_d(t) (2,); k2 (2,), s2 (4,), K1 (2, 4), S1 (4, 4) and
    zmp_final (2,) from lqr_gains.
    """

    t: float
    com: np.ndarray
    com_velocity: np.ndarray
    com_acceleration: np.ndarray
    zmp: np.ndarray
    k2: np.ndarray
    s2: np.ndarray
    K1: np.ndarray
    S1: np.ndarray
    zmp_final: np.ndarray

    _SHAPES = (('com', (2,)), ('com_velocity', (2,)), ('com_acceleration', (2,)),
               ('zmp', (2,)), ('k2', (2,)), ('s2', (4,)), ('K1', (2, 4)), ('S1', (4, 4)),
               ('zmp_final', (2,)))

    def __post_init__(self):
        self.t = float(self.t)
        if not math.isfinite(self.t):
            raise ValueError('reference time must be finite')
        total = 0.0
        for name, shape in self._SHAPES:
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape != shape:
                raise ValueError(f'reference {name} must have shape {shape}, got {value.shape}')
            total += np.add.reduce(value, axis=None)
            setattr(self, name, value)
        if not math.isfinite(total):     # NaN or inf anywhere makes the sum non-finite
            for name, _ in self._SHAPES:
                if not math.isfinite(getattr(self, name).sum()):
                    raise ValueError(f'reference {name} must be finite')

    @classmethod
    def trusted(cls, t, com, com_velocity, com_acceleration, zmp, k2, s2, K1, S1, zmp_final
                ) -> 'ReferenceSample':
        """Build a sample from float arrays of the right shapes without checking them."""
        sample = cls.__new__(cls)
        sample.t, sample.com, sample.com_velocity = t, com, com_velocity
        sample.com_acceleration, sample.zmp, sample.k2, sample.s2 = com_acceleration, zmp, k2, s2
        sample.K1, sample.S1, sample.zmp_final = K1, S1, zmp_final
        return sample

    @classmethod
    def hold(cls, t: float, point, K1: Optional[np.ndarray] = None,
             S1: Optional[np.ndarray] = None) -> 'ReferenceSample':
        """
        Return a sample that holds the COM over ``point`` (2,) (standing still).

        With k2 = s2 = 0 and zmp_final = point, eq. 20 is u = K1 (x - [point; 0]).
        K1 defaults to HOLD_K1 (about the LQR gain of the walking defaults).
        """
        point = np.asarray(point, dtype=float).reshape(2)
        zero2 = np.zeros(2)
        return cls(t, point, zero2, zero2, point, zero2, np.zeros(4),
                   HOLD_K1 if K1 is None else K1, np.eye(4) if S1 is None else S1, point)

    def control(self, x: np.ndarray) -> np.ndarray:
        """Return u = K1 (x - [zmp_final; 0]) + k2 (eq. 20)."""
        xbar = np.asarray(x, dtype=float).copy()
        xbar[:2] -= self.zmp_final
        return self.K1 @ xbar + self.k2


def sample_plan(plan, t: float) -> ReferenceSample:
    """Return the ReferenceSample of a ``zmp_lqr_ros.lqr`` plan at time t."""
    state = plan.com_state(t)
    return ReferenceSample(
        t=t, com=state[:2], com_velocity=state[2:], com_acceleration=plan.com_acceleration(t),
        zmp=plan.zmp(t), k2=plan.k2(t), s2=plan.s2(t), K1=plan.lqr.K1, S1=plan.lqr.S1,
        zmp_final=plan.zmp_final)


class PlanSampler:
    """
    ReferenceSamples of a ``zmp_lqr_ros.lqr`` plan, tabulated once on a grid.

    Evaluating the closed-form plan costs far more than a control tick can
    afford; like the ROS bridge (which interpolates the published messages)
    this samples the plan every ``dt`` seconds up to ``horizon`` seconds past
    t_final and interpolates linearly in between (COM, ZMP and gains).
    """

    def __init__(self, plan, dt: float = 0.002, horizon: float = 10.0):
        """Tabulate the plan on [breaks[0], t_final + horizon] every dt seconds."""
        if not (dt > 0.0 and math.isfinite(dt)):
            raise ValueError(f'dt must be positive, got {dt}')
        self.plan = plan
        self.t0 = float(plan.breaks[0])
        self.dt = float(dt)
        times = np.arange(self.t0, plan.t_final + horizon + dt, dt)
        self._table = np.hstack([plan.com_state(times), plan.com_acceleration(times),
                                 plan.zmp(times), plan.k2(times), plan.s2(times)])
        self._last = len(times) - 1
        self.K1 = np.array(plan.lqr.K1, dtype=float)
        self.S1 = np.array(plan.lqr.S1, dtype=float)
        self.zmp_final = np.array(plan.zmp_final, dtype=float)

    def __call__(self, t: float) -> ReferenceSample:
        """Return the sample at time t (clamped to the table)."""
        x = (float(t) - self.t0) / self.dt
        if x <= 0.0:
            row = self._table[0]
        elif x >= self._last:
            row = self._table[self._last]
        else:
            i = int(x)
            f = x - i
            row = (1.0 - f) * self._table[i] + f * self._table[i + 1]
        return ReferenceSample.trusted(t, row[0:2], row[2:4], row[4:6], row[6:8], row[8:10],
                                       row[10:14], self.K1, self.S1, self.zmp_final)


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


def minimum_jerk(s: float):
    """Return h(s) = 10 s^3 - 15 s^4 + 6 s^5 and dh/ds, s clipped to [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return s * s * s * (10.0 + s * (-15.0 + 6.0 * s)), 30.0 * s * s * (1.0 - s) ** 2


class SwingTracker:
    """Second-order task-space tracker of the swing-foot x, y reference."""

    def __init__(self, position, kp: float, kd: float):
        """Start at rest at ``position`` (2,) with gains kp (1/s^2), kd (1/s)."""
        self.position = np.array(position, dtype=float)
        self.velocity = np.zeros(2)
        self.kp = float(kp)
        self.kd = float(kd)

    def update(self, reference, reference_velocity, dt: float) -> np.ndarray:
        """Advance dt toward the reference (semi-implicit Euler); return the position."""
        acc = (self.kp * (np.asarray(reference) - self.position)
               + self.kd * (np.asarray(reference_velocity) - self.velocity))
        self.velocity = self.velocity + dt * acc
        self.position = self.position + dt * self.velocity
        return self.position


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
        self._trunk_setup()
        self._trunk_tuples = [(tuple(arm.tolist()), tuple(axis.tolist()), float(mass))
                              for arm, axis, mass in self._trunk]
        self._set_gain_lists()
        x_lo, x_hi = SOLE_X_RANGE
        y_lo, y_hi = SOLE_Y_RANGE_LEFT
        # sole rectangle around the sole centre, shrunk by the margin
        self._half_length = max(0.5 * (x_hi - x_lo) - cop_margin, 0.0)
        self._half_width = max(0.5 * (y_hi - y_lo) - cop_margin, 0.0)
        self.touchdowns: List[Touchdown] = []
        self.output = ControllerOutput()
        self._initialised = False

    def _set_gain_lists(self) -> None:
        """Cache the joint gains as float lists for the scalar torque code."""
        g = self.gains
        self._trunk_kp = [float(v) for v in g.trunk_kp]
        self._trunk_kd = [float(v) for v in g.trunk_kd]
        self._swing_kp = [float(v) for v in g.swing_kp]
        self._swing_kd = [float(v) for v in g.swing_kd]
        self._stance_kd = [float(v) for v in g.stance_kd]

    def _trunk_setup(self) -> None:
        """Precompute the upper-body gravity moments for the back and neck joints."""
        model = self.model
        self._trunk = []
        for name in TRUNK_JOINTS:
            joint = model.joint(name)
            links = model.subtree_links(joint.child)
            mass = sum(model.links[n].mass for n in links)
            com = sum(model.links[n].mass * (model.link_origin_zero(n) + model.links[n].com)
                      for n in links) / mass
            self._trunk.append((com - model.link_origin_zero(joint.child),
                                np.array(joint.axis), mass))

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
        points, shares, zmp = self._distribute_cop(zmp_des, support)
        # 3. stance wrench: vertical force for the pelvis height, horizontal force
        #    through the COM from the achieved COP, orientation moment on the trunk
        targets = {side: (self._swing_target(side, phase, t, state) if side == phase.swing_side
                          else self._holds[side]) for side in SIDES}
        yaw = math.atan2(math.sin(targets['left'][3]) + math.sin(targets['right'][3]),
                         math.cos(targets['left'][3]) + math.cos(targets['right'][3]))
        force, moment = self._stance_wrench(state, zmp, yaw)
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
        tau = self._torques(state, q_des, qd_des, support, points, shares, force, moment)
        self.output = ControllerOutput(
            t=t, u=u, com_state=x_meas, zmp_desired=zmp_des, zmp_command=zmp,
            ground_force=force, pelvis_yaw=yaw,
            foot_targets={s: np.array(targets[s]) for s in SIDES},
            q_desired=q_des, torques=tau, support=support, ik_exact=exact)
        return tau

    def _distribute_cop(self, zmp_des, support):
        """Split the desired COP over the support soles; return points, shares, COP."""
        if len(support) == 1:
            side = support[0]
            point = self._clip_to_sole(side, zmp_des)
            return {side: point}, {side: 1.0}, point[:2]
        pl, pr = self._holds['left'][:2], self._holds['right'][:2]
        d = pl - pr
        alpha = float(np.clip((zmp_des - pr) @ d / max(d @ d, 1e-9), 0.0, 1.0))
        centre = alpha * pl + (1.0 - alpha) * pr
        offset = zmp_des - centre
        points = {side: self._clip_to_sole(side, self._holds[side][:2] + offset)
                  for side in SIDES}
        zmp = alpha * points['left'][:2] + (1.0 - alpha) * points['right'][:2]
        return points, {'left': alpha, 'right': 1.0 - alpha}, zmp

    def _stance_wrench(self, state, zmp, yaw):
        """Return the total ground force (3,) and trunk moment (3,) to apply."""
        g = self.gains
        height = float(state.pelvis_position[2])
        fz = self.mass * (GRAVITY + g.height_kp * (self.pelvis_height - height)
                          - g.height_kd * float(state.pelvis_velocity[2]))
        fz = max(fz, 0.0)
        cx, cy, cz = state.com_position.tolist()
        lever = max(cz, 0.3)
        force = np.array([fz * (cx - zmp[0]) / lever, fz * (cy - zmp[1]) / lever, fz])
        # orientation error E = Rz(yaw)^T R of the pelvis against upright with the
        # commanded yaw; its small-angle rotation vector, rotated back to the world
        (r00, r01, r02), (r10, r11, r12), (r20, r21, _) = state.pelvis_rotation.tolist()
        c, s = math.cos(yaw), math.sin(yaw)
        e21, e12 = r21, -s * r02 + c * r12
        e02, e20 = c * r02 + s * r12, r20
        e10, e01 = -s * r00 + c * r10, c * r01 + s * r11
        v0, v1, v2 = 0.5 * (e21 - e12), 0.5 * (e02 - e20), 0.5 * (e10 - e01)
        wx, wy, wz = c * v0 - s * v1, s * v0 + c * v1, v2
        ox, oy, oz = state.pelvis_angular_velocity.tolist()
        moment = np.array([-g.tilt_kp * wx - g.tilt_kd * ox, -g.tilt_kp * wy - g.tilt_kd * oy,
                           -g.yaw_kp * wz - g.yaw_kd * oz])
        return force, moment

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
        tracker = SwingTracker(self._holds[side][:2] - state.pelvis_position[:2],
                               scale * self.gains.foot_kp, scale * self.gains.foot_kd)
        tracker.velocity = -np.array(state.pelvis_velocity[:2], dtype=float)
        return tracker

    def _swing_target(self, side: str, phase, t: float, state) -> np.ndarray:
        """
        Return the commanded swing sole (x, y, z, yaw) at time t.

        The x, y tracker works on the foot position relative to the measured
        pelvis (like a leg servo): with weak gains the foot lags its reference
        and is dragged along by the pelvis sway.
        """
        start = self._holds[side]
        goal = phase.swing_target
        duration = max(phase.end - phase.start, 1e-6)
        s = (t - phase.start) / duration
        # x, y, yaw travel in the middle 80 % of the swing; z lifts and lands
        s_xy = (s - 0.1) / 0.8
        h, dh = minimum_jerk(s_xy)
        dh = dh / (0.8 * duration) if 0.0 < s_xy < 1.0 else 0.0
        delta = np.array([goal.x - start[0], goal.y - start[1]])
        pelvis = state.pelvis_position[:2]
        ref = start[:2] + h * delta - pelvis
        ref_vel = dh * delta - state.pelvis_velocity[:2]
        tracker = self._trackers.get(side)
        if tracker is None:
            tracker = self._trackers[side] = self._new_tracker(side, state)
        xy = tracker.update(ref, ref_vel, self.dt) + pelvis
        sc = min(max(s, 0.0), 1.0)
        z = self.step_height * 64.0 * sc ** 3 * (1.0 - sc) ** 3
        yaw = start[3] + h * wrap_angle(goal.yaw - start[3])
        return np.array([xy[0], xy[1], z, yaw])

    def _torques(self, state, q_des, qd_des, support, points, shares, force, moment
                 ) -> np.ndarray:
        """Return the joint torques, clipped to the effort limits (scalar code)."""
        q, qd = state.q.tolist(), state.qd.tolist()
        qdes, qddes = q_des.tolist(), qd_des.tolist()
        r0 = tuple(state.pelvis_rotation.ravel().tolist())
        p0 = tuple(state.pelvis_position.tolist())
        tau = [0.0] * len(ACTUATED_JOINTS)
        # trunk: PD to upright plus the gravity of the links above each joint
        for i, (arm, axis, mass) in enumerate(self._trunk_tuples):
            ax, ay = r0[0] * arm[0] + r0[1] * arm[1] + r0[2] * arm[2], \
                r0[3] * arm[0] + r0[4] * arm[1] + r0[5] * arm[2]
            wx, wy = r0[0] * axis[0] + r0[1] * axis[1] + r0[2] * axis[2], \
                r0[3] * axis[0] + r0[4] * axis[1] + r0[5] * axis[2]
            tau[i] = (self._trunk_kp[i] * (qdes[i] - q[i]) + self._trunk_kd[i] * (qddes[i] - qd[i])
                      + mass * GRAVITY * (wx * ay - wy * ax))
        force_l, moment_l = force.tolist(), moment.tolist()
        for side in SIDES:
            sl = LEG_SLICE[side]
            start = sl.start
            wrench = None
            if side in support:
                share = shares.get(side, 0.0)
                if share > 0.0:
                    wrench = [share * v for v in force_l] + [share * v for v in moment_l] + \
                        points[side].tolist()
                kd = self._stance_kd
                pd = [-kd[j] * qd[start + j] for j in range(6)]
            else:
                kp, kd = self._swing_kp, self._swing_kd
                pd = [kp[j] * (qdes[start + j] - q[start + j])
                      + kd[j] * (qddes[start + j] - qd[start + j]) for j in range(6)]
            static = self._leg_static_torques(side, q[sl], p0, r0, wrench)
            for j in range(6):
                tau[start + j] = pd[j] + static[j]
        return np.clip(np.array(tau), -self.efforts, self.efforts)

    def _leg_static_torques(self, side, q, p0, r0, wrench):
        """
        Return the leg torques that hold its links against gravity and apply a foot wrench.

        tau_j = -a_j . [sum over the links distal to joint j of (c_l - p_j) x m_l g
        + (c - p_j) x f + m] for the ground wrench (f at point c, moment m) on
        the foot, i.e. tau = -J^T w plus gravity compensation (scalar code).
        """
        leg = self.legs[side]
        positions, axes, coms, _, _ = leg.frame_tuples(q, p0, r0)
        out = [0.0] * 6
        cwx = cwy = ws = 0.0
        if wrench is not None:
            fx, fy, fz, nx, ny, nz, cx, cy, cz = wrench
        for j in range(5, -1, -1):
            w = -GRAVITY * leg._masses[j]       # link j is the child of joint j
            com = coms[j]
            cwx += com[0] * w
            cwy += com[1] * w
            ws += w
            px, py, pz = positions[j]
            mx = cwy - py * ws
            my = px * ws - cwx
            mz = 0.0
            if wrench is not None:
                rx, ry, rz = cx - px, cy - py, cz - pz
                mx += ry * fz - rz * fy + nx
                my += rz * fx - rx * fz + ny
                mz += rx * fy - ry * fx + nz
            ax, ay, az = axes[j]
            out[j] = -(ax * mx + ay * my + az * mz)
        return out

    def _clip_to_sole(self, side: str, point) -> np.ndarray:
        """Return a ground point clipped into the held sole rectangle of a foot."""
        x, y, _, yaw = self._holds[side]
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = point[0] - x, point[1] - y
        lx = min(max(c * dx + s * dy, -self._half_length), self._half_length)
        ly = min(max(-s * dx + c * dy, -self._half_width), self._half_width)
        return np.array([x + c * lx - s * ly, y + s * lx + c * ly, 0.0])
