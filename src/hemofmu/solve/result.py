"""Simulation results: named signals on a time grid, beat boundaries, steady-state report."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hemofmu.solve.run_loop import LoopOutcome


@dataclass
class Result:
    """Named signals (outputs y and states x) at times t, plus run facts."""

    t: np.ndarray
    signals: dict[str, np.ndarray]
    units: dict[str, str]
    beat_starts: list[float]
    periodic_steady_state: bool
    periodic_change: float
    events_located: int = 0
    parameter_events: list[tuple[float, str, float]] = field(default_factory=list)
    common_period_beats: int = 1  # beats after which heart and asynchronous pumps repeat

    @classmethod
    def from_rows(cls, times: Sequence[float], rows: Sequence[Sequence[float]] | np.ndarray,
                  names: Sequence[str], units: dict[str, str], outcome: LoopOutcome,
                  events_located: int = 0) -> Result:
        """A Result from rows recorded at `times` (s), one value per name in each row: units
        looked up by name ("" if none), beats and steady-state facts from the run's outcome."""
        data = np.asarray(rows, dtype=float).reshape(len(times), len(names))
        signals = {name: data[:, k] for k, name in enumerate(names)}
        return cls(np.asarray(times, dtype=float), signals,
                   {name: units.get(name, "") for name in signals}, list(outcome.beats),
                   outcome.periodic, outcome.change, events_located, list(outcome.applied),
                   outcome.common_period)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no signal {name!r}; known: {', '.join(self.signals)}") from None

    def last_beats(self, count: int) -> tuple[float, float]:
        """Start and end time (s) of the last `count` complete beats."""
        starts = self.beat_starts
        count = max(1, min(count, len(starts) - 1))
        return starts[-count - 1], starts[-1]

    def window(self, start: float, end: float) -> np.ndarray:
        """Boolean mask of samples with start <= t <= end."""
        return (self.t >= start - 1e-12) & (self.t <= end + 1e-12)

    def write_csv(self, path: Path, columns: list[str]) -> None:
        """Write `t` and the named columns to a CSV file."""
        with path.open("w", newline="") as handle:
            writer = csv.writer(handle)
            writer.writerow(["t", *columns])
            data = np.column_stack([self.t, *[self[c] for c in columns]])
            writer.writerows(np.round(data, 9).tolist())
