"""One co-simulation instance of an FMU through fmpy's low-level API (FMU2Slave),
its variables addressed by name."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


class FmuInstance:
    """One co-simulation instance of an FMU, with variables addressed by name."""

    def __init__(self, fmu: Path, instance: str = "hemofmu",
                 start_values: dict[str, float] | None = None) -> None:
        self.description = read_model_description(str(fmu))
        self.folder = extract(str(fmu), unzipdir=tempfile.mkdtemp(prefix="hemofmu-run-"))
        self.vr = {v.name: v.valueReference for v in self.description.modelVariables}
        self.units = {v.name: v.unit or "" for v in self.description.modelVariables}
        self.slave = FMU2Slave(guid=self.description.guid, unzipDirectory=self.folder,
                               modelIdentifier=self.description.coSimulation.modelIdentifier,
                               instanceName=instance)
        self.slave.instantiate()
        self.slave.setupExperiment(startTime=0.0)
        for name, value in (start_values or {}).items():
            self.set(name, value)
        self.slave.enterInitializationMode()
        self.slave.exitInitializationMode()
        self.time = 0.0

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
        shutil.rmtree(self.folder, ignore_errors=True)
