"""Stiffly accurate, L-stable Rosenbrock methods (RODAS4 and RODAS5), compiled.

Hairer & Wanner, *Solving ODEs II* (1996), Sec. IV.7, in the transformed form where each
stage solves (I / (gamma h) - J) k_i = ... (:class:`Tableau`). RODAS5 (Di Marzo 1993,
order 5(4), eight stages) is the default: at rtol = 1e-6 on the paper's runs it takes about
half the steps of RODAS4 (order 4(3), six stages) for a third more work per step (see
``benchmarks/bench_solver.py``). The Jacobian J (exact, analytic:
:func:`shapeflow.model.dynamics.jacobian_blocks`) is block-tridiagonal, so each step costs one
Jacobian, one block LU and, per stage, one right-hand side and one block solve. The last
stage is the embedded error estimate; step sizes follow the standard controller with
Gustafsson's predictive correction. Every output time is a step end (no interpolation:
the stiff strain fields would amplify interpolation errors into the velocities).

The same step optionally records the base velocities and a few shape channels after every
accepted step, advances tangent vectors of the variational equation w' = J(y) w with the
trajectory (the augmented Jacobian [[J, 0], [J'(y)[w], J]] reuses the one factorisation; see
:func:`advance`), and returns to the caller after a given number of steps so that it can poll
for signals; none of these changes the trajectory.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from shapeflow.model.dynamics import jacobian_into, rhs_into, shape_channels_into
from shapeflow.numerics.linalg import bt_factor, bt_solve


class Tableau(NamedTuple):
    """A stiffly accurate Rosenbrock method in the transformed form (Hairer & Wanner IV.7).

    Stage i solves (I / (gamma h) - J) k_i = rhs(t + c_i h, y + sum_j a_ij k_j)
    + sum_j (C_ij / h) k_j + h d_i dF/dt. The new solution is y + sum_j a_sj k_j + k_s,
    the embedded one leaves out k_s, so k_s is the error estimate.
    a, C (s, s): strictly lower triangular; c, d (s,); order: of the embedded solution + 1.
    """

    name: str
    gamma: float
    a: np.ndarray
    C: np.ndarray
    c: np.ndarray
    d: np.ndarray
    order: int


def _lower(rows: list[list[float]]) -> np.ndarray:
    s = len(rows) + 1
    out = np.zeros((s, s))
    for i, row in enumerate(rows):
        out[i + 1, : len(row)] = row
    return out


def _stiffly_accurate(a_last: list[float], s: int) -> list[list[float]]:
    """The a rows from the first stage at t + h to the last: each later stage is evaluated at the
    previous stage's point plus that stage's increment (a_i = a_{i-1} + e_{i-1})."""
    rows = [a_last]
    for _ in range(s - len(a_last) - 1):
        rows.append(rows[-1] + [1.0])
    return rows


#: RODAS4: Hairer & Wanner (1996), the coefficient set of their code RODAS.
RODAS4 = Tableau(
    "RODAS4",
    0.25,
    _lower(
        [
            [1.544],
            [0.9466785280815826, 0.2557011698983284],
            [3.314825187068521, 2.896124015972201, 0.9986419139977817],
            *_stiffly_accurate([1.221224509226641, 6.019134481288629, 12.53708332932087, -0.6878860361058950], 6),
        ]
    ),
    _lower(
        [
            [-5.6688],
            [-2.430093356833875, -0.2063599157091915],
            [-0.1073529058151375, -9.594562251023355, -20.47028614809616],
            [7.496443313967647, -10.24680431464352, -33.99990352819905, 11.70890893206160],
            [8.083246795921522, -7.981132988064893, -31.52159432874371, 16.31930543123136, -6.058818238834054],
        ]
    ),
    np.array([0.0, 0.386, 0.21, 0.63, 1.0, 1.0]),
    np.array([0.25, -0.1043, 0.1035, -0.0362, 0.0, 0.0]),
    4,
)

#: RODAS5: Di Marzo (1993), order 5(4), eight stages; coefficients as tabulated in
#: Hairer & Wanner's transformed form.
RODAS5 = Tableau(
    "RODAS5",
    0.19,
    _lower(
        [
            [2.0],
            [3.040894194418781, 1.041747909077569],
            [2.576417536461461, 1.622083060776640, -0.9089668560264532],
            [2.760842080225597, 1.446624659844071, -0.3036980084553738, 0.2877498600325443],
            *_stiffly_accurate(
                [-14.09640773051259, 6.925207756232704, -41.47510893210728, 2.343771018586405, 24.13215229196062], 8
            ),
        ]
    ),
    _lower(
        [
            [-10.31323885133993],
            [-21.04823117650003, -7.234992135176716],
            [32.22751541853323, -4.943732386540191, 19.44922031041879],
            [-20.69865579590063, -8.816374604402768, 1.260436877740897, -0.7495647613787146],
            [-46.22004352711257, -17.49534862857472, -289.6389582892057, 93.60855400400906, 318.3822534212147],
            [34.20013733472935, -14.15535402717690, 57.82335640988400, 25.83362985412365, 1.408950972071624,
             -6.551835421242162],
            [42.57076742291101, -13.80770672017997, 93.98938432427124, 18.77919633714503, -31.58359187223370,
             -6.685968952921985, -5.810979938412932],
        ]
    ),
    np.array([0.0, 0.38, 0.3878509998321533, 0.4839718937873840, 0.4570477008819580, 1.0, 1.0, 1.0]),
    np.array([0.19, -0.1823079225333714636, -0.319231832186874912, 0.3449828624725343, -0.377417564392089818,
              0.0, 0.0, 0.0]),
    5,
)

#: The methods by name (``SolverSettings.method``).
METHODS = {"rodas4": RODAS4, "rodas5": RODAS5}

SAFETY = 0.9
FAC_MIN = 0.2  # h_new / h >= FAC_MIN
FAC_MAX = 6.0  # h_new / h <= FAC_MAX

# status codes of advance()
OK, MAX_STEPS, STEP_COLLAPSE, NOT_FINITE, RECORD_FULL, PAUSED = 0, 1, 2, 3, 4, 5
STATUS_TEXT = {
    RECORD_FULL: "the step record is full (internal: grow it and call again)",
    PAUSED: "returned after step_limit steps (internal: poll, then call again)",
    OK: "ok",
    MAX_STEPS: "the step budget (max_steps) was exhausted",
    STEP_COLLAPSE: "the step size collapsed below h_min (error test kept failing)",
    NOT_FINITE: "the solution became non-finite (NaN/inf) and step reduction did not cure it",
}

#: Imaginary step of the complex-step Jacobian-vector product (exact to round-off for any tiny step).
STEP = 1e-30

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
    :class:`shapeflow.model.coefficients.CoefficientTable`); no-op when rows is empty."""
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
def _tangent_rhs(y, w, coef, dm, dn, Vc, yc, fc, out):
    """out = J(y) w, exact to round-off by a complex step through the compiled right-hand side
    (yc, Vc, fc: complex workspaces of the shapes of y, (N, 6), y)."""
    for j in range(y.shape[0]):
        yc[j] = complex(y[j], STEP * w[j])
    rhs_into(yc, coef, dm, dn, Vc, fc)
    for j in range(y.shape[0]):
        out[j] = fc[j].imag / STEP


@njit(cache=True, error_model="numpy")
def _second_derivative(y, w, coef, dm, dn, V, B, Jl, Jd, Ju, Hl, Hd, Hu, ys):
    """H = J'(y)[w] (block diagonals, (nb, 6, 6) each) = (J(y + e w) - J(y - e w)) / (2 e):
    exact for any e, J being quadratic in y (the right-hand side is a cubic polynomial)."""
    wmax = np.max(np.abs(w))
    e = max(1.0, np.max(np.abs(y))) / wmax if wmax > 0 else 1.0
    for j in range(y.shape[0]):
        ys[j] = y[j] + e * w[j]
    jacobian_into(ys, coef, dm, dn, V, B, Hl, Hd, Hu)
    for j in range(y.shape[0]):
        ys[j] = y[j] - e * w[j]
    jacobian_into(ys, coef, dm, dn, V, B, Jl, Jd, Ju)
    s = 0.5 / e
    Hl -= Jl
    Hd -= Jd
    Hu -= Ju
    Hl *= s
    Hd *= s
    Hu *= s


@njit(cache=True, error_model="numpy")
def _block_matvec_add(lower, diag, upper, x, out):
    """out += A x for the block-tridiagonal A = (lower, diag, upper), blocks (nb, 6, 6)."""
    nb = diag.shape[0]
    for i in range(nb):
        o = 6 * i
        for r in range(6):
            acc = 0.0
            for q in range(6):
                acc += diag[i, r, q] * x[o + q]
                if i > 0:
                    acc += lower[i, r, q] * x[o - 6 + q]
                if i < nb - 1:
                    acc += upper[i, r, q] * x[o + 6 + q]
            out[o + r] += acc


@njit(cache=True, error_model="numpy")
def advance(
    y, f0, t, h, t_stop, coef, rows, knots, poly, dm, dn, rtol, atol, h_max, h_min, max_steps, stats, ctrl,
    rec_t, rec_v, rec_n, rec_g, chan_w, W, tangent_error, step_limit, gamma, a, C, c, d, order,
):  # fmt: skip
    """Integrate dy/dt = rhs(y; coef(t)) from t to exactly t_stop, in place.

    y, f0: state and rhs at t, (n,), updated. h: proposed step. coef (10, N+1): the
    coefficients, with rows/knots/poly their time dependence (empty rows: constant; then
    coef is never written). ctrl (2,): controller memory (last accepted h, its error), kept
    between calls; ctrl[0] <= 0 means none yet. rec_t (M,), rec_v (M, 6), rec_n (1,): the
    step record, (t, v, Omega at u = 0) after every accepted step, rec_n[0] entries used; the
    call returns RECORD_FULL before a step that would not fit (M = 0: no record).
    rec_g (M, 2K), chan_w (8, n/6): the shape channels and their rates after every step
    (:func:`shapeflow.model.dynamics.shape_channels_into`; chan_w with 0 rows: none recorded).
    W (p, n): tangent vectors, advanced by the variational equation w' = J(y) w with the same
    method (stage k_w = M^-1 (J(Y_i) W_i + sum C k_w / h + H k_y), H = J'(y)[w], M the one
    factorised matrix), in the error norm only if ``tangent_error``; p = 0: none. The call
    returns PAUSED after ``step_limit`` accepted steps (<= 0: no limit), to let the caller poll.
    gamma, a, C, c, d, order: the method (the fields of a :class:`Tableau`).
    Returns (status, t, h) with h the step proposed for the next call.
    """
    n = y.shape[0]
    nb = n // 6
    s = c.shape[0]
    p = W.shape[0]
    V = np.empty((dm.shape[0], 6))
    B = np.zeros((dm.shape[0], 2, 6, 6))
    Jl = np.empty((nb, 6, 6))
    Jd = np.empty((nb, 6, 6))
    Ju = np.empty((nb, 6, 6))
    Ad = np.empty((nb, 6, 6))
    Dinv = np.empty((nb, 6, 6))
    Lc = np.empty((nb, 6, 6))
    Uc = np.empty((nb, 6, 6))
    work = np.empty((6, 6))
    piv = np.empty(6, dtype=np.int64)
    K = np.empty((s, n))
    f1 = np.empty(n)
    ft = np.zeros(n)  # d rhs / dt at fixed y (non-autonomous problems only)
    fm = np.empty(n)
    ys = np.empty(n)
    # tangent workspaces (empty when p = 0)
    KW = np.empty((p, s, n))
    Wt = np.zeros((p, n))  # d (J w) / dt at fixed y, w (non-autonomous problems only)
    W1 = np.empty((p, n))
    Hl = np.empty((p, nb, 6, 6))
    Hd = np.empty((p, nb, 6, 6))
    Hu = np.empty((p, nb, 6, 6))
    Tl = np.empty((nb, 6, 6))
    Td = np.empty((nb, 6, 6))
    Tu = np.empty((nb, 6, 6))
    ws = np.empty(n)
    wm = np.empty(n)
    Vc = np.empty((dm.shape[0], 6), dtype=np.complex128)
    yc = np.empty(n, dtype=np.complex128)
    fc = np.empty(n, dtype=np.complex128)
    timed = rows.shape[0] > 0
    recording = rec_t.shape[0] > 0
    channels = chan_w.shape[0] > 0
    c_base = 0.5 * dm[0] / (0.5 * (dm[0] + dm[1]))  # linear extrapolation of midpoints 0, 1 to u = 0
    expo = 1.0 / order
    status = OK
    need_jac = True
    accepted = 0
    while t < t_stop:
        if stats[S_STEPS] + stats[S_REJECT] >= max_steps:
            status = MAX_STEPS
            break
        if recording and rec_n[0] >= rec_t.shape[0]:
            status = RECORD_FULL
            break
        if step_limit > 0 and accepted >= step_limit:
            status = PAUSED
            break
        if need_jac:
            if timed:
                dt = 1e-4 * (knots[1] - knots[0])
                coef_at(t + dt, coef, rows, knots, poly)
                rhs_into(y, coef, dm, dn, V, ft)
                for q in range(p):
                    _tangent_rhs(y, W[q], coef, dm, dn, Vc, yc, fc, Wt[q])
                coef_at(t - dt, coef, rows, knots, poly)
                rhs_into(y, coef, dm, dn, V, fm)
                for j in range(n):
                    ft[j] = (ft[j] - fm[j]) / (2.0 * dt)
                for q in range(p):
                    _tangent_rhs(y, W[q], coef, dm, dn, Vc, yc, fc, wm)
                    for j in range(n):
                        Wt[q, j] = (Wt[q, j] - wm[j]) / (2.0 * dt)
                stats[S_RHS] += 2
                coef_at(t, coef, rows, knots, poly)
            for q in range(p):
                _second_derivative(y, W[q], coef, dm, dn, V, B, Tl, Td, Tu, Hl[q], Hd[q], Hu[q], ys)
            jacobian_into(y, coef, dm, dn, V, B, Jl, Jd, Ju)
            Jl *= -1.0  # off-diagonal blocks of I / (gamma h) - J
            Ju *= -1.0
            stats[S_JAC] += 1
            need_jac = False
        h = min(h, h_max)
        h_try = h
        last = False
        if t + 1.01 * h >= t_stop:
            h = t_stop - t
            last = True
        fac = 1.0 / (gamma * h)
        for i in range(nb):
            for r in range(6):
                for q in range(6):
                    Ad[i, r, q] = -Jd[i, r, q]
                Ad[i, r, r] += fac
        stats[S_LU] += 1
        ok = bt_factor(Jl, Ad, Ju, Dinv, Lc, Uc, work, piv)
        err = np.inf
        if ok:
            for i in range(s):
                k = K[i]
                ys[:] = y
                for m in range(i):
                    am = a[i, m]
                    if am != 0.0:
                        km = K[m]
                        for j in range(n):
                            ys[j] += am * km[j]
                coef_at(t + c[i] * h, coef, rows, knots, poly)
                if i == 0:
                    k[:] = f0
                else:
                    rhs_into(ys, coef, dm, dn, V, k)
                if timed:
                    for j in range(n):
                        k[j] += (h * d[i]) * ft[j]
                for m in range(i):
                    cm = C[i, m] / h
                    km = K[m]
                    for j in range(n):
                        k[j] += cm * km[j]
                bt_solve(Dinv, Lc, Uc, k)
                for q in range(p):
                    kw = KW[q, i]
                    ws[:] = W[q]
                    for m in range(i):
                        am = a[i, m]
                        if am != 0.0:
                            for j in range(n):
                                ws[j] += am * KW[q, m, j]
                    _tangent_rhs(ys, ws, coef, dm, dn, Vc, yc, fc, kw)
                    if timed:
                        for j in range(n):
                            kw[j] += (h * d[i]) * Wt[q, j]
                    for m in range(i):
                        cm = C[i, m] / h
                        for j in range(n):
                            kw[j] += cm * KW[q, m, j]
                    _block_matvec_add(Hl[q], Hd[q], Hu[q], k, kw)
                    bt_solve(Dinv, Lc, Uc, kw)
                    if i == s - 1:  # stiffly accurate, as for y below
                        for j in range(n):
                            W1[q, j] = ws[j] + kw[j]
            for j in range(n):  # stiffly accurate: the last stage's point plus its increment
                ys[j] += K[s - 1, j]
            stats[S_RHS] += s - 1
            stats[S_SOLVE] += s * (1 + p)
            err = _error_norm(K[s - 1], y, ys, rtol, atol)
            if tangent_error:
                for q in range(p):
                    err = max(err, _error_norm(KW[q, s - 1], W[q], W1[q], rtol, atol))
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
        fac_new = max(1.0 / FAC_MAX, min(1.0 / FAC_MIN, err**expo / SAFETY))
        if err <= 1.0:
            t_new = t_stop if last else t + h
            if ctrl[0] > 0.0:
                fac_gus = (ctrl[0] / h) * (err * err / ctrl[1]) ** expo / SAFETY
                fac_gus = max(1.0 / FAC_MAX, min(1.0 / FAC_MIN, fac_gus))
                fac_new = max(fac_new, fac_gus)
            if not last:
                ctrl[0] = h
                ctrl[1] = max(1e-2, err)
            y[:] = ys
            f0[:] = f1
            W[:, :] = W1
            t = t_new
            stats[S_STEPS] += 1
            accepted += 1
            if recording:  # V holds the midpoint velocities of the new state (from f1)
                q = rec_n[0]
                rec_t[q] = t
                for r in range(6):
                    rec_v[q, r] = V[0, r] - c_base * (V[1, r] - V[0, r])
                if channels:
                    shape_channels_into(y, f1, chan_w, rec_g[q])
                rec_n[0] = q + 1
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
