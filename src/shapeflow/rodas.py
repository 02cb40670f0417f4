"""RODAS4: a stiffly accurate, L-stable Rosenbrock method of order 4(3), compiled.

Hairer & Wanner, *Solving ODEs II* (1996), Sec. IV.7, coefficient set of their code
RODAS in the transformed form where each stage solves (I / (gamma h) - J) k_i = ...
The Jacobian J (exact, analytic: :func:`shapeflow.dynamics.jacobian_blocks`) is
block-tridiagonal, so each step costs one block LU, six block solves, six
right-hand sides and one Jacobian. The embedded error estimate is the last
stage k6; step sizes follow the standard controller with Gustafsson's
predictive correction. Every output time is a step end (no interpolation: the
stiff strain fields would amplify interpolation errors into the velocities).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .dynamics import jacobian_into, rhs_into
from .linalg import bt_factor, bt_solve

GAMMA = 0.25
A21 = 1.544
A31, A32 = 0.9466785280815826, 0.2557011698983284
A41, A42, A43 = 3.314825187068521, 2.896124015972201, 0.9986419139977817
A51, A52, A53, A54 = 1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950
C21 = -5.6688
C31, C32 = -2.430093356833875, -0.2063599157091915
C41, C42, C43 = -0.1073529058151375, -9.594562251023355, -20.47028614809616
C51, C52, C53, C54 = 7.496443313967647, -10.24680431464352, -33.99990352819905, 11.70890893206160
C61, C62, C63, C64, C65 = 8.083246795921522, -7.981132988064893, -31.52159432874371, 16.31930543123136, -6.058818238834054

# stage times c_i and time-derivative weights d_i (non-autonomous problems)
C2, C3, C4 = 0.386, 0.21, 0.63
D1, D2, D3, D4 = 0.25, -0.1043, 0.1035, -0.0362

SAFETY = 0.9
FAC_MIN = 0.2  # h_new / h >= FAC_MIN
FAC_MAX = 6.0  # h_new / h <= FAC_MAX

# status codes of advance()
OK, MAX_STEPS, STEP_COLLAPSE, NOT_FINITE, RECORD_FULL = 0, 1, 2, 3, 4
STATUS_TEXT = {
    RECORD_FULL: "the step record is full (internal: grow it and call again)",
    OK: "ok",
    MAX_STEPS: "the step budget (max_steps) was exhausted",
    STEP_COLLAPSE: "the step size collapsed below h_min (error test kept failing)",
    NOT_FINITE: "the solution became non-finite (NaN/inf) and step reduction did not cure it",
}

# stats slots
S_STEPS, S_REJECT, S_RHS, S_JAC, S_LU, S_SOLVE = range(6)
N_STATS = 6


@njit(cache=True, error_model="numpy")
def _error_norm(k6, y0, y1, rtol, atol):
    s = 0.0
    for i in range(y0.shape[0]):
        sk = atol + rtol * max(abs(y0[i]), abs(y1[i]))
        e = k6[i] / sk
        s += e * e
    return np.sqrt(s / y0.shape[0])


@njit(cache=True, error_model="numpy")
def coef_at(t, coef, rows, knots, poly):
    """Overwrite the time-dependent rows of coef (10, N+1) with their values at t (see
    :class:`shapeflow.coefficients.CoefficientTable`); no-op when rows is empty."""
    if rows.shape[0] == 0:
        return
    m = knots.shape[0]
    lo, hi = 0, m - 1
    while hi - lo > 1:  # bisection for knots[lo] <= t < knots[hi]
        mid = (lo + hi) // 2
        if knots[mid] <= t:
            lo = mid
        else:
            hi = mid
    s = t - knots[lo]
    for r in range(rows.shape[0]):
        row = rows[r]
        for j in range(coef.shape[1]):
            coef[row, j] = ((poly[lo, 0, r, j] * s + poly[lo, 1, r, j]) * s + poly[lo, 2, r, j]) * s + poly[lo, 3, r, j]


@njit(cache=True, error_model="numpy")
def advance(
    y, f0, t, h, t_stop, coef, rows, knots, poly, dm, dn, rtol, atol, h_max, h_min, max_steps, stats, ctrl,
    rec_t, rec_v, rec_n,
):  # fmt: skip
    """Integrate dy/dt = rhs(y; coef(t)) from t to exactly t_stop, in place.

    y, f0: state and rhs at t, (n,), updated. h: proposed step. coef (10, N+1): the
    coefficients, with rows/knots/poly their time dependence (empty rows: constant; then
    coef is never written). ctrl (2,): controller memory (last accepted h, its error), kept
    between calls; ctrl[0] <= 0 means none yet. rec_t (M,), rec_v (M, 6), rec_n (1,): the
    step record, (t, v, Omega at u = 0) after every accepted step, rec_n[0] entries used; the
    call returns RECORD_FULL before a step that would not fit (M = 0: no record).
    Returns (status, t, h) with h the step proposed for the next call.
    """
    n = y.shape[0]
    nb = n // 6
    V = np.empty((dm.shape[0], 6))
    B = np.zeros((dm.shape[0], 2, 6, 6))
    Jl = np.empty((nb, 6, 6))
    Jd = np.empty((nb, 6, 6))
    Ju = np.empty((nb, 6, 6))
    Ad = np.empty((nb, 6, 6))
    Dinv = np.empty((nb, 6, 6))
    Uc = np.empty((nb, 6, 6))
    work = np.empty((6, 6))
    piv = np.empty(6, dtype=np.int64)
    tmp = np.empty(6)
    fs = np.empty(n)
    f1 = np.empty(n)
    ft = np.zeros(n)  # d rhs / dt at fixed y (non-autonomous problems only)
    fm = np.empty(n)
    timed = rows.shape[0] > 0
    recording = rec_t.shape[0] > 0
    c_base = 0.5 * dm[0] / (0.5 * (dm[0] + dm[1]))  # linear extrapolation of midpoints 0, 1 to u = 0
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    k5 = np.empty(n)
    k6 = np.empty(n)
    ys = np.empty(n)
    status = OK
    need_jac = True
    while t < t_stop:
        if stats[S_STEPS] + stats[S_REJECT] >= max_steps:
            status = MAX_STEPS
            break
        if recording and rec_n[0] >= rec_t.shape[0]:
            status = RECORD_FULL
            break
        if need_jac:
            if timed:
                dt = 1e-4 * (knots[1] - knots[0])
                coef_at(t + dt, coef, rows, knots, poly)
                rhs_into(y, coef, dm, dn, V, ft)
                coef_at(t - dt, coef, rows, knots, poly)
                rhs_into(y, coef, dm, dn, V, fm)
                for j in range(n):
                    ft[j] = (ft[j] - fm[j]) / (2.0 * dt)
                stats[S_RHS] += 2
                coef_at(t, coef, rows, knots, poly)
            jacobian_into(y, coef, dm, dn, V, B, Jl, Jd, Ju)
            Jl *= -1.0  # off-diagonal blocks of A = I / (gamma h) - J
            Ju *= -1.0
            stats[S_JAC] += 1
            need_jac = False
        h = min(h, h_max)
        h_try = h
        last = False
        if t + 1.01 * h >= t_stop:
            h = t_stop - t
            last = True
        fac = 1.0 / (GAMMA * h)
        for i in range(nb):
            for r in range(6):
                for c in range(6):
                    Ad[i, r, c] = -Jd[i, r, c]
                Ad[i, r, r] += fac
        stats[S_LU] += 1
        ok = bt_factor(Jl, Ad, Ju, Dinv, Uc, work, piv)
        err = np.inf
        if ok:
            # stage 1
            for j in range(n):
                k1[j] = f0[j] + (h * D1) * ft[j]
            bt_solve(Jl, Dinv, Uc, k1, tmp)
            # stages 2-6: k_i solves A k_i = rhs(y + sum_j a_ij k_j) + sum_j (c_ij / h) k_j
            for j in range(n):
                ys[j] = y[j] + A21 * k1[j]
            coef_at(t + C2 * h, coef, rows, knots, poly)
            rhs_into(ys, coef, dm, dn, V, fs)
            for j in range(n):
                k2[j] = fs[j] + (C21 / h) * k1[j] + (h * D2) * ft[j]
            bt_solve(Jl, Dinv, Uc, k2, tmp)
            for j in range(n):
                ys[j] = y[j] + A31 * k1[j] + A32 * k2[j]
            coef_at(t + C3 * h, coef, rows, knots, poly)
            rhs_into(ys, coef, dm, dn, V, fs)
            for j in range(n):
                k3[j] = fs[j] + (C31 * k1[j] + C32 * k2[j]) / h + (h * D3) * ft[j]
            bt_solve(Jl, Dinv, Uc, k3, tmp)
            for j in range(n):
                ys[j] = y[j] + A41 * k1[j] + A42 * k2[j] + A43 * k3[j]
            coef_at(t + C4 * h, coef, rows, knots, poly)
            rhs_into(ys, coef, dm, dn, V, fs)
            for j in range(n):
                k4[j] = fs[j] + (C41 * k1[j] + C42 * k2[j] + C43 * k3[j]) / h + (h * D4) * ft[j]
            bt_solve(Jl, Dinv, Uc, k4, tmp)
            for j in range(n):
                ys[j] = y[j] + A51 * k1[j] + A52 * k2[j] + A53 * k3[j] + A54 * k4[j]
            coef_at(t + h, coef, rows, knots, poly)  # stages 5, 6 and the new solution at t + h
            rhs_into(ys, coef, dm, dn, V, fs)
            for j in range(n):
                k5[j] = fs[j] + (C51 * k1[j] + C52 * k2[j] + C53 * k3[j] + C54 * k4[j]) / h
            bt_solve(Jl, Dinv, Uc, k5, tmp)
            # embedded solution ys + k5; new solution ys + k5 + k6 (stiffly accurate)
            for j in range(n):
                ys[j] += k5[j]
            rhs_into(ys, coef, dm, dn, V, fs)
            for j in range(n):
                k6[j] = fs[j] + (C61 * k1[j] + C62 * k2[j] + C63 * k3[j] + C64 * k4[j] + C65 * k5[j]) / h
            bt_solve(Jl, Dinv, Uc, k6, tmp)
            for j in range(n):
                ys[j] += k6[j]
            stats[S_RHS] += 5
            stats[S_SOLVE] += 6
            err = _error_norm(k6, y, ys, rtol, atol)
        if np.isfinite(err) and err <= 1.0:
            rhs_into(ys, coef, dm, dn, V, f1)  # rhs at the new point: next step's first stage
            stats[S_RHS] += 1
            if not np.all(np.isfinite(f1)):
                err = np.inf
        if not np.isfinite(err):
            coef_at(t, coef, rows, knots, poly)
            stats[S_REJECT] += 1
            h *= 0.1
            if h < h_min:
                status = NOT_FINITE
                break
            continue
        err = max(err, 1e-10)
        fac_new = max(1.0 / FAC_MAX, min(1.0 / FAC_MIN, err**0.25 / SAFETY))
        if err <= 1.0:
            t_new = t_stop if last else t + h
            if ctrl[0] > 0.0:
                fac_gus = (ctrl[0] / h) * (err * err / ctrl[1]) ** 0.25 / SAFETY
                fac_gus = max(1.0 / FAC_MAX, min(1.0 / FAC_MIN, fac_gus))
                fac_new = max(fac_new, fac_gus)
            ctrl[0] = h
            ctrl[1] = max(1e-2, err)
            y[:] = ys
            f0[:] = f1
            t = t_new
            stats[S_STEPS] += 1
            if recording:  # V holds the midpoint velocities of the new state (from f1)
                k = rec_n[0]
                rec_t[k] = t
                for c in range(6):
                    rec_v[k, c] = V[0, c] - c_base * (V[1, c] - V[0, c])
                rec_n[0] = k + 1
            need_jac = True
            # a step clipped to t_stop says little about the next: keep the planned one
            h = h_try if last else h / fac_new
        else:
            coef_at(t, coef, rows, knots, poly)
            stats[S_REJECT] += 1
            h = h / fac_new
            if h < h_min:
                status = STEP_COLLAPSE
                break
    return status, t, h
