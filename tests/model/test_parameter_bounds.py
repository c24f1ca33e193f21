"""Declared parameter ranges (issue 12 point 3): every parameter of every scenario has finite
physiological bounds holding its value, the modelDescription carries them, and the FMU
refuses a value outside them with fmi2Error naming the variable."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException

from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.fmu.run_fmu import parameter_values
from hemofmu.model import load_model

SCENARIOS = sorted(p.stem for p in (Path(__file__).parents[2] / "models/scenarios").glob("*.toml"))


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_every_parameter_declares_bounds_around_its_value(scenario: str) -> None:
    model = load_model(scenario)
    for name, value in zip(model.dae.p_names, model.parameters, strict=True):
        spec = model.dae.parameter_specs[name]
        assert math.isfinite(spec.minimum) and math.isfinite(spec.maximum), name
        assert spec.minimum < spec.maximum, name
        assert spec.minimum <= value <= spec.maximum, (name, value)


def test_model_description_has_the_bounds_and_the_fmu_refuses_outside() -> None:
    model = load_model("normal")
    fmu = kernel_fmu(model)
    variables = {v.name: v for v in read_model_description(str(fmu)).modelVariables}
    assert float(variables["CC.P_venoff"].max) == 50.0
    assert float(variables["CC.P_venoff"].min) == -50.0
    assert float(variables["SAC.arteries.C"].min) == 1e-4
    messages: list[str] = []
    runner = FmuInstance(fmu, start_values=parameter_values(model), messages=messages)
    try:
        with pytest.raises(FMICallException):
            runner.set("CC.P_venoff", 1e12)
        assert any("CC.P_venoff" in m and "maximum" in m for m in messages), messages
        runner.restart(parameter_values(model))
        with pytest.raises(FMICallException):
            runner.set("Emax_lv", 1e-5)
        assert any("Emax_lv" in m and "minimum" in m for m in messages), messages
    finally:
        runner.close()
