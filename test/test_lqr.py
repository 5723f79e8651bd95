"""
Checks of the closed-form ZMP LQR against independent numerics.

s2 is integrated backward (eq. 22) and the COM forward (eq. 32, driven by the
integrated s2, never by the plan's own k2) with solve_ivp at tight tolerances;
the Riccati/HJB conditions are checked directly; the optimal policy's cost is
compared with perturbed policies; the fast eigen-coordinate path is compared
with the reference path (Algorithms 1 and 2 with expm).
"""

import os
import subprocess
import sys
import warnings

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm, solve_continuous_are

from zmp_lqr_ros.lqr import ZmpLqr

HEIGHT = 0.9
GRAVITY = 9.81
Q_ND = np.array([[1.0, 0.3], [0.3, 0.8]])
R_ND = np.array([[0.1, 0.02], [0.02, 0.15]])
IVP = dict(method='DOP853', rtol=1e-12, atol=1e-12, dense_output=True)


def random_reference(rng, n, k, dt=(0.3, 1.2), scale=0.5, continuous=False):
    """Return random breaks (n+1,) and coefs (n, k+1, 2); discontinuous unless asked."""
    breaks = np.r_[0.0, np.cumsum(rng.uniform(dt[0], dt[1], n))] + rng.uniform(-2, 2)
    coefs = rng.normal(scale=scale, size=(n, k + 1, 2))
    coefs[:, 1:] /= np.arange(1, k + 1)[None, :, None] ** 2
    if continuous:
        dts = np.diff(breaks)
        for j in range(1, n):
            coefs[j, 0] = np.polynomial.polynomial.polyval(dts[j - 1], coefs[j - 1])
    return breaks, coefs


def ref_value(breaks, coefs, t):
    """Evaluate y_d at scalar t (held after the last break), independently of the plan."""
    n = coefs.shape[0]
    if t >= breaks[-1]:
        return np.polynomial.polynomial.polyval(breaks[-1] - breaks[-2], coefs[-1])
    j = min(max(np.searchsorted(breaks, t, side='right') - 1, 0), n - 1)
    return np.polynomial.polynomial.polyval(t - breaks[j], coefs[j])


class PaperMatrices:
    """The paper's matrices (eqs. 1-2, 9-14, 17, 21-24), built independently of lqr.py."""

    def __init__(self, height, Q, R, gravity=GRAVITY):
        self.A = np.zeros((4, 4))
        self.A[:2, 2:] = np.eye(2)
        self.B = np.vstack([np.zeros((2, 2)), np.eye(2)])
        self.C = np.hstack([np.eye(2), np.zeros((2, 2))])
        self.D = -height / gravity * np.eye(2)
        self.Q, self.R = Q, R
        self.Q1 = self.C.T @ Q @ self.C
        self.R1 = R + self.D.T @ Q @ self.D
        self.N = self.C.T @ Q @ self.D
        self.S1 = solve_continuous_are(self.A, self.B, self.Q1, self.R1, s=self.N)
        self.NB = self.N.T + self.B.T @ self.S1
        self.K1 = -np.linalg.solve(self.R1, self.NB)
        self.A2 = self.NB.T @ np.linalg.solve(self.R1, self.B.T) - self.A.T
        self.B2 = 2 * (self.C.T - self.NB.T @ np.linalg.solve(self.R1, self.D)) @ Q

    def k2(self, s2, ybar):
        """Eq. 21."""
        return -np.linalg.solve(self.R1, 0.5 * self.B.T @ s2 - self.D @ self.Q @ ybar)


def integrate_s2(pm, breaks, coefs):
    """Backward integration of eq. 22 segment by segment; returns s2(t) callable."""
    y_f = ref_value(breaks, coefs, breaks[-1])
    sols = []
    s_end = np.zeros(4)
    for j in range(len(breaks) - 2, -1, -1):
        def f(t, s, j=j):
            ybar = np.polynomial.polynomial.polyval(t - breaks[j], coefs[j]) - y_f
            return pm.A2 @ s + pm.B2 @ ybar
        sol = solve_ivp(f, (breaks[j + 1], breaks[j]), s_end, **IVP)
        s_end = sol.y[:, -1]
        sols.append(sol)
    sols = sols[::-1]

    def s2(t):
        if t >= breaks[-1]:
            return np.zeros(4)
        j = min(max(np.searchsorted(breaks, t, side='right') - 1, 0), len(sols) - 1)
        return sols[j].sol(t)
    return s2


def integrate_com(pm, breaks, coefs, x0, s2, t_after=4.0):
    """Forward closed loop (eq. 32) with u = K1 xbar + k2(s2_ivp); returns x(t) callable."""
    y_f = ref_value(breaks, coefs, breaks[-1])
    shift = np.r_[y_f, 0.0, 0.0]
    edges = list(breaks) + [breaks[-1] + t_after]
    sols = []
    x = np.array(x0, dtype=float)
    for j in range(len(edges) - 1):
        def f(t, x, j=j):
            ybar = ref_value(breaks, coefs, min(t, np.nextafter(edges[j + 1], -np.inf))) - y_f
            if j >= len(breaks) - 1:
                ybar = np.zeros(2)
            u = pm.K1 @ (x - shift) + pm.k2(s2(t), ybar)
            return pm.A @ x + pm.B @ u
        sol = solve_ivp(f, (edges[j], edges[j + 1]), x, **IVP)
        x = sol.y[:, -1]
        sols.append(sol)

    def state(t):
        j = min(max(np.searchsorted(edges, t, side='right') - 1, 0), len(sols) - 1)
        return sols[j].sol(t)
    return state


@pytest.fixture(scope='module')
def lqr():
    return ZmpLqr(HEIGHT, Q_ND, R_ND, gravity=GRAVITY)


@pytest.fixture(scope='module')
def pm():
    return PaperMatrices(HEIGHT, Q_ND, R_ND)


# --------------------------------------------------------------- constant parts
def test_riccati_and_constant_matrices(lqr, pm):
    S1 = lqr.S1
    res = (pm.A.T @ S1 + S1 @ pm.A - (S1 @ pm.B + pm.N) @ np.linalg.solve(
        pm.R1, pm.B.T @ S1 + pm.N.T) + pm.Q1)
    assert np.max(np.abs(res)) < 1e-10
    assert np.allclose(S1, S1.T, atol=0) and np.min(np.linalg.eigvalsh(S1)) > 0
    assert lqr.S1.shape == (4, 4) and lqr.K1.shape == (2, 4)
    assert lqr.A2.shape == (4, 4) and lqr.B2.shape == (4, 2)
    assert np.allclose(lqr.K1, pm.K1, rtol=1e-10, atol=1e-12)
    assert np.allclose(lqr.A2, pm.A2, rtol=1e-10, atol=1e-12)
    assert np.allclose(lqr.B2, pm.B2, rtol=1e-10, atol=1e-12)
    # A2 = -(A + B K1)^T (errata identity), closed loop Hurwitz.
    assert np.allclose(lqr.A2, -(pm.A + pm.B @ pm.K1).T, atol=1e-12)
    assert np.max(np.linalg.eigvals(pm.A + pm.B @ pm.K1).real) < 0
    assert lqr.fast_path_available


def test_solve_does_not_resolve_riccati(lqr, monkeypatch):
    import zmp_lqr_ros.lqr as mod

    def forbidden(*args, **kwargs):
        raise AssertionError('solve() must not call the Riccati solver')
    monkeypatch.setattr(mod, 'solve_continuous_are', forbidden)
    monkeypatch.setattr(mod, 'solve_sylvester', forbidden)
    breaks, coefs = random_reference(np.random.default_rng(3), 6, 1)
    for method in ('fast', 'reference'):
        lqr.solve(breaks, coefs, np.zeros(4), method=method).com(1.0)


# ------------------------------------------------------ against solve_ivp
@pytest.mark.parametrize('n, k, continuous, seed', [(7, 0, False, 0), (7, 1, True, 1),
                                                    (7, 1, False, 2), (7, 3, False, 3),
                                                    (1, 1, False, 4), (1, 2, False, 6)])
def test_against_integration(lqr, pm, n, k, continuous, seed):
    """
    Every output of evaluate() and of the accessors against solve_ivp, on both paths.

    s2 is integrated backward (eq. 22), the COM forward under u = K1 xbar + k2 with
    k2 from the integrated s2 (eq. 21, PaperMatrices), y_d from numpy's polyval:
    nothing on the reference side comes from lqr.py.  The check has teeth: the plan
    of x0 moved by 1e-5 fails it.
    """
    rng = np.random.default_rng(seed)
    breaks, coefs = random_reference(rng, n, k, continuous=continuous)
    x0 = np.r_[rng.normal(scale=0.3, size=2), rng.normal(scale=0.2, size=2)]
    s2_ivp = integrate_s2(pm, breaks, coefs)
    x_ivp = integrate_com(pm, breaks, coefs, x0, s2_ivp)
    ts = np.r_[np.linspace(breaks[0], breaks[-1] + 4.0, 97), breaks[1:-1] + 1e-9]
    s2_ref = np.array([s2_ivp(t) for t in ts])
    x_ref = np.array([x_ivp(t) for t in ts])
    zmp_ref = np.array([ref_value(breaks, coefs, t) for t in ts])
    y_f = ref_value(breaks, coefs, breaks[-1])
    k2_ref = np.array([pm.k2(s2, zmp - y_f) for s2, zmp in zip(s2_ref, zmp_ref)])
    u_ref = (x_ref - np.r_[y_f, 0, 0]) @ pm.K1.T + k2_ref
    want = dict(com=x_ref[:, :2], com_velocity=x_ref[:, 2:], com_acceleration=u_ref,
                zmp=zmp_ref, s2=s2_ref, k2=k2_ref)

    def worst(plan):
        samples = plan.evaluate(ts)
        errors = [np.max(np.abs(getattr(samples, name) - value)) for name, value in want.items()]
        errors += [np.max(np.abs(getattr(plan, name)(ts) - value)) for name, value in want.items()]
        return max(errors + [np.max(np.abs(plan.com_state(ts) - x_ref))])
    for method in ('fast', 'reference'):
        assert worst(lqr.solve(breaks, coefs, x0, method=method)) <= 1e-7, method
    assert worst(lqr.solve(breaks, coefs, x0 + 1e-5)) > 1e-6          # a wrong plan fails
    assert np.max(np.abs(s2_ref)) > 0.1 and np.max(np.abs(k2_ref)) > 0.01   # not trivial


def test_x0_far_from_reference(lqr, pm):
    rng = np.random.default_rng(11)
    breaks, coefs = random_reference(rng, 4, 1)
    x0 = np.array([40.0, -25.0, 6.0, -3.0])
    s2_ivp = integrate_s2(pm, breaks, coefs)
    x_ivp = integrate_com(pm, breaks, coefs, x0, s2_ivp, t_after=20.0)
    ts = np.linspace(breaks[0], breaks[-1] + 20.0, 60)
    x_ref = np.array([x_ivp(t) for t in ts])
    for method in ('fast', 'reference'):
        plan = lqr.solve(breaks, coefs, x0, method=method)
        assert np.max(np.abs(plan.com_state(ts) - x_ref)) <= 1e-7 * 40
        assert np.allclose(plan.com_state(breaks[0]), x0, atol=1e-12, rtol=1e-13)


# --------------------------------------------------- HJB / Riccati residuals
def test_hjb_residuals(lqr, pm):
    rng = np.random.default_rng(5)
    breaks, coefs = random_reference(rng, 9, 2)
    x0 = np.array([0.2, -0.1, 0.3, 0.0])
    plan = lqr.solve(breaks, coefs, x0)
    y_f = plan.zmp_final
    # Interior points, away from the breaks where ybar_d may jump.
    ts = (breaks[:-1, None] + np.diff(breaks)[:, None] * np.linspace(0.1, 0.9, 5)).ravel()
    h = 1e-5
    ybar = plan.zmp(ts) - y_f
    ds2 = (plan.s2(ts + h) - plan.s2(ts - h)) / (2 * h)
    assert np.max(np.abs(ds2 - (plan.s2(ts) @ pm.A2.T + ybar @ pm.B2.T))) < 1e-6
    # COM kinematics and closed loop (eq. 32).
    state = plan.com_state(ts)
    dstate = (plan.com_state(ts + h) - plan.com_state(ts - h)) / (2 * h)
    assert np.max(np.abs(dstate[:, :2] - state[:, 2:])) < 1e-6
    assert np.max(np.abs(dstate[:, 2:] - plan.com_acceleration(ts))) < 1e-6
    # HJB minimisation over u: d/du [g + dJ/dx B u] = 0 at u = control(t, x) for any x.
    xs = rng.normal(size=(ts.size, 4))
    u = plan.control(ts, xs)
    xbar = xs - np.r_[y_f, 0, 0]
    r2 = -2 * ybar @ (pm.D @ pm.Q).T
    grad = (2 * u @ pm.R1 + r2 + 2 * xbar @ pm.N + (2 * xbar @ pm.S1 + plan.s2(ts)) @ pm.B)
    assert np.max(np.abs(grad)) < 1e-10
    # Boundary condition and the hold after t_f.
    assert np.max(np.abs(plan.s2(breaks[-1] - 1e-12))) < 1e-9
    after = breaks[-1] + np.array([0.0, 0.5, 3.0, 50.0, 1e4])
    assert np.all(plan.s2(after) == 0) and np.all(plan.k2(after) == 0)
    assert np.allclose(plan.zmp(after), y_f, atol=0)
    xf = plan.com_state(breaks[-1]) - np.r_[y_f, 0, 0]
    expect = np.array([expm(lqr.A_cl * (t - breaks[-1])) @ xf for t in after])
    assert np.allclose(plan.com_state(after) - np.r_[y_f, 0, 0], expect, atol=1e-13)
    assert np.allclose(plan.com(1e4 + breaks[-1]), y_f, atol=1e-12)


def test_hjb_holds_for_every_state(lqr, pm):
    """
    The HJB equation along the plan, for states away from the nominal.

    With J = xbar^T S1 xbar + xbar^T s2 + s3 (eq. 15) and u* = control(t, x), the
    residual dJ/dt + g(x, u*) + dJ/dx (A x + B u*) is quadratic in x with an
    x-independent part -ds3/dt (s3 is not part of the plan): its differences
    between states must vanish, which tests S1, s2 and ds2/dt together.
    """
    rng = np.random.default_rng(15)
    breaks, coefs = random_reference(rng, 6, 3)
    plan = lqr.solve(breaks, coefs, np.zeros(4))
    ts = (breaks[:-1, None] + np.diff(breaks)[:, None] * np.linspace(0.05, 0.95, 7)).ravel()
    h = 1e-5
    ds2 = (plan.s2(ts + h) - plan.s2(ts - h)) / (2 * h)
    s2, ybar = plan.s2(ts), plan.zmp(ts) - plan.zmp_final

    def residual(xbar):
        u = plan.control(ts, xbar + np.r_[plan.zmp_final, 0, 0])
        err = xbar @ pm.C.T + u @ pm.D.T - ybar                 # y - y_d
        g = np.einsum('mi,ij,mj->m', err, pm.Q, err) + np.einsum('mi,ij,mj->m', u, pm.R, u)
        grad = 2 * xbar @ pm.S1 + s2                            # dJ/dx (S1 symmetric)
        xdot = xbar @ pm.A.T + u @ pm.B.T
        return np.sum(xbar * ds2, axis=1) + g + np.sum(grad * xdot, axis=1)
    base = residual(np.zeros((ts.size, 4)))
    assert np.max(np.abs(base)) > 1e-3                          # -ds3/dt is not trivial
    for scale in (0.1, 1.0, 10.0):
        xbar = rng.normal(scale=scale, size=(ts.size, 4))
        assert np.max(np.abs(residual(xbar) - base)) <= 1e-7 * max(1.0, scale)
    # A wrong s2 (or S1) leaves an x-dependent residual: the check has teeth.
    xbar = rng.normal(size=(ts.size, 4))
    s2 = 1.01 * s2
    assert np.max(np.abs(residual(xbar) - residual(np.zeros((ts.size, 4))))) > 1e-4


def policy_cost(pm, breaks, coefs, x0, policy, horizon=25.0):
    """Integrate the cost (4) of u = policy(t, x) over [t0, t_f + horizon]."""
    edges = list(breaks) + [breaks[-1] + horizon]
    z = np.r_[x0, 0.0]
    for j in range(len(edges) - 1):
        def f(t, z, j=j):
            x = z[:4]
            u = policy(t, x)
            yd = ref_value(breaks, coefs, min(t, np.nextafter(edges[j + 1], -np.inf)))
            e = pm.C @ x + pm.D @ u - yd
            return np.r_[pm.A @ x + pm.B @ u, e @ pm.Q @ e + u @ pm.R @ u]
        z = solve_ivp(f, (edges[j], edges[j + 1]), z, method='DOP853',
                      rtol=1e-11, atol=1e-12).y[:, -1]
    return z[4]


def test_policy_cost_beats_perturbations(lqr, pm):
    rng = np.random.default_rng(8)
    breaks, coefs = random_reference(rng, 5, 1, continuous=True)
    x0 = np.array([0.1, 0.2, -0.1, 0.05])
    plan = lqr.solve(breaks, coefs, x0)

    def optimal(t, x):
        return plan.control(t, x)
    j_opt = policy_cost(pm, breaks, coefs, x0, optimal)
    perturbations = [
        lambda t, x: 0.05 * np.array([np.sin(2 * t), np.cos(3 * t)]),
        lambda t, x: 0.05 * np.exp(-(t - breaks[2]) ** 2) * np.array([1.0, -1.0]),
        lambda t, x: 0.05 * (lqr.K1 @ (x - np.r_[plan.zmp_final, 0, 0])),
        lambda t, x: -0.05 * plan.k2(t),
    ]
    for delta in perturbations:
        for sign in (1.0, -1.0):
            j_pert = policy_cost(pm, breaks, coefs, x0,
                                 lambda t, x: optimal(t, x) + sign * delta(t, x))
            assert j_pert > j_opt * (1 + 1e-7)
    # Value function differences: J(x0) - J(x0') = xbar^T S1 xbar + xbar^T s2(t0) - (...)
    # (s3 cancels), checked against the integrated costs.
    x1 = x0 + np.array([0.05, -0.03, 0.02, 0.04])
    plan1 = lqr.solve(breaks, coefs, x1)
    j1 = policy_cost(pm, breaks, coefs, x1, plan1.control)
    s2_0 = plan.s2(breaks[0])
    xb0, xb1 = x0 - np.r_[plan.zmp_final, 0, 0], x1 - np.r_[plan.zmp_final, 0, 0]
    predicted = xb1 @ lqr.S1 @ xb1 + xb1 @ s2_0 - xb0 @ lqr.S1 @ xb0 - xb0 @ s2_0
    assert abs((j1 - j_opt) - predicted) < 1e-7
    # The value itself, J(x0) = xbar^T S1 xbar + xbar^T s2 + s3 (eq. 15): at xbar = 0 the
    # HJB gives -ds3/dt = g(0, k2) + s2^T B k2, integrated here by Gauss-Legendre.
    nodes, weights = np.polynomial.legendre.leggauss(40)
    half = np.diff(breaks)[:, None] / 2
    ts = (breaks[:-1, None] + half * (nodes + 1)).ravel()
    w = (half * weights).ravel()
    k2, s2 = plan.k2(ts), plan.s2(ts)
    err = k2 @ pm.D.T - (plan.zmp(ts) - plan.zmp_final)
    rate = (np.einsum('mi,ij,mj->m', err, pm.Q, err) + np.einsum('mi,ij,mj->m', k2, pm.R, k2)
            + np.einsum('mi,ij,mj->m', s2, pm.B, k2))
    value = xb0 @ lqr.S1 @ xb0 + xb0 @ s2_0 + w @ rate
    assert abs(value - j_opt) < 1e-7 * max(1.0, j_opt)
    assert j_opt > 0.01


# ------------------------------------------------------- fast vs reference path
@pytest.mark.parametrize('n, k, seed', [(1, 0, 0), (1, 2, 1), (3, 4, 2), (40, 1, 3),
                                        (25, 3, 4), (200, 0, 5)])
def test_fast_matches_reference(lqr, n, k, seed):
    rng = np.random.default_rng(seed)
    breaks, coefs = random_reference(rng, n, k)
    x0 = rng.normal(size=4)
    fast = lqr.solve(breaks, coefs, x0, method='fast')
    ref = lqr.solve(breaks, coefs, x0, method='reference')
    assert fast.method == 'fast' and ref.method == 'reference'
    ts = np.r_[np.linspace(breaks[0] - 0.5, breaks[-1] + 3, 400), breaks]
    for name in ('com', 'com_velocity', 'com_acceleration', 's2', 'k2'):
        a, b = getattr(fast, name)(ts), getattr(ref, name)(ts)
        assert np.max(np.abs(a - b)) <= 1e-10 * max(1.0, np.max(np.abs(b))), name


@pytest.mark.parametrize('n, k, seed', [(1, 0, 0), (3, 4, 2), (40, 1, 3), (25, 3, 4)])
def test_sample_points_matches_reference_path(lqr, n, k, seed):
    """The one-pass sampling of the fast plan against the expm path's public methods."""
    rng = np.random.default_rng(seed)
    breaks, coefs = random_reference(rng, n, k)
    x0 = rng.normal(size=4)
    fast = lqr.solve(breaks, coefs, x0, method='fast')
    ref = lqr.solve(breaks, coefs, x0, method='reference')
    seg = np.sort(rng.integers(0, n, 300))
    tau = rng.uniform(0.0, 1.0, seg.size) * np.diff(breaks)[seg]
    seg = np.r_[seg, np.arange(n), np.arange(n)]        # both sides of every break
    tau = np.r_[tau, np.zeros(n), np.diff(breaks)]
    t = breaks[seg] + tau
    left = np.arange(t.size) >= t.size - n               # the left limits at the breaks
    for plan in (fast, ref):
        p = plan.sample_points(t, seg)
        want = (ref.com(t), ref.com_velocity(t), ref.com_acceleration(t), ref.zmp(t),
                ref.zmp(t, 1), ref.zmp(t, 2), ref.s2(t), ref.k2(t))
        for name, a, b in zip(p._fields, p, want):
            if name not in ('com', 'com_velocity', 's2'):  # the others may jump at breaks
                a, b = a[~left], b[~left]
            assert np.max(np.abs(a - b)) <= 1e-10 * max(1.0, np.max(np.abs(b))), name


def printed_beta(pm, cbar):
    """Return beta by the printed eq. 27 (beta_{j,0} = B2 c_0): a deliberately wrong input."""
    beta = np.zeros(cbar.shape[:2] + (4,))
    k = cbar.shape[1] - 1
    A2_inv_T = np.linalg.inv(pm.A2).T
    beta[:, k] = -cbar[:, k] @ pm.B2.T @ A2_inv_T
    for i in range(k - 1, -1, -1):
        beta[:, i] = ((i + 1) * beta[:, i + 1] - cbar[:, i] @ pm.B2.T) @ A2_inv_T
    beta[:, 0] = cbar[:, 0] @ pm.B2.T
    return beta


@pytest.mark.parametrize('method', ['fast', 'reference'])
def test_segment_parameters_against_the_odes(lqr, pm, method):
    """
    alpha, beta, gamma (eqs. 25-29) against the ODE (22) and the integrated s2.

    beta must make sum_i beta_{j,i} tau^i a particular solution of eq. 22 (a
    polynomial identity in PaperMatrices' A2, B2); alpha must carry what is left of
    the integrated s2: s2_ivp(t_j + tau) - beta_j(tau) = e^{A2 tau} alpha_j; gamma
    must give the integrated k2 by eq. 28.  The printed beta_{j,0} = B2 c_0 and the
    printed exponent sign e^{+A2 dt} fail these checks (shown at the end).
    """
    rng = np.random.default_rng(41)
    breaks, coefs = random_reference(rng, 6, 3)
    plan = lqr.solve(breaks, coefs, np.zeros(4), method=method)
    alpha, beta, gamma = plan.alpha, plan.beta, plan.gamma
    y_f = ref_value(breaks, coefs, breaks[-1])
    cbar = coefs.copy()
    cbar[:, 0] -= y_f

    def ode_residual(beta):
        # d/dtau sum beta_i tau^i - A2 beta(tau) - B2 cbar(tau), coefficient by coefficient.
        lhs = np.zeros_like(beta)
        lhs[:, :-1] = beta[:, 1:] * np.arange(1, beta.shape[1])[None, :, None]
        return np.max(np.abs(lhs - beta @ pm.A2.T - cbar @ pm.B2.T))
    assert ode_residual(beta) < 1e-12
    s2_ivp = integrate_s2(pm, breaks, coefs)
    taus = np.linspace(0.0, 1.0, 6)[:, None] * np.diff(breaks)[None, :]

    def alpha_error(alpha, beta):
        err = 0.0
        for j in range(len(breaks) - 1):
            for tau in taus[:, j]:
                rest = s2_ivp(breaks[j] + tau) - np.polynomial.polynomial.polyval(tau, beta[j])
                err = max(err, np.max(np.abs(rest - expm(pm.A2 * tau) @ alpha[j])))
        return err
    assert alpha_error(alpha, beta) < 1e-8
    assert np.max(np.abs(alpha)) > 0.01
    K_y = np.linalg.solve(pm.R1, pm.D @ pm.Q)
    K_s2 = -0.5 * np.linalg.solve(pm.R1, pm.B.T)
    assert np.max(np.abs(gamma - (cbar @ K_y.T + beta @ K_s2.T))) < 1e-12       # eq. 29
    ts = breaks[:-1] + 0.37 * np.diff(breaks)
    j = np.arange(ts.size)
    k2_ivp = np.array([pm.k2(s2_ivp(t), ref_value(breaks, coefs, t) - y_f) for t in ts])
    k2_eq28 = np.array([K_s2 @ expm(pm.A2 * (t - breaks[i])) @ alpha[i]
                        + np.polynomial.polynomial.polyval(t - breaks[i], gamma[i])
                        for i, t in zip(j, ts)])
    assert np.max(np.abs(k2_eq28 - k2_ivp)) < 1e-8
    # Deliberately wrong inputs fail: the printed beta_{j,0}, the printed exponent sign.
    wrong = printed_beta(pm, cbar)
    assert np.max(np.abs(wrong[:, 1:] - beta[:, 1:])) < 1e-10 and ode_residual(wrong) > 1e-2
    dt = np.diff(breaks)
    alpha_printed_sign = np.array([expm(2 * pm.A2 * d) @ a for d, a in zip(dt, alpha)])
    assert alpha_error(alpha_printed_sign, beta) > 1e-2


def test_long_horizon_10000_segments(lqr):
    """10,000 segments over 4,000 s: finite, matches the reference path."""
    rng = np.random.default_rng(9)
    n = 10000
    # Three segment durations (footstep-like), so the reference path's expm cache works.
    breaks = np.r_[0.0, np.cumsum(rng.choice([0.3, 0.4, 0.5], n))]
    breaks *= 4000.0 / breaks[-1]
    knots = np.cumsum(rng.normal(scale=0.1, size=(n + 1, 2)), axis=0)
    knots[-1] = knots[-2]
    coefs = np.stack([knots[:-1], (knots[1:] - knots[:-1]) / np.diff(breaks)[:, None]], 1)
    x0 = np.array([0.0, 0.0, 0.1, 0.0])
    fast = lqr.solve(breaks, coefs, x0, method='fast')
    ref = lqr.solve(breaks, coefs, x0, method='reference')
    # e^{|Re lam| t} over the plan overflows a float many times over (e^709.8): every
    # exponential must stay referenced to a nearby break.
    assert (breaks[-1] - breaks[0]) * np.max(-lqr.eigenvalues.real) > 5 * 709.8
    # At every break (the recurrences' own points).
    scale = np.max(np.abs(ref.com_state(breaks)))
    assert np.max(np.abs(fast.com_state(breaks) - ref.com_state(breaks))) <= 1e-10 * scale
    assert np.max(np.abs(fast.s2(breaks) - ref.s2(breaks))) <= 1e-10 * scale
    ts = np.r_[rng.uniform(0, 4000, 150), np.linspace(3990, 4010, 50)]
    for name in ('com_state', 's2', 'k2'):
        got, want = getattr(fast, name)(ts), getattr(ref, name)(ts)
        assert np.all(np.isfinite(got))
        assert np.max(np.abs(got - want)) <= 1e-10 * max(1.0, np.max(np.abs(want))), name


def test_long_segment_and_tiny_segments(lqr, pm):
    """A 300 s hold (e^{|Re lam| 300 s} overflows) and 1e-4 s segments."""
    breaks = np.r_[0.0, 1.0, 1.0001, 1.0002, 1.0003, 301.0003, 301.0004, 302.0]
    rng = np.random.default_rng(12)
    coefs = rng.normal(scale=0.3, size=(7, 2, 2))
    coefs[4, 1] = 0.0  # the long segment is a hold
    x0 = np.array([0.1, -0.1, 0.0, 0.2])
    plan = lqr.solve(breaks, coefs, x0)
    s2_ivp = integrate_s2(pm, breaks, coefs)
    x_ivp = integrate_com(pm, breaks, coefs, x0, s2_ivp)
    ts = np.r_[np.linspace(0, 1.0004, 41), np.linspace(290, 306, 41), 150.0]
    assert np.max(np.abs(plan.s2(ts) - np.array([s2_ivp(t) for t in ts]))) <= 1e-7
    assert np.max(np.abs(plan.com_state(ts) - np.array([x_ivp(t) for t in ts]))) <= 1e-7
    tiny = np.r_[0.0, np.cumsum(np.full(60, 1e-4))]
    tiny_coefs = rng.normal(size=(60, 2, 2))
    fast = lqr.solve(tiny, tiny_coefs, x0, method='fast')
    ref = lqr.solve(tiny, tiny_coefs, x0, method='reference')
    tt = np.linspace(0, 0.01, 77)
    assert np.max(np.abs(fast.com_state(tt) - ref.com_state(tt))) < 1e-11
    assert np.max(np.abs(fast.s2(tt) - ref.s2(tt))) < 1e-11


def test_ill_conditioned_eigenbasis_falls_back():
    """
    A nearly critically damped closed loop (R = 1e-9 I): the reference path, exact.

    The COM and s2 (not only s2) on 0.3 s ramps and a 20 s hold against solve_ivp;
    a deliberately wrong input (the plan of coefficients moved by 1e-6) fails.
    """
    lqr = ZmpLqr(1.0, np.eye(2), 1e-9 * np.eye(2))
    assert not lqr.fast_path_available and lqr.eigenbasis_condition > 1e6
    breaks = np.array([0.0, 0.3, 0.6, 20.6, 20.9, 21.2])
    knots = np.array([[0, 0], [0.1, 0.1], [0.2, -0.1], [0.2, -0.1], [0.4, 0.1], [0.4, 0.1]])
    coefs = np.stack([knots[:-1], np.diff(knots, axis=0) / np.diff(breaks)[:, None]], 1)
    x0 = np.array([0.05, -0.02, 0.1, 0.0])
    plan = lqr.solve(breaks, coefs, x0)
    assert plan.method == 'reference'
    with pytest.raises(ValueError, match='fast path'):
        lqr.solve(breaks, coefs, x0, method='fast')
    pm_stiff = PaperMatrices(1.0, np.eye(2), 1e-9 * np.eye(2))
    s2_ivp = integrate_s2(pm_stiff, breaks, coefs)
    x_ivp = integrate_com(pm_stiff, breaks, coefs, x0, s2_ivp)
    ts = np.r_[np.linspace(0, 0.6, 31), np.linspace(0.6, 20.6, 41), np.linspace(20.6, 24, 31)]
    s2_ref = np.array([s2_ivp(t) for t in ts])
    x_ref = np.array([x_ivp(t) for t in ts])
    assert np.max(np.abs(plan.s2(ts) - s2_ref)) <= 1e-8 and np.max(np.abs(s2_ref)) > 0.05
    assert np.max(np.abs(plan.com_state(ts) - x_ref)) <= 1e-8
    moved = coefs.copy()
    moved[3, 0] += 1e-6
    assert np.max(np.abs(lqr.solve(breaks, moved, x0).com_state(ts) - x_ref)) > 1e-7


def test_plan_keeps_read_only_copies(lqr):
    """Mutating breaks, coefs or x0 after solve changes nothing (issue 10.3)."""
    rng = np.random.default_rng(13)
    breaks, coefs = random_reference(rng, 5, 2)
    x0 = rng.normal(size=4)
    ts = np.linspace(breaks[0], breaks[-1] + 1, 57)
    for method in ('fast', 'reference'):
        b, c, x = breaks.copy(), coefs.copy(), x0.copy()
        plan = lqr.solve(b, c, x, method=method)
        before = plan.evaluate(ts)
        b[2] += 0.1
        c[:] *= 3.0
        x[:] = 7.0
        after = plan.evaluate(ts)
        for name in before._fields:
            assert np.array_equal(getattr(before, name), getattr(after, name)), name
        assert np.array_equal(plan.breaks, breaks) and np.array_equal(plan.coefs, coefs)
        for arr in (plan.breaks, plan.coefs, plan.zmp_final):
            with pytest.raises(ValueError, match='read-only'):
                arr[0] = 1.0
    # The same mutation before solving does change the plan: the check can fail.
    c = coefs.copy()
    c[:] *= 3.0
    assert np.max(np.abs(lqr.solve(breaks, c, x0).k2(ts) - before.k2)) > 1e-3


@pytest.mark.parametrize('method', ['fast', 'reference'])
def test_overflow_raises_instead_of_returning_garbage(lqr, method):
    """Finite but absurd inputs whose solution overflows raise a clear ValueError."""
    breaks = np.array([0.0, 1.0, 2.0])
    coefs = np.zeros((2, 2, 2))
    coefs[0, 1] = 1e308
    with warnings.catch_warnings():
        # numpy's overflow warnings on the reference path; the compiled kernel emits none
        warnings.simplefilter('ignore', RuntimeWarning)
        with pytest.raises(ValueError, match='not finite'):
            lqr.solve(breaks, coefs, np.zeros(4), method=method)
    coefs[0, 1] = 1e3                                    # large but fine
    assert np.all(np.isfinite(lqr.solve(breaks, coefs, np.zeros(4), method=method).com(1.5)))


# ---------------------------------------------------------------- the ZmpPlan API
def test_plan_api_shapes_and_vectorization(lqr):
    rng = np.random.default_rng(4)
    breaks, coefs = random_reference(rng, 5, 2)
    plan = lqr.solve(list(breaks), coefs.tolist(), [0, 0, 0, 0])
    ts = np.linspace(breaks[0], breaks[-1] + 1, 13)
    assert plan.t_final == breaks[-1] and np.array_equal(plan.breaks, breaks)
    assert plan.coefs.shape == coefs.shape and plan.zmp_final.shape == (2,)
    expect = {'com': 2, 'com_velocity': 2, 'com_acceleration': 2, 'com_state': 4,
              's2': 4, 'k2': 2, 'zmp': 2}
    for name, dim in expect.items():
        arr = getattr(plan, name)(ts)
        assert arr.shape == (ts.size, dim), name
        single = np.array([getattr(plan, name)(t) for t in ts])
        assert single.shape == (ts.size, dim)
        assert np.allclose(arr, single, rtol=0, atol=1e-14), name
    assert plan.control(ts[0], np.zeros(4)).shape == (2,)
    assert plan.control(ts, np.zeros((ts.size, 4))).shape == (ts.size, 2)
    x = rng.normal(size=4)
    u = plan.control(ts[3], x)
    assert np.allclose(u, lqr.K1 @ (x - np.r_[plan.zmp_final, 0, 0]) + plan.k2(ts[3]))
    # The nominal control is the nominal acceleration.
    assert np.allclose(plan.control(ts, plan.com_state(ts)), plan.com_acceleration(ts),
                       atol=1e-12)
    # Times before breaks[0] are clamped to breaks[0].
    assert np.allclose(plan.com_state(breaks[0] - 5.0), plan.com_state(breaks[0]))
    # evaluate(): shapes here; its values are checked against integration above.
    samples = plan.evaluate(ts[4])
    assert [getattr(samples, name).shape for name in samples._fields] == [(2,)] * 4 + [(4,), (2,)]


def test_zmp_reference_and_derivatives(lqr):
    breaks = np.array([0.0, 1.0, 2.5])
    coefs = np.array([[[1.0, 2.0], [0.5, -1.0], [0.2, 0.0]],
                      [[0.0, 1.0], [0.0, 0.0], [0.0, 0.0]]])
    plan = lqr.solve(breaks, coefs, np.zeros(4))
    t = 0.4
    assert np.allclose(plan.zmp(t), [1 + 0.5 * t + 0.2 * t * t, 2 - t])
    assert np.allclose(plan.zmp(t, derivative=1), [0.5 + 0.4 * t, -1])
    assert np.allclose(plan.zmp(t, derivative=2), [0.4, 0])
    assert np.allclose(plan.zmp(t, derivative=3), [0, 0])
    assert np.allclose(plan.zmp(1.0), [0, 1])  # right-continuous at a jump
    assert np.allclose(plan.zmp(9.0), [0, 1]) and np.allclose(plan.zmp_final, [0, 1])
    assert np.allclose(plan.zmp(9.0, derivative=1), [0, 0])
    with pytest.raises(ValueError, match='derivative'):
        plan.zmp(t, derivative=-1)


@pytest.mark.parametrize('method', ['fast', 'reference'])
@pytest.mark.parametrize('k, t0', [(0, 0.0), (1, 37.5), (3, -3.0), (1, 1000.0)])
def test_no_jump_just_below_a_break(lqr, method, k, t0):
    """Regression: a query at break - 1e-13 sees the same COM and s2 as at the break."""
    rng = np.random.default_rng(20 + k)
    breaks, coefs = random_reference(rng, 8, k)       # discontinuous reference
    breaks += t0 - breaks[0]
    plan = lqr.solve(breaks, coefs, rng.normal(size=4), method=method)
    inner = breaks[1:]                                 # every break after the first
    below = np.r_[inner - 1e-13, np.nextafter(inner, -np.inf)]
    at = np.r_[inner, inner]
    assert np.all(below < at)
    assert np.max(np.abs(plan.com_state(below) - plan.com_state(at))) <= 1e-11
    assert np.max(np.abs(plan.s2(below) - plan.s2(at))) <= 1e-11
    # Scalar queries take the same path.
    t = float(inner[2])
    assert np.max(np.abs(plan.com(t - 1e-13) - plan.com(t))) <= 1e-11
    # ... while the reference itself does jump there, so the segment changed.
    assert np.max(np.abs(plan.zmp(below[:-1]) - plan.zmp(at[:-1]))) > 1e-3


@pytest.mark.parametrize('method', ['fast', 'reference'])
def test_hold_after_the_last_break_is_exact(lqr, method):
    """After t_f: y_d = y_d(t_f), s2 = k2 = 0, closed-loop decay; no extrapolation."""
    rng = np.random.default_rng(31)
    breaks, coefs = random_reference(rng, 5, 2)
    coefs[-1, 1:] = [[0.8, -0.6], [0.3, 0.2]]          # the last segment keeps moving
    plan = lqr.solve(breaks, coefs, np.array([0.3, 0.1, -0.2, 0.4]), method=method)
    t_f = breaks[-1]
    y_f = np.polynomial.polynomial.polyval(t_f - breaks[-2], coefs[-1])
    assert np.array_equal(plan.zmp_final, y_f)
    after = t_f + np.array([0.0, 1e-13, 0.5, 3.0, 50.0, 1e4])
    assert np.array_equal(plan.zmp(after), np.tile(y_f, (after.size, 1)))
    assert np.all(plan.zmp(after, derivative=1) == 0)
    assert np.all(plan.s2(after) == 0) and np.all(plan.k2(after) == 0)
    xbar_f = plan.com_state(t_f) - np.r_[y_f, 0, 0]
    expect = np.array([expm(lqr.A_cl * (t - t_f)) @ xbar_f for t in after])
    xbar = plan.com_state(after) - np.r_[y_f, 0, 0]
    assert np.max(np.abs(xbar - expect)) <= 1e-13
    assert np.max(np.abs(plan.com_acceleration(after) - xbar @ lqr.K1.T)) <= 1e-13
    assert np.max(np.abs(plan.com(t_f + 1e4) - y_f)) <= 1e-12
    # Extrapolating the last segment would have moved the ZMP and the COM elsewhere.
    assert np.max(np.abs(np.polynomial.polynomial.polyval(t_f + 3 - breaks[-2], coefs[-1])
                         - y_f)) > 1.0
    assert np.max(np.abs(xbar_f)) > 1e-2                # the decay is not trivially zero


@pytest.mark.parametrize('method', ['fast', 'reference'])
def test_queries_are_vectorized(lqr, method):
    """The number of Python calls per query batch does not grow with the batch size."""
    rng = np.random.default_rng(6)
    breaks, coefs = random_reference(rng, 9, 3)
    plan = lqr.solve(breaks, coefs, rng.normal(size=4), method=method)
    x = rng.normal(size=4)

    def calls(m):
        # Same longest time into a segment and past t_f: the exponential's squaring
        # steps depend on it.
        ts = np.r_[np.linspace(breaks[0] - 1, breaks[-1] + 5, m), breaks[-1] + 60,
                   np.nextafter(breaks[1:], -np.inf)]
        xs = np.tile(x, (ts.size, 1))
        count = [0]

        def profile(frame, event, arg):
            count[0] += event in ('call', 'c_call')
        sys.setprofile(profile)
        try:
            for name in ('com', 'com_velocity', 'com_acceleration', 'com_state', 's2', 'k2',
                         'zmp'):
                getattr(plan, name)(ts)
            plan.control(ts, xs)
        finally:
            sys.setprofile(None)
        return count[0]
    calls(20)                                          # warm-up: lazy imports, caches
    small, large = calls(20), calls(5000)
    assert small > 50                                  # the profiler saw the work
    assert large == small


def test_scaled_expm_matches_scipy():
    """The batched exponential of the reference path's queries, against scipy's expm."""
    for R in (R_ND, 1e-9 * np.eye(2)):                 # fast path and fallback cases
        lqr = ZmpLqr(HEIGHT, Q_ND, R)
        for mat, expo in ((lqr.A_cl, lqr._expm_cl),):
            taus = np.r_[0.0, 1e-13, 1e-4, np.linspace(0.01, 3.0, 23), 8.0]
            got = expo(taus)
            assert got.shape == (taus.size, mat.shape[0], mat.shape[0])
            for tau, e in zip(taus, got):
                want = expm(mat * tau)
                assert np.max(np.abs(e - want)) <= 1e-12 * max(1.0, np.max(np.abs(want)))
        decay = lqr._expm_cl(np.array([1e4]))[0]
        assert np.all(np.isfinite(decay)) and np.max(np.abs(decay)) < 1e-300


def test_fast_path_shares_recurrences_of_equal_eigenvalues():
    """Isotropic cost: x and y modes share e^{lam dt} (one distinct eigenvalue); same plan."""
    lqr = ZmpLqr(HEIGHT, np.eye(2), 0.1 * np.eye(2))
    assert lqr._distinct_lam.size == 1 and lqr._mode_group.tolist() == [0, 0]
    rng = np.random.default_rng(22)
    breaks, coefs = random_reference(rng, 30, 3)
    x0 = rng.normal(size=4)
    fast = lqr.solve(breaks, coefs, x0, method='fast')
    ref = lqr.solve(breaks, coefs, x0, method='reference')
    ts = np.r_[np.linspace(breaks[0], breaks[-1] + 3, 300), breaks]
    for name in ('com_state', 's2', 'k2'):
        a, b = getattr(fast, name)(ts), getattr(ref, name)(ts)
        assert np.max(np.abs(a - b)) <= 1e-10 * max(1.0, np.max(np.abs(b))), name


@pytest.mark.parametrize('k', [1, 3])
def test_fast_path_without_exact_conjugate_pairs(monkeypatch, k):
    """
    Eigenvectors that are not exact conjugates: all four modes kept with weight 1.

    np.linalg.eig returns exact conjugate pairs for this real A + B K1, so the
    fallback is forced by rotating every second eigenvector's phase (still an
    eigenbasis); the plan must equal the reference path's (which uses no eig).
    """
    eig = np.linalg.eig

    def unpaired(mat):
        lam, V = eig(mat)
        V = V.copy()
        V[:, 1::2] *= np.exp(0.7j)
        return lam, V
    monkeypatch.setattr(np.linalg, 'eig', unpaired)
    lqr = ZmpLqr(HEIGHT, Q_ND, R_ND)
    monkeypatch.undo()
    assert lqr.fast_path_available and lqr._n_modes == 4 and lqr._distinct_lam.size == 4
    rng = np.random.default_rng(23)
    breaks, coefs = random_reference(rng, 20, k)
    x0 = rng.normal(size=4)
    fast = lqr.solve(breaks, coefs, x0, method='fast')
    ref = lqr.solve(breaks, coefs, x0, method='reference')
    ts = np.r_[np.linspace(breaks[0], breaks[-1] + 3, 300), breaks]
    for name in ('com_state', 's2', 'k2', 'com_acceleration'):
        a, b = getattr(fast, name)(ts), getattr(ref, name)(ts)
        assert np.max(np.abs(a - b)) <= 1e-10 * max(1.0, np.max(np.abs(b))), name
    inside = np.linspace(breaks[0], breaks[-1], 200)         # sample_block's domain
    got = fast.sample_block(inside, np.minimum(
        np.searchsorted(breaks, inside, side='right') - 1, breaks.size - 2))
    assert np.max(np.abs(got[:, 8:12] - ref.s2(inside))) <= 1e-10
    assert np.max(np.abs(got[:, 0:4] - ref.com_state(inside))) <= 1e-10


def test_fast_path_takes_any_float_array_layout(lqr):
    """Strided, read-only and list inputs give the reference path's plan; inputs untouched."""
    rng = np.random.default_rng(24)
    breaks, coefs = random_reference(rng, 12, 2)
    x0 = rng.normal(size=4)
    ref = lqr.solve(breaks, coefs, x0, method='reference')
    ts = np.linspace(breaks[0], breaks[-1] + 2, 91)
    held = [np.zeros(2 * a.size) for a in (breaks, coefs, x0)]    # every second element
    for h, a in zip(held, (breaks, coefs, x0)):
        h[1::2] = a.ravel()
    strided = [h[1::2].reshape(a.shape) for h, a in zip(held, (breaks, coefs, x0))]
    assert not any(a.flags.c_contiguous for a in strided)
    readonly = [a.copy() for a in (breaks, coefs, x0)]
    for a in readonly:
        a.setflags(write=False)
    cases = [strided, readonly, (breaks.tolist(), coefs.tolist(), x0.tolist())]
    for b, c, x in cases:
        plan = lqr.solve(b, c, x)
        assert plan.method == 'fast'
        assert np.max(np.abs(plan.com_state(ts) - ref.com_state(ts))) <= 1e-10
        assert np.max(np.abs(plan.s2(ts) - ref.s2(ts))) <= 1e-10
    assert all(np.array_equal(a, b) for a, b in zip(strided, (breaks, coefs, x0)))


def test_constant_reference_at_rest_is_stationary(lqr):
    """A single k = 0 segment with the COM on it: nothing moves, s2 = k2 = 0."""
    plan = lqr.solve([0.0, 2.0], [[[0.3, -0.2]]], [0.3, -0.2, 0, 0])
    ts = np.linspace(0, 5, 11)
    assert np.allclose(plan.com(ts), [0.3, -0.2], atol=1e-15)
    assert np.allclose(plan.s2(ts), 0, atol=1e-15)
    assert np.allclose(plan.k2(ts), 0, atol=1e-15)


# -------------------------------------------------------------- invalid inputs
@pytest.mark.parametrize('kwargs, match', [
    (dict(com_height=0.0), 'com_height'),
    (dict(com_height=-1.0), 'com_height'),
    (dict(com_height=np.nan), 'com_height'),
    (dict(gravity=0.0), 'gravity'),
    (dict(gravity=-9.81), 'gravity'),
    (dict(Q=np.eye(3)), 'Q must have shape'),
    (dict(Q=[[1.0, 0.5], [0.0, 1.0]]), 'Q must be symmetric'),
    (dict(Q=[[1.0, 0.0], [0.0, -1.0]]), 'Q must be positive definite'),
    (dict(Q=[[1.0, 0.0], [0.0, 0.0]]), 'Q must be positive definite'),
    (dict(R=[[1.0, np.inf], [np.inf, 1.0]]), 'R contains non-finite'),
    (dict(R=[[1.0, 2.0], [2.0, 1.0]]), 'R must be positive definite'),
    (dict(com_height='high'), 'com_height'),
    (dict(com_height=np.inf), 'com_height'),
    (dict(gravity=np.nan), 'gravity'),
    (dict(Q=[[np.nan, 0.0], [0.0, 1.0]]), 'Q contains non-finite'),
    (dict(R=np.eye(3)), 'R must have shape'),
    (dict(R=[1.0, 1.0]), 'R must have shape'),
    (dict(R=[[0.1, 0.05], [0.0, 0.1]]), 'R must be symmetric'),
    (dict(R=-0.1 * np.eye(2)), 'R must be positive definite'),
])
def test_invalid_constructor_arguments(kwargs, match):
    args = dict(com_height=1.0, Q=np.eye(2), R=0.1 * np.eye(2), gravity=9.81)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        ZmpLqr(**args)


GOOD = (np.array([0.0, 1.0, 2.0]), np.zeros((2, 2, 2)), np.zeros(4))


@pytest.mark.parametrize('index, value, match', [
    (0, np.array([0.0, 1.0]), 'breaks must have shape'),
    (0, np.array([0.0, 1.0, 1.0]), 'strictly increasing'),
    (0, np.array([0.0, 2.0, 1.0]), 'strictly increasing'),
    (0, np.array([0.0, np.nan, 2.0]), 'breaks contains non-finite'),
    (0, np.array([0.0, 1.0, np.inf]), 'breaks contains non-finite'),
    (0, np.array([-np.inf, 1.0, 2.0]), 'breaks contains non-finite'),
    (0, np.array([-1e308, 0.0, 1e308]), 'finite span'),
    (0, np.zeros((3, 1)), 'breaks must have shape'),
    (1, np.zeros((2, 2)), 'coefs must have shape'),
    (1, np.zeros((2, 2, 3)), 'coefs must have shape'),
    (1, np.zeros((0, 2, 2)), 'coefs must have shape'),
    (1, np.zeros((2, 0, 2)), 'coefs must have shape'),
    (1, np.full((2, 2, 2), np.inf), 'coefs contains non-finite'),
    (1, np.where(np.arange(8).reshape(2, 2, 2) == 5, np.nan, 0.0), 'coefs contains non-finite'),
    (2, np.zeros(3), 'x0 must have shape'),
    (2, np.array([0.0, 0.0, np.nan, 0.0]), 'x0 contains non-finite'),
    (2, np.array([np.inf, 0.0, 0.0, 0.0]), 'x0 contains non-finite'),
    (2, np.zeros((1, 4)), 'x0 must have shape'),
    (2, 'x', 'numeric'),
])
@pytest.mark.parametrize('method', ['auto', 'fast', 'reference'])
@pytest.mark.filterwarnings('ignore::RuntimeWarning')
def test_invalid_solve_arguments(lqr, index, value, match, method):
    """Every invalid input raises ValueError naming the problem, on both paths."""
    args = list(GOOD)
    args[index] = value
    with pytest.raises(ValueError, match=match):
        lqr.solve(*args, method=method)
    with pytest.raises(ValueError, match='method'):
        lqr.solve(*GOOD, method='magic')


def test_invalid_query_arguments(lqr):
    plan = lqr.solve(*GOOD)
    with pytest.raises(ValueError, match='non-finite'):
        plan.com([0.0, np.nan])
    with pytest.raises(ValueError, match='1-D'):
        plan.s2(np.zeros((2, 2)))
    with pytest.raises(ValueError, match='x must have shape'):
        plan.control(0.0, np.zeros(3))


def test_the_kernel_compiles_in_memory_when_no_cache_directory_is_writable():
    # NUMBA_CACHE_LOCATOR_CLASSES=ZipCacheLocator leaves numba no place to cache (that locator
    # only serves zipped sources): as on a read-only install with a read-only home
    script = (
        'import warnings, numpy as np\n'
        'with warnings.catch_warnings(record=True) as caught:\n'
        '    warnings.simplefilter("always")\n'
        '    from zmp_lqr_ros.lqr import ZmpLqr\n'
        'print(sum("compiling the ZMP-LQR solve kernel in memory" in str(w.message)'
        ' for w in caught))\n'
        'lqr = ZmpLqr(1.0, np.eye(2), 1e-3 * np.eye(2))\n'
        'breaks = np.array([0.0, 0.7, 1.5, 2.0])\n'
        'coefs = np.array([[[0.0, 0.0], [0.2, -0.1]], [[0.14, -0.07], [0.0, 0.0]],'
        ' [[0.14, -0.07], [-0.28, 0.14]]])\n'
        'fast, reference = (lqr.solve(breaks, coefs, np.zeros(4), method=m)'
        ' for m in ("fast", "reference"))\n'
        'print(max(np.max(np.abs(fast.com(t) - reference.com(t))) for t in (0.0, 0.9, 1.7)))\n')
    env = dict(os.environ, NUMBA_CACHE_LOCATOR_CLASSES='ZipCacheLocator')
    result = subprocess.run([sys.executable, '-c', script], env=env, capture_output=True,
                            text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    warned, difference = result.stdout.split()
    assert int(warned) == 1
    assert float(difference) < 1e-10
