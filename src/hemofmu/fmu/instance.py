"""One co-simulation instance of an FMU through fmpy's low-level API (FMU2Slave), its
variables addressed by name, optionally with its log messages collected."""

from __future__ import annotations

import shutil
import tempfile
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


class FmuInstance:
    """One co-simulation instance of an FMU, with variables addressed by name.

    With `messages` given, the FMU's log messages are appended to it instead of printed."""

    def __init__(self, fmu: Path, instance: str = "hemofmu",
                 start_values: dict[str, float] | None = None,
                 messages: list[str] | None = None) -> None:
        self.description = read_model_description(str(fmu))
        self.folder = extract(str(fmu), unzipdir=tempfile.mkdtemp(prefix="hemofmu-run-"))
        self.vr = {v.name: v.valueReference for v in self.description.modelVariables}
        self.units = {v.name: v.unit or "" for v in self.description.modelVariables}
        self.outputs = [v.name for v in self.description.modelVariables
                        if v.causality == "output"]  # in value-reference order
        self._output_vrs = [self.vr[n] for n in self.outputs]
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

    def get_outputs(self) -> np.ndarray:
        """Current values of every output, in the order of `outputs`."""
        return np.array(self.slave.getReal(self._output_vrs))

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
