"""The beat estimator as the pump controller's beat source: the driver's own signals through
its sensors, never the monitor.

`EstimatedBeats` is a hemofmu.fmu.beat_source.BeatSource: it declares only the FMU outputs its
sensors sense (`P_pn`, `Q_pn`, from the sensor set's channels) and the driver's phase and
systole setting (the firmware knows them: no sensor), so the control path's VisibleVariables
hold nothing of the blood side. At every master step it samples on its own clock at the
sensor set's rate (1 kHz): a sample instant that falls inside the last master step takes the
physical values interpolated linearly between the step's ends (the FMU's outputs are
continuous), goes through a SensorStream (lag, noise, offset, quantisation, faults) and into
the BeatEstimator with the systole command the driver had then. The master step should be at
most one sample interval (ControlPlan.step = 1e-3 s), so that the interpolation spans one
sample.

The estimator's stroke volume and end-stop volumes need the device constants from the
start-up manoeuvre (hemofmu.vad.startup) run first: `startup_constants` runs it on a fresh
instance of the same FMU, the driver stepping through STARTUP_SETTINGS (P_max included, a
setting the per-beat controller never touches) with this source in the loop, and calibrates on
its beats. The constants are then stored and given to the source of the controlled run, as a
driver runs its start-up test when the pump is connected.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from hemofmu.errors import InputError
from hemofmu.fmu.beat_source import PumpPort, SourceFactory
from hemofmu.fmu.pump_control_loop import ControlPlan, ParameterStep, PumpPlan, run_pump_control
from hemofmu.fmu.pump_controller import BeatReading, DriverSetting
from hemofmu.vad.beat_estimator import BeatEstimate, BeatEstimator, DeviceConstants
from hemofmu.vad.sensor_faults import SensorFault
from hemofmu.vad.sensor_set import SensorSet
from hemofmu.vad.sensor_stream import PLANT_CONSTANTS, SensorStream
from hemofmu.vad.startup import STARTUP_SETTINGS, calibrate

SAMPLE_STEP = 1e-3  # s: the master step the source expects (one sample at 1 kHz)
STARTUP_BEATS = 3  # beats per start-up setting
NO_READING = BeatReading(False, False, math.nan, math.nan, math.nan)


class EstimatedBeats:
    """A BeatSource from the driver's sensed pressure and air flow (module docstring)."""

    def __init__(self, port: PumpPort, sensors: SensorSet, constants: DeviceConstants | None,
                 seed: int = 1, noise_scale: float = 1.0,
                 faults: tuple[SensorFault, ...] = ()) -> None:
        self.signals = tuple(c.signal for c in sensors.channels
                             if c.signal not in PLANT_CONSTANTS)
        self.inputs = (*self.signals, port.phase, port.sys)
        self.stream = SensorStream(sensors, seed, faults, noise_scale)
        self.estimator = BeatEstimator(sensors, constants)
        self.interval = self.stream.interval
        self.estimates: list[BeatEstimate] = []
        self._previous: tuple[float, np.ndarray] | None = None
        self._next_sample = math.nan
        # called with (time s, systole, sensed sample) at every sample: a fault detector's tap
        self.listeners: list[Callable[[float, bool, dict[str, float]], None]] = []

    def observe(self, time: float, values: np.ndarray) -> None:
        """Sample at every instant of the sensor clock up to `time` (s) since the last step."""
        values = np.asarray(values, dtype=float)
        if self._previous is None:
            self._previous, self._next_sample = (time, values), time
        t0, v0 = self._previous
        if time - t0 > self.interval * (1.0 + 1e-6):
            raise InputError("estimated beats", "master step", f"{time - t0:.6g} s between "
                             f"steps at t = {time:.6f} s; the sensors sample every "
                             f"{self.interval:.6g} s (ControlPlan.step = {self.interval:g})")
        while self._next_sample <= time + 1e-9:
            t = self._next_sample
            w = 0.0 if time <= t0 else (t - t0) / (time - t0)
            self._sample(t, v0 + w * (values - v0), sys=float(values[-1]))
            self._next_sample = t + self.interval
        self._previous = (time, values)

    def _sample(self, time: float, values: np.ndarray, sys: float) -> None:
        n = len(self.signals)
        sensed = self.stream.sample(time, dict(zip(self.signals, values[:n], strict=True)))
        systole = bool(values[n] % 1.0 < sys)
        for listen in self.listeners:
            listen(time, systole, sensed)
        estimate = self.estimator.update(time, systole, sensed)
        if estimate is not None:
            self.estimates.append(estimate)

    def reading(self, time: float, values: np.ndarray) -> BeatReading:
        """The estimate of the beat that ended at the last systole onset (not full, NaN times
        and stroke before the estimator has closed a beat)."""
        return self.estimates[-1].reading if self.estimates else NO_READING


def estimated_source(sensors: SensorSet, constants: DeviceConstants, seed: int = 1,
                     noise_scale: float = 1.0, faults: tuple[SensorFault, ...] = ()
                     ) -> SourceFactory:
    """A source factory for a PumpPlan: the estimator with stored device constants."""
    return lambda port: EstimatedBeats(port, sensors, constants, seed, noise_scale, faults)


def startup_constants(fmu: Path, start_values: dict[str, float], port: PumpPort,
                      sensors: SensorSet, p_max: str, seed: int = 1) -> DeviceConstants:
    """The device constants (ml) from the start-up manoeuvre on a fresh instance of `fmu`:
    STARTUP_BEATS beats at each STARTUP_SETTINGS (BPM, SYS, P_max, P_min; `p_max` the FMI
    name of the driver's P_max), seen through the driver's sensors only."""
    if port.bpm is None:
        raise InputError("start-up manoeuvre", port.pump, "needs a pump with its own rate")
    sources: list[EstimatedBeats] = []

    def factory(p: PumpPort) -> EstimatedBeats:
        sources.append(EstimatedBeats(p, sensors, None, seed))
        return sources[-1]

    beat_time = STARTUP_BEATS * 60.0 / STARTUP_SETTINGS[0][0]
    if any(s[0] != STARTUP_SETTINGS[0][0] for s in STARTUP_SETTINGS):
        raise InputError("start-up manoeuvre", "STARTUP_SETTINGS", "one rate for all levels")
    bpm, sys, p_high, p_low = STARTUP_SETTINGS[0]
    steps = tuple(ParameterStep(k * beat_time, values={port.sys: s, p_max: high,
                                                       port.p_min: low})
                  for k, (_, s, high, low) in enumerate(STARTUP_SETTINGS) if k)
    run_pump_control(ControlPlan(
        fmu, (PumpPlan(port, DriverSetting(bpm, sys, p_low), None, factory),),
        len(STARTUP_SETTINGS) * beat_time + 1e-3, steps=steps,
        start_values={**start_values, p_max: p_high}, step=SAMPLE_STEP))
    return calibrate(sources[0].estimates)

