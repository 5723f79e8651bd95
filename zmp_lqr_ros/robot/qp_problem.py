"""
The fixed-size QP of one control tick: its weights, the COM Hamiltonian (eq. 15), its matrices.

x = [vd (22); beta (32)]: the generalized accelerations (Pinocchio's
free-flyer convention, robot.dynamics) and the friction-cone edge weights at
the four corners of each sole (robot.contact_model). ProxQP's form
min 1/2 x^T H x + g^T x, A x = b, lower <= C x <= upper, with

* A x = b: the 6 floating-base rows of M vd + h = G beta, G = J_c^T W;
* C rows 0-15: torques tau = M_a vd + h_a - G_a beta within the URDF effort
  limits; rows 16-27: stance soles do not accelerate, J vd + Jdot v =
  -stance_kd J v (lower = upper; +-inf for a swing sole); rows 28-59:
  beta >= 0 at stance soles, beta = 0 at swing soles (contacts switch by
  bounds, never by the QP's size);
* cost: the Hamiltonian of eq. 15 in u = cdd_xy = J_com,xy vd + Jdot_com v
  (:func:`com_hamiltonian`), weighted tasks (swing sole, pelvis orientation,
  COM height, posture) and small vd / beta regularization.

Every matrix is allocated once and filled in place each tick. The
formulation, with every weight: doc/qp_controller.md.
"""

from dataclasses import dataclass
import math
from typing import Dict, Tuple

import numpy as np
import pinocchio as pin

from zmp_lqr_ros.contact_schedule import EARLY_TOUCHDOWN_FRACTION
from zmp_lqr_ros.robot.contact_model import (
    BETAS_PER_SOLE, cone_edges, sole_contact_points, SoleCone, SwingPath)
from zmp_lqr_ros.robot.dynamics import WholeBodyDynamics
from zmp_lqr_ros.robot.model import nominal_joint_positions, SIDES
from zmp_lqr_ros.robot.reference_sample import ReferenceSample
from zmp_lqr_ros.robot.rotations import rot_z, yaw_of

INFINITY = 1e20
NV = 22
NB = 2 * BETAS_PER_SOLE
N_TORQUE = 16


@dataclass
class QpGains:
    """
    Every weight and gain of the QP controller (units: accelerations in m/s^2, rad/s^2).

    Weights multiply squared acceleration errors, except ``com_weight``,
    which multiplies the Hamiltonian (its curvature in u is R1 = R + D^T Q D,
    about 0.0145 I for the walking defaults, so 1000 weighs u like a task
    of weight ~15).
    """

    com_weight: float = 1000.0
    # swing sole: x, y PD (scaled by foot_tracking_gain_scale, no feedforward, like the
    # J^T controller's swing tracker); z and orientation PD plus the path's feedforward
    swing_weight: float = 10.0
    swing_xy_kp: float = 400.0
    swing_xy_kd: float = 40.0
    swing_z_kp: float = 400.0
    swing_z_kd: float = 40.0
    swing_rotation_kp: float = 300.0
    swing_rotation_kd: float = 35.0
    # pelvis orientation (upright, yaw = the feet's mean yaw): soft, so that the QP may
    # tilt the trunk to move the COM further than the soles allow (the hip strategy)
    pelvis_weight: float = 0.3
    pelvis_kp: float = 50.0
    pelvis_kd: float = 15.0
    # whole-body COM height (the LIPM's constant height)
    height_weight: float = 10.0
    height_kp: float = 100.0
    height_kd: float = 20.0
    # joint posture (nominal walking posture; back and neck upright)
    posture_weight_trunk: float = 0.01
    posture_weight_legs: float = 0.01
    posture_kp: float = 25.0
    posture_kd: float = 10.0
    # regularization
    acceleration_weight: float = 1e-4
    force_weight: float = 1e-7
    # stance soles: J vd + Jdot v = -stance_kd J v (damps the touchdown velocity)
    stance_kd: float = 10.0
    # friction: mu used = friction_margin * the simulator's mu; the cone's corners lie
    # cop_margin (m) inside the sole's (model errors and pushes must not roll the foot)
    friction_margin: float = 0.7
    cop_margin: float = 0.015
    # contact roles: sensed contact above this normal force (N); an early touchdown
    # counts after this fraction of the swing; late: descend at this speed to this depth
    contact_force: float = 50.0
    early_touchdown_fraction: float = EARLY_TOUCHDOWN_FRACTION
    # a stance foot below release_force (N) within bounce_window (s) of its touchdown
    # bounced: it is in the air again and lands anew
    release_force: float = 20.0
    bounce_window: float = 0.2
    descent_speed: float = 0.2
    max_descent: float = 0.05
    # fallback: hold the last QP torques for at most this long (s), then static torques
    fallback_hold: float = 0.01
    fallback_kd: float = 5.0
    # ProxQP
    eps_abs: float = 1e-5
    max_iter: int = 200


def lqr_terms(S1: np.ndarray, K1: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """
    Return R1 (eq. 12) and N^T (eq. 14) recovered from S1 and K1 = -R1^-1 (N^T + B^T S1).

    N = C^T Q D has zero velocity rows, so the velocity columns give
    R1 = -S1_vv K1_v^-1 and then N^T = -R1 K1 - B^T S1: the planner's Q and
    R come with the gains it publishes.
    """
    R1 = -S1[2:, 2:] @ np.linalg.inv(K1[:, 2:])
    R1 = 0.5 * (R1 + R1.T)
    NT = -R1 @ K1 - S1[2:, :]
    NT[:, 2:] = 0.0
    return R1, NT


def com_hamiltonian(reference: ReferenceSample, x: np.ndarray, R1: np.ndarray,
                    NT: np.ndarray) -> np.ndarray:
    """
    Return g_u with H(u) = u^T R1 u + g_u^T u + const, the Hamiltonian of eq. 15.

    H = (y - y_d)^T Q (y - y_d) + u^T R u + (2 S1 xbar + s2)^T (A xbar + B u),
    y = C x + D u, xbar = x - [y_f; 0]: g_u = 2 (N^T xbar - D^T Q ybar_d)
    + B^T (2 S1 xbar + s2), with D^T Q = the position columns of N^T.
    Unconstrained, argmin H = -R1^-1 g_u / 2 = K1 xbar + k2 (eq. 20).
    """
    xbar = np.array(x, dtype=float)
    xbar[:2] -= reference.zmp_final
    ybar = reference.zmp - reference.zmp_final
    return (2.0 * (NT @ xbar - NT[:, :2] @ ybar)
            + 2.0 * reference.S1[2:, :] @ xbar + reference.s2[2:])


class QpProblem:
    """The QP's matrices for the robot, filled in place by :meth:`build` each tick."""

    def __init__(self, gains: QpGains, dynamics: WholeBodyDynamics, friction: float,
                 com_height: float):
        """Allocate the fixed-size QP: n = 54, 6 equalities, 60 inequality rows."""
        self.gains = gains
        self.dyn = dynamics
        self.com_height = float(com_height)
        self.efforts = dynamics.effort_limits.copy()
        self.edges = cone_edges(gains.friction_margin * float(friction))
        self.cones = {side: SoleCone(sole_contact_points(side, gains.cop_margin), self.edges)
                      for side in SIDES}
        self._q_nominal = nominal_joint_positions()
        self.paths: Dict[str, SwingPath] = {}
        self.foot_tracking_gain_scale = 1.0
        self._posture_weight = np.full(N_TORQUE, gains.posture_weight_legs)
        self._posture_weight[:4] = gains.posture_weight_trunk
        n = NV + NB
        self.n_in = N_TORQUE + 12 + NB
        self.H = np.zeros((n, n))
        self.g = np.zeros(n)
        self.A = np.zeros((6, n))
        self.b = np.zeros(6)
        self.C = np.zeros((self.n_in, n))
        self.lower = np.zeros(self.n_in)
        self.upper = np.zeros(self.n_in)
        self.C[28:, NV:] = np.eye(NB)
        self.W = {side: np.zeros((6, BETAS_PER_SOLE)) for side in SIDES}
        self.G = np.zeros((NV, NB))       # J_c^T W: generalized force of beta
        # task rows on vd: COM height (1), pelvis rotation (3), two soles (12), posture (16)
        self.tasks = np.zeros((32, NV))
        self.task_target = np.zeros(32)
        self.task_weight = np.zeros(32)
        self.tasks[16:, 6:] = np.eye(N_TORQUE)
        self._acceleration_regularization = 2.0 * gains.acceleration_weight * np.eye(NV)
        self.H[NV:, NV:] = 2.0 * gains.force_weight * np.eye(NB)

    def build(self, state, stance: Dict[str, bool], t: float, R1: np.ndarray,
              g_u: np.ndarray, paths: Dict[str, SwingPath], foot_tracking_gain_scale: float
              ) -> None:
        """Fill H, g, A, b, C, lower, upper in place for this tick (dyn updated to state)."""
        self.paths = paths
        self.foot_tracking_gain_scale = foot_tracking_gain_scale
        dyn, gains = self.dyn, self.gains
        H, g, G = self.H, self.g, self.G
        for i, side in enumerate(SIDES):
            W = self.cones[side].wrench_basis(dyn.sole_rotation[side], self.W[side])
            G[:, i * BETAS_PER_SOLE:(i + 1) * BETAS_PER_SOLE] = dyn.sole_jacobian[side].T @ W
        # dynamics: floating-base rows are equalities, actuated rows are the torque limits
        self.A[:, :NV] = dyn.M[:6]
        self.A[:, NV:] = -G[:6]
        self.b[:] = -dyn.h[:6]
        C, lower, upper = self.C, self.lower, self.upper
        C[:N_TORQUE, :NV] = dyn.M[6:]
        C[:N_TORQUE, NV:] = -G[6:]
        lower[:N_TORQUE] = -self.efforts - dyn.h[6:]
        upper[:N_TORQUE] = self.efforts - dyn.h[6:]
        # stance soles do not accelerate (hard); swing soles: free, no force
        tasks, target, weight = self.tasks, self.task_target, self.task_weight
        for i, side in enumerate(SIDES):
            rows = slice(N_TORQUE + 6 * i, N_TORQUE + 6 * (i + 1))
            J = dyn.sole_jacobian[side]
            C[rows, :NV] = J
            betas = slice(28 + i * BETAS_PER_SOLE, 28 + (i + 1) * BETAS_PER_SOLE)
            task = slice(4 + 6 * i, 10 + 6 * i)
            tasks[task] = J
            if stance[side]:
                level = -dyn.sole_drift[side] - gains.stance_kd * (J @ dyn.v)
                lower[rows] = level
                upper[rows] = level
                lower[betas] = 0.0
                upper[betas] = INFINITY
                weight[task] = 0.0
                target[task] = 0.0
            else:
                lower[rows] = -INFINITY
                upper[rows] = INFINITY
                lower[betas] = 0.0
                upper[betas] = 0.0
                target[task] = self._swing_acceleration(side, J, t) - dyn.sole_drift[side]
                weight[task] = gains.swing_weight
        # COM height, pelvis orientation, posture
        v = dyn.v
        tasks[0] = dyn.J_com[2]
        target[0] = (gains.height_kp * (self.com_height - dyn.com[2])
                     - gains.height_kd * dyn.com_velocity[2] - dyn.com_drift[2])
        weight[0] = gains.height_weight
        tasks[1:4] = dyn.pelvis_jacobian[3:]
        yaw = self._pelvis_yaw(stance, t)
        error = pin.log3(rot_z(yaw) @ state.pelvis_rotation.T)
        target[1:4] = (gains.pelvis_kp * error - gains.pelvis_kd * (dyn.pelvis_jacobian[3:] @ v)
                       - dyn.pelvis_drift[3:])
        weight[1:4] = gains.pelvis_weight
        joints = dyn.joint_v
        target[16:] = (gains.posture_kp * (self._q_nominal - state.q)
                       - gains.posture_kd * v[joints])
        weight[16:] = self._posture_weight
        # H = 2 sum w A^T A + the Hamiltonian's 2 w_com J^T R1 J (+ regularization)
        Jxy = dyn.J_com[:2]
        wc = gains.com_weight
        weighted = tasks * weight[:, None]
        H[:NV, :NV] = 2.0 * (tasks.T @ weighted + wc * (Jxy.T @ R1 @ Jxy))
        H[:NV, :NV] += self._acceleration_regularization
        drift = dyn.com_drift[:2]
        g[:NV] = -2.0 * weighted.T @ target + wc * Jxy.T @ (2.0 * R1 @ drift + g_u)
        g[NV:] = 0.0

    def _swing_acceleration(self, side: str, J: np.ndarray, t: float) -> np.ndarray:
        """Return the desired [linear; angular] acceleration of a swing sole."""
        dyn, gains = self.dyn, self.gains
        path = self.paths.get(side)
        position = dyn.sole_position[side]
        rotation = dyn.sole_rotation[side]
        if path is None:    # a swing foot without a path (held up): hold where it is
            path = self.paths[side] = SwingPath(position, yaw_of(rotation), (
                position[0], position[1], yaw_of(rotation)), t - 1.0, t, 0.0,
                gains.descent_speed, gains.max_descent)
        ref = path(t)
        velocity = J @ dyn.v
        out = np.empty(6)
        scale = self.foot_tracking_gain_scale
        out[:2] = scale * (gains.swing_xy_kp * (ref.position[:2] - position[:2])
                           + gains.swing_xy_kd * (ref.velocity[:2] - velocity[:2]))
        out[2] = (ref.acceleration[2] + gains.swing_z_kp * (ref.position[2] - position[2])
                  + gains.swing_z_kd * (ref.velocity[2] - velocity[2]))
        error = pin.log3(rot_z(ref.yaw) @ rotation.T)
        out[3:] = (gains.swing_rotation_kp * error
                   + gains.swing_rotation_kd * (np.array([0.0, 0.0, ref.yaw_rate])
                                                - velocity[3:]))
        out[5] += ref.yaw_acceleration
        return out

    def _pelvis_yaw(self, stance, t: float) -> float:
        """Return the mean yaw of the feet (stance: sensed; swing: its reference)."""
        s = c = 0.0
        for side in SIDES:
            path = self.paths.get(side)
            yaw = (path(t).yaw if (not stance[side] and path is not None)
                   else yaw_of(self.dyn.sole_rotation[side]))
            s += math.sin(yaw)
            c += math.cos(yaw)
        return math.atan2(s, c)
