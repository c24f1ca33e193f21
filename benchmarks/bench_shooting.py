"""Wall time to periodic steady state at a scaled residual of 1e-8: shooting vs beats (JSON).

Both start from the scenario's start state with its final parameters and include loading
the model and building the solver. Beat by beat: the reference solver from the start
state, one beat at a time, until max |x(t) - x(t - T)| / max(|x|, 1) over the moving
states is <= 1e-8, T the common period of heart and pumps (K beats). Shooting: the
warm-up beats and the Newton iterations to the same residual over the same period.
The indices of both steady states (one common period, at least 5 beats, simulated from
each, not timed) are compared: `index_max_rel_diff` over every index whose beat-by-beat
value is not below 1e-6 in modulus.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

from hemofmu.model import Model, load_model
from hemofmu.output.files import json_writer, write_outputs
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.indices import summarize
from hemofmu.solve.periodic import moving_states
from hemofmu.solve.reference import ReferenceSolver, ReferenceStepper, State
from hemofmu.solve.shooting import (
    RESIDUAL_TOLERANCE,
    WARMUP_BEATS,
    period_beats,
    period_end,
    run_beats,
    scaled_residual,
    shoot,
    start_state,
)

MAX_BEATS = 600
SCENARIOS = ("normal", "lhf", "rhf", "cso", "lvad")


def steady_indices(model: Model, solver: ReferenceSolver, s: State) -> dict[str, float]:
    """The summary indices over whole common periods (>= WARMUP_BEATS beats) from s."""
    period = period_beats(model, s.p)
    beats = -(-WARMUP_BEATS // period) * period
    _, result = run_beats(model, solver, s, beats, Experiment(duration=math.inf))
    summary = summarize(result, model.dae.index_groups)
    return {k: float(v) for k, v in summary.items()
            if isinstance(v, float) and k not in ("periodic_change", "blood_volume_drift_ml")}


def beats_to_tolerance(name: str) -> tuple[dict[str, float | int], dict[str, float]]:
    """Beats and wall time (s) of a beat-by-beat reference run to the shooting tolerance;
    the indices of the state reached."""
    started = time.perf_counter()
    model = load_model(name)
    experiment = Experiment(duration=math.inf)
    solver = ReferenceSolver(model.dae, experiment.rtol, experiment.atol)
    p = model.parameters_after_events()
    stepper = ReferenceStepper(solver, start_state(model, solver, p), experiment)
    moving, period = moving_states(model.dae), period_beats(model, p)
    history = [stepper.states()[moving]]
    residual, beats = math.inf, 0
    while residual > RESIDUAL_TOLERANCE and beats < MAX_BEATS:
        stepper.advance(period_end(model.dae, stepper.s, 1))
        history.append(stepper.states()[moving])
        beats += 1
        if beats >= period:
            residual = scaled_residual(history[-1 - period], history[-1])
    wall = time.perf_counter() - started
    facts = {"beats": beats, "period_beats": period, "residual": residual, "wall_s": wall}
    return facts, steady_indices(model, solver, stepper.s)


def shooting_to_tolerance(name: str) -> tuple[dict[str, float | int], dict[str, float]]:
    """Newton iterations, residuals and wall time (s) of shooting (with its warm-up beats);
    the indices of the state found."""
    started = time.perf_counter()
    model = load_model(name)
    found, solver = shoot(model)
    wall = time.perf_counter() - started
    facts = {"iterations": found.iterations, "residual": found.residuals[-1],
             "residuals": found.residuals, "period_beats": found.period_beats,
             "floquet_max_modulus": found.summary()["floquet_max_modulus"], "wall_s": wall}
    return facts, steady_indices(model, solver, found.state)


def agreement(shot: dict[str, float], beats: dict[str, float]) -> dict[str, float | str]:
    """Largest relative difference of the shooting indices from the beat-by-beat ones."""
    relative = {k: abs(shot[k] - v) / abs(v) for k, v in beats.items() if abs(v) >= 1e-6}
    worst = max(relative, key=relative.__getitem__)
    return {"index_max_rel_diff": relative[worst], "index_worst": worst,
            "indices_compared": len(relative)}


def measure(name: str) -> dict[str, object]:
    """Shooting and beat-by-beat facts of one scenario, their time ratio and agreement."""
    shot, shot_indices = shooting_to_tolerance(name)
    beats, beat_indices = beats_to_tolerance(name)
    return {"shooting": shot, "beats": beats,
            "speedup": beats["wall_s"] / shot["wall_s"],
            **agreement(shot_indices, beat_indices),
            "indices_shooting": shot_indices, "indices_beats": beat_indices}


def main() -> None:
    """Measure the scenarios given (default all five) and write bench_shooting.json."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("scenarios", nargs="*", default=list(SCENARIOS))
    parser.add_argument("--out", default="benchmarks/results")
    args = parser.parse_args()
    report = {name: measure(name) for name in args.scenarios}
    write_outputs(Path(args.out), {"bench_shooting.json": json_writer(report)})
    print(json.dumps({name: {k: v for k, v in entry.items() if not k.startswith("indices_")}
                      for name, entry in report.items()}, indent=2))


if __name__ == "__main__":
    main()
