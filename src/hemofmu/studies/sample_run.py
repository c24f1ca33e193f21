"""One study sample: a parameter set run through the compiled kernel to periodic steady state.

A sample ends in one of four states, all of them data:
- `ok`: periodic steady state reached; the summary indices of its last beats are kept;
- `refused`: a value is outside its declared bounds or breaks a parameter constraint
  (pacemaker systole longer than the beat ...): refused before any step, with the reason;
- `failed`: the FMU stopped the run (fmi2Discard / fmi2Error), with the FMU's own message;
- `no_cycle`: the run went on for DURATION_FACTOR times the scenario's duration (360 s,
  at least 270 beats, for `normal`) without a solver failure and without settling: the
  beat-start states still change by more than the periodic tolerance from one common
  period to the next. (Settling can take over 150 beats at a slow heart rate with large
  compliances, which the scenario's own 120 s do not hold.)

The heart is run beat by beat with one fmi2DoStep per beat (the kernel's own fixed steps
and event location inside it), then one more beat (one common period of heart and pump) is
recorded on the output grid for the indices (hemofmu.solve.indices.summarize).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

from fmpy.fmi1 import FMICallException

from hemofmu.errors import InputError
from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.run_fmu import FmuStepper, parameter_values
from hemofmu.model import Model
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.indices import summarize
from hemofmu.solve.periodic import phase_rates
from hemofmu.solve.result import Result
from hemofmu.solve.run_loop import LoopOutcome, run_loop

STATUSES = ("ok", "refused", "failed", "no_cycle")
RECORDED_BEATS = 1  # beats (rounded up to common periods) recorded for the indices: at periodic
# steady state (1e-3) more identical beats add nothing but run time (the recording on the 2 ms
# output grid was 58 % of a sample)
WHOLE_BEAT = 1e9  # s: an output interval longer than any beat: one fmi2DoStep per beat
DURATION_FACTOR = 3.0  # a sample may run this many times its scenario's duration


@dataclass
class Outcome:
    """What one sample gave: status, reason (empty when ok) and the indices (NaN unless ok)."""

    status: str
    message: str = ""
    indices: dict[str, float] = field(default_factory=dict)


def first_message(messages: list[str], fallback: str) -> str:
    """The FMU's first error message of a call (or `fallback`), on one line."""
    text = messages[0] if messages else fallback
    return " ".join(text.split())


def last_beats(runner: FmuInstance, model: Model, settled: LoopOutcome) -> Result:
    """Record RECORDED_BEATS beats (whole common periods of heart and pump) from the settled
    state."""
    dae, p = model.dae, model.parameters_after_events()
    period = 1.0 / phase_rates(dae, p)[dae.heart_phase]  # s
    beats = -(-RECORDED_BEATS // settled.common_period) * settled.common_period
    stepper = FmuStepper(runner, dae, Experiment(1.0).output_interval)
    end = runner.time + beats * period + 1e-6
    outcome = run_loop(dae, p, stepper, Experiment(end, until_periodic=False,
                                                   periodic_tolerance=math.inf, min_beats=0))
    return stepper.result(replace(outcome, periodic=True, change=settled.change,
                                  common_period=settled.common_period))


def run_sample(runner: FmuInstance, messages: list[str], base: Model, changes: dict[str, float],
               indices: tuple[str, ...]) -> Outcome:
    """Run one parameter set (full names -> values in the parameters' units) on `runner`."""
    try:
        model = base.with_values(changes)
    except InputError as exc:
        single = exc.key in changes
        return Outcome("refused", f"{exc.key}: {exc.message}" if single else exc.message)
    messages.clear()
    try:
        runner.restart(parameter_values(model))
    except FMICallException as exc:
        return Outcome("refused", first_message(messages, str(exc)))
    experiment = Experiment(DURATION_FACTOR * model.scenario.duration, events=model.events)
    try:
        stepper = FmuStepper(runner, model.dae, WHOLE_BEAT)
        settled = run_loop(model.dae, model.parameters, stepper, experiment)
        if not settled.periodic:
            return Outcome("no_cycle", f"no periodic steady state in {experiment.duration:g} s "
                                       f"(beat-to-beat change {settled.change:.3g})")
        summary = summarize(last_beats(runner, model, settled), model.dae.index_groups)
    except FMICallException as exc:
        return Outcome("failed", first_message(messages, str(exc)))
    return Outcome("ok", "", {name: float(summary.get(name, math.nan)) for name in indices})
