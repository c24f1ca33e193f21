"""Running a scenario through its FMU with fmpy's low-level API (FMU2Slave).

The run loop is hemofmu.solve.run_loop's, shared with the reference solver:
communication steps of the output interval, shortened to land exactly on each beat end and
on each scenario event (where the parameter is set through fmi2SetReal), and the same
periodic-steady-state test.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np

from hemofmu.codegen.variables import fmi_name
from hemofmu.fmu.instance import FmuInstance
from hemofmu.model import Model
from hemofmu.model.dae import Dae
from hemofmu.solve.catalogue import HEART_PHASE
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.periodic import whole_beat_starts
from hemofmu.solve.result import Result
from hemofmu.solve.run_loop import LoopOutcome, run_loop


class FmuStepper:
    """An FMU as a runloop Stepper: communication steps of the output interval, recorded."""

    def __init__(self, runner: FmuInstance, dae: Dae, output_interval: float) -> None:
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

    def result(self, outcome: LoopOutcome) -> Result:
        """The recorded rows as a Result (outputs y, then states x)."""
        return Result.from_rows(self.times, self.rows, self.recorded, self.dae.units, outcome)


def parameter_values(model: Model) -> dict[str, float]:
    """Every parameter of a model by its FMI name: what a shared kernel is given at start."""
    return {fmi_name(model.dae, name): float(value)
            for name, value in zip(model.dae.p_names, model.parameters, strict=True)}


def run_fmu(model: Model, fmu: Path, experiment: Experiment,
            progress: Callable[[float], None] | None = None,
            start_values: dict[str, float] | None = None) -> Result:
    """Simulate a scenario through its FMU; same Result layout as the reference solver.

    Every parameter is set from `model` before initialization (then `start_values`), so one
    FMU serves every scenario of its netlist."""
    dae = model.dae
    runner = FmuInstance(fmu, start_values={**parameter_values(model), **(start_values or {})})
    try:
        stepper = FmuStepper(runner, dae, experiment.output_interval)
        outcome = run_loop(dae, model.parameters, stepper,
                           replace(experiment, events=model.events + experiment.events), progress)
    finally:
        runner.close()
    return stepper.result(outcome)


def beats_from_phase(t: np.ndarray, phase: np.ndarray) -> list[float]:
    """Beat start times (s): samples where the cardiac phase passes a whole number."""
    return [float(t[0])] + [float(t[k]) for k in whole_beat_starts(phase)]


def result_from_fmpy(samples: np.ndarray, dae_units: dict[str, str]) -> Result:
    """A Result from fmpy.simulate_fmu's structured array (needs HEART_PHASE recorded)."""
    names = [n for n in samples.dtype.names if n != "time"]
    t = np.asarray(samples["time"], dtype=float)
    keep = np.concatenate([[True], np.diff(t) > 0])  # drop the duplicate samples at events
    rows = np.column_stack([np.asarray(samples[n], dtype=float)[keep] for n in names])
    return recorded_result(t[keep], rows, names, dae_units, 1)


def recorded_result(times: np.ndarray, rows: np.ndarray, names: list[str],
                    units: dict[str, str], common_period: int) -> Result:
    """A Result of rows recorded outside the run loop (needs HEART_PHASE among `names`):
    beats from the cardiac phase, no steady-state test."""
    phase = np.asarray(rows, dtype=float)[:, list(names).index(HEART_PHASE)]
    beats = beats_from_phase(np.asarray(times, dtype=float), phase)
    return Result.from_rows(times, rows, names, units,
                            LoopOutcome(beats, False, float("nan"), common_period))
