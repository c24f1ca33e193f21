"""Output-error estimation of the fuzzy ARX model: the free run's Jacobian is the exact
derivative of the recursion, and Gauss-Newton on it recovers a generating model from a
perturbed start (coefficients, or breakpoints), with the breakpoints kept within bounds."""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from hemofmu.components.fuzzy_arx import RULES, ArxStructure, step_function
from hemofmu.vad.identify import ArxModel, free_run, measured_history
from hemofmu.vad.measurements import Series
from hemofmu.vad.metrics import fit_percent
from hemofmu.vad.output_error import (
    FLOW,
    FUZZY,
    OPEN,
    SINGLE,
    FreeRunProblem,
    fit,
    pole_radii,
    set_bounds,
    shut_valve_ties,
    stable,
)
from hemofmu.vad.stable_ar import theta_expression, theta_unknowns

STRUCTURE = ArxStructure(2, 1, (0, 1, 0, 0))
SETS = np.array([-10.0, 20.0, 190.0, 240.0, 290.0])


def generating_model(rng: np.random.Generator) -> ArxModel:
    """Nine stable local models that differ from rule to rule (gains and constants spread
    around one model's)."""
    n = len(STRUCTURE.coefficients)
    gains = rng.normal(0.0, 0.3, n - 3)
    theta = np.concatenate([np.r_[0.4 - 0.02 * r, -0.1, gains * (1.0 + 0.1 * (r - 4)),
                                  r - 4.0] for r in range(len(RULES))])
    return ArxModel(STRUCTURE, SETS, theta, "global")


def generated_series(model: ArxModel, dp: float, rng: np.random.Generator,
                     count: int = 300) -> Series:
    """Smooth random inputs and the model's free-run Q_out, from the estimation's start
    (the first measured samples repeated: Q_out(0) a fixed point, found by iteration)."""
    signals = {key: np.convolve(rng.normal(0.0, spread, count), np.ones(5) / 5.0, "same")
               for key, spread in (("P_in", 3.0), ("Q_in", 60.0), ("P_out", 10.0),
                                   ("P_pn", 80.0))}
    series = Series(f"s{dp:g}", 2e-3 * np.arange(count), {**signals, "dP": np.full(count, dp),
                                                          "Q_out": np.zeros(count)})
    for _ in range(60):
        series.signals["Q_out"][:] = free_run(model, series)
    return series


def test_jacobian_is_the_derivative_of_the_free_run() -> None:
    rng = np.random.default_rng(3)
    model = generating_model(rng)
    series = [generated_series(model, dp, rng, 120) for dp in (200.0, 260.0)]
    problem = FreeRunProblem(series, STRUCTURE, SETS, FUZZY)
    x = np.r_[theta_unknowns(STRUCTURE, model.theta * 1.01), SETS + 3.0]
    _, jacobian = problem(x)
    # the same recursion built as one CasADi MX graph, differentiated by CasADi directly
    n = len(STRUCTURE.coefficients) * len(RULES)
    symbol, step, rows = ca.MX.sym("x", len(x)), step_function(STRUCTURE), []
    theta = theta_expression(STRUCTURE, symbol[:n], len(RULES))
    for s in series:
        spread = np.linalg.norm(s["Q_out"] - s["Q_out"].mean())
        history = measured_history(s, STRUCTURE)[:, 0]
        _, y = step.mapaccum(len(s.t))(history, np.array([s[k] for k in ("P_in", "Q_in",
                                       "P_out", "P_pn")]), s["dP"][None, :], symbol[n:],
                                       theta)
        rows.append(y.T / spread)
    direct = ca.Function("direct", [symbol], [ca.jacobian(ca.vertcat(*rows), symbol)])
    assert np.allclose(jacobian, np.asarray(direct(x)), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(("theta_spread", "set_shift"), [
    (0.01, (0.0, 0.0, 0.0, 0.0, 0.0)), (0.0, (-1.0, 1.5, 0.0, 0.0, 0.0))])
def test_gauss_newton_recovers_a_generating_model(theta_spread: float,
                                                  set_shift: tuple[float, ...]) -> None:
    rng = np.random.default_rng(5)
    model = generating_model(rng)
    series = [generated_series(model, dp, rng) for dp in (190.0, 240.0, 290.0)]
    start = ArxModel(STRUCTURE, SETS + np.array(set_shift), model.theta * (
        1.0 + theta_spread * rng.standard_normal(model.theta.size)), "global", 1)
    problem = FreeRunProblem(series, STRUCTURE, SETS, FUZZY)
    with threadpool_limits(1):
        found, facts = fit(problem, start)
    assert facts["cost"] < 1e-10 * facts["cost_start"]
    fresh = generated_series(model, 240.0, rng)
    assert fit_percent(fresh["Q_out"], free_run(found, fresh)) > 99.99
    lower, upper = set_bounds(start.sets, problem.dp_levels)
    assert np.all((found.sets >= lower) & (found.sets <= upper))
    assert found.sets[:2] == pytest.approx(SETS[:2], abs=1e-3)
    # three dP levels for three dP sets: the centres cannot be placed, they stay
    assert np.array_equal(found.sets[2:], start.sets[2:])
    assert stable(found)


def test_pole_radii_flag_an_unstable_local_model() -> None:
    model = generating_model(np.random.default_rng(0))
    theta = model.theta.reshape(len(RULES), -1).copy()
    theta[4, :2] = (1.5, -0.2)  # z^2 - 1.5 z + 0.2: a pole at 1.35
    unstable = ArxModel(STRUCTURE, SETS, theta.ravel(), "global")
    radii = pole_radii(unstable)
    assert radii[4] == pytest.approx(1.35208, rel=1e-4) and not stable(unstable)
    assert np.all(np.delete(radii, 4) < 1.0)


@pytest.mark.parametrize("groups", [FLOW, OPEN])
def test_grouped_rules_share_one_local_model(groups: tuple[int, ...]) -> None:
    rng = np.random.default_rng(7)
    model = generating_model(rng)
    series = [generated_series(model, dp, rng, 80) for dp in (190.0, 240.0, 290.0)]
    problem = FreeRunProblem(series, STRUCTURE, SETS, groups)
    assert not problem.uses_dp and problem.group_count == max(groups) + 1
    with threadpool_limits(1):
        found, _ = fit(problem, model)
    rows = found.theta.reshape(len(RULES), -1)
    for r, g in enumerate(groups):
        assert np.array_equal(rows[r], rows[groups.index(g)])
    assert np.array_equal(found.sets[2:], SETS[2:])  # tied dP rules: the centres stay
    assert stable(found)


def test_shut_valve_ties_cover_the_shut_rules_only() -> None:
    structure = ArxStructure(2, 2, (0, 0, 0, 0))
    names = [name for name, _ in structure.coefficients]
    assert shut_valve_ties(structure, SINGLE) is None  # one model has the open valve too
    rows = shut_valve_ties(structure, FLOW)  # groups backward and none, P_in and P_out each
    assert rows.shape == (4, 3 * len(names))
    marked = [[names[i % len(names)] for i in np.flatnonzero(row)] for row in rows]
    assert marked == [["P_in0", "P_in1"], ["P_out0", "P_out1"]] * 2
    assert np.all(rows[:, 2 * len(names):] == 0.0)  # the open valve's model is free
    assert len(shut_valve_ties(structure, OPEN)) == 2 and len(shut_valve_ties(
        structure, FUZZY)) == 12


def test_tied_fit_keeps_shut_rules_free_of_steady_pressure_flow() -> None:
    rng = np.random.default_rng(11)
    names = [name for name, _ in STRUCTURE.coefficients]  # one sample of each input
    theta = generating_model(rng).theta.reshape(len(RULES), -1).copy()
    theta[:6, [names.index("P_in0"), names.index("P_out0")]] = 0.0  # obeys the ties
    model = ArxModel(STRUCTURE, SETS, theta.ravel(), "global")
    series = [generated_series(model, dp, rng) for dp in (190.0, 240.0, 290.0)]
    start = replace(model, theta=model.theta * (1.0 + 0.01 * rng.standard_normal(
        model.theta.size)))
    problem, ties = FreeRunProblem(series, STRUCTURE, SETS, FUZZY), shut_valve_ties(
        STRUCTURE, FUZZY)
    with threadpool_limits(1):
        found, facts = fit(problem, start, ties=ties)
    assert facts["cost"] < 1e-10 * facts["cost_start"]
    assert np.array_equal(ties @ theta_unknowns(STRUCTURE, found.theta), np.zeros(len(ties)))
    fresh = generated_series(model, 240.0, rng)
    assert fit_percent(fresh["Q_out"], free_run(found, fresh)) > 99.99
