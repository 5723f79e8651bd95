"""
The paper's whole-body controller: one QP per tick that descends the ZMP-LQR cost-to-go.

Sec. IV-A of the paper (after Kuindersma, Permenter, Tedrake, ICRA 2014).
Each tick: the dynamics at the sensed state (robot.dynamics), stance or
swing per foot from the schedule and the sensed contact (robot.contact_model),
one dense ProxQP (warm-started, fixed size) of robot.qp_problem, and the
joint torques from its solution; a failed QP gets the documented fallback
and is counted. Formulation, weights, fallback and timings:
doc/qp_controller.md.
"""

from dataclasses import dataclass, field
import math
import time
from typing import Dict, List, Optional, Tuple

import numpy as np
from proxsuite import proxqp

from zmp_lqr_ros.robot.contact_model import (
    BETAS_PER_SOLE, ContactRoles, SwingPath, Touchdown)
from zmp_lqr_ros.robot.dynamics import WholeBodyDynamics
from zmp_lqr_ros.robot.model import GRAVITY, SIDES, WALK_COM_HEIGHT
from zmp_lqr_ros.robot.qp_problem import (
    com_hamiltonian, lqr_terms, N_TORQUE, NB, NV, QpGains, QpProblem)
from zmp_lqr_ros.robot.reference_sample import ReferenceSample
from zmp_lqr_ros.robot.rotations import yaw_of

SOLVED = proxqp.QPSolverOutput.PROXQP_SOLVED
#: The planner's default input weight R (Q = I): for gains that are no LQR's only.
DEFAULT_R = 1e-3


def _finite_state(state) -> bool:
    """Return True if every number of the state the QP uses is finite."""
    reduce = np.add.reduce      # not np.sum: its wrapper costs more than the sums (every tick)
    total = (reduce(state.q) + reduce(state.qd) + reduce(state.pelvis_position)
             + reduce(state.pelvis_rotation, axis=None) + reduce(state.pelvis_velocity)
             + reduce(state.pelvis_angular_velocity) + reduce(state.com_position)
             + reduce(state.com_velocity)
             + sum(c.normal_force for c in state.contacts.values()))
    return math.isfinite(total)


@dataclass
class QpOutput:
    """What the QP controller commanded at the last tick (for logging and tests)."""

    t: float = 0.0
    u: np.ndarray = field(default_factory=lambda: np.zeros(2))      # achieved cdd_xy
    u_lqr: np.ndarray = field(default_factory=lambda: np.zeros(2))  # eq. 20 (unconstrained)
    com_state: np.ndarray = field(default_factory=lambda: np.zeros(4))
    vd: np.ndarray = field(default_factory=lambda: np.zeros(NV))
    beta: np.ndarray = field(default_factory=lambda: np.zeros(NB))
    wrenches: Dict[str, np.ndarray] = field(default_factory=dict)   # [f; m] about the sole
    torques: np.ndarray = field(default_factory=lambda: np.zeros(N_TORQUE))
    support: tuple = ()
    solved: bool = False
    status: str = ''


class QpController:
    """The pure whole-body QP controller (no ROS, no PyBullet)."""

    def __init__(self, control_period: float = 0.002, com_height: float = WALK_COM_HEIGHT,
                 feedback_gain_scale: float = 1.0, foot_tracking_gain_scale: float = 1.0,
                 step_height: float = 0.07, friction: float = 1.0,
                 gains: Optional[QpGains] = None, dynamics: Optional[WholeBodyDynamics] = None,
                 history: int = 4096):
        """Set the period (s), COM height (m), gain scales, step height, ground friction."""
        for name, value in (('control_period', control_period), ('com_height', com_height),
                            ('step_height', step_height), ('friction', friction)):
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be positive, got {value}')
        for name, value in (('feedback_gain_scale', feedback_gain_scale),
                            ('foot_tracking_gain_scale', foot_tracking_gain_scale)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be >= 0, got {value}')
        self.dt = float(control_period)
        self.com_height = float(com_height)
        self.feedback_gain_scale = float(feedback_gain_scale)
        self.foot_tracking_gain_scale = float(foot_tracking_gain_scale)
        self.step_height = float(step_height)
        self.gains = gains or QpGains()
        self.dyn = dynamics or WholeBodyDynamics()
        self.mass = self.dyn.total_mass
        self.problem = QpProblem(self.gains, self.dyn, friction, com_height)
        self.efforts = self.problem.efforts
        self._torque_tolerance = 1.01 * self.efforts + 1e-3
        self.roles = ContactRoles(self.gains.contact_force, self.gains.early_touchdown_fraction,
                                  self.gains.release_force, self.gains.bounce_window)
        self.qp = None
        self.qp_failures = 0
        self.solve_ms = np.zeros(history)
        self.solve_count = 0
        self.touchdowns: List[Touchdown] = []
        self.output = QpOutput()
        self._lqr_cache = (None, None, None, None)
        # R1 = R + D^T Q D of the planner's default weights (Q = I, R = 1e-3 I), used only
        # with gains from which no R1 recovers
        D = self.com_height / GRAVITY
        self._default_R1 = (DEFAULT_R + D * D) * np.eye(2)
        self.lqr_gain_mismatches = 0
        self._initialised = False

    def _new_solver(self):
        solver = proxqp.dense.QP(NV + NB, 6, self.problem.n_in)
        solver.settings.eps_abs = self.gains.eps_abs
        solver.settings.eps_rel = 0.0
        solver.settings.max_iter = int(self.gains.max_iter)
        solver.settings.verbose = False
        solver.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        return solver

    def reset(self, state) -> None:
        """Start from a sensed state: both feet in stance, no swing, fresh solver."""
        self.roles.reset()
        self.paths: Dict[str, SwingPath] = {}
        self.touchdowns = []
        self.qp = None
        self._last_good = None
        self._last_good_time = -math.inf
        self._swing_steps: Dict[str, tuple] = {}
        self._initialised = True

    @property
    def support(self) -> Tuple[str, ...]:
        """Return the feet currently in stance."""
        return tuple(side for side in SIDES if self.roles.stance[side])

    # ---- the control tick ----------------------------------------------------------------
    def update(self, state, reference: ReferenceSample, schedule) -> np.ndarray:
        """Return the joint torques (ACTUATED_JOINTS order) for this tick."""
        if not self._initialised:
            self.reset(state)
        t = reference.t
        if not _finite_state(state):
            # a state with NaN or inf (a bad estimate): nothing to solve; the last QP
            # torques (or zero) for this tick, counted as a failure
            self.qp_failures += 1
            self.output.solved, self.output.status = False, 'non-finite state'
            return (self._last_good.copy() if self._last_good is not None
                    else np.zeros(N_TORQUE))
        phase = schedule.phase_at(t)
        dyn = self.dyn
        dyn.update(state)
        forces = {side: state.contacts[side].normal_force for side in SIDES}
        stance = self.roles.update(t, phase, forces)
        self._contact_events(state, phase, t)
        x = np.array([state.com_position[0], state.com_position[1],
                      state.com_velocity[0], state.com_velocity[1]])
        x_nominal = np.concatenate([reference.com, reference.com_velocity])
        x_used = x_nominal + self.feedback_gain_scale * (x - x_nominal)
        R1, NT = self._lqr(reference)
        if NT is not None:
            g_u = com_hamiltonian(reference, x_used, R1, NT)
        else:   # gains that are no LQR's: track eq. 20's u with the default R1
            g_u = -2.0 * R1 @ reference.control(x_used)
        self.problem.build(state, stance, t, R1, g_u, self.paths, self.foot_tracking_gain_scale)
        tau, solved, status = self._solve(state, stance, t)
        out = self.output
        out.t, out.com_state, out.support, out.solved, out.status = (
            t, x, self.support, solved, status)
        out.u_lqr = -0.5 * (self._R1_inverse @ g_u)
        out.torques = tau
        return tau

    def _lqr(self, reference):
        """Return R1, N^T of the sample's S1, K1 (recomputed only when they change)."""
        S1, K1, R1, NT = self._lqr_cache
        # (shapes checked by ReferenceSample; == then all() costs less than np.array_equal)
        if S1 is None or not ((S1 == reference.S1).all() and (K1 == reference.K1).all()):
            try:
                R1, NT = lqr_terms(reference.S1, reference.K1)
                recovered = np.all(np.isfinite(R1)) and np.all(np.linalg.eigvalsh(R1) > 0.0)
            except np.linalg.LinAlgError:       # K1's velocity block singular
                recovered = False
            if not recovered:
                # S1 and K1 are not the gains of one LQR: no Hamiltonian to descend
                self.lqr_gain_mismatches += 1
                R1, NT = self._default_R1, None
            self._lqr_cache = (reference.S1.copy(), reference.K1.copy(), R1, NT)
            self._R1_inverse = np.linalg.inv(R1)
        return R1, NT

    def _contact_events(self, state, phase, t: float) -> None:
        """Start swing paths at lift-off; record touchdowns."""
        dyn = self.dyn
        for side, event in self.roles.events:
            if event == 'liftoff':
                target = phase.swing_target
                self.paths[side] = SwingPath(
                    dyn.sole_position[side], yaw_of(dyn.sole_rotation[side]),
                    (target.x, target.y, target.yaw), t, phase.end, self.step_height,
                    self.gains.descent_speed, self.gains.max_descent)
                self._swing_steps[side] = (phase.step_index, target)
            elif event == 'bounce':     # land again where it is: the late descent at once
                pos, yaw = dyn.sole_position[side], yaw_of(dyn.sole_rotation[side])
                self.paths[side] = SwingPath(pos, yaw, (pos[0], pos[1], yaw), t - 1.0, t, 0.0,
                                             self.gains.descent_speed, self.gains.max_descent)
            else:
                step = self._swing_steps.pop(side, None)
                self.paths.pop(side, None)
                if step is not None:
                    index, target = step
                    pos = dyn.sole_position[side]
                    self.touchdowns.append(Touchdown(
                        index, side, t, np.array([target.x, target.y, target.yaw]),
                        np.array([pos[0], pos[1], yaw_of(dyn.sole_rotation[side])])))

    # ---- solve and fall back -----------------------------------------------------------------
    def _solve(self, state, stance, t: float):
        """Solve the QP; return (torques, solved, status); on failure the fallback."""
        start = time.perf_counter()
        status = 'exception'
        try:
            qp = self.problem
            if self.qp is None:
                self.qp = self._new_solver()
                self.qp.init(qp.H, qp.g, qp.A, qp.b, qp.C, qp.lower, qp.upper)
            else:
                # the scaling of init is kept: recomputing it every tick costs 4 x the solve
                self.qp.update(qp.H, qp.g, qp.A, qp.b, qp.C, qp.lower, qp.upper,
                               update_preconditioner=False)
            self.qp.solve()
            result = self.qp.results
            code = result.info.status
            ok = code == SOLVED
            status = 'PROXQP_SOLVED' if ok else str(code).rsplit('.', 1)[-1]
            x = result.x
            ok = ok and math.isfinite(np.add.reduce(x))
        except (RuntimeError, ValueError):
            ok = False
        self.solve_ms[self.solve_count % len(self.solve_ms)] = 1e3 * (time.perf_counter()
                                                                      - start)
        self.solve_count += 1
        if ok:
            vd = x[:NV].copy()      # results.x is a view of the solver's memory
            # beta to its bounds (it is within the solver's tolerance of them): a swing
            # foot's force is exactly zero, a stance foot's edge weights never negative
            problem = self.problem
            beta = np.minimum(np.maximum(x[NV:], problem.lower[-NB:]), problem.upper[-NB:])
            tau = self.dyn.joint_torques(vd, problem.G @ beta)
            # the QP's limits hold to its tolerance; more than 1 % over is a failure
            ok = bool((np.abs(tau) <= self._torque_tolerance).all())
            if not ok:
                status = 'torque limits violated'
        if not ok:
            self.qp_failures += 1
            self.qp = None            # the next tick starts the solver afresh
            return self._fallback(state, stance, t), False, status
        out = self.output
        out.vd, out.beta = vd, beta     # both new arrays
        out.u = self.dyn.J_com[:2] @ vd + self.dyn.com_drift[:2]
        W = problem.W
        out.wrenches = {side: W[side] @ beta[i * BETAS_PER_SOLE:(i + 1) * BETAS_PER_SOLE]
                        for i, side in enumerate(SIDES)}
        tau = np.minimum(np.maximum(tau, -self.efforts), self.efforts)
        self._last_good, self._last_good_time = tau, t
        return tau, True, status

    def _fallback(self, state, stance, t: float) -> np.ndarray:
        """
        Return the safe torques of a tick whose QP failed.

        The last QP torques if they are at most ``fallback_hold`` old, else
        static torques: the actuated rows of h minus the weight shared equally
        by the stance soles (a vertical force at each sole centre), plus joint
        damping; clipped to the effort limits.
        """
        if self._last_good is not None and t - self._last_good_time <= self.gains.fallback_hold:
            return self._last_good.copy()
        dyn = self.dyn
        support = [side for side in SIDES if stance[side]] or list(SIDES)
        generalized = np.zeros(NV)
        wrench = np.zeros(6)
        wrench[2] = self.mass * GRAVITY / len(support)
        for side in support:
            generalized += dyn.sole_jacobian[side].T @ wrench
        tau = dyn.h[dyn.joint_v] - generalized[dyn.joint_v] - self.gains.fallback_kd * state.qd
        return np.clip(tau, -self.efforts, self.efforts)

    def solve_ms_median(self) -> float:
        """Return the median QP solve time (ms) over the recent ticks (nan before any)."""
        count = min(self.solve_count, len(self.solve_ms))
        return float(np.median(self.solve_ms[:count])) if count else math.nan
