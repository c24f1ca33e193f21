"""The pump controller in the loop of a running FMU: one controller per pump, each fed by
its own beat source.

The master steps the FMU (fmpy FMU2Slave through hemofmu.fmu.instance.FmuInstance) on a
grid of `ControlPlan.step` s, shortened to land just past each pump's systole onset
(predicted from the pump phase and rate). At every step each pump's source observes its
inputs and the scoring signals are recorded; just past an onset the source gives the beat's
reading and the controller sends the next setting through fmi2SetReal. The control path
sees the FMU only through hemofmu.fmu.beat_source.VisibleVariables. Timed parameter steps
(the exercise step) are applied at their times.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hemofmu.fmu.beat_source import (
    MonitorTruth,
    PumpPort,
    SourceFactory,
    VisibleVariables,
)
from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.pump_controller import (
    BeatReading,
    ControllerSettings,
    DriverSetting,
    PumpController,
    Range,
)
from hemofmu.solve.beat_statistics import ML_S_TO_L_MIN

RECORD_INTERVAL = 0.01  # s
PAST_ONSET = 1e-3  # s: the step ends this far past the predicted onset, so the onset is in it
RECORDED = ("Q_out", "Q_in", "V_vad", "P_as", "P_la", "Q_sa")


@dataclass(frozen=True)
class ParameterStep:
    """At `time` (s), multiply each named parameter by its factor or set it to a value."""

    time: float
    factors: dict[str, float] = field(default_factory=dict)
    values: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class PumpPlan:
    """One pump in the loop: its start setting, its controller (its settings, or a factory
    of a controller such as hemofmu.fmu.safe_fallback.FallbackController; None: held at the
    start setting) and the source of its beat readings."""

    port: PumpPort
    start: DriverSetting
    controller: ControllerSettings | Callable[[], PumpController] | None = None
    source: SourceFactory = MonitorTruth


@dataclass(frozen=True)
class ControlPlan:
    """A controlled run: the FMU (parameters `start_values` set first), its pumps, `duration`
    (s), control from `control_from` (s) on, the timed parameter steps, the scoring signals
    recorded and the master step (s)."""

    fmu: Path
    pumps: tuple[PumpPlan, ...]
    duration: float
    control_from: float = 0.0
    steps: tuple[ParameterStep, ...] = ()
    start_values: dict[str, float] = field(default_factory=dict)
    recorded: tuple[str, ...] = RECORDED
    step: float = RECORD_INTERVAL


@dataclass
class BeatRecord:
    """One completed pump beat: its end time (s), the setting it ran with, its reading."""

    time: float
    setting: DriverSetting
    reading: BeatReading

    @property
    def pump_output(self) -> float:
        """Pump output of the beat (L/min)."""
        return self.reading.stroke_volume / self.setting.period * ML_S_TO_L_MIN

    @property
    def full(self) -> bool:
        """Full fill and full empty in this beat."""
        return self.reading.full_fill and self.reading.full_empty


@dataclass
class ControlRun:
    """Beats and controller logs per pump, and the recorded waveforms of one run."""

    beats: dict[str, list[BeatRecord]]
    t: np.ndarray
    signals: dict[str, np.ndarray]
    log: dict[str, list[str]]


def declared_ranges(runner: FmuInstance, port: PumpPort) -> dict[str, Range]:
    """The declared (min, max) of a pump's settings, from the FMU's modelDescription (a
    driver knows its own ranges); BPM is the heart's rate when the pump follows it."""
    declared = {v.name: v for v in runner.description.modelVariables}

    def bounds(name: str) -> Range:
        v = declared[name]
        return (float(v.min) if v.min is not None else -math.inf,
                float(v.max) if v.max is not None else math.inf)

    ranges = {"SYS": bounds(port.sys), "P_min": bounds(port.p_min)}
    ranges["BPM"] = bounds(port.bpm) if port.bpm is not None else (math.nan, math.nan)
    return ranges


class PumpLoop:
    """One pump's control path: its visible variables, source and controller."""

    def __init__(self, runner: FmuInstance, plan: PumpPlan) -> None:
        self.plan, self.port = plan, plan.port
        self.source = plan.source(plan.port)
        settings = tuple(n for n in (plan.port.bpm, plan.port.sys, plan.port.p_min) if n)
        self.view = VisibleVariables(runner, (*plan.port.own_names, *self.source.inputs),
                                     settings)
        self.declared = declared_ranges(runner, plan.port)
        self.controller = (PumpController(plan.controller)
                           if isinstance(plan.controller, ControllerSettings)
                           else plan.controller() if plan.controller is not None else None)
        self.beats: list[BeatRecord] = []
        self.send(plan.start)

    def next_onset(self) -> float:
        """Predicted time (s) of the pump's next systole onset, from its phase and rate."""
        phase, bpm = self.view.get([self.port.phase, self.port.rate])
        return self.view.time + (math.floor(phase + 1e-9) + 1.0 - phase) * 60.0 / bpm

    def setting(self) -> DriverSetting:
        """The setting the pump runs with now (the heart's rate for a synchronised one)."""
        bpm, sys, p_min = self.view.get([self.port.rate, self.port.sys, self.port.p_min])
        return DriverSetting(float(bpm), float(sys), float(p_min))

    def send(self, setting: DriverSetting) -> None:
        """fmi2SetReal of the settings the driver has (never a synchronised pump's rate)."""
        if self.port.bpm is not None:
            self.view.set(self.port.bpm, setting.bpm)
        self.view.set(self.port.sys, setting.sys)
        self.view.set(self.port.p_min, setting.p_min)

    def observe(self) -> None:
        """The source's inputs at the current step."""
        self.source.observe(self.view.time, self.view.get(list(self.source.inputs)))

    def end_beat(self, ran_with: DriverSetting, control: bool) -> None:
        """Just past an onset: the beat's reading, and with `control` the next setting."""
        time = self.view.time
        reading = self.source.reading(time, self.view.get(list(self.source.inputs)))
        self.beats.append(BeatRecord(time, ran_with, reading))
        if control and self.controller is not None:
            declared = dict(self.declared)
            if self.port.bpm is None:
                declared["BPM"] = (ran_with.bpm, ran_with.bpm)
            self.send(self.controller.within(declared).update(time, ran_with, reading))


class Recorder:
    """Steps an FMU on the master grid, lets the sources observe, keeps the scoring
    signals."""

    def __init__(self, runner: FmuInstance, plan: ControlPlan, loops: list[PumpLoop]) -> None:
        self.runner, self.names, self.interval, self.loops = (runner, list(plan.recorded),
                                                              plan.step, loops)
        self.times: list[float] = [runner.time]
        self.rows: list[np.ndarray] = [runner.get(self.names)]

    def step_to(self, t_end: float) -> None:
        """Master steps up to t_end (s), landing exactly on it."""
        while t_end - self.runner.time > 1e-9:
            self.runner.step_to(min(t_end, self.runner.time + self.interval))
            for loop in self.loops:
                loop.observe()
            self.times.append(self.runner.time)
            self.rows.append(self.runner.get(self.names))

    def signals(self) -> dict[str, np.ndarray]:
        """Recorded signals by name."""
        data = np.array(self.rows)
        return {name: data[:, k] for k, name in enumerate(self.names)}


def apply_step(runner: FmuInstance, step: ParameterStep) -> None:
    """Apply a timed parameter step."""
    for name, factor in step.factors.items():
        runner.set(name, float(runner.get([name])[0]) * factor)
    for name, value in step.values.items():
        runner.set(name, value)


def run_pump_control(plan: ControlPlan) -> ControlRun:
    """Run the plan: every pump from its start setting, controlled from `control_from` s."""
    runner = FmuInstance(plan.fmu, start_values=plan.start_values)
    try:
        loops = [PumpLoop(runner, pump) for pump in plan.pumps]
        recorder = Recorder(runner, plan, loops)
        pending = sorted(plan.steps, key=lambda s: s.time)
        while plan.duration - runner.time > 1e-9:
            onsets = [loop.next_onset() + PAST_ONSET for loop in loops]
            t_next = min([*onsets, plan.duration])
            if pending and pending[0].time < t_next:
                recorder.step_to(pending[0].time)
                apply_step(runner, pending.pop(0))
                continue
            settings = [loop.setting() for loop in loops]
            recorder.step_to(t_next)
            for loop, onset, setting in zip(loops, onsets, settings, strict=True):
                if onset <= runner.time + 1e-9:
                    loop.end_beat(setting, runner.time >= plan.control_from)
        return ControlRun({loop.port.pump: loop.beats for loop in loops},
                          np.array(recorder.times), recorder.signals(),
                          {loop.port.pump: loop.controller.log if loop.controller else []
                           for loop in loops})
    finally:
        runner.close()
