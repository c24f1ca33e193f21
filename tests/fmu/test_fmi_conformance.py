"""FMI 2.0 conformance found by abuse testing (issue 13, items 1-4): modes change only in
event mode under model exchange, the state of an initialized instance set before
initialization ends is kept, FMU states can be got and set before initialization (as the
standard allows: such a state starts the instance as a fresh one, with the parameters it was
taken with, and is refused once initialization has ended), a deserialized
state with a non-finite value is refused, and a discarded step leaves the slave in the
step-failed state with a message that names the parameters changed before it."""

from __future__ import annotations

import ctypes
import shutil
import struct
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Model,
    FMU2Slave,
    fmi2CallbackFunctions,
    fmi2Discard,
    fmi2Error,
    fmi2LastSuccessfulTime,
    fmi2Terminated,
)

from hemofmu.fmu.instance import collecting_callbacks
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.model import load_model
from hemofmu.model.scenarios import UNITS

MARKER = 77.123456789  # a heart rate whose 8 bytes are found in a serialized state
UNSOLVABLE_INLET = 1e12  # mmHg at the pump's inlet: accepted (inputs are unbounded), and
#                         the pump's equations cannot follow it


class Unzipped:
    """An FMU extracted once, its value references by name, instances made on demand."""

    def __init__(self, fmu: Path) -> None:
        self.description = read_model_description(str(fmu))
        self.folder = extract(str(fmu))
        self.vr = {v.name: v.valueReference for v in self.description.modelVariables}

    def slave(self, name: str, callbacks: fmi2CallbackFunctions | None = None) -> FMU2Slave:
        slave = FMU2Slave(guid=self.description.guid, unzipDirectory=self.folder,
                          modelIdentifier=self.description.coSimulation.modelIdentifier,
                          instanceName=name)
        slave.instantiate(callbacks=callbacks)
        return slave

    def model(self) -> FMU2Model:
        model = FMU2Model(guid=self.description.guid, unzipDirectory=self.folder,
                          modelIdentifier=self.description.modelExchange.modelIdentifier,
                          instanceName="me")
        model.instantiate()
        return model


@pytest.fixture(scope="module")
def normal() -> Iterator[Unzipped]:
    unzipped = Unzipped(kernel_fmu(load_model("normal")))
    yield unzipped
    shutil.rmtree(unzipped.folder, ignore_errors=True)


@pytest.fixture(scope="module")
def coronary_me() -> Iterator[Unzipped]:
    unzipped = Unzipped(kernel_fmu(load_model("coronary", folder=UNITS), ("me",)))
    yield unzipped
    shutil.rmtree(unzipped.folder, ignore_errors=True)


def initialized(slave: FMU2Slave) -> FMU2Slave:
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    return slave


def states(fmu: Unzipped, slave: FMU2Slave) -> np.ndarray:
    names = [v.name for v in fmu.description.modelVariables if v.name.startswith("der(")]
    return np.array(slave.getReal([fmu.vr[n[4:-1]] for n in names]))


def test_model_exchange_changes_modes_only_in_event_mode(coronary_me: Unzipped) -> None:
    model = coronary_me.model()
    model.setupExperiment(startTime=0.0)
    model.enterInitializationMode()
    model.exitInitializationMode()
    model.newDiscreteStates()
    model.enterContinuousTimeMode()
    switches = [coronary_me.vr["solver.mode_switches"]]
    before = model.getReal(switches)[0]
    model.setReal([coronary_me.vr["P_il"]], [0.0])  # every inflow reverses
    nx = len(coronary_me.description.derivatives)
    model.getDerivatives((ctypes.c_double * nx)(), nx)
    assert model.getReal(switches)[0] == before
    model.enterEventMode()
    model.newDiscreteStates()
    assert model.getReal(switches)[0] > before
    model.terminate()
    model.freeInstance()


def test_a_state_set_in_initialization_mode_is_kept(normal: Unzipped) -> None:
    original = initialized(normal.slave("original"))
    original.doStep(0.0, 2.0)
    saved = original.serializeFMUstate(original.getFMUstate())
    original.doStep(2.0, 0.5)
    for phase in ("instantiated", "initialization"):
        copy = normal.slave(phase)
        copy.setupExperiment(startTime=2.0)
        if phase == "initialization":
            copy.enterInitializationMode()
        copy.setFMUstate(copy.deSerializeFMUstate(saved))
        if phase == "instantiated":
            copy.enterInitializationMode()
        copy.exitInitializationMode()
        copy.doStep(2.0, 0.5)
        assert np.array_equal(states(normal, copy), states(normal, original)), phase
        copy.terminate()
        copy.freeInstance()
    original.terminate()
    original.freeInstance()


def test_states_can_be_got_and_set_before_initialization(normal: Unzipped) -> None:
    heart_rate = [normal.vr["HR"]]
    slave = normal.slave("fresh")
    slave.setReal(heart_rate, [MARKER])
    state = slave.getFMUstate()
    slave.setReal(heart_rate, [60.0])
    slave.setFMUstate(state)
    slave.freeFMUstate(state)
    initialized(slave)
    assert slave.getReal(heart_rate) == [MARKER]
    slave.terminate()
    slave.freeInstance()


def test_a_state_got_before_initialization_starts_like_a_fresh_instance(
        normal: Unzipped) -> None:
    heart_rate = [normal.vr["HR"]]
    restored, fresh = normal.slave("restored"), normal.slave("fresh")
    state = restored.getFMUstate()
    restored.setFMUstate(state)
    restored.freeFMUstate(state)
    for instance in (restored, fresh):
        instance.setReal(heart_rate, [MARKER])
        initialized(instance)
    assert np.array_equal(states(normal, restored), states(normal, fresh))
    for instance in (restored, fresh):
        instance.terminate()
        instance.freeInstance()


def test_a_state_got_before_initialization_restores_its_parameters(normal: Unzipped) -> None:
    """Set after a parameter changed, the state brings back the value it was taken with."""
    heart_rate = [normal.vr["HR"]]
    restored, fresh = normal.slave("restored"), normal.slave("fresh")
    for instance in (restored, fresh):
        instance.setReal(heart_rate, [MARKER])
    state = restored.getFMUstate()
    restored.setReal(heart_rate, [60.0])
    restored.setFMUstate(state)
    restored.freeFMUstate(state)
    for instance in (restored, fresh):
        initialized(instance)
        instance.doStep(0.0, 0.5)
    assert restored.getReal(heart_rate) == [MARKER]
    assert np.array_equal(states(normal, restored), states(normal, fresh))
    for instance in (restored, fresh):
        instance.terminate()
        instance.freeInstance()


@pytest.mark.parametrize("corruption", ["nan", "inf"])
def test_a_deserialized_state_with_a_non_finite_value_is_refused(normal: Unzipped,
                                                                 corruption: str) -> None:
    slave = normal.slave("corrupt")
    slave.setReal([normal.vr["HR"]], [MARKER])
    initialized(slave)
    blob = bytearray(slave.serializeFMUstate(slave.getFMUstate()))
    at = bytes(blob).find(struct.pack("<d", MARKER))
    assert at >= 0
    blob[at:at + 8] = struct.pack("<d", float(corruption))
    with pytest.raises(FMICallException):
        slave.deSerializeFMUstate(bytes(blob))
    slave.terminate()
    slave.freeInstance()


@pytest.fixture
def messages() -> list[str]:
    """The log messages of an instance made with `collecting_callbacks(messages)`."""
    return []


def status_of(call: Callable[[], object]) -> int:
    """The fmi2Status with which `call` failed (0 if it did not)."""
    try:
        call()
    except FMICallException as exc:
        return exc.status
    return 0


def test_a_state_got_before_initialization_is_refused_after_it(normal: Unzipped,
                                                                messages: list[str]) -> None:
    slave = normal.slave("running", collecting_callbacks(messages))
    early = slave.getFMUstate()
    initialized(slave)
    slave.doStep(0.0, 0.5)
    before = states(normal, slave)
    assert status_of(lambda: slave.setFMUstate(early)) == fmi2Error
    assert "taken before initialization ended" in messages[-1]
    assert np.array_equal(states(normal, slave), before)
    slave.doStep(0.5, 0.5)  # the instance is unchanged and goes on
    slave.freeFMUstate(early)
    slave.terminate()
    slave.freeInstance()


def test_a_discarded_step_leaves_the_step_failed_state_and_names_the_change(
        messages: list[str]) -> None:
    pump = Unzipped(kernel_fmu(load_model("polvad", folder=UNITS)))
    slave = initialized(pump.slave("failing", collecting_callbacks(messages)))
    slave.doStep(0.0, 1.0)
    good = slave.getFMUstate()
    flow = [pump.vr["Q_out"]]
    at_good = slave.getReal(flow)
    slave.setReal([pump.vr["P_max"], pump.vr["P_in"]], [150.0, UNSOLVABLE_INLET])
    assert status_of(lambda: slave.doStep(1.0, 1.0)) == fmi2Discard
    assert messages[-1].endswith("parameters changed since the last good point: P_max = 150")
    failed_at = slave.getRealStatus(fmi2LastSuccessfulTime)
    assert 1.0 <= failed_at < 2.0
    assert slave.getBooleanStatus(fmi2Terminated)
    assert np.isfinite(slave.getReal(flow)).all()
    assert status_of(lambda: slave.doStep(failed_at, 0.5)) == fmi2Error
    assert status_of(lambda: slave.setReal([pump.vr["P_in"]], [10.0])) == fmi2Error
    assert "not allowed in the current state" in messages[-1]
    slave.setFMUstate(good)
    assert slave.getReal(flow) == at_good
    assert not slave.getBooleanStatus(fmi2Terminated)
    slave.doStep(1.0, 1.0)
    slave.freeFMUstate(good)
    slave.terminate()
    slave.freeInstance()
    shutil.rmtree(pump.folder, ignore_errors=True)
