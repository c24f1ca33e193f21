"""Periodic steady state: when heart (and asynchronous pumps) repeat beat after beat.

The state (all but the phases) at each heart-beat start is compared with the one a common
period earlier: one beat for a heart alone or a synchronised pump, K beats when an
asynchronous pump needs K heart beats to come back into phase with the heart.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from fractions import Fraction
from math import gcd

import numpy as np

from hemofmu.model.dae import Dae

MAX_COMMON_BEATS = 40


def whole_beat_starts(phase: np.ndarray) -> np.ndarray:
    """Indices of the samples where a phase (beats) passes a whole number."""
    whole = np.floor(phase + 1e-9)
    return np.flatnonzero(np.diff(whole) > 0) + 1


def phase_rates(dae: Dae, p: np.ndarray) -> dict[str, float]:
    """Rate (beats/s) of every phase state, from the model's own equations."""
    rates = np.asarray(dae.f_phase_rates(p)).ravel()
    return dict(zip(dae.phase_names, rates, strict=True))


def common_period_beats(dae: Dae, p: np.ndarray) -> int | None:
    """Heart beats after which heart and asynchronous pumps are all back in phase.

    1 without an asynchronous pump; None when that takes more than MAX_COMMON_BEATS beats
    (the run is then quasi-periodic and cannot reach an exact periodic steady state).
    """
    rates = {name: Fraction(round(rate * 6000), 6000) for name, rate in phase_rates(dae, p).items()}
    heart = rates.pop(dae.heart_phase)
    beats = 1
    for rate in rates.values():
        ratio = rate / heart  # pump beats per heart beat
        beats = beats * ratio.denominator // gcd(beats, ratio.denominator)
    return beats if beats <= MAX_COMMON_BEATS else None


def moving_states(dae: Dae) -> list[int]:
    """Indices of the states compared beat to beat (not those that only accumulate: phases,
    volume counters)."""
    return [k for k, periodic in enumerate(dae.x_periodic) if periodic]


@dataclass
class PeriodicMonitor:
    """Beat-start states of a run and the periodic-steady-state test on them."""

    period: int | None
    tolerance: float
    min_beats: int
    last_event: float
    states: list[np.ndarray] = field(default_factory=list)
    change: float = float("inf")

    def settled(self, t: float, state: np.ndarray) -> bool:
        """Record the state at a beat start (s); True once the run is periodic."""
        self.states.append(state)
        if self.period is None or len(self.states) <= self.period:
            return False
        self.change = float(np.max(np.abs(self.states[-1] - self.states[-1 - self.period])))
        return (self.change < self.tolerance and t >= self.last_event
                and len(self.states) > self.min_beats + self.period)
