"""The run loop both solvers share (solve/run_loop.run_loop), driven by a scripted
stepper: stretches end at each beat end, scenario event and the duration; events change
the parameters the beat ends follow; the periodic steady state stops the run at the first
beat that meets the tolerance; a unit without a heart advances in fixed stretches."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from hemofmu.model import Model, load_model
from hemofmu.model.dae import Dae
from hemofmu.model.parameters import Entry
from hemofmu.model.scenarios import UNITS, Event
from hemofmu.solve import run_loop as run_loop_module
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.periodic import moving_states, phase_rates

OPEN_LOOP_STRETCH = run_loop_module.OPEN_LOOP_STRETCH


class ScriptedStepper:
    """Phases advance at the model's rates; every periodic state is 2^(-t / half_life)."""

    def __init__(self, dae: Dae, parameters: np.ndarray, half_life: float) -> None:
        self.dae, self.p, self.half_life = dae, parameters.copy(), half_life
        self.t = 0.0
        self.x = np.zeros(len(dae.x_names))
        self.stops: list[float] = []
        self.changes: list[tuple[float, str, float]] = []
        self.x[moving_states(dae)] = 1.0

    def states(self) -> np.ndarray:
        return self.x.copy()

    def advance(self, t_stop: float) -> None:
        for name, rate in phase_rates(self.dae, self.p).items():
            self.x[self.dae.index("x", name)] += rate * (t_stop - self.t)
        self.x[moving_states(self.dae)] = 2.0 ** (-t_stop / self.half_life)
        self.t = t_stop
        self.stops.append(t_stop)

    def set_parameter(self, name: str, value: float) -> None:
        self.p[self.dae.index("p", name)] = value
        self.changes.append((self.t, name, value))


def loop(model: Model, stepper: ScriptedStepper, experiment: Experiment,
         progress: Callable[[float], None] | None = None) -> run_loop_module.LoopOutcome:
    """run_loop of `model` on `stepper` for `experiment`."""
    return run_loop_module.run_loop(model.dae, model.parameters, stepper, experiment, progress)


@pytest.fixture(scope="module")
def normal() -> Model:
    return load_model("normal")


def event(time: float, name: str, value: float) -> Event:
    return Event(time, name, Entry(value, "1/min", "test", "test"))


def test_stretches_end_at_beat_ends_and_the_duration(normal: Model) -> None:
    stepper = ScriptedStepper(normal.dae, normal.parameters, half_life=math.inf)
    outcome = loop(normal, stepper, Experiment(2.0, until_periodic=False))
    assert stepper.stops == pytest.approx([0.8, 1.6, 2.0])  # 75 /min: 0.8 s beats
    assert outcome.beats == pytest.approx([0.0, 0.8, 1.6])
    assert outcome.common_period == 1 and outcome.applied == []


def test_an_event_ends_a_stretch_and_sets_the_beat_length(normal: Model) -> None:
    stepper = ScriptedStepper(normal.dae, normal.parameters, half_life=math.inf)
    beats: list[float] = []
    outcome = loop(normal, stepper, Experiment(2.5, until_periodic=False,
                                               events=(event(1.0, "HR", 60.0),)), beats.append)
    full = normal.dae.aliases["HR"]
    assert stepper.changes == [(pytest.approx(1.0), full, 60.0)]
    assert outcome.applied == [(pytest.approx(1.0), "HR", 60.0)]
    # phase 1.25 beats at 1.0 s, then one beat per second
    assert stepper.stops == pytest.approx([0.8, 1.0, 1.75, 2.5])
    assert outcome.beats == pytest.approx([0.0, 0.8, 1.75])
    assert beats == pytest.approx([0.8, 1.75])  # progress is told each beat end


def test_the_run_stops_at_the_first_periodic_beat(normal: Model) -> None:
    stepper = ScriptedStepper(normal.dae, normal.parameters, half_life=0.8)
    outcome = loop(normal, stepper, Experiment(60.0))
    # the beat-to-beat change at beat k is 2^-k: first below 1e-3 at beat 10
    assert outcome.periodic
    assert len(outcome.beats) == 11 and stepper.t == pytest.approx(8.0)
    assert outcome.change == pytest.approx(2.0**-10)


def test_a_run_to_a_duration_goes_on_past_the_periodic_beat(normal: Model) -> None:
    stepper = ScriptedStepper(normal.dae, normal.parameters, half_life=0.8)
    outcome = loop(normal, stepper, Experiment(12.0, until_periodic=False))
    assert outcome.periodic and stepper.t == pytest.approx(12.0)
    assert len(outcome.beats) == 16


def test_a_unit_without_a_heart_advances_in_fixed_stretches() -> None:
    pump = load_model("polvad", folder=UNITS)
    assert pump.dae.heart_phase is None
    stepper = ScriptedStepper(pump.dae, pump.parameters, half_life=math.inf)
    outcome = loop(pump, stepper, Experiment(2.5, until_periodic=False))
    assert stepper.stops == pytest.approx([OPEN_LOOP_STRETCH, 2 * OPEN_LOOP_STRETCH, 2.5])
    assert outcome.beats == [0.0] and outcome.common_period == 1
