"""Wall time to periodic steady state at a scaled residual of 1e-8: shooting vs beats (JSON).

Beat by beat: the reference solver from the start state, one beat at a time, until
max |x(beat end) - x(beat start)| / max(|x|, 1) over the moving states is <= 1e-8.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

from hemofmu.model import load_model
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.master_loop import next_beat_end
from hemofmu.solve.periodic import moving_states
from hemofmu.solve.reference import ReferenceSolver, ReferenceStepper
from hemofmu.solve.shooting import (
    RESIDUAL_TOLERANCE,
    final_parameters,
    scaled_residual,
    shoot,
    start_state,
)

MAX_BEATS = 400


def beats_to_tolerance(name: str) -> dict[str, float | int]:
    """Beats and wall time (s) of beat-by-beat reference runs to the shooting tolerance."""
    started = time.perf_counter()
    model = load_model(name)
    experiment = Experiment(duration=math.inf)
    solver = ReferenceSolver(model.dae, experiment.rtol, experiment.atol)
    stepper = ReferenceStepper(solver, start_state(model, solver, final_parameters(model)),
                               experiment)
    moving = moving_states(model.dae)
    residual, beats = math.inf, 0
    while residual > RESIDUAL_TOLERANCE and beats < MAX_BEATS:
        x = stepper.states()[moving]
        stepper.advance(next_beat_end(model.dae, stepper.t, stepper.states(), stepper.s.p))
        residual, beats = scaled_residual(x, stepper.states()[moving]), beats + 1
    return {"beats": beats, "residual": residual, "wall_s": time.perf_counter() - started}


def shooting_to_tolerance(name: str) -> dict[str, float | int]:
    """Newton iterations, residual and wall time (s) of shooting (with its warm-up beats)."""
    started = time.perf_counter()
    found, _ = shoot(load_model(name))
    return {"iterations": found.iterations, "residual": found.residuals[-1],
            "wall_s": time.perf_counter() - started}


def main() -> None:
    """Measure the scenarios given (default normal) and write bench_shooting.json."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("scenarios", nargs="*", default=["normal"])
    parser.add_argument("--out", default="benchmarks/results")
    args = parser.parse_args()
    report = {name: {"shooting": shooting_to_tolerance(name), "beats": beats_to_tolerance(name)}
              for name in args.scenarios}
    for entry in report.values():
        entry["speedup"] = entry["beats"]["wall_s"] / entry["shooting"]["wall_s"]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "bench_shooting.json").write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
