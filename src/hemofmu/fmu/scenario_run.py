"""Running a scenario end to end: load, simulate with progress, summarise, write outputs."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from hemofmu.errors import InputError
from hemofmu.fmu.kernel import kernel_of
from hemofmu.fmu.settings import parse_settings
from hemofmu.fmu.simulate import simulate_fmu
from hemofmu.model import Model, load_model
from hemofmu.output.files import json_writer, timeseries_columns, write_outputs
from hemofmu.output.plots import plot_panels, plot_pv_loops
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.indices import check_index_groups, summarize
from hemofmu.solve.reference import simulate
from hemofmu.solve.result import Result
from hemofmu.solve.shooting import shooting_run


@dataclass(frozen=True)
class Run:
    """A finished scenario run."""

    model: Model
    result: Result
    summary: dict


SOLVERS = ("kernel", "reference")
STEADY = ("beats", "shooting")


def run_scenario(name: str, duration: float | None = None, show_progress: bool = True,
                 root: Path | None = None, solver: str | None = None,
                 settings: tuple[str, ...] = (), steady: str = "beats") -> Run:
    """Simulate scenario `name` to periodic steady state (or `duration` s, if given).

    `solver` is "kernel" (the compiled FMU of the scenario's netlist, from the kernel cache,
    in co-simulation through fmpy) or "reference" (CasADi IDAS, every event located);
    `settings` are `--set NAME=VALUE[UNIT]` items (hemofmu.fmu.settings). `steady` is
    "beats" (simulate beat after beat) or "shooting" (Newton shooting on the reference
    solver, hemofmu.solve.shooting, then a few beats from the periodic state; solver
    defaults to "kernel" for beats and must be "reference" for shooting).
    """
    if steady not in STEADY:
        raise InputError("--steady", steady, f"unknown method; choose {', '.join(STEADY)}")
    solver = solver or ("reference" if steady == "shooting" else "kernel")
    if steady == "shooting" and (solver != "reference" or duration is not None):
        raise InputError("--steady", steady, "shooting runs use the reference solver "
                         "to periodic steady state (no --solver kernel, no --duration)")
    if solver not in SOLVERS:
        raise InputError("--solver", solver, f"unknown solver; choose {', '.join(SOLVERS)}")
    model = load_model(name, root)
    changes, solver_settings = parse_settings(list(settings), model.dae)
    if solver_settings and solver != "kernel":
        raise InputError("--set", next(iter(solver_settings)), "solver settings are the "
                         "kernel's; the reference solver has none")
    model = model.with_values(changes)
    check_index_groups(model)
    if steady == "shooting":
        result, facts = shooting_run(model)
        return Run(model, result, {**summarize(result, model.dae.index_groups), **facts})
    total = duration if duration is not None else model.scenario.duration
    experiment = Experiment(duration=total, until_periodic=duration is None)
    with tqdm(total=round(total, 1), unit="s", desc=name, leave=False,
              disable=None if show_progress else True) as bar:
        def progress(t: float) -> None:
            bar.update(round(t, 1) - bar.n)

        if solver == "kernel":
            result = simulate_fmu(model, kernel_of(model), experiment, progress,
                                  solver_settings)
        else:
            result = simulate(model, experiment, progress)
    return Run(model, result, summarize(result, model.dae.index_groups))


def write_run(folder: Path, run: Run) -> list[Path]:
    """summary.json, timeseries.csv and PNG figures (the netlist's [plots], PV loops) of one
    run into `folder`."""
    name, dae = run.model.scenario.name, run.model.dae
    title = f"{name}: {run.model.scenario.description}"
    writers = {
        "summary.json": json_writer({"scenario": name, **run.summary}),
        "timeseries.csv": lambda p: run.result.write_csv(p, timeseries_columns(dae, run.result)),
        **{f"{figure}.png": lambda p, panels=panels: plot_panels(run.result, panels, p, title)
           for figure, panels in dae.plots.items()},
        "pv_loops.png": lambda p: plot_pv_loops({name: run.result}, p),
    }
    return write_outputs(folder, writers)
