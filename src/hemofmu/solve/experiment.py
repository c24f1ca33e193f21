"""What a run asks of a solver: duration, periodic-steady-state test, output grid,
tolerances and timed events (shared by the reference solver and the FMU runs)."""

from __future__ import annotations

from dataclasses import dataclass, field

from hemofmu.model.scenarios import Event


@dataclass(frozen=True)
class Experiment:
    """How to run: maximum duration (s), stop at periodic steady state, grid and tolerances."""

    duration: float
    until_periodic: bool = True
    periodic_tolerance: float = 1e-3
    min_beats: int = 3
    output_interval: float = 2e-3
    rtol: float = 1e-9
    atol: float = 1e-9
    event_time_tolerance: float = 1e-10
    events: tuple[Event, ...] = field(default_factory=tuple)
