"""The fuzzy ARX model (method 3): its memberships, and least squares that recover the
coefficients of a model that generated the data (free run of the same CasADi function)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from hemofmu.components.fuzzy_arx import RULES, ArxStructure, memberships
from hemofmu.vad.identify import ArxModel, estimate, free_run, fuzzy_sets
from hemofmu.vad.measurements import Series
from hemofmu.vad.metrics import fit_percent, vaf_percent

STRUCTURE = ArxStructure(2, 2, (0, 1, 0, 2))


def random_series(name: str, dp: float, rng: np.random.Generator, count: int = 3000) -> Series:
    """Zero-mean random inputs (so that every flow set is visited), Q_out still to fill."""
    signals = {key: rng.normal(0.0, spread, count) for key, spread in
               (("P_in", 3.0), ("Q_in", 30.0), ("P_out", 10.0), ("P_pn", 40.0))}
    return Series(name, 2e-3 * np.arange(count), {**signals, "dP": np.full(count, dp),
                                                  "Q_out": np.zeros(count)})


def test_memberships_sum_to_one_and_pick_the_sets() -> None:
    sets = ca.DM([-10.0, 20.0, 190.0, 240.0, 290.0])
    for q, dp, rule in ((-50.0, 190.0, ("backward", "low")), (0.0, 240.0, ("none", "medium")),
                        (300.0, 400.0, ("forward", "high"))):
        weights = np.asarray(ca.evalf(memberships(q, dp, sets))).ravel()
        assert weights.sum() == pytest.approx(1.0, abs=1e-15)
        assert weights[RULES.index(rule)] == pytest.approx(1.0)
    halfway = np.asarray(ca.evalf(memberships(10.0, 215.0, sets))).ravel()
    assert halfway[RULES.index(("forward", "low"))] == pytest.approx(0.25)
    assert halfway.sum() == pytest.approx(1.0, abs=1e-15)


def test_global_least_squares_recovers_a_generating_model() -> None:
    rng = np.random.default_rng(1)
    training = [random_series(f"s{dp}", dp, rng) for dp in (190.0, 240.0, 290.0)]
    sets = fuzzy_sets(training)
    coefficients = len(STRUCTURE.coefficients)
    theta = np.concatenate([np.r_[0.5 - 0.1 * r / len(RULES), -0.1, rng.normal(0, 0.2,
                                  coefficients - 3), r - 4.0] for r in range(len(RULES))])
    true = ArxModel(STRUCTURE, sets, theta, "global")
    start = np.zeros(len(STRUCTURE.history))
    for s in training:
        s.signals["Q_out"][:] = free_run(true, s, start)
    # from sample 10 on, where the measured history no longer holds the padded start
    found = estimate([(s, slice(10, None)) for s in training], STRUCTURE, sets, "global")
    assert np.allclose(found.theta, theta, atol=1e-7)
    verification = random_series("v", 215.0, rng)
    verification.signals["Q_out"][:] = free_run(true, verification, start)
    assert fit_percent(verification["Q_out"], free_run(found, verification, start)) > 99.99
    assert vaf_percent(verification["Q_out"], free_run(found, verification, start)) > 99.99
