"""Another tool runs the FMI 3.0 FMUs (issue 24 point 3): Ecos (ecospy, fmilibcpp's FMI 3.0
slave) runs the `normal` circulation's and the `polvad` unit's FMI 3.0 kernels in
co-simulation and gives the outputs fmpy gives on the same 10 ms grid."""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.model import load_model
from hemofmu.model.scenarios import UNITS

ecospy = pytest.importorskip("ecospy", reason="ecospy (the dev extras) is not installed")

STEP, STEPS = 0.01, 200  # s, communication steps: 2 s
# Ecos adds up its time in floating point, so its communication points differ from fmpy's
# by ulps, which moves a located valve event by as much (NOTES: 4e-10 mmHg over 4 s)
AGREEMENT = 1e-7


@pytest.mark.parametrize(("name", "folder"), [("normal", None), ("polvad", UNITS)])
def test_ecos_runs_the_fmi3_fmu_as_fmpy_does(name: str, folder: str | None) -> None:
    model = load_model(name, folder=folder) if folder else load_model(name)
    fmu = str(kernel_fmu(model, ("cs", "me"), 3))
    outputs = [v.name for v in read_model_description(fmu).modelVariables
               if v.causality == "output"]
    structure = ecospy.EcosSimulationStructure()
    structure.add_model("m", fmu)
    simulation = ecospy.EcosSimulation(structure=structure, step_size=STEP)
    simulation.init()
    for _ in range(STEPS):
        simulation.step()
    ecos = np.array([simulation.get_real(f"m::{n}") for n in outputs])
    simulation.terminate()
    reference = simulate_fmu(fmu, stop_time=STEP * STEPS, output_interval=STEP,
                             output=outputs)[-1]
    fmpy_values = np.array([reference[n] for n in outputs])
    assert np.allclose(ecos, fmpy_values, rtol=AGREEMENT, atol=AGREEMENT)
