"""The pump controller in the loop of a running LVAD FMU, and the sweep of fixed settings
it is judged against.

The master steps the FMU (fmpy FMU2Slave through hemofmu.fmu.run_fmu.FmuInstance) to just
past each pump systole onset, predicted from the pump phase, reads the latched per-beat
outputs there, and sends the controller's next setting through fmi2SetReal; in between it
records the waveforms on a 10 ms grid. Timed parameter steps (the exercise step) are
applied at their times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.pump_controller import BeatReading, DriverSetting, PumpController
from hemofmu.solve.beat_statistics import ML_S_TO_L_MIN

RECORD_INTERVAL = 0.01  # s
PAST_ONSET = 1e-3  # s: the step ends this far past the predicted onset, so the onset is in it
SETTING_NAMES = ("BPM", "SYS", "P_min")
BEAT_OUTPUTS = ("full_fill_beat_vad", "full_empty_beat_vad", "eject_time_beat_vad",
                "fill_time_beat_vad", "stroke_volume_beat_vad")
RECORDED = ("Q_out", "Q_in", "V_vad", "P_as", "P_la", "Q_sa")


@dataclass(frozen=True)
class ParameterStep:
    """At `time` (s), multiply each named parameter by its factor or set it to a value."""

    time: float
    factors: dict[str, float] = field(default_factory=dict)
    values: dict[str, float] = field(default_factory=dict)


@dataclass
class BeatRecord:
    """One completed pump beat: its end time (s), the setting it ran with, what was latched."""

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
    """Beats, recorded waveforms and the controller's log of one run."""

    beats: list[BeatRecord]
    t: np.ndarray
    signals: dict[str, np.ndarray]
    log: list[str]


def driver_ranges(runner: FmuInstance) -> dict[str, tuple[float, float]]:
    """The declared (min, max) of the driver settings, from the FMU's modelDescription."""
    declared = {v.name: v for v in runner.description.modelVariables}
    return {name: (float(declared[name].min if declared[name].min is not None else -math.inf),
                   float(declared[name].max if declared[name].max is not None else math.inf))
            for name in SETTING_NAMES}


def current_setting(runner: FmuInstance) -> DriverSetting:
    """The driver setting now in the FMU."""
    return DriverSetting(*runner.get(list(SETTING_NAMES)))


def send(runner: FmuInstance, setting: DriverSetting) -> None:
    """fmi2SetReal of the three settings."""
    for name, value in zip(SETTING_NAMES, (setting.bpm, setting.sys, setting.p_min),
                           strict=True):
        runner.set(name, value)


def reading(runner: FmuInstance) -> BeatReading:
    """The latched outputs of the last completed pump beat."""
    fill, empty, eject_time, fill_time, stroke = runner.get(list(BEAT_OUTPUTS))
    return BeatReading(fill > 0.5, empty > 0.5, eject_time, fill_time, stroke)


class Recorder:
    """Steps an FMU on the record grid and keeps the RECORDED signals."""

    def __init__(self, runner: FmuInstance) -> None:
        self.runner = runner
        self.times: list[float] = [runner.time]
        self.rows: list[np.ndarray] = [runner.get(list(RECORDED))]

    def step_to(self, t_end: float) -> None:
        """Record on the grid up to t_end (s), landing exactly on it."""
        while t_end - self.runner.time > 1e-9:
            self.runner.step_to(min(t_end, self.runner.time + RECORD_INTERVAL))
            self.times.append(self.runner.time)
            self.rows.append(self.runner.get(list(RECORDED)))

    def signals(self) -> dict[str, np.ndarray]:
        """Recorded signals by name."""
        data = np.array(self.rows)
        return {name: data[:, k] for k, name in enumerate(RECORDED)}


def next_onset(runner: FmuInstance) -> float:
    """Predicted time (s) of the next pump systole onset, from the pump phase and rate."""
    phase, bpm = runner.get(["phi_vad", "BPM"])
    return runner.time + (math.floor(phase + 1e-9) + 1.0 - phase) * 60.0 / bpm


def apply_step(runner: FmuInstance, step: ParameterStep) -> None:
    """Apply a timed parameter step."""
    for name, factor in step.factors.items():
        runner.set(name, float(runner.get([name])[0]) * factor)
    for name, value in step.values.items():
        runner.set(name, value)


def run_pump_control(fmu: Path, start: DriverSetting, controller: PumpController | None,
                     duration: float, control_from: float = 0.0,
                     steps: tuple[ParameterStep, ...] = (),
                     start_values: dict[str, float] | None = None) -> ControlRun:
    """Run the LVAD FMU (parameters `start_values` set first) from `start` for `duration` s,
    controlled from `control_from` s on (never with controller None), with the timed
    parameter steps."""
    runner = FmuInstance(fmu, start_values=start_values)
    try:
        send(runner, start)
        if controller is not None:
            controller = controller.within(driver_ranges(runner))
        recorder, beats = Recorder(runner), []
        pending = sorted(steps, key=lambda s: s.time)
        while duration - runner.time > 1e-9:
            onset = next_onset(runner) + PAST_ONSET
            if pending and pending[0].time < onset:
                recorder.step_to(pending[0].time)
                apply_step(runner, pending.pop(0))
                continue
            setting = current_setting(runner)
            recorder.step_to(min(onset, duration))
            if runner.time < onset - 1e-9:
                break
            beats.append(BeatRecord(runner.time, setting, reading(runner)))
            if controller is not None and runner.time >= control_from:
                send(runner, controller.update(runner.time, setting, beats[-1].reading))
        return ControlRun(beats, np.array(recorder.times), recorder.signals(),
                          controller.log if controller is not None else [])
    finally:
        runner.close()


@dataclass(frozen=True)
class SweepPoint:
    """A fixed setting, the mean pump output (L/min) of its last beats, and whether every one
    of them filled and emptied fully."""

    setting: DriverSetting
    pump_output: float
    full_every_beat: bool


def beats_until(runner: FmuInstance, t_end: float) -> list[BeatRecord]:
    """Step to just past every pump onset up to t_end (s); the beats completed."""
    beats = []
    while True:
        onset = next_onset(runner) + PAST_ONSET
        if onset > t_end:
            return beats
        setting = current_setting(runner)
        runner.step_to(onset)
        beats.append(BeatRecord(runner.time, setting, reading(runner)))


class FixedSettingTrials:
    """Fixed settings tried one after another from one warm state of an FMU: the FMU (with
    `start_values` set) run for `warm_time` s at `warmup` (the parameter steps applied at its
    start), saved, restored for
    every trial; a trial runs `settle` s and is judged on its last `judged` pump beats."""

    def __init__(self, fmu: Path, warmup: DriverSetting, steps: tuple[ParameterStep, ...] = (),
                 start_values: dict[str, float] | None = None, warm_time: float = 40.0,
                 settle: float = 25.0, judged: int = 10) -> None:
        self.runner = FmuInstance(fmu, start_values=start_values)
        for step in steps:
            apply_step(self.runner, step)
        send(self.runner, warmup)
        self.runner.step_to(warm_time)
        self.warm = self.runner.slave.getFMUstate()
        self.warm_time, self.settle, self.judged = warm_time, settle, judged

    def trial(self, setting: DriverSetting) -> SweepPoint:
        """Run one fixed setting from the warm state."""
        self.runner.slave.setFMUstate(self.warm)
        self.runner.time = self.warm_time
        send(self.runner, setting)
        last = beats_until(self.runner, self.warm_time + self.settle)[-self.judged:]
        return SweepPoint(setting, float(np.mean([b.pump_output for b in last])),
                          all(b.full for b in last))

    def close(self) -> None:
        """Free the saved state and the FMU."""
        self.runner.slave.freeFMUstate(self.warm)
        self.runner.close()
