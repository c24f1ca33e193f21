"""Running a scenario through its FMU with fmpy's low-level API (FMU2Slave).

The master loop mirrors the reference solver's: communication steps of the output
interval, shortened to land exactly on each beat end and on each scenario event (where
the parameter is set through fmi2SetReal), and the same periodic-steady-state test.
"""

from __future__ import annotations

import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from hemofmu.codegen.variables import fmi_name
from hemofmu.model import Model
from hemofmu.periodic import (
    HEART_RATE,
    MAX_COMMON_BEATS,
    PeriodicMonitor,
    common_period_beats,
    moving_states,
)
from hemofmu.result import Result
from hemofmu.simulate import PHASE_STATE, Experiment


class FmuRunner:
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


def simulate_fmu(model: Model, fmu: Path, experiment: Experiment,
                 progress: Callable[[float], None] | None = None,
                 start_values: dict[str, float] | None = None) -> Result:
    """Simulate a scenario through its FMU; same Result layout as the reference solver."""
    dae = model.dae
    runner = FmuRunner(fmu, start_values=start_values)
    recorded = [*dae.y_names, *dae.x_names]
    rate_name = fmi_name(dae, dae.aliases.get(HEART_RATE, HEART_RATE))
    pending = sorted(model.events + experiment.events, key=lambda e: e.time)
    last_event = pending[-1].time if pending else 0.0
    moving = moving_states(dae)
    times, rows = [0.0], [runner.get(recorded)]
    split = len(dae.y_names)
    monitor = PeriodicMonitor(common_period_beats(dae, model.parameters),
                              experiment.periodic_tolerance, experiment.min_beats, last_event,
                              [rows[0][split:][moving]])
    beats, periodic, applied = [0.0], False, []
    parameters = model.parameters.copy()
    try:
        while experiment.duration - runner.time > 1e-9:
            phase = runner.get([PHASE_STATE])[0]
            rate = runner.get([rate_name])[0] / 60.0
            beat_end = runner.time + (np.floor(phase + 1e-9) + 1.0 - phase) / rate
            next_event = pending[0].time if pending else np.inf
            t_stop = min(beat_end, next_event, experiment.duration)
            start = runner.time
            count = max(1, round((t_stop - start) / experiment.output_interval))
            for k in range(1, count + 1):
                runner.step_to(t_stop if k == count else start + k * (t_stop - start) / count)
                times.append(runner.time)
                rows.append(runner.get(recorded))
            while pending and pending[0].time <= runner.time + 1e-9:
                event = pending.pop(0)
                name = dae.aliases.get(event.name, event.name)
                runner.set(fmi_name(dae, name), event.entry.value)
                parameters[dae.index("p", name)] = event.entry.value
                applied.append((runner.time, event.name, event.entry.value))
            if abs(runner.time - beat_end) < 1e-9:
                if progress is not None:
                    progress(runner.time)
                beats.append(runner.time)
                monitor.period = common_period_beats(dae, parameters)
                if monitor.settled(runner.time, rows[-1][split:][moving]):
                    periodic = True
                    if experiment.until_periodic:
                        break
    finally:
        runner.close()
    data = np.array(rows)
    signals = {name: data[:, k] for k, name in enumerate(recorded)}
    units = {name: dae.units.get(name, "") for name in recorded}
    return Result(np.array(times), signals, units, beats, periodic, monitor.change, 0, applied,
                  monitor.period or MAX_COMMON_BEATS)


def beats_from_phase(t: np.ndarray, phase: np.ndarray) -> list[float]:
    """Beat start times (s): samples where the cardiac phase passes a whole number."""
    whole = np.floor(phase + 1e-9)
    return [float(t[0])] + [float(t[k]) for k in range(1, len(t)) if whole[k] > whole[k - 1]]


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
