"""Running a scenario end to end: load, apply `--set`, simulate with progress, summarise."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.fmu.run_fmu import run_fmu
from hemofmu.model import Model, load_model
from hemofmu.output.progress import bar as progress_bar
from hemofmu.run.method import RunMethod
from hemofmu.run.settings import parse_settings
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.indices import check_index_groups, summarize
from hemofmu.solve.reference import run_reference
from hemofmu.solve.result import Result
from hemofmu.solve.shooting import shooting_run


@dataclass(frozen=True)
class Run:
    """A finished scenario run."""

    model: Model
    result: Result
    summary: dict


def run_scenario(name: str, duration: float | None = None, show_progress: bool = True,
                 root: Path | None = None, solver: str | None = None,
                 settings: tuple[str, ...] = (), steady: str = "beats") -> Run:
    """Simulate scenario `name` to periodic steady state (or `duration` s, if given).

    `solver` and `steady` are the command line's flags (hemofmu.run.method.RunMethod);
    `settings` are `--set NAME=VALUE[UNIT]` items (hemofmu.run.settings).
    """
    method = RunMethod.from_flags(solver, steady, duration)
    model = load_model(name, root)
    changes, solver_settings = parse_settings(list(settings), model.dae)
    method.check_solver_settings(solver_settings)
    return run_model(model.with_values(changes), method, duration, solver_settings,
                     show_progress)


def run_model(model: Model, method: RunMethod, duration: float | None = None,
              solver_settings: dict[str, float] | None = None,
              show_progress: bool = True) -> Run:
    """Run a loaded model by `method` to periodic steady state (or `duration` s); kernel
    `solver_settings` by FMI name (solver.step_min ...); a progress bar per simulated second."""
    check_index_groups(model)
    if method.steady == "shooting":
        result, facts = shooting_run(model)
        return Run(model, result, {**summarize(result, model.dae.index_groups), **facts})
    total = duration if duration is not None else model.scenario.duration
    experiment = Experiment(duration=total, until_periodic=duration is None)
    with progress_bar(total=round(total, 1), unit="s", desc=model.scenario.name,
                      enabled=show_progress) as bar:
        def progress(t: float) -> None:
            bar.update(round(t, 1) - bar.n)

        if method.solver == "kernel":
            result = run_fmu(model, kernel_fmu(model), experiment, progress, solver_settings)
        else:
            result = run_reference(model, experiment, progress)
    return Run(model, result, summarize(result, model.dae.index_groups))
