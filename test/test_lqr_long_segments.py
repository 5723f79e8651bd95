"""
Long segments (issue 10.1): holds of 20 s and 300 s, R from 1e-9 I to I, every path.

The reference is integration (test_lqr's helpers: s2 backward by eq. 22, the COM
forward under u = K1 xbar + k2 with k2 from the integrated s2), never lqr.py.
Drake's ZmpPlanner is compared on the 20 s holds in test_lqr_drake.py; on the
300 s holds Drake itself returns NaN (R <= 1e-3) or an s2 that is still at its
hold value 1 s before the hold ends (R = I), so only integration is used there.
"""

import numpy as np
import pytest
from scipy.linalg import expm

from test_lqr import PaperMatrices, integrate_com, integrate_s2
from zmp_lqr_ros.lqr import ZmpLqr

HEIGHT = 1.0
R_SCALES = (1e-9, 1e-6, 1e-3, 1.0)
HOLDS = (20.0, 300.0)
TOL = 1e-8


def long_hold_reference(hold):
    """Ramp, ramp, a hold of ``hold`` s, ramp, a final hold of ``hold`` s (linear)."""
    breaks = np.array([0.0, 0.5, 1.0, 1.0 + hold, 1.5 + hold, 1.5 + 2 * hold])
    knots = np.array([[0.0, 0.0], [0.1, 0.1], [0.2, -0.1], [0.2, -0.1], [0.4, 0.1],
                      [0.4, 0.1]])
    coefs = np.stack([knots[:-1], np.diff(knots, axis=0) / np.diff(breaks)[:, None]], 1)
    return breaks, coefs


X0 = np.array([0.05, -0.02, 0.1, 0.0])
_INTEGRATED = {}


def integrated(hold, r_scale):
    """Return (times, s2, COM state) from solve_ivp, cached per case."""
    key = (hold, r_scale)
    if key not in _INTEGRATED:
        pm = PaperMatrices(HEIGHT, np.eye(2), r_scale * np.eye(2))
        breaks, coefs = long_hold_reference(hold)
        s2_ivp = integrate_s2(pm, breaks, coefs)
        x_ivp = integrate_com(pm, breaks, coefs, X0, s2_ivp)
        near = (breaks[2:5, None] + np.array([0.01, 0.5, 2.0, 10.0])).ravel()
        ts = np.sort(np.r_[np.linspace(0.0, breaks[-1] + 4.0, 301), breaks[1:] - 1e-9, near])
        _INTEGRATED[key] = (ts, np.array([s2_ivp(t) for t in ts]),
                            np.array([x_ivp(t) for t in ts]))
    return _INTEGRATED[key]


@pytest.mark.parametrize('hold', HOLDS)
@pytest.mark.parametrize('r_scale', R_SCALES)
def test_long_holds_against_integration(hold, r_scale):
    """
    COM state and s2 on every path; the fast path refuses when its basis is bad.

    A 300 s hold: any exponential of the fast path's recurrences referenced at
    the hold's far end would overflow or lose all precision.
    """
    lqr = ZmpLqr(HEIGHT, np.eye(2), r_scale * np.eye(2))
    breaks, coefs = long_hold_reference(hold)
    if hold == 300.0:
        # e^{|Re lam| hold} > e^200: an exponential referenced at the hold's other end
        # would leave nothing of float precision.
        assert hold * np.max(-lqr.eigenvalues.real) > 200.0
    ts, s2_ref, x_ref = integrated(hold, r_scale)
    assert np.max(np.abs(s2_ref)) > 0.1 and np.max(np.abs(x_ref[:, 2:])) > 0.05
    methods = ['auto', 'reference'] + (['fast'] if lqr.fast_path_available else [])
    for method in methods:
        plan = lqr.solve(breaks, coefs, X0, method=method)
        assert np.max(np.abs(plan.com_state(ts) - x_ref)) <= TOL, method
        assert np.max(np.abs(plan.s2(ts) - s2_ref)) <= TOL, method
    if not lqr.fast_path_available:
        assert r_scale == 1e-9
        with pytest.raises(ValueError, match='fast path unavailable'):
            lqr.solve(breaks, coefs, X0, method='fast')


def start_referenced_com(lqr, breaks, coefs, x0, ts):
    """
    Return the COM by eqs. 25 and 37 as printed: exponentials from segment starts.

    Algorithms 1 and 2 with the errata's corrections but alpha_j at t_j, so s2 is
    e^{A2 tau} alpha_j with alpha_j = e^{-A2 dt_j} (...): exact in exact arithmetic,
    but on a long segment e^{A2 tau} and e^{Az tau} grow like e^{|lam| tau} while
    alpha_j's rounding error does not shrink.  A deliberately wrong implementation
    (the previous reference path) for piecewise linear references.
    """
    Az, Bz, A2 = lqr.Az, lqr.Bz, lqr.A2
    y_f = coefs[-1, 0] + coefs[-1, 1] * (breaks[-1] - breaks[-2])
    cbar = coefs.copy()
    cbar[:, 0] -= y_f
    Az_inv_T = np.linalg.inv(Az).T
    b1 = -cbar[:, 1] @ Bz.T @ Az_inv_T
    b0 = (b1 - cbar[:, 0] @ Bz.T) @ Az_inv_T
    dt = np.diff(breaks)
    alpha = np.zeros((dt.size, 4))
    s2_next = np.zeros(4)
    for j in range(dt.size - 1, -1, -1):
        alpha[j] = expm(-A2 * dt[j]) @ (s2_next - b0[j, 4:] - b1[j, 4:] * dt[j])
        s2_next = alpha[j] + b0[j, 4:]
    a = np.zeros((dt.size, 8))
    xbar = x0 - np.r_[y_f, 0, 0]
    for j in range(dt.size):
        a[j] = np.r_[xbar - b0[j, :4], alpha[j]]
        xbar = (expm(Az * dt[j]) @ a[j])[:4] + b0[j, :4] + b1[j, :4] * dt[j]
    j = np.clip(np.searchsorted(breaks, ts, side='right') - 1, 0, dt.size - 1)
    tau = ts - breaks[j]
    z = np.array([expm(Az * t) @ a[i] for i, t in zip(j, tau)]) + b0[j] + b1[j] * tau[:, None]
    return z[:, :2] + y_f


def test_start_referenced_exponentials_fail_the_check():
    """The check has teeth: the previous (start-referenced) reference path fails it."""
    lqr = ZmpLqr(HEIGHT, np.eye(2), 1e-3 * np.eye(2))
    breaks, coefs = long_hold_reference(20.0)
    ts, _, x_ref = integrated(20.0, 1e-3)
    inside = ts < breaks[-1]
    wrong = start_referenced_com(lqr, breaks, coefs, X0, ts[inside])
    assert np.max(np.abs(wrong - x_ref[inside, :2])) > 1.0          # metres off
    # ... while on short segments the same formulas are right (they are not garbage).
    short = np.array([0.0, 0.5, 1.0, 1.6, 2.1, 2.7])
    s_coefs = np.stack([coefs[:, 0], coefs[:, 1] * np.diff(breaks)[:, None]
                        / np.diff(short)[:, None]], 1)
    tt = np.linspace(0, 2.6, 27)
    good = lqr.solve(short, s_coefs, X0, method='reference').com(tt)
    assert np.max(np.abs(start_referenced_com(lqr, short, s_coefs, X0, tt) - good)) < 1e-10
