"""Error control against fixed steps of equal accuracy along the trajectory, side by side.

bench_speed.py compares error control with the default fixed 2 ms steps, which are less
accurate along the trajectory. Here, for `normal` and `lvad`, each kernel setting runs
ACCURACY_SECONDS from the start state, communicating every GRID s (a multiple of every step
tried, and of error control's step_max, so the grid changes no run), and is compared over
the last BEATS beats with the same kernel at REFERENCE_STEP fixed steps with a Newton
tolerance of 1e-10 (itself checked against IDAS at rtol 1e-9 at the end, a beat start): at
each grid time the worst state error in each of two NORMS, then its largest value and its
median over the window. Per norm, the coarsest of FIXED_STEPS whose largest error is at
most error control's is timed against error control, with the fixed DEFAULT_STEP, one
fmi2DoStep over 60 s each, in turn round after round.

    python benchmarks/bench_equal_accuracy.py [--out benchmarks/results] [--repeats 5]
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
from bench_speed import (
    ACCURACY_SECONDS,
    ADAPTIVE,
    beat_start_error,
    interleaved,
    kernel_job,
    paired_ratio,
    summary,
)

from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.fmu.run_fmu import parameter_values
from hemofmu.model import load_model
from hemofmu.output.files import json_writer, write_outputs

GRID = 0.01  # s: communication interval of the accuracy runs
BEATS = 3  # the last beats over which the trajectory error is taken
REFERENCE_STEP = 6.25e-5  # s: 1/32 of the default step
REFERENCE_NEWTON_TOLERANCE = 1e-10  # the default 1e-6 alone leaves about 1e-7
DEFAULT_STEP = 2e-3  # s
FIXED_STEPS = (DEFAULT_STEP, 1.25e-3, 1e-3, 6.25e-4, 5e-4, 4e-4, 3.125e-4, 2.5e-4)  # dividing GRID
# how a state's error is scaled (description, scale of the reference's rows): by 1 + |x_ref|
# (the beat-start measure, which magnifies errors of flows near zero), or by the
# state's largest |x_ref| in the window
NORMS: dict[str, tuple[str, Callable[[np.ndarray], np.ndarray]]] = {
    "relative": ("|x - x_ref| / (1 + |x_ref|)", lambda ref: 1.0 + np.abs(ref)),
    "amplitude": ("|x - x_ref| / max over the window of |x_ref|",
                  lambda ref: np.abs(ref).max(axis=0)),
}


def fixed(step: float) -> dict[str, float]:
    """Solver settings for fixed Radau IIA steps of `step` s."""
    return {"solver.step_min": step, "solver.step_max": step}


REFERENCE = {**fixed(REFERENCE_STEP), "solver.tolerance": REFERENCE_NEWTON_TOLERANCE}


def trajectory(fmu: Path, start_values: dict[str, float], names: list[str]) -> np.ndarray:
    """The states `names` at every multiple of GRID up to ACCURACY_SECONDS (rows)."""
    runner = FmuInstance(fmu, start_values=start_values)
    count = round(ACCURACY_SECONDS / GRID)
    rows = []
    for k in range(1, count + 1):
        runner.step_to(k * GRID)
        rows.append(runner.get(names))
    runner.close()
    return np.array(rows)


def trajectory_errors(states: np.ndarray, reference: np.ndarray,
                      names: list[str]) -> dict[str, dict[str, float | str]]:
    """Per norm (NORMS), the largest and the median over the grid times of the worst state
    error, and the state where the largest is, of `states` against `reference` (rows: grid
    times of the window)."""
    difference = np.abs(states - reference)
    report = {}
    for norm, (_, scale) in NORMS.items():
        error = difference / scale(reference)
        worst_per_time = error.max(axis=1)
        report[norm] = {"max": float(worst_per_time.max()),
                        "median": float(np.median(worst_per_time)),
                        "worst_state": names[int(error.max(axis=0).argmax())]}
    return report


def setting_name(step: float) -> str:
    """The report's name of fixed steps of `step` s."""
    return f"fixed_{step * 1e3:g}ms"


def scenario_accuracy(name: str, fmu: Path, parameters: dict[str, float],
                      names: list[str]) -> dict:
    """Trajectory errors of error control and of each fixed step for scenario `name` (its
    kernel `fmu`, parameter values, state names), the reference's own beat-start error
    against IDAS, and per norm the coarsest fixed step at least as accurate as error control
    (None if none of FIXED_STEPS is)."""
    first = round((ACCURACY_SECONDS - BEATS * 60.0 / parameters["HR"]) / GRID)

    def errors_of(settings: dict[str, float]) -> dict[str, dict[str, float | str]]:
        states = trajectory(fmu, {**parameters, **settings}, names)[first:]
        return trajectory_errors(states, reference, names)

    reference = trajectory(fmu, {**parameters, **REFERENCE}, names)[first:]
    errors = {"error_control": errors_of(ADAPTIVE)}
    errors |= {setting_name(step): errors_of(fixed(step)) for step in FIXED_STEPS}
    coarsest = {}
    for norm in NORMS:
        bound = errors["error_control"][norm]["max"]
        matching = [step for step in FIXED_STEPS
                    if errors[setting_name(step)][norm]["max"] <= bound]
        coarsest[norm] = max(matching) if matching else None
    return {"reference_beat_start_error_against_idas": beat_start_error(name, REFERENCE),
            "trajectory_errors": errors, "coarsest_fixed_step_as_accurate_s": coarsest}


def main() -> None:
    """Measure accuracies, then time the matching settings; write bench_equal_accuracy.json."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    report: dict = {"accuracy_seconds": ACCURACY_SECONDS, "grid_s": GRID, "beats": BEATS,
                    "reference_step_s": REFERENCE_STEP, "error_control_settings": ADAPTIVE,
                    "norms": {norm: text for norm, (text, _) in NORMS.items()}}
    for name in ("normal", "lvad"):
        model = load_model(name)
        fmu, parameters = kernel_fmu(model), parameter_values(model)
        accuracy = scenario_accuracy(name, fmu, parameters, list(model.dae.x_names))
        matched = accuracy["coarsest_fixed_step_as_accurate_s"].values()
        steps = {DEFAULT_STEP} | {step for step in matched if step is not None}
        jobs = {"error_control": (kernel_job(fmu, {**parameters, **ADAPTIVE}), args.repeats)}
        jobs |= {setting_name(step): (kernel_job(fmu, {**parameters, **fixed(step)}),
                                      args.repeats) for step in sorted(steps, reverse=True)}
        speeds = interleaved(jobs)
        ratios = {f"error_control_over_{key}": paired_ratio(speeds["error_control"], values)
                  for key, values in speeds.items() if key != "error_control"}
        report[name] = {**accuracy, "speed": {key: summary(values)
                                              for key, values in speeds.items()},
                        "ratios": ratios}
    write_outputs(Path(args.out), {"bench_equal_accuracy.json": json_writer(report)})
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
