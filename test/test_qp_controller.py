"""
The whole-body QP controller (robot.qp_controller, robot.contact_model).

Checked against independent facts: the ZMP-LQR core's eq. 20 control
(lqr.ZmpLqr / ZmpPlan), the simulator's sensed contact forces and its
centre-of-pressure function, the URDF effort limits and the sole geometry.
"""

import numpy as np
import pytest

from zmp_lqr_ros.contact_schedule import ContactPhase, Footstep, StepTiming
from zmp_lqr_ros.footstep_generator import generate_plan
from zmp_lqr_ros.footsteps import build_zmp_reference
from zmp_lqr_ros.lqr import ZmpLqr
from zmp_lqr_ros.robot.contact_model import (
    cone_edges, ContactRoles, sole_contact_points, SoleCone, SwingPath)
from zmp_lqr_ros.robot.model import SIDES, SOLE_X_RANGE, SOLE_Y_RANGE_LEFT, WALK_COM_HEIGHT
from zmp_lqr_ros.robot.qp_controller import (
    com_hamiltonian, lqr_terms, QpController, QpGains)
from zmp_lqr_ros.robot.reference_sample import PlanSampler, ReferenceSample
from zmp_lqr_ros.robot.rotations import rot_z
from zmp_lqr_ros.robot.simulator import cop_from_wrench, Simulator

pytestmark = pytest.mark.sim

GRAVITY = 9.81


@pytest.fixture(scope='module')
def lqr():
    return ZmpLqr(WALK_COM_HEIGHT, np.eye(2), 1e-3 * np.eye(2))


def _stand_schedule(state):
    feet = {s: Footstep(s, float(state.sole_positions[s][0]), float(state.sole_positions[s][1]),
                        0.0) for s in SIDES}
    return build_zmp_reference(feet['left'], feet['right'], [], StepTiming()).schedule


def _feet_mid(state):
    return 0.5 * (state.sole_positions['left'][:2] + state.sole_positions['right'][:2])


def _inside_sole(point, state, side, tol=1e-6):
    """Return True if a ground point lies in the (axis-aligned, unrotated) sole rectangle."""
    centre = state.sole_positions[side][:2]
    half_x = 0.5 * (SOLE_X_RANGE[1] - SOLE_X_RANGE[0])
    half_y = 0.5 * (SOLE_Y_RANGE_LEFT[1] - SOLE_Y_RANGE_LEFT[0])
    d = np.abs(point[:2] - centre)
    return d[0] <= half_x + tol and d[1] <= half_y + tol


def _check_forces(controller, state, mu):
    """Each stance foot's QP force: in the friction cone and its CoP in the sole."""
    cops = {}
    for side in controller.support:
        wrench = controller.output.wrenches[side]
        force, torque = wrench[:3], wrench[3:]
        assert force[2] > -1e-6
        if force[2] < 1.0:          # an unloaded stance foot
            assert np.linalg.norm(wrench) < 1.0
            continue
        assert np.hypot(force[0], force[1]) <= mu * force[2] + 1e-6
        cop = cop_from_wrench(force, torque, state.sole_positions[side],
                              state.sole_positions[side][2])
        assert _inside_sole(cop, state, side), (side, cop, state.sole_positions[side])
        cops[side] = cop
    return cops


# ---- the LQR terms and the Hamiltonian -------------------------------------------------------

def test_lqr_terms_recover_the_planners_weights():
    Q = np.array([[2.0, 0.3], [0.3, 1.5]])
    R = np.array([[2e-3, 0.0], [0.0, 5e-4]])
    lqr = ZmpLqr(1.0, Q, R)
    R1, NT = lqr_terms(lqr.S1, lqr.K1)
    np.testing.assert_allclose(R1, lqr.R1, rtol=1e-8)
    np.testing.assert_allclose(NT, lqr.N.T, atol=1e-8)


def test_unconstrained_hamiltonian_minimizer_is_eq20(lqr):
    """The minimizer of eq. 15's Hamiltonian is K1 xbar + k2(t) of the LQR core (eq. 20)."""
    plan_steps = generate_plan(0.75)
    reference = plan_steps.zmp_reference(t0=0.0)
    plan = lqr.solve(reference.breaks, reference.coefs, np.zeros(4))
    rng = np.random.default_rng(3)
    R1, NT = lqr_terms(plan.lqr.S1, plan.lqr.K1)
    for t in rng.uniform(0.0, plan.t_final, 8):
        sample = ReferenceSample(
            t=t, com=plan.com(t), com_velocity=plan.com_velocity(t),
            com_acceleration=plan.com_acceleration(t), zmp=plan.zmp(t), k2=plan.k2(t),
            s2=plan.s2(t), K1=plan.lqr.K1, S1=plan.lqr.S1, zmp_final=plan.zmp_final)
        x = plan.com_state(t) + rng.normal(scale=0.05, size=4)
        g_u = com_hamiltonian(sample, x, R1, NT)
        u_star = -0.5 * np.linalg.solve(R1, g_u)
        np.testing.assert_allclose(u_star, plan.control(t, x), atol=1e-8)


def test_cone_basis_edges_and_moments():
    """W columns: unit edges on the cone (mu), and r x d about the sole centre."""
    mu = 0.6
    edges = cone_edges(mu)
    points = sole_contact_points('right', 0.01)
    rotation = rot_z(0.4)
    W = SoleCone(points, edges).wrench_basis(rotation, np.zeros((6, 16)))
    for i, point in enumerate(points):
        for k, edge in enumerate(edges):
            column = W[:, 4 * i + k]
            np.testing.assert_allclose(column[:3], edge)
            np.testing.assert_allclose(column[3:], np.cross(rotation @ point, edge), atol=1e-12)
    assert np.allclose(np.hypot(edges[:, 0], edges[:, 1]), mu * edges[:, 2])
    np.testing.assert_allclose(np.abs(points[:, 0]), 0.5 * 0.2604 - 0.01, atol=1e-9)
    np.testing.assert_allclose(np.abs(points[:, 1]), 0.5 * 0.1286 - 0.01, atol=1e-9)


# ---- the QP on the robot ------------------------------------------------------------------

@pytest.fixture
def sim():
    simulator = Simulator()
    yield simulator
    simulator.close()


def _stand(sim, controller, reference_at, duration):
    """Run the closed loop for ``duration`` s; return the last sensed state."""
    state = sim.reset_standing()
    schedule = _stand_schedule(state)
    controller.reset(state)
    steps = int(round(controller.dt / sim.time_step))
    while sim.time < duration:
        state = sim.state()
        tau = controller.update(state, reference_at(sim.time, state), schedule)
        sim.set_torques(tau)
        sim.step(steps)
        assert sim.fall_reason() is None
    return sim.state(), schedule


def test_standing_forces_carry_the_weight_cop_in_support_torques_in_limits(sim, lqr):
    controller = QpController(control_period=0.002)
    mid = None

    def hold(t, state):
        nonlocal mid
        mid = _feet_mid(state) if mid is None else mid
        return ReferenceSample.hold(t, mid, lqr.K1, lqr.S1)

    state, schedule = _stand(sim, controller, hold, 0.6)
    tau = controller.update(state, hold(sim.time, state), schedule)
    out = controller.output
    assert out.solved and controller.qp_failures == 0
    assert controller.support == ('left', 'right')
    total = sum(out.wrenches[s][:3] for s in SIDES)
    weight = controller.mass * GRAVITY
    assert abs(total[2] - weight) < 0.02 * weight
    assert np.hypot(total[0], total[1]) < 0.01 * weight
    # the simulator senses the same load
    sensed = sum(state.contacts[s].normal_force for s in SIDES)
    assert abs(sensed - weight) < 0.03 * weight
    _check_forces(controller, state, controller.gains.friction_margin)
    assert np.all(np.abs(tau) <= controller.efforts + 1e-9)
    # the torques are the QP's, not clipped: they satisfy the actuated rows
    generalized = controller.problem.G @ out.beta
    np.testing.assert_allclose(tau, controller.dyn.joint_torques(out.vd, generalized), atol=1e-6)
    assert np.linalg.norm(state.com_position[:2] - mid) < 0.01


def test_qp_follows_eq20_when_no_constraint_binds(sim, lqr):
    """A small COM offset: the achieved cdd_xy is eq. 20's u (COM weight dominant)."""
    gains = QpGains(com_weight=1e6)
    controller = QpController(control_period=0.002, gains=gains)
    state = sim.reset_standing()
    controller.reset(state)
    target = _feet_mid(state) + np.array([0.02, -0.015])
    sample = ReferenceSample.hold(0.0, target, lqr.K1, lqr.S1)
    controller.update(state, sample, _stand_schedule(state))
    out = controller.output
    x = np.concatenate([state.com_position[:2], state.com_velocity[:2]])
    u_eq20 = sample.control(x)
    assert out.solved
    assert np.linalg.norm(u_eq20) > 0.1
    np.testing.assert_allclose(out.u_lqr, u_eq20, atol=1e-9)
    np.testing.assert_allclose(out.u, u_eq20, atol=0.01 * np.linalg.norm(u_eq20))


def test_large_lateral_u_keeps_forces_in_the_cone_and_cop_in_the_soles(sim, lqr):
    controller = QpController(control_period=0.002)
    state = sim.reset_standing()
    controller.reset(state)
    # hold 0.5 m to the left: eq. 20 asks ~4 m/s^2, a ZMP far outside the support
    sample = ReferenceSample.hold(0.0, _feet_mid(state) + np.array([0.0, 0.5]),
                                  lqr.K1, lqr.S1)
    tau = controller.update(state, sample, _stand_schedule(state))
    out = controller.output
    assert out.solved and controller.qp_failures == 0
    assert out.u_lqr[1] > 3.0
    assert 0.3 < out.u[1] < 0.8 * out.u_lqr[1]     # as much as the soles allow, not eq. 20
    cops = _check_forces(controller, state, controller.gains.friction_margin)
    # accelerating to +y needs the CoP to the right of the COM: all the load on the right
    # foot, its CoP on the outer (-y) edge of the cone's corners
    assert 'right' in cops and np.linalg.norm(out.wrenches['left']) < 1.0
    margin = controller.gains.cop_margin
    half_width = 0.5 * (SOLE_Y_RANGE_LEFT[1] - SOLE_Y_RANGE_LEFT[0])
    edge = state.sole_positions['right'][1] - half_width + margin
    assert cops['right'][1] == pytest.approx(edge, abs=2e-3)
    assert np.all(np.abs(tau) <= controller.efforts + 1e-9)


def test_infeasible_request_is_counted_and_gives_safe_torques(sim, lqr):
    """Stance feet asked to stop a fast motion at once: beyond the torque limits."""
    controller = QpController(control_period=0.002, gains=QpGains(stance_kd=1e5))
    state = sim.reset_standing()
    controller.reset(state)
    state.qd[4:] = 3.0      # the leg joints moving fast: the soles slide
    sample = ReferenceSample.hold(0.0, _feet_mid(state), lqr.K1, lqr.S1)
    tau = controller.update(state, sample, _stand_schedule(state))
    assert controller.qp_failures == 1
    assert not controller.output.solved
    assert np.all(np.isfinite(tau)) and np.all(np.abs(tau) <= controller.efforts + 1e-9)
    # no QP succeeded yet: the static fallback holds the weight on the stance soles
    dyn = controller.dyn
    generalized = sum(dyn.sole_jacobian[s].T @ np.array([0, 0, controller.mass * GRAVITY / 2,
                                                         0, 0, 0]) for s in SIDES)
    expected = (dyn.h[dyn.joint_v] - generalized[dyn.joint_v]
                - controller.gains.fallback_kd * state.qd)
    np.testing.assert_allclose(tau, np.clip(expected, -controller.efforts, controller.efforts))
    # a feasible tick after it solves again (fresh solver)
    state = sim.state()
    controller.gains.stance_kd = QpGains().stance_kd
    controller.update(state, sample, _stand_schedule(state))
    assert controller.output.solved and controller.qp_failures == 1


def test_a_non_finite_state_is_counted_and_holds_the_last_torques(sim, lqr):
    controller = QpController(control_period=0.002)
    state = sim.reset_standing()
    controller.reset(state)
    sample = ReferenceSample.hold(0.0, _feet_mid(state), lqr.K1, lqr.S1)
    good = controller.update(state, sample, _stand_schedule(state))
    state.com_velocity[1] = np.nan
    tau = controller.update(state, sample, _stand_schedule(state))
    assert controller.qp_failures == 1 and controller.output.status == 'non-finite state'
    np.testing.assert_array_equal(tau, good)


def test_gains_that_are_no_lqrs_track_eq20(sim, lqr):
    """An S1, K1 pair from which no positive definite R1 recovers: the QP tracks eq. 20."""
    controller = QpController(control_period=0.002, gains=QpGains(com_weight=1e6))
    state = sim.reset_standing()
    controller.reset(state)
    target = _feet_mid(state) + np.array([0.02, 0.0])
    sample = ReferenceSample.hold(0.0, target, lqr.K1, -np.eye(4))   # S1 not K1's
    controller.update(state, sample, _stand_schedule(state))
    assert controller.lqr_gain_mismatches == 1 and controller.output.solved
    x = np.concatenate([state.com_position[:2], state.com_velocity[:2]])
    np.testing.assert_allclose(controller.output.u_lqr, sample.control(x), atol=1e-9)
    singular = ReferenceSample.hold(0.0, target, np.zeros((2, 4)), lqr.S1)   # K1 = 0
    controller.update(state, singular, _stand_schedule(state))
    assert controller.lqr_gain_mismatches == 2 and controller.output.solved


# ---- stance and swing --------------------------------------------------------------------

def _swing_phase(start=1.0, end=1.8):
    left = Footstep('left', 0.0, 0.13, 0.0)
    target = Footstep('right', 0.25, -0.13, 0.0)
    return ContactPhase(start, end, ('left',), (left,), 'right', Footstep('right', 0.0, -0.13),
                        target, 0)


def _double_phase(start=1.8, end=2.2):
    return ContactPhase(start, end, ('left', 'right'),
                        (Footstep('left', 0.0, 0.13), Footstep('right', 0.25, -0.13)), None,
                        None, None, 0)


def test_early_touchdown_is_stance_at_once():
    roles = ContactRoles(contact_force=50.0, early_fraction=0.5, release_force=20.0,
                         bounce_window=0.2)
    swing = _swing_phase()
    loaded = {'left': 800.0, 'right': 800.0}
    assert roles.update(1.0, swing, loaded)['right'] is False       # lift-off, even loaded
    assert roles.update(1.3, swing, loaded)['right'] is False       # early in the swing
    assert roles.update(1.5, swing, {'left': 800.0, 'right': 0.0})['right'] is False
    assert roles.update(1.6, swing, {'left': 800.0, 'right': 120.0})['right'] is True
    assert roles.events == [('right', 'touchdown')]
    # and it does not lift again in the same swing
    assert roles.update(1.7, swing, {'left': 800.0, 'right': 30.0})['right'] is True


def test_late_touchdown_keeps_descending_at_a_bounded_rate():
    roles = ContactRoles(contact_force=50.0, early_fraction=0.5, release_force=20.0,
                         bounce_window=0.2)
    swing, double = _swing_phase(), _double_phase()
    roles.update(1.0, swing, {'left': 800.0, 'right': 800.0})
    air = {'left': 800.0, 'right': 0.0}
    assert roles.update(1.9, double, air)['right'] is False          # scheduled stance, in air
    assert roles.update(2.0, double, {'left': 700.0, 'right': 90.0})['right'] is True
    path = SwingPath(np.array([0.0, -0.13, 0.0]), 0.0, (0.25, -0.13, 0.0), 1.0, 1.8, 0.07,
                     descent_speed=0.2, max_descent=0.05)
    assert path(1.8).position[2] == pytest.approx(0.0, abs=1e-12)
    late = path(1.9)
    assert late.position[2] == pytest.approx(-0.02) and late.velocity[2] == -0.2
    assert path(5.0).position[2] == pytest.approx(-0.05) and path(5.0).velocity[2] == 0.0
    np.testing.assert_allclose(path(1.9).position[:2], [0.25, -0.13])


def test_a_bounce_after_touchdown_is_in_the_air_again():
    roles = ContactRoles(contact_force=50.0, early_fraction=0.5, release_force=20.0,
                         bounce_window=0.2)
    swing, double = _swing_phase(), _double_phase()
    roles.update(1.0, swing, {'left': 800.0, 'right': 800.0})
    assert roles.update(1.7, swing, {'left': 800.0, 'right': 300.0})['right'] is True
    assert roles.update(1.75, swing, {'left': 800.0, 'right': 5.0})['right'] is False
    assert roles.events == [('right', 'bounce')]
    assert roles.update(1.85, double, {'left': 800.0, 'right': 200.0})['right'] is True
    # long after its touchdown an unloaded stance foot stays a stance foot (on the ground)
    assert roles.update(2.2, double, {'left': 900.0, 'right': 0.0})['right'] is True


def test_swing_path_derivatives_are_consistent():
    path = SwingPath(np.array([0.0, -0.13, 0.01]), 0.1, (0.3, -0.1, 0.4), 1.0, 1.8, 0.07,
                     0.2, 0.05)
    h = 1e-5
    for t in np.linspace(1.05, 1.75, 9):
        a, b, c = path(t - h), path(t), path(t + h)
        np.testing.assert_allclose((c.position - a.position) / (2 * h), b.velocity, atol=1e-5)
        np.testing.assert_allclose((c.velocity - a.velocity) / (2 * h), b.acceleration,
                                   atol=1e-3)
        assert (c.yaw - a.yaw) / (2 * h) == pytest.approx(b.yaw_rate, abs=1e-5)
    assert path(1.0).position[2] == pytest.approx(0.01)
    assert path(1.4).position[2] == pytest.approx(0.07 + 0.01 * 0.5, abs=1e-9)
    np.testing.assert_allclose(path(1.8).position, [0.3, -0.1, 0.0], atol=1e-12)


def test_no_force_on_a_swing_foot(sim, lqr):
    """A foot in the air carries no force in the QP (its beta bounds are zero)."""
    controller = QpController(control_period=0.002)
    state = sim.reset_standing()
    controller.reset(state)
    swing = ContactPhase(0.0, 0.8, ('left',), (Footstep('left', 0.0, 0.13),), 'right',
                         Footstep('right', 0.0, -0.13), Footstep('right', 0.2, -0.13), 0)

    class Schedule:
        def phase_at(self, t):
            return swing

    sample = ReferenceSample.hold(0.0, state.sole_positions['left'][:2], lqr.K1, lqr.S1)
    controller.update(state, sample, Schedule())
    assert controller.support == ('left',)
    assert controller.output.solved
    np.testing.assert_array_equal(controller.output.wrenches['right'], np.zeros(6))
    assert controller.output.wrenches['left'][2] > 0.0


# ---- closed loop ----------------------------------------------------------------------

# the limits: single support 0.5 s, double support 0.1 s, 0.35 m steps, 22.5 deg turns
FAST = StepTiming(single_support=0.5, double_support=0.1)


@pytest.mark.parametrize('plan_steps', [
    generate_plan(0.5),
    generate_plan(0.7, np.pi / 4, step_length=0.35, timing=FAST),
    generate_plan(0.0, lateral_distance=0.3, max_side_step=0.15, timing=FAST),
], ids=['forward', 'fast_turn', 'fast_side'])
def test_short_walk_with_the_qp(sim, lqr, plan_steps):
    left, right = plan_steps.initial_left, plan_steps.initial_right
    state = sim.reset_standing((left.x, left.y, left.yaw), (right.x, right.y, right.yaw))
    reference = plan_steps.zmp_reference(t0=0.0)
    x0 = np.concatenate([state.com_position[:2], state.com_velocity[:2]])
    sampler = PlanSampler(lqr.solve(reference.breaks, reference.coefs, x0))
    controller = QpController(control_period=0.002)
    controller.reset(state)
    while sim.time < reference.t_final + 0.5:
        tau = controller.update(sim.state(), sampler(sim.time), reference.schedule)
        sim.set_torques(tau)
        sim.step(2)
        assert sim.fall_reason() is None
    state = sim.state()
    assert len(controller.touchdowns) == len(plan_steps.steps)
    assert max(td.position_error for td in controller.touchdowns) < 0.05
    assert np.linalg.norm(state.com_position[:2] - sampler(sim.time).com) < 0.05
    assert controller.qp_failures == 0


def test_four_steps_on_the_estimated_state_through_the_backend(lqr):
    """
    The QP on PyBulletBackend's default sensing: the state estimator's output, not the truth.

    It fell after 3 of these 4 steps while the estimator held the trunk joints at
    zero (COM estimate off by 6 cm rms, 13 cm at most, as the QP tilts the trunk).
    """
    from sim_plans import SampledPlan

    from zmp_lqr_ros.robot.sensors import SensorParameters
    from zmp_lqr_ros.robot.sim_backend import PyBulletBackend
    plan_steps = generate_plan(0.75, 0.0)
    left, right = plan_steps.initial_left, plan_steps.initial_right
    midline = (0.5 * (left.x + right.x), 0.5 * (left.y + right.y), left.yaw)
    backend = PyBulletBackend(initial_pose=midline, controller='qp',
                              sensor_parameters=SensorParameters(seed=3))
    try:
        assert backend.sensing == 'estimated'
        state = backend.sense()
        reference = plan_steps.zmp_reference(t0=0.0)
        x0 = np.concatenate([state.com_position[:2], state.com_velocity[:2]])
        sampled = SampledPlan(lqr.solve(reference.breaks, reference.coefs, x0))
        t, readings, com_errors = 0.0, None, []
        while t < reference.t_final + 0.5:
            backend.step(t, sampled, reference.schedule)
            t += backend.dt
            if backend.readings is not readings:
                readings = backend.readings
                com_errors.append(backend.sense().com_position
                                  - backend.ground_truth().com_position)
            assert backend.fall_reason() is None, f'fell at t = {t:.2f} s'
        truth = backend.ground_truth()
        controller = backend.controller
        assert len(controller.touchdowns) == len(plan_steps.steps)
        assert max(td.position_error for td in controller.touchdowns) < 0.05
        assert np.linalg.norm(truth.com_position[:2] - sampled.com(t)) < 0.05
        # the estimate the QP ran on (measured: 0.7 mm rms per axis)
        assert np.sqrt(np.mean(np.square(com_errors))) < 0.005
        assert controller.qp_failures == 0
    finally:
        backend.close()


def test_a_force_flicker_before_a_liftoff_leaves_the_step_to_be_taken():
    """
    The 4-step walk replanned by the planner's WalkingSession at every contact change.

    PyBulletBackend (QP, estimated state), no ROS. The planner's detector is
    fed, beside the sensed forces, a lift-off and a touchdown of step 2's foot
    40 and 20 ms before its planned lift-off: the flicker of a foot unloading
    for its lift-off that free-running walks sometimes committed. Taken for an
    early landing, it put step 2's foothold where the foot stood for the whole
    swing, and the robot fell at 5.93 s after 3 of 4 steps.
    """
    from replan_loop import walk_replanned
    plan_steps = generate_plan(0.75, 0.0)
    t0 = 1.0
    liftoff = round(float(plan_steps.zmp_reference(t0=t0).schedule.liftoff_times[2]), 3)
    side = plan_steps.steps[2].side
    flicker_touchdown = round(liftoff - 0.02, 3)
    checked = []

    def check(t, session):
        if t == flicker_touchdown:   # not taken: the foothold stays the plan's
            assert session.steps_taken(t) == 2
            assert session.steps[2] == plan_steps.steps[2]
            checked.append(t)

    fell, touchdowns = walk_replanned(
        plan_steps, seed=1, t0=t0, check=check,
        injected={round(liftoff - 0.04, 3): (side, False), flicker_touchdown: (side, True)})
    assert fell is None, f'fell at t = {fell:.2f} s'
    assert checked == [flicker_touchdown]
    assert len(touchdowns) == 4
    assert max(td.position_error for td in touchdowns) < 0.05


def test_poor_foot_tracking_outlasts_half_a_second_without_replans():
    """
    The paper's experiment (foot tracking x0.1, replanning) with the planner deaf for a while.

    Through the nodes the planner's replans sometimes stopped for a while (up
    to 1.0 s in the runs of 2026-12-16; doc/state_estimation.md). Here the
    planner receives nothing from 5.15 s, 65 ms before step 2's touchdown: for
    0.5 s the walk completes (its touchdown and the next lift-off are replanned
    late); for 1.0 s, the gap of the fallen runs, it falls at 8.0 s after 5 steps
    (measured, not asserted: the margin the controller has).
    """
    from zmp_lqr_ros.walk_setup import load_plan_file
    from replan_loop import walk_replanned
    plan_steps = load_plan_file(None)
    fell, touchdowns = walk_replanned(plan_steps, seed=1692806639, foot_tracking_gain_scale=0.1,
                                      t_end=9.5, planner_deaf=(5.15, 5.65))
    assert fell is None, f'fell at t = {fell:.2f} s'
    assert len(touchdowns) == 6
    errors = [td.position_error for td in touchdowns]
    assert np.mean(errors) > 0.05       # the feet still land off their footholds


@pytest.mark.ros
def test_four_steps_through_the_node_processes_with_the_qp(tmp_path):
    """
    zmp-lqr-demo with the bridge's defaults: the QP on the estimated state.

    Planner, bridge and footstep publisher processes, free-running.
    """
    import json

    from zmp_lqr_ros import demo
    from zmp_lqr_ros.plan_files import save_plan

    plan = generate_plan(0.75, 0.0)
    plan.name = 'four_steps'
    save_plan(plan, tmp_path / 'four_steps.yaml')
    out = tmp_path / 'walk'
    code = demo.main(['--plan', str(tmp_path / 'four_steps.yaml'), '--output', str(out),
                      '--quiet', '--timeout', '600'])
    summary = json.loads((out / 'summary.json').read_text())
    assert code == 0, summary.get('error')
    assert summary['completed'] is True and summary['steps_completed'] == 4
    assert summary['final_position_error_m'] <= 0.10
    assert summary['sensing'] == 'estimated'
    assert summary['controller'] == 'qp' and summary['controller_rate_hz'] == 500.0
    assert summary['qp_failures'] == 0
    assert 0.0 < summary['qp_solve_ms_median'] <= summary['controller_tick_ms_median']
    assert summary['controller_tick_ms_median'] <= summary['controller_tick_ms_p99']


def test_the_backend_chooses_the_controller_by_name():
    from zmp_lqr_ros.robot.sim_backend import make_controller, PyBulletBackend
    from zmp_lqr_ros.robot.walking_controller import WalkingController
    assert isinstance(make_controller('qp', 0.002, 1.0, 1.0, 1.0), QpController)
    assert isinstance(make_controller('jacobian_transpose', 0.002, 1.0, 1.0, 1.0),
                      WalkingController)
    with pytest.raises(ValueError, match='controller must be one of'):
        make_controller('pid', 0.002, 1.0, 1.0, 1.0)
    backend = PyBulletBackend(controller='qp')
    try:
        for _ in range(20):
            backend.step(backend.sim.time, None, None)
        stats = backend.controller_stats()
        assert stats['controller'] == 'qp' and stats['controller_rate_hz'] == 500.0
        assert stats['qp_failures'] == 0 and stats['qp_solve_ms_median'] > 0.0
        assert stats['controller_tick_ms_median'] <= stats['controller_tick_ms_p99']
    finally:
        backend.close()
