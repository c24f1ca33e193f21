"""codegen/variables: the FMI variable table, in value-reference order and contiguous
blocks, read from the Dae (names, aliases, units, parameter values and limits)."""

from __future__ import annotations

import math

import pytest

from hemofmu.codegen.variables import (
    SOLVER_SETTINGS,
    SOLVER_STATISTICS,
    FmiVariable,
    fmi_name,
    offsets,
    per_second,
    variable_table,
)
from hemofmu.model import Model, load_model
from hemofmu.model.scenarios import UNITS

BLOCKS = ("parameter", "solver", "input", "output", "state", "derivative", "statistic")


@pytest.fixture(scope="module")
def pump() -> Model:
    return load_model("polvad", folder=UNITS)


@pytest.fixture(scope="module")
def table(pump: Model) -> list[FmiVariable]:
    return variable_table(pump.dae, pump.parameters, {"P_in": 12.5})


def test_value_references_are_the_position_in_blocks_of_the_dae_sizes(
        pump: Model, table: list[FmiVariable]) -> None:
    dae = pump.dae
    assert [v.vr for v in table] == list(range(len(table)))
    kinds = [v.kind for v in table]
    sizes = {"parameter": len(dae.p_names), "solver": len(SOLVER_SETTINGS),
             "input": len(dae.u_names), "output": len(dae.y_names), "state": len(dae.x_names),
             "derivative": len(dae.x_names), "statistic": len(SOLVER_STATISTICS)}
    assert kinds == [kind for kind in BLOCKS for _ in range(sizes[kind])]
    first = offsets(table)
    assert [first[kind] for kind in BLOCKS] == [kinds.index(kind) for kind in BLOCKS]
    assert first["end"] == len(table)


def test_parameters_carry_their_alias_value_unit_and_limits(pump: Model,
                                                            table: list[FmiVariable]) -> None:
    by_name = {v.name: v for v in table}
    p_max = by_name["P_max"]  # alias of VAD.driver.P_max
    spec = pump.dae.parameter_specs["VAD.driver.P_max"]
    assert "VAD.driver.P_max" not in by_name
    assert p_max.start == pump.value("VAD.driver.P_max")
    assert (p_max.unit, p_max.maximum, p_max.minimum) == (spec.unit, spec.maximum, spec.minimum)
    assert p_max.causality == "parameter"
    assert p_max.variability == ("tunable" if spec.tunable else "fixed")
    assert by_name["P_in"].start == 12.5 and by_name["P_out"].start == 0.0


def test_each_derivative_points_at_its_state(table: list[FmiVariable]) -> None:
    derivatives = [v for v in table if v.kind == "derivative"]
    assert derivatives
    for derivative in derivatives:
        state = table[derivative.derivative_of - 1]  # 1-based ScalarVariable index
        assert state.kind == "state" and derivative.name == f"der({state.name})"
        assert derivative.unit == per_second(state.unit)


def test_outputs_and_states_are_calculated(table: list[FmiVariable]) -> None:
    for var in table:
        if var.kind in ("output", "state", "derivative", "statistic"):
            assert var.initial == "calculated" and var.start is None
        else:
            assert var.start is not None and math.isfinite(var.start)


@pytest.mark.parametrize(("unit", "derivative"), [
    ("ml", "ml/s"), ("ml/s", "ml/s^2"), ("1", "1/s"), ("", "")])
def test_per_second(unit: str, derivative: str) -> None:
    assert per_second(unit) == derivative


def test_fmi_name_is_the_alias_else_the_path(pump: Model) -> None:
    assert fmi_name(pump.dae, "VAD.driver.BPM") == "BPM"
    assert fmi_name(pump.dae, "VAD.driver.tau") == "VAD.driver.tau"
