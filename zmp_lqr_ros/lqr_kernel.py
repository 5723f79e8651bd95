"""
The fast path's solve as one compiled kernel (doc/derivation.md, "The fast path", F1-F5).

``solve_segments`` runs every per-segment step of ZmpLqr's eigen-coordinate
solve in one call of numba-compiled code: the particular solutions b_j, the
jumps g_j in modes (F2), the exponentials e^{lam dt_j}, the backward pass over
the unstable modes (F3), q_0 (F5) and the forward pass over the stable ones
(F4), as scalar loops over the segments, with the input checks and the
finiteness test of the result.  A solve is a few microseconds of compiled
code and no numpy call per step, so its cost hardly grows when the CPU's caches
are cold.  Compiled once per machine (numba's ``cache=True``: a file beside
this module, or in numba's user cache directory when that is read-only) and
loaded when this module is imported.  Pure: numpy and numba.
"""

import warnings

import numba
import numpy as np
from numba import types

#: ``solve_segments`` status: the solution is finite.
OK = 0
#: ``solve_segments`` status: breaks not finite, not strictly increasing or of an infinite
#: span, or x0 not finite (the caller names which).
INVALID_INPUT = 1
#: ``solve_segments`` status: the solution is not finite: a coefficient is not, or an
#: overflow (the caller names which).
NOT_FINITE = 2

_REAL1, _REAL3 = types.float64[::1], types.float64[:, :, ::1]
# breaks, coefs, x0 of any layout, writable or not (a plan's read-only arrays included)
_INPUTS = tuple(types.Array(types.float64, ndim, 'A', readonly=True) for ndim in (1, 3, 1)) + (
    types.float64[:, ::1], types.complex128[:, ::1], types.complex128[:, ::1],
    types.complex128[::1], types.int64[::1])
_SIGNATURE = types.Tuple((types.int64, _REAL1, _REAL3, _REAL1, _REAL3, _REAL1,
                          types.complex128[:, ::1]))(*_INPUTS)


def _compiled(function):
    """
    Compile ``function`` for _SIGNATURE, cached on disk when numba has somewhere to write.

    numba raises RuntimeError at compile time when neither the package
    directory nor its user cache directory is writable (a read-only install
    and home): then the kernel is compiled in memory at every start instead.
    """
    try:
        return numba.njit(_SIGNATURE, cache=True, nogil=True)(function)
    except RuntimeError as error:
        if 'no locator available' not in str(error):
            raise
        warnings.warn(f'{error}: compiling the ZMP-LQR solve kernel in memory at every start '
                      '(2-3 s); set NUMBA_CACHE_DIR to a writable directory to cache it',
                      RuntimeWarning)
        return numba.njit(_SIGNATURE, cache=False, nogil=True)(function)


@_compiled
def solve_segments(breaks, coefs, x0, b_map, from_z, to_s2, distinct_lam, group):
    """
    Solve the fast path's recurrences over all segments (eqs. F2-F5).

    breaks (n+1,), coefs (n, k+1, 2), x0 (4,) as ZmpLqr.solve takes them;
    ``b_map`` (8(k+1), 2(k+1)) maps vec(c_j) to the particular solution's
    coefficients b_{j,i} (rows i-major); ``from_z`` (2 nm, 8) is Z^-1 on the nm
    kept modes (stable, then unstable); ``to_s2`` (4, nm) the weighted s2 rows
    of Z on the unstable ones; ``group[m]`` is mode m's index in
    ``distinct_lam``.  Returns (status, breaks, coefs, dt, stacked, offset,
    modes): copies of the inputs, dt_j, ``stacked`` (n, k+1, 10) the
    polynomials [b_j | c_j], ``offset`` (10,) = [b_n(0); y_d(t_f)] and
    ``modes`` (n+1, 2 nm) with row j = [q_j, r_j] (r_n = 0).
    """
    n, k1 = coefs.shape[0], coefs.shape[1]
    nm, nd = group.size, distinct_lam.size
    breaks_out = np.empty(n + 1)
    coefs_out = np.empty((n, k1, 2))
    dt = np.empty(n)
    stacked = np.empty((n, k1, 10))
    offset = np.empty(10)
    modes = np.empty((n + 1, 2 * nm), dtype=np.complex128)
    decay = np.empty((n, nd), dtype=np.complex128)       # e^{lam dt_j} per distinct lam
    status = OK
    breaks_out[0] = breaks[0]
    for j in range(n):
        breaks_out[j + 1] = breaks[j + 1]
        dt[j] = breaks[j + 1] - breaks[j]
        if not (dt[j] > 0.0 and dt[j] < np.inf):         # NaN fails both
            status = INVALID_INPUT
    if not breaks[n] - breaks[0] < np.inf:
        status = INVALID_INPUT
    for c in range(4):
        if not np.isfinite(x0[c]):
            status = INVALID_INPUT
    # y_d(t_f) = sum_i dt_{n-1}^i c_{n-1,i}: the reference is held there after t_f (eq. 6)
    y_f0 = y_f1 = 0.0
    power = 1.0
    for i in range(k1):
        y_f0 += power * coefs[n - 1, i, 0]
        y_f1 += power * coefs[n - 1, i, 1]
        power *= dt[n - 1]
    # b_n(0) = b00 y_d(t_f): the shift of ybar_d = y_d - y_d(t_f), b of the held reference
    for r in range(8):
        offset[r] = b_map[r, 0] * y_f0 + b_map[r, 1] * y_f1
    offset[8], offset[9] = y_f0, y_f1
    for m in range(2 * nm):
        modes[n, m] = 0.0                                  # r_n = 0: s2(t_f) = 0
    jump = np.empty(8)
    if status != OK:
        return status, breaks_out, coefs_out, dt, stacked, offset, modes
    for j in range(n - 1, -1, -1):
        # b_j = b_map vec(c_j): the particular solution on segment j (Alg. 2, eq. 27);
        # b_map is block upper triangular (b_{j,i} depends on c_{j,i..k} only)
        for i in range(k1):
            for a in range(2):
                coefs_out[j, i, a] = stacked[j, i, 8 + a] = coefs[j, i, a]
        for i in range(k1):
            for c in range(8):
                row = 8 * i + c
                total = 0.0
                for col in range(i, k1):
                    total += (b_map[row, 2 * col] * coefs[j, col, 0]
                              + b_map[row, 2 * col + 1] * coefs[j, col, 1])
                stacked[j, i, c] = total
        # F2: g_j = b_j(dt_j) - b_{j+1}(0), with b_n(0) the shift
        for r in range(8):
            total = 0.0
            for i in range(k1 - 1, -1, -1):                # Horner in dt_j
                total = total * dt[j] + stacked[j, i, r]
            jump[r] = total - (stacked[j + 1, 0, r] if j + 1 < n else offset[r])
        for d in range(nd):
            decay[j, d] = np.exp(distinct_lam[d] * dt[j])
        for m in range(2 * nm):
            g_re = g_im = 0.0                              # Z^-1 (real jump): real products
            for r in range(8):
                g_re += from_z[m, r].real * jump[r]
                g_im += from_z[m, r].imag * jump[r]
            g = complex(g_re, g_im)
            if m < nm:
                modes[j + 1, m] = g                        # g^s_j, F4's input
            else:
                # F3 backward: r_j = e^{lam dt_{j+1}} r_{j+1} - g^u_j (r_n = 0)
                ahead = decay[j + 1, group[m - nm]] * modes[j + 1, m] if j + 1 < n else 0.0j
                modes[j, m] = ahead - g
    # F5: q_0 = [Z^-1 (z(t_0) - bbar_0(0))]_stable, z(t_0) - bbar_0(0) = [x0 - (y_f, 0)
    # - b_0(0) + b_n(0) on the state; the exponential part of s2(t_0), W e^{lam dt_0} r_0]
    for r in range(4):
        jump[r] = x0[r] - stacked[0, 0, r] + offset[r]
    jump[0] -= y_f0
    jump[1] -= y_f1
    for r in range(4):
        total = 0.0
        for m in range(nm):
            total += (to_s2[r, m] * decay[0, group[m]] * modes[0, nm + m]).real
        jump[4 + r] = total
    for m in range(nm):
        g = 0.0j
        for r in range(8):
            g += from_z[m, r] * jump[r]
        modes[0, m] = g
    # F4 forward: q_{j+1} = e^{lam dt_j} q_j + g^s_j; q_n is the decay after t_f
    for j in range(n):
        for m in range(nm):
            modes[j + 1, m] += decay[j, group[m]] * modes[j, m]
    # Every input and every b_j reaches q_n: the coefficients through the jumps (a non-finite
    # real jump makes both parts of its stable modes non-finite), x0 and every r_j through
    # r_0 and q_0, and the recurrences carry an inf or a NaN on (0 * inf is NaN), so an
    # overflow anywhere shows in q_n.
    finite = 0.0
    for m in range(nm):
        finite += (modes[n, m].real + modes[n, m].imag) * 0.0
    if finite != 0.0:
        status = NOT_FINITE
    return status, breaks_out, coefs_out, dt, stacked, offset, modes


def _warm_up() -> None:
    """
    Call the kernel once on a one-segment plan, with writable and with read-only inputs.

    The first call with each combination of argument types costs 0.1-0.3 ms of
    numba's dispatch (measured): paid here, at import, not by the first replan.
    """
    maps = (np.zeros((16, 4)), np.zeros((4, 8), dtype=complex), np.zeros((4, 2), dtype=complex),
            np.full(1, -1.0 + 1.0j), np.zeros(2, dtype=np.int64))
    for writable in (True, False):
        inputs = (np.array([0.0, 1.0]), np.zeros((1, 2, 2)), np.zeros(4))
        for arr in inputs:
            arr.setflags(write=writable)
        solve_segments(*inputs, *maps)


_warm_up()
