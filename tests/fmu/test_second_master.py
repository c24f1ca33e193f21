"""A second, independent FMI master: every shipped FMU (the kernel of every netlist and the
open-loop units) run in co-simulation by DNV's libcosim (libcosimpy) gives the outputs that
fmpy gives, on the same 10 ms communication grid."""

from __future__ import annotations

import numpy as np
import pytest
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave

from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.model import load_model
from hemofmu.model.scenarios import UNITS, load_scenario, scenario_names

STEP = 0.01  # s
DURATION = 2.0  # s
NANOSECONDS = 1e9
# libcosim counts time in integer nanoseconds, so its communication points can differ from
# fmpy's by an ulp; a valve event is located to 1e-10 s, and that much shift of an event
# time moves a pump flow of 500 ml/s by 5e-8 ml: the masters agree to 1e-7, not to round-off
AGREEMENT = 1e-7


def shipped() -> dict[str, tuple[str, str]]:
    """One scenario per netlist, plus every unit: name -> (scenario, models folder)."""
    by_netlist: dict[str, tuple[str, str]] = {}
    for name in scenario_names():
        by_netlist.setdefault(load_scenario(name).netlist.stem, (name, "scenarios"))
    for name in scenario_names(folder=UNITS):
        by_netlist[name] = (name, UNITS)
    return by_netlist


def libcosim_outputs(fmu: str, references: list[int]) -> np.ndarray:
    """The outputs after DURATION s with libcosim's fixed-step master."""
    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_step_size(step_size=int(STEP * NANOSECONDS))
    index = execution.add_local_slave(local_slave=CosimLocalSlave(fmu_path=fmu,
                                                                  instance_name="second"))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer=observer)
    assert execution.simulate_until(target_time=int(DURATION * NANOSECONDS))
    return np.array(observer.last_real_values(slave_index=index,
                                              variable_references=references))


@pytest.mark.parametrize("netlist", sorted(shipped()))
def test_libcosim_and_fmpy_agree(netlist: str) -> None:
    name, folder = shipped()[netlist]
    fmu = kernel_fmu(load_model(name, folder=folder))
    runner = FmuInstance(fmu)
    try:
        outputs = [v for v in runner.description.modelVariables if v.causality == "output"]
        for k in range(1, round(DURATION / STEP) + 1):
            runner.step_to(k * STEP)
        ours = runner.get([v.name for v in outputs])
    finally:
        runner.close()
    theirs = libcosim_outputs(str(fmu), [v.valueReference for v in outputs])
    assert np.allclose(theirs, ours, rtol=AGREEMENT, atol=AGREEMENT)
