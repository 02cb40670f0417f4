"""Rosenbrock methods (RODAS4, RODAS5) and Rosenbrock-W methods (ROS34PW2, ROS34PW3), compiled, for any model.

Hairer & Wanner, *Solving ODEs II* (1996), Sec. IV.7, in the transformed form where each
stage solves (I / (gamma h) - J) k_i = ... (:class:`Tableau`). RODAS5 (Di Marzo 1993,
order 5(4), eight stages) is the default: at rtol = 1e-6 on the paper's runs it takes about
half the steps of RODAS4 (order 4(3), six stages) for a third more work per step (see
``benchmarks/bench_solver.py``). The model (:mod:`shapeflow.model.interface`; the rod:
:mod:`shapeflow.model.rod`) supplies the right-hand side and its block-tridiagonal Jacobian,
so each step costs one Jacobian, one block LU and, per stage, one right-hand side and one block
solve. The error estimate is a combination of the stages (for RODAS the last stage, whose point
is the embedded solution; :class:`Tableau`); step sizes follow the standard
controller with Gustafsson's predictive correction. Every output time is a step end, unless the
caller asks for dense output (``t_clip`` beyond ``t_stop``): then the frames are interpolated in the
steps by :func:`dense_frames` (the fifth-order Hermite polynomial through the ends of the last two
steps, :func:`hermite`), at a price: the stiff strain fields carry the interpolation error, which
their stiffnesses amplify in the velocities computed from the frames (docs/theory.md, "Time stepping").
The step is three functions: the linearisation (``_linearise``), the stage loop
(``_stages``) and the controller (``_factor``, ``_accepted_factor``).

The same step optionally writes the model's record after every accepted step, advances
tangent vectors of the variational equation w' = J(y) w with the trajectory (the augmented
Jacobian [[J, 0], [J'(y)[w], J]] reuses the one factorisation; see :func:`advance`), and
returns to the caller after a given number of steps so that it can poll for signals; none of
these changes the trajectory (a W-method's kept Jacobian travels between the calls in the
caller's workspace, :func:`workspace`).

A Rosenbrock-W method keeps its order for any matrix A in place of J (Steihaug & Wolfbrandt
1979; Hairer & Wanner IV.7, "W-methods"), so it may keep a Jacobian and its factorisation over
several steps (:class:`Reuse`): the factorisation of I / (gamma h_lu) - J made at the step h_lu
serves a step h as the W-method with A = (h_lu / h) J, whose stage increments are (h / h_lu)
times the old matrix's solutions. The RODAS methods lose order with such an A (they satisfy the
W-conditions only to order 1), so their policy is :data:`EVERY_STEP`, which is the plain method.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from shapeflow.model import interface as model
from shapeflow.numerics.linalg import BLOCK, bt_factor, bt_solve


class Tableau(NamedTuple):
    """A Rosenbrock method in the transformed form (Hairer & Wanner IV.7).

    Stage i solves (I / (gamma h) - J) k_i = rhs(t + c_i h, y + sum_j a_ij k_j)
    + sum_j (C_ij / h) k_j + h d_i dF/dt. The new solution is y + sum_j b_j k_j, the error
    estimate sum_j e_j k_j (for a stiffly accurate method of the RODAS kind b = (a_s1 ..
    a_s,s-1, 1) and e = (0 .. 0, 1): the embedded solution is the last stage's point).
    a, C (s, s): strictly lower triangular; c, d, b, e (s,). order: the classical order of the
    new solution; embedded: that of the solution the error estimate compares it with (the
    step-size controller's exponent is 1 / (embedded + 1)); w_order: the order kept for any
    matrix in place of J (the W-conditions; 0: none beyond consistency, not a W-method).
    """

    name: str
    gamma: float
    a: np.ndarray
    C: np.ndarray
    c: np.ndarray
    d: np.ndarray
    order: int
    b: np.ndarray
    e: np.ndarray
    embedded: int
    w_order: int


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


def _rodas(name: str, gamma: float, a: np.ndarray, C: np.ndarray, c: np.ndarray, d: np.ndarray, order: int) -> Tableau:
    """A stiffly accurate method whose embedded solution is its last stage's point."""
    s = c.shape[0]
    b = a[s - 1].copy()
    b[s - 1] = 1.0
    e = np.zeros(s)
    e[s - 1] = 1.0
    return Tableau(name, gamma, a, C, c, d, order, b, e, order - 1, 0)


def transformed(
    name: str, alpha: np.ndarray, Gamma: np.ndarray, b: np.ndarray, b_hat: np.ndarray, orders: tuple[int, int, int]
) -> Tableau:
    """The transformed form of a method given as published (Hairer & Wanner IV.7, Eq. 7.4):
    stage k_i = h f(y + sum_j alpha_ij k_j) + h J sum_j Gamma_ij k_j (Gamma lower triangular
    with the diagonal gamma), new solution y + sum b_i k_i, embedded y + sum b_hat_i k_i.
    With G = Gamma^-1: a = alpha G, C = diag(1 / gamma) - G, weights b G and (b - b_hat) G,
    c = alpha 1, d = Gamma 1. orders: (classical, embedded, W-order)."""
    gamma = float(Gamma[0, 0])
    G = np.linalg.inv(Gamma)
    s = b.shape[0]
    C = np.tril(np.eye(s) / gamma - G, -1)
    return Tableau(name, gamma, np.tril(alpha @ G, -1), C, alpha.sum(axis=1), Gamma.sum(axis=1), orders[0],
                   b @ G, (b - b_hat) @ G, orders[1], orders[2])  # fmt: skip


def _classical(lower: list[list[float]], gamma: float) -> np.ndarray:
    """A lower-triangular (s, s) matrix from its rows below the diagonal, with gamma on it."""
    return _lower(lower) + gamma * np.eye(len(lower) + 1)


#: RODAS4: Hairer & Wanner (1996), the coefficient set of their code RODAS.
RODAS4 = _rodas(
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
RODAS5 = _rodas(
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

#: ROS34PW2: Rang & Angermann, BIT 45 (2005) 761-787, the stiffly accurate L-stable W-method of
#: order 3 (embedded 2), four stages; published as (alpha, Gamma, b, b_hat).
_PW2_GAMMA = 4.3586652150845900e-01
ROS34PW2 = transformed(
    "ROS34PW2",
    _lower([[8.7173304301691801e-01], [8.4457060015369423e-01, -1.1299064236484185e-01], [0.0, 0.0, 1.0]]),
    _classical(
        [
            [-8.7173304301691801e-01],
            [-9.0338057013044082e-01, 5.4180672388095326e-02],
            [2.4212380706095346e-01, -1.2232505839045147e00, 5.4526025533510214e-01],
        ],
        _PW2_GAMMA,
    ),
    np.array([2.4212380706095346e-01, -1.2232505839045147e00, 1.5452602553351020e00, _PW2_GAMMA]),
    np.array([3.7810903145819369e-01, -9.6042292212423178e-02, 0.5, 2.1793326075422950e-01]),
    (3, 2, 3),
)

#: ROS34PW3: Rang & Angermann (2005), the A-stable method of classical order 4 and W-order 3
#: (|R(inf)| = 0.63), four stages; its embedded solution is of order 2 (computed by the tests).
_PW3_GAMMA = 1.0685790213016289
ROS34PW3 = transformed(
    "ROS34PW3",
    _lower(
        [
            [2.5155456020628817],
            [5.0777280103144085e-01, 0.75],
            [1.3959081404277204e-01, -3.3111001065419338e-01, 8.2040559712714178e-01],
        ]
    ),
    _classical(
        [
            [-2.5155456020628817],
            [-8.7991339217106512e-01, -9.6014187766190695e-01],
            [-4.1731389379448741e-01, 4.1091047035857703e-01, -1.3558873204765276],
        ],
        _PW3_GAMMA,
    ),
    np.array([2.2047681286931747e-01, 2.7828278331185935e-03, 7.1844787635140066e-03, 7.6955588053404989e-01]),
    np.array([3.1300297285209688e-01, -2.8946895245112692e-01, 9.7646597959903003e-01, 0.0]),
    (4, 2, 3),
)

#: The Rosenbrock methods by name: a new Jacobian every step (they need the exact one).
METHODS = {"rodas4": RODAS4, "rodas5": RODAS5}
#: The Rosenbrock-W methods by name: they keep a Jacobian over steps (:data:`W_REUSE`).
W_METHODS = {"ros34pw2": ROS34PW2, "ros34pw3": ROS34PW3}
#: Every method by name (``SolverSettings.method``).
ALL_METHODS = {**METHODS, **W_METHODS}


class Reuse(NamedTuple):
    """When the stepper makes a new Jacobian and a new factorisation.

    max_age: accepted steps one Jacobian serves (1: a new one after every accepted step);
    ratio_lo, ratio_hi: a step h uses the factorisation made at h_lu while ratio_lo <= h / h_lu
    <= ratio_hi (as the W-method with A = (h_lu / h) J), else it refactors with the same
    Jacobian; a rejected step gets a new Jacobian if its Jacobian is from an earlier step, and
    so does the step after an accepted one whose error norm exceeded err_refresh.
    """

    max_age: int
    ratio_lo: float
    ratio_hi: float
    err_refresh: float = np.inf

    def describe(self) -> str:
        if self.max_age == 1 and self.ratio_lo == self.ratio_hi == 1.0:
            return "Jacobian and factorisation every step"
        return (f"Jacobian kept up to {self.max_age} steps (new after a rejection or an error norm > {self.err_refresh:g}), "
                f"factorisation while h / h_lu in [{self.ratio_lo:g}, {self.ratio_hi:g}]")


#: The plain Rosenbrock step: a new Jacobian after every accepted step, a factorisation every try.
EVERY_STEP = Reuse(1, 1.0, 1.0)

#: The W-methods' policies: the band of h / h_lu is where the W-method with A = (h_lu / h) J and
#: its embedded method stay A-stable (tests/test_wmethod.py); the age and no refresh on the error
#: norm are chosen by measurement (``benchmarks/bench_solver.py --reuse``: the least time and
#: kernel work, geometric mean over the U-shape, limit cycle, chaos and hairpin at rtol 1e-4, 1e-6).
W_REUSE = {"ROS34PW2": Reuse(20, 0.5, 1.4), "ROS34PW3": Reuse(20, 0.7, 1.4)}


def default_reuse(tableau: Tableau) -> Reuse:
    """The policy a method runs with: its :data:`W_REUSE` for a W-method, else :data:`EVERY_STEP`."""
    return W_REUSE.get(tableau.name, EVERY_STEP)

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

# stats slots (S_REUSED: step tries that used an earlier step's factorisation)
S_STEPS, S_REJECT, S_RHS, S_JAC, S_LU, S_SOLVE, S_REUSED = range(7)
N_STATS = 7


@njit(cache=True, error_model="numpy")
def _error_norm(k6, y0, y1, rtol, atol):
    s = 0.0
    for i in range(y0.shape[0]):
        sk = atol + rtol * max(abs(y0[i]), abs(y1[i]))
        e = k6[i] / sk
        s += e * e
    return np.sqrt(s / y0.shape[0])


@njit(cache=True, error_model="numpy")
def _block_matvec_add(lower, diag, upper, x, out):
    """out += A x for the block-tridiagonal A = (lower, diag, upper), blocks (nb, b, b)."""
    nb, bs = diag.shape[0], diag.shape[1]
    for i in range(nb):
        o = bs * i
        for r in range(bs):
            acc = 0.0
            for q in range(bs):
                acc += diag[i, r, q] * x[o + q]
                if i > 0:
                    acc += lower[i, r, q] * x[o - bs + q]
                if i < nb - 1:
                    acc += upper[i, r, q] * x[o + bs + q]
            out[o + r] += acc



@njit(cache=True, error_model="numpy")
def _linearise(m, t, y, W, Jl, Jd, Ju, Hl, Hd, Hu, ft, Wt, fm, wm):
    """The step's linearisation at (t, y): the off-diagonal blocks of I / (gamma h) - J into Jl, Ju
    and J into Jd; H = J'(y)[w] per tangent vector; for a non-autonomous model (time_step > 0)
    the centred time derivatives ft = d rhs / dt and Wt = d (J w) / dt at fixed y, w
    (fm, wm: workspaces). Returns the number of right-hand sides it evaluated."""
    p = W.shape[0]
    n = y.shape[0]
    n_rhs = 0
    dt = model.time_step(m)
    if dt > 0.0:
        model.set_time(m, t + dt)
        model.rhs(m, y, ft)
        for q in range(p):
            model.jvp(m, y, W[q], Wt[q])
        model.set_time(m, t - dt)
        model.rhs(m, y, fm)
        for j in range(n):
            ft[j] = (ft[j] - fm[j]) / (2.0 * dt)
        for q in range(p):
            model.jvp(m, y, W[q], wm)
            for j in range(n):
                Wt[q, j] = (Wt[q, j] - wm[j]) / (2.0 * dt)
        n_rhs = 2
        model.set_time(m, t)
    for q in range(p):
        model.jacobian_derivative(m, y, W[q], Hl[q], Hd[q], Hu[q])
    model.jacobian(m, y, Jl, Jd, Ju)
    Jl *= -1.0  # off-diagonal blocks of I / (gamma h) - J
    Ju *= -1.0
    return n_rhs


@njit(cache=True, error_model="numpy")
def _combine(base, weights, K, out):
    """out = base + sum_j weights_j K[j] (zero weights skipped, in the order of j)."""
    out[:] = base
    for mm in range(weights.shape[0]):
        wm = weights[mm]
        if wm != 0.0:
            km = K[mm]
            for j in range(out.shape[0]):
                out[j] += wm * km[j]


@njit(cache=True, error_model="numpy")
def _stages(m, t, h, y, f0, W, timed, ft, Wt, Hl, Hd, Hu, Dinv, Lc, Uc, scale, K, KW, ys, ws, W1, a, C, c, d, b):
    """The s stages of one step from (t, y) with the factorised I / (gamma h_lu) - J (Dinv, Lc, Uc),
    each solve times scale = h / h_lu (1: the matrix of this step): K (s, n) the increments, ys the
    new point y + sum b_j k_j; per tangent vector q, KW[q] the increments and W1[q] the new vector."""
    n = y.shape[0]
    s = c.shape[0]
    p = W.shape[0]
    for i in range(s):
        k = K[i]
        ys[:] = y
        for mm in range(i):
            am = a[i, mm]
            if am != 0.0:
                km = K[mm]
                for j in range(n):
                    ys[j] += am * km[j]
        model.set_time(m, t + c[i] * h)
        if i == 0:
            k[:] = f0
        else:
            model.rhs(m, ys, k)
        if timed:
            for j in range(n):
                k[j] += (h * d[i]) * ft[j]
        for mm in range(i):
            cm = C[i, mm] / h
            km = K[mm]
            for j in range(n):
                k[j] += cm * km[j]
        bt_solve(Dinv, Lc, Uc, k)
        if scale != 1.0:
            k *= scale
        for q in range(p):
            kw = KW[q, i]
            ws[:] = W[q]
            for mm in range(i):
                am = a[i, mm]
                if am != 0.0:
                    for j in range(n):
                        ws[j] += am * KW[q, mm, j]
            model.jvp(m, ys, ws, kw)
            if timed:
                for j in range(n):
                    kw[j] += (h * d[i]) * Wt[q, j]
            for mm in range(i):
                cm = C[i, mm] / h
                for j in range(n):
                    kw[j] += cm * KW[q, mm, j]
            _block_matvec_add(Hl[q], Hd[q], Hu[q], k, kw)
            bt_solve(Dinv, Lc, Uc, kw)
            if scale != 1.0:
                kw *= scale
    _combine(y, b, K, ys)
    for q in range(p):
        _combine(W[q], b, KW[q], W1[q])


@njit(cache=True, error_model="numpy")
def _factor(err, expo):
    """h / h_new of the standard controller for the error norm err (>= 1e-10), clipped."""
    return max(1.0 / FAC_MAX, min(1.0 / FAC_MIN, err**expo / SAFETY))


@njit(cache=True, error_model="numpy")
def _accepted_factor(err, h, ctrl, expo, last):
    """h / h_new after an accepted step of size h with error norm err: the larger of the
    standard and Gustafsson's predictive factor (from ctrl = (last accepted h, its error));
    ctrl is updated unless the step was clipped to the end of the interval (last)."""
    fac_new = _factor(err, expo)
    if ctrl[0] > 0.0:
        fac_gus = (ctrl[0] / h) * (err * err / ctrl[1]) ** expo / SAFETY
        fac_gus = max(1.0 / FAC_MAX, min(1.0 / FAC_MIN, fac_gus))
        fac_new = max(fac_new, fac_gus)
    if not last:
        ctrl[0] = h
        ctrl[1] = max(1e-2, err)
    return fac_new


@njit(cache=True, error_model="numpy")
def advance(
    m, y, f0, t, h, t_stop, t_clip, rtol, atol, h_max, h_min, max_steps, stats, ctrl, rec_t, rec_n, rec,
    W, tangent_error, step_limit, gamma, a, C, c, d, order, b, e, max_age, ratio_lo, ratio_hi, err_refresh, lin, ft, kept, prev,
):  # fmt: skip
    """Integrate dy/dt = rhs(t, y) of the model m (:mod:`shapeflow.model.interface`) from t to
    t_stop, in place: to exactly t_stop if t_clip = t_stop, else to the end of the first step at or
    past t_stop, the steps clipped to t_clip >= t_stop (dense output: :func:`hermite` through the
    ends of the last two steps, whose starts ``prev`` keeps).

    y, f0: state and rhs at t, (n,), updated (n = b n_blocks, b the block size of lin). h: proposed step. ctrl (2,):
    controller memory (last accepted h, its error), kept between calls; ctrl[0] <= 0 means none
    yet. rec_t (M,), rec_n (1,): the step record, t after every accepted step and the model's
    record row (``record(m, y, f, rec, q)``, rec a tuple of arrays of M rows), rec_n[0] entries
    used; the call returns RECORD_FULL before a step that would not fit (M = 0: no record).
    W (p, n): tangent vectors, advanced by the variational equation w' = J(y) w with the same
    method (stage k_w = M^-1 (J(Y_i) W_i + sum C k_w / h + H k_y), H = J'(y)[w], M the one
    factorised matrix), in the error norm only if ``tangent_error``; p = 0: none. The call
    returns PAUSED after ``step_limit`` accepted steps (<= 0: no limit), to let the caller poll.
    gamma, a, C, c, d, b, e: the method (the fields of a :class:`Tableau`); order: the controller's
    (the embedded order + 1). max_age, ratio_lo, ratio_hi: when to make a new Jacobian and a new
    factorisation, err_refresh (the fields of a :class:`Reuse`). lin (LIN_ARRAYS, n_blocks, b, b), ft (n,), kept
    (5,), prev (4, n): the caller's workspace (:func:`workspace`) with the Jacobian, its
    factorisation and d rhs / dt, and kept = (valid, age, h_lu, t_1, t_2), which carry them from one call
    to the next (so that where the calls return does not change the trajectory); kept[0] = 0: make
    them anew (always so with tangent vectors); t_1, t_2 and prev = (y_1, f_1, y_2, f_2): the starts of
    the last accepted step and of the one before (t_2 NaN: none yet), written by every accepted step.
    Returns (status, t, h) with h the step proposed for the next call.
    """
    n = y.shape[0]
    s = c.shape[0]
    p = W.shape[0]
    Jl, Jd, Ju, Ad, Dinv, Lc, Uc = lin[0], lin[1], lin[2], lin[3], lin[4], lin[5], lin[6]
    nb, bs = Jd.shape[0], Jd.shape[1]  # blocks of the model's Jacobian and their size
    work = np.empty((bs, bs))
    piv = np.empty(bs, dtype=np.int64)
    K = np.empty((s, n))
    E = np.empty(n)
    zero = np.zeros(n)
    f1 = np.empty(n)
    fm = np.empty(n)
    ys = np.empty(n)
    # tangent workspaces (empty when p = 0)
    KW = np.empty((p, s, n))
    Wt = np.zeros((p, n))  # d (J w) / dt at fixed y, w (non-autonomous problems only)
    W1 = np.empty((p, n))
    Hl = np.empty((p, nb, bs, bs))
    Hd = np.empty((p, nb, bs, bs))
    Hu = np.empty((p, nb, bs, bs))
    ws = np.empty(n)
    wm = np.empty(n)
    timed = model.time_step(m) > 0.0
    recording = rec_t.shape[0] > 0
    expo = 1.0 / order
    status = OK
    need_jac = p > 0 or kept[0] == 0.0
    need_lu = need_jac
    age = int(kept[1])  # accepted steps since the Jacobian was made
    h_lu = kept[2]  # the step of the factorisation
    ok = not need_jac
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
            stats[S_RHS] += _linearise(m, t, y, W, Jl, Jd, Ju, Hl, Hd, Hu, ft, Wt, fm, wm)
            stats[S_JAC] += 1
            need_jac = False
            need_lu = True
            age = 0
        h = min(h, h_max)
        h_try = h
        last = False
        if t + 1.01 * h >= t_clip:
            h = t_clip - t
            last = True
        scale = 1.0
        if need_lu or not (ratio_lo * h_lu <= h <= ratio_hi * h_lu):
            fac = 1.0 / (gamma * h)
            for i in range(nb):
                for r in range(bs):
                    for q in range(bs):
                        Ad[i, r, q] = -Jd[i, r, q]
                    Ad[i, r, r] += fac
            stats[S_LU] += 1
            ok = bt_factor(Jl, Ad, Ju, Dinv, Lc, Uc, work, piv)
            h_lu = h
            need_lu = not ok
        elif h != h_lu:
            scale = h / h_lu
            stats[S_REUSED] += 1
        else:
            stats[S_REUSED] += 1
        err = np.inf
        if ok:
            _stages(m, t, h, y, f0, W, timed, ft, Wt, Hl, Hd, Hu, Dinv, Lc, Uc, scale, K, KW, ys, ws, W1, a, C, c, d, b)
            stats[S_RHS] += s - 1
            stats[S_SOLVE] += s * (1 + p)
            _combine(zero, e, K, E)
            err = _error_norm(E, y, ys, rtol, atol)
            if tangent_error:
                for q in range(p):
                    _combine(zero, e, KW[q], E)
                    err = max(err, _error_norm(E, W[q], W1[q], rtol, atol))
        if np.isfinite(err) and err <= 1.0:
            model.set_time(m, t + h)
            model.rhs(m, ys, f1)  # rhs at the new point: next step's first stage
            stats[S_RHS] += 1
            if not np.all(np.isfinite(f1)):
                err = np.inf
        if not np.isfinite(err):
            model.set_time(m, t)
            stats[S_REJECT] += 1
            need_jac = age > 0
            h *= 0.1
            if h < h_min:
                status = NOT_FINITE
                break
            continue
        err = max(err, 1e-10)
        if err <= 1.0:
            fac_new = _accepted_factor(err, h, ctrl, expo, last)
            kept[4] = kept[3]
            prev[2] = prev[0]
            prev[3] = prev[1]
            kept[3] = t
            prev[0] = y
            prev[1] = f0
            t = t_clip if last else t + h
            y[:] = ys
            f0[:] = f1
            W[:, :] = W1
            stats[S_STEPS] += 1
            accepted += 1
            if recording:  # the model's workspaces hold the rhs evaluation of f1
                q = rec_n[0]
                rec_t[q] = t
                model.record(m, y, f1, rec, q)
                rec_n[0] = q + 1
            age += 1
            need_jac = age >= max_age or err > err_refresh
            # a step clipped to t_clip says little about the next: keep the planned one
            h = h_try if last else h / fac_new
        else:
            model.set_time(m, t)
            stats[S_REJECT] += 1
            need_jac = age > 0
            h = h / _factor(err, expo)
            if h < h_min:
                status = STEP_COLLAPSE
                break
    kept[0] = 0.0 if (need_jac or need_lu) else 1.0
    kept[1] = age
    kept[2] = h_lu
    return status, t, h


#: Arrays of a linearisation workspace: J's three block diagonals, the diagonal blocks of
#: I / (gamma h) - J and the factors Dinv, Lc, Uc.
LIN_ARRAYS = 7


def workspace(n: int, block: int = BLOCK) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A fresh (empty) workspace (lin, ft, kept, prev) of :func:`advance` for n unknowns in
    blocks of ``block`` (the model's Jacobian block size: 6 for the rod's finite volumes, n for a
    dense model's one block)."""
    kept = np.array([0.0, 0.0, 0.0, np.nan, np.nan])
    return np.empty((LIN_ARRAYS, n // block, block, block)), np.zeros(n), kept, np.zeros((4, n))


@njit(cache=True, error_model="numpy")
def hermite(times, Y, F, t, out):
    """out = the Hermite interpolant at t of k step ends: times (k,) increasing, states Y (k, n) and
    rates F (k, n) there; the polynomial of degree 2k - 1 with those values and derivatives
    (Newton's divided differences on the doubled nodes). With the last two steps' three ends
    (k = 3, the dense output of :func:`advance`'s ``prev``) it is of fifth order, as RODAS5's steps;
    the rates are the model's own, so a stiff component near its slow manifold (rate ~ 0) is
    interpolated along it."""
    k = times.shape[0]
    m = 2 * k
    z = np.empty(m)
    q = np.empty(m)
    for i in range(m):
        z[i] = times[i // 2]
    for j in range(out.shape[0]):
        for i in range(m):
            q[i] = Y[i // 2, j]
        for level in range(1, m):
            for i in range(m - 1, level - 1, -1):
                if level == 1 and i % 2 == 1:
                    q[i] = F[i // 2, j]
                else:
                    q[i] = (q[i] - q[i - 1]) / (z[i] - z[i - level])
        p = q[m - 1]
        for i in range(m - 2, -1, -1):
            p = p * (t - z[i]) + q[i]
        out[j] = p


@njit(cache=True, error_model="numpy")
def dense_frames(kept, prev, y, f, t, t_out, i, Y, ends_t, ends):
    """The frames of :func:`advance`'s dense output in its last step, which ends at (t, y, f): Y[j] =
    :func:`hermite` at t_out[j] for j = i, i + 1, ... while t_out[j] <= t (the end itself exactly),
    through the ends of the last two steps (the starts from the workspace's kept, prev; only the last
    step's before there is an earlier one), which it writes in time order to ends_t (3,) and ends
    (6, n) (rows y, f per end). Returns (the index of the first frame after the step, the number of ends)."""
    k = 3 if np.isfinite(kept[4]) else 2
    for q in range(k - 1):  # the starts, the earlier first: kept[3 + r], prev[2 r: 2 r + 2] with r = k - 2 - q
        r = k - 2 - q
        ends_t[q] = kept[3 + r]
        ends[2 * q] = prev[2 * r]
        ends[2 * q + 1] = prev[2 * r + 1]
    ends_t[k - 1] = t
    ends[2 * k - 2] = y
    ends[2 * k - 1] = f
    while i < t_out.shape[0] and t_out[i] <= t:
        if t_out[i] == t:
            Y[i] = y
        else:
            hermite(ends_t[:k], ends[0 : 2 * k : 2], ends[1 : 2 * k : 2], t_out[i], Y[i])
        i += 1
    return i, k


#: Entries of :func:`advance_dense`'s snapshot before the counters: h, ctrl (2), the record's length.
SNAP_H, SNAP_CTRL, SNAP_REC = 0, 1, 3
SNAP_STATS = 4


@njit(cache=True, error_model="numpy")
def advance_dense(
    m, y, f0, t, h, t_out, i_out, Y, ends_t, ends, snap, frame_limit, rtol, atol, h_max, h_min, max_steps, stats, ctrl,
    rec_t, rec_n, rec, step_limit, gamma, a, C, c, d, order, b, e, max_age, ratio_lo, ratio_hi, err_refresh, lin, ft,
    kept, prev,
):  # fmt: skip
    """Dense output: :func:`advance` towards t_out[-1] with the steps unhindered by the frames, each
    step's frames filled in Y by :func:`dense_frames` (i_out (1,): the next frame, updated), until
    ``frame_limit`` frames are done in this call, the last frame, ``step_limit`` accepted steps
    (PAUSED; <= 0: no limit) or a failure. After every step that made frames, snap (SNAP_STATS +
    N_STATS,) = (h, ctrl, rec_n, stats) and ends_t, ends (:func:`dense_frames`) hold the stepper
    as of its last frame, from where a stopped run resumes. The other arguments as for
    :func:`advance` (no tangent vectors). Returns (status, t, h, k) with k the number of ends in ends."""
    t_end = t_out[t_out.shape[0] - 1]
    none = np.empty((0, y.shape[0]))
    steps_before = stats[S_STEPS]
    i_first = i_out[0]
    status, k = OK, 0
    while i_out[0] < t_out.shape[0]:
        limit = 0
        if step_limit > 0:
            limit = step_limit - (stats[S_STEPS] - steps_before)
            if limit <= 0:
                status = PAUSED
                break
        status, t, h = advance(m, y, f0, t, h, t_out[i_out[0]], t_end, rtol, atol, h_max, h_min, max_steps, stats, ctrl,
                               rec_t, rec_n, rec, none, False, limit, gamma, a, C, c, d, order, b, e, max_age, ratio_lo,
                               ratio_hi, err_refresh, lin, ft, kept, prev)  # fmt: skip
        if status != OK:
            break
        i_out[0], k = dense_frames(kept, prev, y, f0, t, t_out, i_out[0], Y, ends_t, ends)
        snap[SNAP_H] = h
        snap[SNAP_CTRL] = ctrl[0]
        snap[SNAP_CTRL + 1] = ctrl[1]
        snap[SNAP_REC] = rec_n[0]
        for q in range(N_STATS):
            snap[SNAP_STATS + q] = stats[q]
        if i_out[0] - i_first >= frame_limit:
            break
    return status, t, h, k
