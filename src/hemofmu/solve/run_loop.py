"""The run loop both solvers share (not an FMI master): stretches up to each beat end and
scenario event, parameter events applied, beats counted, periodic steady state tested.

A solver plugs in as a `Stepper` (the reference solver in hemofmu.solve.reference, the FMU in
hemofmu.fmu.run_fmu); the loop itself knows only the Dae.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from hemofmu.model.dae import Dae
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.periodic import (
    MAX_COMMON_BEATS,
    PeriodicMonitor,
    common_period_beats,
    moving_states,
    phase_rates,
)

__all__ = ["LoopOutcome", "Stepper", "next_beat_end", "run_loop"]
OPEN_LOOP_STRETCH = 1.0  # s: longest stretch between checks (the stretch of a unit without a heart)


class Stepper(Protocol):
    """What the loop needs of a solver."""

    @property
    def t(self) -> float:
        """Current time (s)."""

    def states(self) -> np.ndarray:
        """Current state vector x (Dae order)."""

    def advance(self, t_stop: float) -> None:
        """Integrate (and record) up to t_stop (s)."""

    def set_parameter(self, name: str, value: float) -> None:
        """Change one parameter (full name) at the current time."""


@dataclass
class LoopOutcome:
    """Beat starts (s), steady-state facts and the parameter events applied."""

    beats: list[float]
    periodic: bool
    change: float
    common_period: int
    applied: list[tuple[float, str, float]] = field(default_factory=list)


def next_beat_end(dae: Dae, t: float, x: np.ndarray, p: np.ndarray) -> float:
    """Time (s) at which the cardiac phase reaches its next whole beat (inf without a heart)."""
    heart = dae.heart_phase
    if heart is None:
        return math.inf
    phase = x[dae.index("x", heart)]
    return t + (np.floor(phase + 1e-9) + 1.0 - phase) / phase_rates(dae, p)[heart]


def run_loop(dae: Dae, parameters: np.ndarray, stepper: Stepper, experiment: Experiment,
             progress: Callable[[float], None] | None = None) -> LoopOutcome:
    """Drive `stepper` to `experiment.duration` s (or to periodic steady state if
    `experiment.until_periodic`), applying `experiment.events`; `progress(t)` after each beat.
    """
    p = parameters.copy()
    duration = experiment.duration
    has_heart = dae.heart_phase is not None
    moving = moving_states(dae)
    pending = sorted(experiment.events, key=lambda e: e.time)
    monitor = PeriodicMonitor(common_period_beats(dae, p) if has_heart else None,
                              experiment.periodic_tolerance, experiment.min_beats,
                              pending[-1].time if pending else 0.0, [stepper.states()[moving]])
    outcome = LoopOutcome([stepper.t], False, math.inf, 1)
    while duration - stepper.t > 1e-9:
        beat_end = next_beat_end(dae, stepper.t, stepper.states(), p)
        next_event = pending[0].time if pending else math.inf
        stepper.advance(min(beat_end, next_event, duration, stepper.t + OPEN_LOOP_STRETCH))
        while pending and pending[0].time <= stepper.t + 1e-9:
            event = pending.pop(0)
            name = dae.parameter_name(event.name, event.entry.origin)
            p[dae.index("p", name)] = event.entry.value
            stepper.set_parameter(name, event.entry.value)
            outcome.applied.append((stepper.t, event.name, event.entry.value))
        if abs(stepper.t - beat_end) < 1e-9:
            if progress is not None:
                progress(stepper.t)
            outcome.beats.append(stepper.t)
            monitor.period = common_period_beats(dae, p)
            if monitor.settled(stepper.t, stepper.states()[moving]):
                outcome.periodic = True
                if experiment.until_periodic:
                    break
    outcome.change = monitor.change
    outcome.common_period = (monitor.period or MAX_COMMON_BEATS) if has_heart else 1
    return outcome
