"""The FMI 3.0 state machine (issue 24), call by call: every call is tried in every state of
both interface types; it succeeds where the standard's tables allow it
(docs/2_3_common_states.adoc, 3_2_model_exchange_api.adoc and 4_2_co-simulation_api.adoc
of modelica/fmi-standard) and is refused with fmi3Error everywhere else, which leaves the
instance Terminated (the standard: any fmi3Error in the FMU-state-settable states). Also:
the wrong instantiation token is refused, a call that fails terminates, and a step the
solver cannot take is discarded with the FMU as before the call."""

from __future__ import annotations

import re
import subprocess
from collections.abc import Callable
from ctypes import POINTER, byref, c_double, c_size_t
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import (
    FMU3Model,
    FMU3Slave,
    fmi3Boolean,
    fmi3Discard,
    fmi3Error,
    fmi3Float64,
    fmi3True,
)

from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.model import load_model
from hemofmu.model.scenarios import UNITS

CS_STATES = ("cs_instantiated", "cs_initialization", "step", "cs_event", "step_event_mode",
             "cs_terminated")
UNSOLVABLE_INLET = 1e12  # mmHg at the pump's inlet: accepted, and the pump cannot follow it
ME_STATES = ("me_instantiated", "me_initialization", "me_event", "continuous", "me_terminated")
INSTANTIATED = {"cs_instantiated", "me_instantiated"}
INITIALIZATION = {"cs_initialization", "me_initialization"}
TERMINATED = {"cs_terminated", "me_terminated"}
CS_RUNNING = {"step", "cs_event", "step_event_mode"}
ME_RUNNING = {"me_event", "continuous"}
INITIALIZED = INITIALIZATION | CS_RUNNING | ME_RUNNING | TERMINATED
ME_MODEL = {"me_initialization", "me_event", "continuous", "me_terminated"}
EVERY = set(CS_STATES) | set(ME_STATES)
# where each call is allowed (everywhere else it must return fmi3Error)
ALLOWED: dict[str, set[str]] = {
    "enterInitializationMode": INSTANTIATED,
    "exitInitializationMode": INITIALIZATION,
    "enterEventMode": {"step_event_mode", "continuous"},
    "terminate": CS_RUNNING | ME_RUNNING,
    "getFloat64 (output)": INITIALIZED,
    "getFloat64 (parameter)": EVERY,
    "setFloat64 (input)": EVERY - TERMINATED,
    "setFloat64 (parameter)": EVERY - TERMINATED - {"continuous"},
    "getDirectionalDerivative": INITIALIZED,
    "getAdjointDerivative": INITIALIZED,
    "doStep": {"step", "step_event_mode"},
    "enterStepMode": {"cs_event"},
    "updateDiscreteStates": {"cs_event", "me_event"},
    "enterContinuousTimeMode": {"me_event"},
    "completedIntegratorStep": {"continuous"},
    "setTime": ME_RUNNING,
    "setContinuousStates": {"continuous"},
    "getContinuousStates": ME_MODEL,
    "getContinuousStateDerivatives": ME_MODEL,
    "getEventIndicators": ME_MODEL,
    "getNominalsOfContinuousStates": ME_MODEL,
    "getNumberOfContinuousStates": set(ME_STATES),
    "getFMUState": EVERY,
    "reset": EVERY,
}


class Unit:
    """The polvad unit's FMI 3.0 kernel, extracted once, with instances made in any state."""

    def __init__(self, fmu: Path) -> None:
        self.description = read_model_description(str(fmu))
        self.folder = extract(str(fmu))
        variables = self.description.modelVariables
        self.output = next(v.valueReference for v in variables if v.causality == "output")
        self.input = next(v.valueReference for v in variables if v.causality == "input")
        self.parameter = next(v.valueReference for v in variables
                              if v.causality == "parameter" and v.variability == "tunable")
        self.parameter_start = float(next(v.start for v in variables
                                          if v.valueReference == self.parameter))
        self.nx = len(self.description.derivatives)
        self.ni = len(self.description.eventIndicators)
        self.messages: list[str] = []

    def log(self, env: object, status: int, category: bytes, message: bytes) -> None:
        self.messages.append(message.decode())

    def instance(self, state: str) -> FMU3Slave | FMU3Model:
        """A new instance brought into `state` (one of CS_STATES, ME_STATES)."""
        cosimulation = state in CS_STATES
        kind, interface = ((FMU3Slave, self.description.coSimulation) if cosimulation
                           else (FMU3Model, self.description.modelExchange))
        fmu = kind(guid=self.description.guid, unzipDirectory=self.folder,
                   modelIdentifier=interface.modelIdentifier, instanceName=state)
        if cosimulation:
            fmu.instantiate(eventModeUsed=state in ("cs_event", "step_event_mode"),
                            logMessage=self.log)
        else:
            fmu.instantiate(logMessage=self.log)
        if state.endswith("instantiated"):
            return fmu
        fmu.enterInitializationMode(startTime=0.0)
        if state.endswith("initialization"):
            return fmu
        fmu.exitInitializationMode()
        if state == "step_event_mode":
            fmu.updateDiscreteStates()
            fmu.enterStepMode()
        if state == "continuous":
            fmu.updateDiscreteStates()
            fmu.enterContinuousTimeMode()
        if state.endswith("terminated"):
            fmu.terminate()
        return fmu

    def calls(self) -> dict[str, Callable[[FMU3Slave | FMU3Model], object]]:
        """Each call of ALLOWED with valid arguments, through fmpy's raw fmi3 functions where
        its classes offer a call only for one interface type."""
        x = np.ones(max(self.nx, 1))
        states = x.ctypes.data_as(POINTER(c_double))
        g = np.zeros(max(self.ni, 1)).ctypes.data_as(POINTER(c_double))
        flag, flag2, flag3, time, count = (fmi3Boolean(), fmi3Boolean(), fmi3Boolean(),
                                           fmi3Float64(), c_size_t())
        return {
            "enterInitializationMode": lambda f: f.enterInitializationMode(startTime=0.0),
            "exitInitializationMode": lambda f: f.exitInitializationMode(),
            "enterEventMode": lambda f: f.enterEventMode(),
            "terminate": lambda f: f.terminate(),
            "getFloat64 (output)": lambda f: f.getFloat64([self.output]),
            "getFloat64 (parameter)": lambda f: f.getFloat64([self.parameter]),
            "setFloat64 (input)": lambda f: f.setFloat64([self.input], [1.0]),
            "setFloat64 (parameter)": lambda f: f.setFloat64([self.parameter],
                                                             [self.parameter_start]),
            "getDirectionalDerivative": lambda f: f.getDirectionalDerivative(
                [self.output], [self.input], [1.0]),
            "getAdjointDerivative": lambda f: f.getAdjointDerivative(
                [self.output], [self.input], [1.0], 1),
            "doStep": lambda f: f.fmi3DoStep(f.component, 0.0, 1e-3, fmi3True, byref(flag),
                                             byref(flag2), byref(flag3), byref(time)),
            "enterStepMode": lambda f: f.fmi3EnterStepMode(f.component),
            "updateDiscreteStates": lambda f: f.updateDiscreteStates(),
            "enterContinuousTimeMode": lambda f: f.fmi3EnterContinuousTimeMode(f.component),
            "completedIntegratorStep": lambda f: f.fmi3CompletedIntegratorStep(
                f.component, fmi3True, byref(flag), byref(flag2)),
            "setTime": lambda f: f.fmi3SetTime(f.component, 0.0),
            "setContinuousStates": lambda f: f.fmi3SetContinuousStates(
                f.component, own_states(f, states, self.nx), self.nx),
            "getContinuousStates": lambda f: f.fmi3GetContinuousStates(f.component, states,
                                                                       self.nx),
            "getContinuousStateDerivatives": lambda f: f.fmi3GetContinuousStateDerivatives(
                f.component, states, self.nx),
            "getEventIndicators": lambda f: f.fmi3GetEventIndicators(f.component, g, self.ni),
            "getNominalsOfContinuousStates": lambda f: f.fmi3GetNominalsOfContinuousStates(
                f.component, states, self.nx),
            "getNumberOfContinuousStates": lambda f: f.fmi3GetNumberOfContinuousStates(
                f.component, byref(count)),
            "getFMUState": lambda f: f.getFMUState(),
            "reset": lambda f: f.reset(),
        }


def own_states(fmu: FMU3Slave | FMU3Model, buffer: object, nx: int) -> object:
    """`buffer` filled with the instance's own states (so setting them changes nothing)."""
    fmu.fmi3GetContinuousStates(fmu.component, buffer, nx)
    return buffer


@pytest.fixture(scope="module")
def unit() -> Unit:
    return Unit(kernel_fmu(load_model("polvad", folder=UNITS), ("cs", "me"), 3))


def is_terminated(unit: Unit, fmu: FMU3Slave | FMU3Model) -> bool:
    """Whether the instance is Terminated: values can be read, fmi3Terminate is refused."""
    fmu.getFloat64([unit.parameter])
    try:
        fmu.terminate()
    except FMICallException:
        return True
    return False


def test_every_call_is_refused_outside_its_states_and_allowed_in_them(unit: Unit) -> None:
    calls = unit.calls()
    assert set(calls) == set(ALLOWED)
    wrong, terminated = [], []
    for name, call in calls.items():
        for state in (*CS_STATES, *ME_STATES):
            fmu = unit.instance(state)
            try:
                call(fmu)
                refused = None
            except FMICallException as error:
                refused = error.status
            if (refused is None) != (state in ALLOWED[name]):
                wrong.append((name, state, refused))
            elif refused is not None:
                assert refused == fmi3Error
                terminated.append(is_terminated(unit, fmu))
            fmu.freeInstance()
    assert wrong == []
    assert terminated and all(terminated)  # a refused call leaves the instance Terminated
    assert any("not allowed in the current state" in m for m in unit.messages)


def test_wrong_token_is_refused_and_a_failed_call_terminates(unit: Unit) -> None:
    fmu = FMU3Slave(guid="{00000000-0000-0000-0000-000000000000}",
                    unzipDirectory=unit.folder,
                    modelIdentifier=unit.description.coSimulation.modelIdentifier,
                    instanceName="wrong")
    with pytest.raises(Exception, match="instantiate"):
        fmu.instantiate(logMessage=unit.log)
    assert any("wrong instantiation token" in m for m in unit.messages)
    slave = unit.instance("step")
    with pytest.raises(FMICallException):
        slave.doStep(1.0, 1e-3)  # not the current time: an error
    assert is_terminated(unit, slave)
    slave.freeInstance()


def test_a_discarded_step_leaves_the_fmu_as_before_the_call(unit: Unit) -> None:
    variables = {v.name: v.valueReference for v in unit.description.modelVariables}
    slave = unit.instance("step")
    slave.doStep(0.0, 1.0)
    flow, inlet = [variables["Q_out"]], [variables["P_in"]]
    before, inlet_before = slave.getFloat64(flow), slave.getFloat64(inlet)
    slave.setFloat64([variables["P_max"], *inlet], [150.0, UNSOLVABLE_INLET])
    with pytest.raises(FMICallException) as discarded:
        slave.doStep(1.0, 1.0)
    assert discarded.value.status == fmi3Discard
    assert unit.messages[-1].endswith("parameters changed since the last good point: "
                                      "P_max = 150")
    assert slave.getFloat64(inlet) == [UNSOLVABLE_INLET]  # the values set before the call
    slave.setFloat64(inlet, inlet_before)
    assert slave.getFloat64(flow) == before  # and the state of the FMU, unchanged
    assert slave.doStep(1.0, 1.0)[3] == 2.0  # still in Step Mode: a step from 1 s works
    slave.terminate()
    slave.freeInstance()


def test_every_function_of_the_header_is_exported_and_nothing_else(unit: Unit) -> None:
    header = (Path(fmpy.__file__).parent / "c-code" / "fmi3Functions.h").read_text()
    declared = set(re.findall(r"FMI3_Export\s+fmi3\w+TYPE\s+(fmi3\w+);", header))
    binary = Path(unit.folder) / "binaries" / "x86_64-linux" / (
        unit.description.coSimulation.modelIdentifier + ".so")
    out = subprocess.run(["nm", "-gD", "--defined-only", str(binary)], capture_output=True,
                         text=True, check=True).stdout
    assert len(declared) == 75
    assert {line.split()[-1] for line in out.splitlines() if line.strip()} == declared


def test_the_types_the_model_lacks_are_errors_but_for_no_variables(unit: Unit) -> None:
    slave = unit.instance("step")
    assert slave.getInt32([]) == []  # no variables: nothing to do
    with pytest.raises(FMICallException):
        slave.getInt32([unit.output])
    assert is_terminated(unit, slave)
    slave.freeInstance()
    slave = unit.instance("cs_instantiated")
    with pytest.raises(FMICallException):
        slave.enterConfigurationMode()  # no structural parameters
    assert "no structural parameters" in unit.messages[-1]
    slave.freeInstance()
