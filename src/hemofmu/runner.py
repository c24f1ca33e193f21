"""Running a scenario end to end: load, simulate with progress, summarise, write outputs."""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from hemofmu.codegen.build import build_fmu, scenario_spec
from hemofmu.errors import InputError
from hemofmu.fmu_simulate import simulate_fmu
from hemofmu.indices import summarize
from hemofmu.model import Model, load_model
from hemofmu.outputs import json_writer, timeseries_columns, write_outputs
from hemofmu.plots import plot_pump, plot_pv_loops, plot_waveforms
from hemofmu.result import Result
from hemofmu.simulate import Experiment, simulate


@dataclass(frozen=True)
class Run:
    """A finished scenario run."""

    model: Model
    result: Result
    summary: dict


SOLVERS = ("reference", "fmu")


def run_scenario(name: str, duration: float | None = None, show_progress: bool = True,
                 root: Path | None = None, solver: str = "reference") -> Run:
    """Simulate scenario `name` to periodic steady state (or `duration` s, if given).

    `solver` is "reference" (CasADi IDAS) or "fmu" (the scenario's FMU built now and run
    in co-simulation through fmpy).
    """
    if solver not in SOLVERS:
        raise InputError("--solver", solver, f"unknown solver; choose {', '.join(SOLVERS)}")
    model = load_model(name, root)
    total = duration if duration is not None else model.scenario.duration
    experiment = Experiment(duration=total, until_periodic=duration is None)
    with tqdm(total=round(total, 1), unit="s", desc=name, leave=False,
              disable=None if show_progress else True) as bar:
        def progress(t: float) -> None:
            bar.update(round(t, 1) - bar.n)

        if solver == "fmu":
            with tempfile.TemporaryDirectory(prefix="hemofmu-") as scratch:
                fmu = build_fmu(scenario_spec(model), Path(scratch) / f"{name}.fmu")
                result = simulate_fmu(model, fmu, experiment, progress)
        else:
            result = simulate(model, experiment, progress)
    return Run(model, result, summarize(result))


def write_run(folder: Path, run: Run) -> list[Path]:
    """summary.json, timeseries.csv and PNG figures of one run into `folder`."""
    name = run.model.scenario.name
    title = f"{name}: {run.model.scenario.description}"
    writers = {
        "summary.json": json_writer({"scenario": name, **run.summary}),
        "timeseries.csv": lambda p: run.result.write_csv(p, timeseries_columns(run.result)),
        "waveforms.png": lambda p: plot_waveforms(run.result, p, title),
        "pv_loops.png": lambda p: plot_pv_loops({name: run.result}, p),
    }
    if "Q_out" in run.result.signals:
        writers["pump.png"] = lambda p: plot_pump(run.result, p, f"{name}: assist device")
    return write_outputs(folder, writers)
