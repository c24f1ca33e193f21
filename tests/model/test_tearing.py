"""model/tearing: algebraics linear with a constant coefficient are solved for and
substituted everywhere; the rest stay, with residuals free of every eliminated variable."""

from __future__ import annotations

import casadi as ca
import pytest

from hemofmu.model.tearing import tear


def evaluate(expression: ca.SX, symbols: ca.SX, values: list[float]) -> float:
    """The value of an expression at the given values of `symbols`."""
    return float(ca.Function("f", [symbols], [expression])(values))


def test_a_chain_is_eliminated_and_the_implicit_rest_kept() -> None:
    z = ca.SX.sym("z", 3)  # a, b, c
    a, b, c = z[0], z[1], z[2]
    torn = tear([a - 2.0, b - 3.0 * a, c * c + b - 1.0], z, [False] * 3)
    assert torn.kept == [2]
    assert sorted(torn.eliminated) == [0, 1]
    assert evaluate(torn.eliminated[0], z, [0, 0, 0]) == 2.0
    assert evaluate(torn.eliminated[1], z, [0, 0, 0]) == 6.0  # b = 3 a, a substituted
    assert len(torn.residuals) == 1
    assert evaluate(torn.residuals[0], z, [0, 0, 4.0]) == pytest.approx(4.0**2 + 6.0 - 1.0)
    for expression in [*torn.residuals, *torn.eliminated.values()]:
        assert not ca.depends_on(expression, ca.vertcat(a, b))


def test_a_coefficient_that_is_not_constant_keeps_the_variable() -> None:
    z, x = ca.SX.sym("z", 1), ca.SX.sym("x")
    torn = tear([x * z[0] - 1.0], z, [False])
    assert torn.kept == [0] and torn.eliminated == {}
    assert len(torn.residuals) == 1


def test_an_equation_in_the_variable_squared_is_kept() -> None:
    z = ca.SX.sym("z", 1)
    torn = tear([z[0] ** 2 - 4.0], z, [False])
    assert torn.kept == [0] and len(torn.residuals) == 1


def test_preferred_variables_are_eliminated_first() -> None:
    z = ca.SX.sym("z", 2)  # p (an internal variable), q (a port variable)
    equations = [z[0] - z[1], z[0] ** 3 + z[0] - 2.0]
    plain = tear(equations, z, [False, False])
    port_first = tear(equations, z, [False, True])
    assert plain.kept == [1] and sorted(plain.eliminated) == [0]
    assert port_first.kept == [0] and sorted(port_first.eliminated) == [1]
    assert evaluate(port_first.residuals[0], z, [1.0, 0.0]) == 0.0  # p = 1 solves p^3 + p = 2


def test_a_solution_of_the_torn_system_solves_the_original() -> None:
    z = ca.SX.sym("z", 4)
    equations = [2.0 * z[0] - z[1] - 1.0, z[1] + z[2] - 3.0, ca.exp(z[2]) - z[3],
                 z[3] + z[0] - 5.0]
    torn = tear(equations, z, [False] * 4)
    assert len(torn.kept) == len(torn.residuals) == 1
    solver = ca.rootfinder("solve", "newton", ca.Function(
        "g", [z[torn.kept[0]]], [torn.residuals[0]]))
    kept_value = float(solver(1.0))
    values = [0.0] * 4
    values[torn.kept[0]] = kept_value
    for j, expression in torn.eliminated.items():
        values[j] = evaluate(expression, z, values)
    for equation in equations:
        assert evaluate(equation, z, values) == pytest.approx(0.0, abs=1e-10)
