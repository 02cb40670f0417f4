"""The numbers the paper states (:data:`CLAIMS`), each with how to compute it and its tolerance
(by default half a unit in the last digit the paper prints, :func:`stated_tolerance`), and their
evaluation into rows of the report's table (:func:`evaluate`)."""

from __future__ import annotations

import importlib
import math
import re
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from shapeflow.analysis.summary import summary
from shapeflow.model.params import Params
from shapeflow.paper.runs import Context, cycle_period

# ----------------------------------------------------------------------------
# Stated numbers
# ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Claim:
    """A number (or class) the paper states, beside the computed one.

    stated: the paper's words; paper: its value (a number, a formula evaluated, a class name, or
    a function of ctx where it depends on a run);
    compute(ctx): the computed value; relation: "=" (|computed - paper| <= tolerance), "<" or ">"
    (an inequality the paper implies), "info" (no paper value); rtol: relative tolerance (None:
    half a unit in the last digit of ``stated``); discrepancy: why the row is expected to be
    outside its tolerance (a slip in the paper), or ""."""

    quantity: str
    source: str
    stated: str
    paper: float | str | None | Callable[[Context], float]
    compute: Callable[[Context], float | str]
    relation: str = "="
    rtol: float | None = None
    discrepancy: str = ""
    requires: tuple[str, ...] = ()


def stated_tolerance(stated: str) -> float:
    """Half a unit in the last digit of the first number in ``stated`` ("~ 8.99" -> 0.005,
    "77" -> 0.5, "80" -> 5: trailing zeros of an integer are not significant)."""
    numbers = re.findall(r"\d+(?:\.\d+)?", stated)
    if not numbers:
        raise ValueError(f"no number in {stated!r}")
    text = numbers[0]
    if "." in text:
        return 0.5 * 10.0 ** -len(text.split(".")[1])
    return 0.5 * 10.0 ** (len(text) - len(text.rstrip("0")) if text.rstrip("0") else 0)


def _thresholds(ctx: Context):
    from shapeflow.solve.stability import thresholds

    return ctx.cached("thresholds", thresholds)


def _ep(ctx: Context):
    from shapeflow.solve.stability import exceptional_point

    return ctx.cached("ep", exceptional_point)


def _hopf5(ctx: Context):
    from shapeflow.solve.stability import hopf_point

    return ctx.cached("hopf5", lambda: hopf_point(5.0))


def _speed_constant(ctx: Context) -> float:
    from shapeflow.solve.weakly_nonlinear import amplitude_equation

    return ctx.cached("wnl", amplitude_equation).speed_constant


def _speed_constant_fit(model: str) -> Callable[[Context], float]:
    """C from a quadratic fit of v^2 = C^2 (alpha - alpha_c) + O((alpha - alpha_c)^2) over the first
    points of the steady U-branch from its threshold (:func:`shapeflow.solve.steady.trace_from_threshold`;
    the full model on the profile's grid)."""

    def compute(ctx: Context) -> float:
        from shapeflow.solve import steady

        problem, branch, alpha_c = steady.trace_from_threshold(
            steady.make_model(Params(), "alpha", model, n=ctx.profile.n), ds=0.02, ds_max=0.2, max_points=14, with_stability=False
        )
        shapes = [problem.shape(q.x, q.p) for q in branch.points[1:]]
        excess = np.array([shape.p for shape in shapes]) - alpha_c
        return math.sqrt(np.polyfit(excess, np.array([shape.speed for shape in shapes]) ** 2, 2)[1])

    return lambda ctx: ctx.cached(f"C-fit-{model}", lambda: compute(ctx))


def _speed_relation(ctx: Context) -> tuple[float, float]:
    """(2 alpha sin(kappa_bar / 2), centre-of-mass speed) of the U-shape run [L/T]."""
    s = summary(ctx.run("u-shape"))
    return 2 * ctx.run("u-shape").attrs["param_alpha"] * math.sin(s["kappa_bar"] / 2), s["com_speed"]


def _paper_class(run: str) -> Callable[[Context], str]:
    def compute(ctx: Context) -> str:
        from shapeflow.analysis.attractors import paper_classification

        return paper_classification(ctx.run(run))

    return compute


#: The paper's formula for C, evaluated (its quoted 14.676 is an arithmetic slip).
C_FORMULA = 4 * math.pi**2 / math.sqrt(35 / 8 + math.pi**2 / 3)
C_SLIP = f"the paper's arithmetic slip: its own formula 4 pi^2/sqrt(35/8 + pi^2/3) equals {C_FORMULA:.6g}, not 14.676"

CLAIMS: list[Claim] = [
    Claim("alpha_c (first U-mode)", "main text, Eq. (7)", "4 pi^2", 4 * math.pi**2, lambda c: _thresholds(c).alpha_c, rtol=1e-9),
    Claim(
        "second U-mode alpha_2",
        "SM, linear stability",
        "4 pi^2 n^2, n = 2",
        16 * math.pi**2,
        lambda c: _thresholds(c).alpha_U[1],
        rtol=1e-9,
    ),
    Claim("S-mode alpha_S", "SM, linear stability", "alpha ~ 80", 80.0, lambda c: _thresholds(c).alpha_S),
    Claim("S-mode xi = sqrt(alpha_S)", "SM, linear stability", "xi ~ 9", 9.0, lambda c: math.sqrt(_thresholds(c).alpha_S)),
    Claim("delta_c (helical buckling)", "main text", "delta_c ~ 8.99", 8.99, lambda c: _thresholds(c).delta_c),
    Claim(
        "C in v = C sqrt(alpha - alpha_c), formula",
        "SM, weakly nonlinear",
        "4 pi^2 / sqrt(35/8 + pi^2/3)",
        C_FORMULA,
        _speed_constant,
        rtol=1e-6,
    ),
    Claim(
        "C, value the SM quotes",
        "SM, weakly nonlinear",
        "~ 14.676",
        14.676,
        _speed_constant,
        discrepancy=C_SLIP,
    ),
    Claim(
        "C, value the main text quotes",
        "main text, Fig. 2(f)",
        "v ~ 14.7 sqrt(alpha - 4 pi^2)",
        14.7,
        _speed_constant,
        discrepancy=C_SLIP,
    ),
    *(
        Claim(
            f"C, fit of v^2 = C^2 (alpha - alpha_c) on the steady U-branch ({model} model)",
            "(steady shapes, shapeflow.solve.steady)",
            "4 pi^2 / sqrt(35/8 + pi^2/3)",
            C_FORMULA,
            _speed_constant_fit(model),
            rtol=1e-3,
        )
        for model in ("filament", "full")
    ),
    Claim(
        "v = 2 alpha sin(kappa_bar/2) at alpha = 50",
        "main text, Eq. (8)",
        "exact (filament limit); paper value = 2 alpha sin(kappa_bar/2) of the run",
        lambda c: _speed_relation(c)[0],
        lambda c: _speed_relation(c)[1],
        rtol=1e-3,
    ),
    Claim("exceptional point alpha", "main text, Fig. 3(g)", "alpha ~ 77", 77.0, lambda c: _ep(c).alpha),
    Claim("exceptional point beta", "main text, Fig. 3(g)", "beta ~ 3", 3.0, lambda c: _ep(c).beta),
    Claim(
        "Hopf onset alpha_H at beta = 5 (linear)",
        "main text, Fig. 3(d)",
        "below 100 (limit cycle at alpha = 100, beta = 5)",
        100.0,
        lambda c: _hopf5(c).alpha,
        relation="<",
    ),
    Claim(
        "Hopf frequency at beta = 5 [1/T]",
        "main text",
        "a complex-conjugate pair crosses",
        0.0,
        lambda c: _hopf5(c).omega,
        relation=">",
    ),
    Claim(
        "mean |d kappa/dt| of the alpha = 100, beta = 5 run",
        "SM rule (>= 1: limit cycle)",
        ">= 1",
        1.0,
        lambda c: summary(c.run("limit-cycle"))["dkappa_dt_mean"],
        relation=">",
    ),
    Claim(
        "class of the alpha = 30 run",
        "main text, Fig. 2(e)",
        "straight (alpha < alpha_c)",
        "straight",
        _paper_class("straight"),
    ),
    Claim(
        "class of the alpha = 50 run",
        "main text, Fig. 2",
        "fixed point (U-shape)",
        "fixed_point",
        _paper_class("u-shape"),
    ),
    Claim(
        "class of the alpha = 100, beta = 5 run",
        "main text, Fig. 3",
        "limit cycle",
        "limit_cycle",
        _paper_class("limit-cycle"),
    ),
    Claim(
        "limit-cycle period of Pi2, Pi3 [T]",
        "(not stated)",
        "-",
        None,
        cycle_period,
        relation="info",
    ),
    Claim(
        "limit-cycle period of the shape (modulo rotation about e1) [T]",
        "(not stated)",
        "-",
        None,
        lambda c: importlib.import_module("shapeflow.analysis.attractors").classify(c.run("limit-cycle")).period.period,
        relation="info",
    ),
    Claim(
        "hairpin rotation rate at delta = 10 [1/T]",
        "(Fig. 2(j), not stated)",
        "-",
        None,
        lambda c: summary(c.run("hairpin"))["angular_speed_mean"],
        relation="info",
    ),
    Claim(
        "U-shape speed at alpha = 50 [L/T]",
        "(Fig. 2(f), not stated)",
        "-",
        None,
        lambda c: _speed_relation(c)[1],
        relation="info",
    ),
]


@dataclass
class Row:
    """One line of the numbers table."""

    quantity: str
    source: str
    stated: str
    paper: float | str | None = None
    computed: float | str | None = None
    rel_diff: float | None = None
    tolerance: str = ""
    status: str = ""
    note: str = ""


def missing(requires: tuple[str, ...]) -> list[str]:
    """The entries of ``requires`` ("module" or "module:attribute") that cannot be imported."""
    absent = []
    for item in requires:
        module, _, attribute = item.partition(":")
        try:
            found = importlib.import_module(module)
        except ImportError:
            absent.append(module)
            continue
        if attribute and not hasattr(found, attribute):
            absent.append(item)
    return absent


def evaluate(claim: Claim, ctx: Context) -> Row:
    """The table row of a claim: computed value, relative difference, status (ok, FAIL, flagged,
    UNEXPECTED AGREEMENT, info, pending: ..., error: ...)."""
    row = Row(claim.quantity, claim.source, claim.stated, note=claim.discrepancy)
    absent = missing(claim.requires)
    if absent:
        row.status = "pending: " + ", ".join(absent)
        return row
    try:
        row.paper = claim.paper(ctx) if callable(claim.paper) else claim.paper
        row.computed = claim.compute(ctx)
    except Exception as exc:  # noqa: BLE001 -- a failing computation is reported, the rest goes on
        row.status = f"error: {type(exc).__name__}: {exc}"
        return row
    if claim.relation == "info":
        row.status = "info"
        return row
    if isinstance(row.paper, str):
        agree = row.computed == row.paper
        row.tolerance = "same class"
    elif claim.relation in "<>":
        agree = row.computed < row.paper if claim.relation == "<" else row.computed > row.paper
        row.tolerance = f"{claim.relation} {row.paper:g}"
    else:
        rtol = claim.rtol if claim.rtol is not None else stated_tolerance(claim.stated) / abs(row.paper)
        row.rel_diff = abs(row.computed - row.paper) / abs(row.paper)
        agree = row.rel_diff <= rtol
        row.tolerance = f"{rtol:.2g}" + (" (stated digits)" if claim.rtol is None else "")
    if claim.discrepancy:
        row.status = "flagged" if not agree else "UNEXPECTED AGREEMENT"
    else:
        row.status = "ok" if agree else "FAIL"
    return row


#: Statuses of a healthy report (a flagged row is a confirmed slip of the paper).
GOOD = ("ok", "flagged", "info")
