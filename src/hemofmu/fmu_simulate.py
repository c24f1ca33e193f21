"""Running a scenario through its FMU with fmpy's low-level API (FMU2Slave).

The master loop is hemofmu.runloop's, shared with the reference solver: communication steps
of the output interval, shortened to land exactly on each beat end and on each scenario
event (where the parameter is set through fmi2SetReal), and the same periodic-steady-state
test.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable
from ctypes import byref
from pathlib import Path

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import printLogMessage
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy

from hemofmu.codegen.variables import fmi_name
from hemofmu.dae import Dae
from hemofmu.model import Model
from hemofmu.periodic import whole_beat_starts
from hemofmu.result import Result
from hemofmu.runloop import PHASE_STATE, run_loop
from hemofmu.simulate import Experiment


def _dispatch_message(environment: int | None, instance: bytes, status: int, category: bytes,
                      message: bytes) -> None:
    sink = _MESSAGE_SINKS.get(environment or 0)
    if sink is None:
        printLogMessage(environment, instance, status, category, message)
    else:
        sink.append(message.decode(errors="replace"))


# fmpy's logger proxy (it formats the variadic message) keeps ONE Python logger for the whole
# process, so every instance, fmpy's default ones too, goes through this one dispatcher: an
# instance created with a message list logs into it, any other prints as fmpy does.
_MESSAGE_SINKS: dict[int, list[str]] = {}
_DISPATCH = fmi2CallbackLoggerTYPE(_dispatch_message)


def collecting_callbacks(messages: list[str]) -> fmi2CallbackFunctions:
    """FMI callbacks whose logger appends each message (text only) to `messages`."""
    key = max(_MESSAGE_SINKS, default=0) + 1
    _MESSAGE_SINKS[key] = messages
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = _DISPATCH
    callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    callbacks.componentEnvironment = key
    addLoggerProxy(byref(callbacks))
    return callbacks


class FmuRunner:
    """One co-simulation instance of an FMU, with variables addressed by name.

    With `messages` given, the FMU's log messages are appended to it instead of printed."""

    def __init__(self, fmu: Path, instance: str = "hemofmu",
                 start_values: dict[str, float] | None = None,
                 messages: list[str] | None = None) -> None:
        self.description = read_model_description(str(fmu))
        self.folder = extract(str(fmu), unzipdir=tempfile.mkdtemp(prefix="hemofmu-run-"))
        self.vr = {v.name: v.valueReference for v in self.description.modelVariables}
        self.units = {v.name: v.unit or "" for v in self.description.modelVariables}
        self.slave = FMU2Slave(guid=self.description.guid, unzipDirectory=self.folder,
                               modelIdentifier=self.description.coSimulation.modelIdentifier,
                               instanceName=instance)
        self.callbacks = None if messages is None else collecting_callbacks(messages)
        self.slave.instantiate(callbacks=self.callbacks)
        self.start(start_values or {})

    def start(self, start_values: dict[str, float]) -> None:
        """Set values before initialization (in one fmi2SetReal, so that parameter constraints
        see the new set as a whole) and initialize at t = 0 s."""
        self.slave.setupExperiment(startTime=0.0)
        if start_values:
            self.slave.setReal([self.vr[n] for n in start_values], list(start_values.values()))
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()
        self.time = 0.0

    def restart(self, start_values: dict[str, float]) -> None:
        """fmi2Reset, then start again from `start_values` (the instance is reused)."""
        self.slave.reset()
        self.start(start_values)

    def get(self, names: list[str]) -> np.ndarray:
        """Current values of the named variables."""
        return np.array(self.slave.getReal([self.vr[n] for n in names]))

    def set(self, name: str, value: float) -> None:
        """Set one variable (tunable parameter or input)."""
        self.slave.setReal([self.vr[name]], [value])

    def step_to(self, t_next: float) -> None:
        """One fmi2DoStep from the current time to t_next (s)."""
        self.slave.doStep(currentCommunicationPoint=self.time,
                          communicationStepSize=t_next - self.time)
        self.time = t_next

    def close(self) -> None:
        """Terminate, free the instance and remove the extracted files."""
        self.slave.terminate()
        self.slave.freeInstance()
        if self.callbacks is not None:
            _MESSAGE_SINKS.pop(self.callbacks.componentEnvironment, None)
        shutil.rmtree(self.folder, ignore_errors=True)


class FmuStepper:
    """An FMU as a runloop Stepper: communication steps of the output interval, recorded."""

    def __init__(self, runner: FmuRunner, dae: Dae, output_interval: float) -> None:
        self.runner, self.dae, self.output_interval = runner, dae, output_interval
        self.recorded = [*dae.y_names, *dae.x_names]
        self.times, self.rows = [runner.time], [runner.get(self.recorded)]

    @property
    def t(self) -> float:
        """Current time (s)."""
        return self.runner.time

    def states(self) -> np.ndarray:
        """Current state vector (the last recorded row)."""
        return self.rows[-1][len(self.dae.y_names):]

    def advance(self, t_stop: float) -> None:
        """Steps of about the output interval, landing exactly on t_stop."""
        start = self.runner.time
        count = max(1, round((t_stop - start) / self.output_interval))
        for k in range(1, count + 1):
            self.runner.step_to(t_stop if k == count else start + k * (t_stop - start) / count)
            self.times.append(self.runner.time)
            self.rows.append(self.runner.get(self.recorded))

    def set_parameter(self, name: str, value: float) -> None:
        """fmi2SetReal on the parameter's FMI name."""
        self.runner.set(fmi_name(self.dae, name), value)


def parameter_values(model: Model) -> dict[str, float]:
    """Every parameter of a model by its FMI name: what a shared kernel is given at start."""
    return {fmi_name(model.dae, name): float(value)
            for name, value in zip(model.dae.p_names, model.parameters, strict=True)}


def simulate_fmu(model: Model, fmu: Path, experiment: Experiment,
                 progress: Callable[[float], None] | None = None,
                 start_values: dict[str, float] | None = None) -> Result:
    """Simulate a scenario through its FMU; same Result layout as the reference solver.

    Every parameter is set from `model` before initialization (then `start_values`), so one
    FMU serves every scenario of its netlist."""
    dae = model.dae
    runner = FmuRunner(fmu, start_values={**parameter_values(model), **(start_values or {})})
    try:
        stepper = FmuStepper(runner, dae, experiment.output_interval)
        outcome = run_loop(dae, model.parameters, stepper, experiment.duration,
                           experiment.until_periodic,
                           (experiment.periodic_tolerance, experiment.min_beats),
                           model.events + experiment.events, progress)
    finally:
        runner.close()
    data = np.array(stepper.rows)
    signals = {name: data[:, k] for k, name in enumerate(stepper.recorded)}
    units = {name: dae.units.get(name, "") for name in stepper.recorded}
    return Result(np.array(stepper.times), signals, units, outcome.beats, outcome.periodic,
                  outcome.change, 0, outcome.applied, outcome.common_period)


def beats_from_phase(t: np.ndarray, phase: np.ndarray) -> list[float]:
    """Beat start times (s): samples where the cardiac phase passes a whole number."""
    return [float(t[0])] + [float(t[k]) for k in whole_beat_starts(phase)]


def result_from_fmpy(samples: np.ndarray, dae_units: dict[str, str]) -> Result:
    """A Result from fmpy.simulate_fmu's structured array (needs `pacemaker.phase` recorded)."""
    names = [n for n in samples.dtype.names if n != "time"]
    t = np.asarray(samples["time"], dtype=float)
    keep = np.concatenate([[True], np.diff(t) > 0])  # drop the duplicate samples at events
    signals = {n: np.asarray(samples[n], dtype=float)[keep] for n in names}
    t = t[keep]
    beats = beats_from_phase(t, signals[PHASE_STATE])
    return Result(t, signals, {n: dae_units.get(n, "") for n in names}, beats, False,
                  float("nan"))
