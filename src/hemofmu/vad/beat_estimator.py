"""Per pump beat, from the driver's sensed samples alone: full fill, full empty, the times to
them, the stroke volume, the pump output and a plausibility flag per sensor.

It runs on a stream, one sample at a time (the form a driver's firmware takes), with the
driver's own systole command (the firmware knows it: no sensor). A beat runs from one
systole onset to the next, as the pump monitor's (hemofmu.components.pump_monitor):

- full empty / full fill: an end stop found by the collapse of the air flow in the systole /
  the diastole (hemofmu.vad.air_balance), counted only if the flow stays quiet to the
  phase's end (a pause is not a stop; a collapse still in its hold at the switch counts
  after `end_hold`); once anchored, only where V_gas is within ANCHOR_TOLERANCE of the
  stop's value (a far one still updates the drift rate; a fill and an empty one, or REACQUIRE
  of one kind in a row, that agree within AGREE on the balance's error re-anchor it: then
  the balance is the one that is off); V_gas more than LOST beyond a stop's value cannot be
  and re-anchors there. Or V_gas = N / P_abs within VOLUME_TOLERANCE of the stop's value
  (V_f + S in the beat, V_f in its diastole): a stop reached while the driver's pressure
  still moves (ejection carried on by the blood's inertia past the systole) hides in the
  compression flow; the times are from the phase's onset to the stop's first quiet sample,
  or, for a stop the volume rule alone found, to the sample V_gas entered its band (the
  fill's from the diastole on; so an empty stop just past the switch is not timed at the
  systole's length), else the whole phase;
- stroke volume (ml): the rise of V_gas over the beat (its highest value less the lowest
  before it), a value within VOLUME_TOLERANCE of a stop taken as the stop's (V_f, V_f + S);
  N anchored at the last end stop by the device constants (hemofmu.vad.startup); NaN until a
  stop has anchored it or without constants. A stop reached by the volume rule counts for the
  beat it is reached in (the monitor's rule: the valve closing at the stop in the beat);
- pump output (L/min): stroke volume / beat length;
- plausibility: hemofmu.vad.plausibility, per sensor; a beat with an implausible pressure or
  flow has no stroke volume estimate (NaN) and a sample with a non-finite value is left out
  of the balance. The flow's offset at a stop is the air that does not stay in the stop's
  V_gas to the phase's end (the compression flow of a pressure still rising is none); the
  check latches when both stops of a beat show the same offset or after OFFSET_LATCH beats
  in a row (a drift does not go away, and once past the stop threshold it hides the
  collapses that show it) until `rezero()`.

The readings are hemofmu.fmu.pump_controller.BeatReading, so the per-beat controller can take
them in place of the monitor's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from hemofmu.errors import InputError
from hemofmu.fmu.pump_controller import BeatReading
from hemofmu.vad.air_balance import (
    AirBalance,
    Stop,
    StopDetector,
    StopSettings,
    offset_flow,
)
from hemofmu.vad.plausibility import PlausibilityLimits, plausible
from hemofmu.vad.sensor_set import SensorSet

PRESSURE, FLOW, AMBIENT = "P_drv", "Q_drv", "P_amb"  # the sensed channels it reads
VOLUME_TOLERANCE = 1.0  # ml: V_gas this close to a stop's value counts as the stop
DWELL = 5  # samples V_gas stays in the fill stop's band to count as arriving there
ANCHOR_TOLERANCE = 10.0  # ml: a flow collapse farther from the stop's V_gas is not the stop
AGREE = 2.0  # ml: far collapses this close in the error they imply agree
REACQUIRE = 3  # far collapses of one kind in a row that agree re-anchor the balance
LINE_RESISTANCE = 0.0027  # mmHg*s/ml: the driveline's, the shipped 2 m x 8 mm line's
# Poiseuille value (models/parameters/POLVAD_pneumatic.toml); the air space's pressure is the
# driver's less its drop along the line (the gas in the air space is N / that pressure)
LOST = 3.0  # ml: V_gas this far beyond a stop's value re-anchors the balance there
OFFSET_LATCH = 2  # beats in a row with a flow collapse off zero latch the flow's offset fault


def arrives(at_stop: np.ndarray, dwell: int = DWELL) -> bool:
    """True if the samples reach a stop in the beat (not only stay where the beat began) and
    stay there `dwell` samples or to the beat's end (a dip of the noise is no stop)."""
    edges = np.diff(np.r_[0, at_stop.astype(np.int8), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return bool(np.any((starts > 0) & ((ends - starts >= dwell) | (ends == len(at_stop)))))


def crossing(at_stop: np.ndarray, start: int = 0) -> int | None:
    """Index of the first sample from `start` on that enters the stop's band `at_stop`
    (the volume rule's time of the stop), None if none does."""
    entries = np.flatnonzero(at_stop[start + 1:] & ~at_stop[start:-1])
    return start + 1 + int(entries[0]) if len(entries) else None


@dataclass(frozen=True)
class DeviceConstants:
    """V_gas at the fill stop (driveline and housing air, ml) and the full stroke (ml)."""

    fill_volume: float
    stroke: float

    def volume(self, phase: str) -> float:
        """V_gas (ml) at the stop of a phase ("fill" or "empty")."""
        return self.fill_volume + (self.stroke if phase == "empty" else 0.0)


@dataclass(frozen=True)
class BeatEstimate:
    """One pump beat's estimate: onset (s), length (s), the reading, output (L/min), the
    plausibility per sensor, and the stops found (for the start-up calibration)."""

    start: float
    period: float
    reading: BeatReading
    pump_output: float
    plausible: dict[str, bool]
    empty_stop: Stop | None
    fill_stop: Stop | None


@dataclass
class _Beat:
    """What the open beat has collected."""

    start: float
    diastole: float = math.nan
    samples: dict[str, list[float]] = field(default_factory=dict)
    pressures: list[float] = field(default_factory=list)
    raws: list[float] = field(default_factory=list)
    delivered: list[float] = field(default_factory=list)  # mmHg*ml, without the drift's
    times: list[float] = field(default_factory=list)  # s, of the balance's samples
    stops: dict[str, Stop] = field(default_factory=dict)
    collapses: list[tuple[str, Stop]] = field(default_factory=list)  # every one, by phase


class BeatEstimator:
    """The per-beat estimator over a sensor set (module docstring)."""

    def __init__(self, sensors: SensorSet, constants: DeviceConstants | None = None,
                 stops: StopSettings | None = None,
                 limits: PlausibilityLimits | None = None,
                 line_resistance: float = LINE_RESISTANCE) -> None:
        missing = {PRESSURE, FLOW, AMBIENT} - set(sensors.names)
        if missing:
            raise InputError(sensors.source, "channels", f"the estimator needs sensors "
                             f"{sorted(missing)}")
        self.sensors, self.constants = sensors, constants
        self.line_resistance = line_resistance
        self.limits = limits or PlausibilityLimits()
        self.interval = 1.0 / sensors.sample_rate
        self.balance = AirBalance(self.interval)
        self.detector = StopDetector(stops or StopSettings(), self.interval)
        self.in_systole = False
        self.beat: _Beat | None = None
        self.pending: tuple[str, Stop] | None = None  # a collapse quiet so far, by phase
        self.refused: dict[str, list[float]] = {}  # phase -> balance errors (ml) of far
        # collapses in a row that agree
        self.flow_offset = False  # latched: flow collapses off zero in OFFSET_LATCH beats
        self.off_zero_beats = 0  # beats in a row with a flow collapse off zero

    def update(self, time: float, systole: bool, sample: Mapping[str, float]
               ) -> BeatEstimate | None:
        """Feed one sensed sample at `time` (s) with the driver's systole command; returns the
        estimate of the beat that ends at a systole onset, else None."""
        finished = None
        if systole and not self.in_systole:
            self._end_phase()
            finished = self._close(time) if self.beat is not None else None
            self.beat = _Beat(time, samples={name: [] for name in self.sensors.names})
            self.detector.reset()
        elif not systole and self.in_systole and self.beat is not None:
            self._end_phase()
            self.beat.diastole = time
            self.detector.reset()
        self.in_systole = systole
        values = {name: float(sample[name]) for name in self.sensors.names}
        if all(math.isfinite(values[n]) for n in (PRESSURE, FLOW, AMBIENT)):
            self._balance(time, values)
        if self.beat is not None:
            for name, value in values.items():
                self.beat.samples[name].append(value)
        return finished

    def _balance(self, time: float, values: dict[str, float]) -> None:
        driver = values[AMBIENT] + values[PRESSURE]
        raw = self.balance.update(driver, values[FLOW])
        pressure = driver - self.line_resistance * values[FLOW]  # in the air space
        if self.pending is not None and abs(values[FLOW]) >= self.detector.settings.stop_flow:
            self.pending = None  # the flow came back: a pause, not a stop
            self.detector.resume()
        stop = self.detector.update(time, values[FLOW], pressure, raw)
        if self.beat is None:
            return
        self.beat.pressures.append(pressure)
        self.beat.raws.append(raw)
        self.beat.delivered.append(self.balance.delivered)
        self.beat.times.append(time)
        if stop is not None:
            self.pending = ("empty" if self.in_systole else "fill", stop)

    def _end_phase(self) -> None:
        """The phase ends: a collapse still in its hold may be the stop; confirm it."""
        if self.pending is None and self.beat is not None:
            stop = self.detector.finish()
            if stop is not None:
                self.pending = ("empty" if self.in_systole else "fill", stop)
        self._confirm()

    def _confirm(self) -> None:
        """At a phase's end: a collapse whose flow stayed quiet to the end is the phase's
        stop; with constants, it anchors the balance unless it is far from where the
        balance puts the stop (then a fill and an empty collapse, or REACQUIRE of one kind
        in a row, that agree on the balance's error re-anchor it: the balance is off, not
        the collapses)."""
        if self.pending is None or self.beat is None:
            return
        (phase, stop), self.pending = self.pending, None
        self.beat.collapses.append((phase, stop))
        if self.constants is None:
            self.beat.stops[phase] = stop
            return
        volume = self.constants.volume(phase)
        error = volume - self.balance.volume(stop.pressure, stop.amount)
        if self.balance.anchored and abs(error) > ANCHOR_TOLERANCE:
            same = [e for e in self.refused.get(phase, []) if abs(e - error) <= AGREE]
            self.refused[phase] = [*same, error]
            other = self.refused.get("fill" if phase == "empty" else "empty", [])
            if len(same) + 1 < REACQUIRE and not any(abs(e - error) <= AGREE for e in other):
                self.balance.anchor(stop, volume, phase, move=False)
                return
        self.refused = {}
        self.beat.stops[phase] = stop
        self.balance.anchor(stop, volume, phase)

    def _project(self, beat: _Beat, volumes: np.ndarray) -> np.ndarray:
        """V_gas beyond a stop's value by more than LOST ml cannot be: the balance is off;
        it is re-anchored there, at the stop's value (a stop of that kind for the drift)."""
        for phase, index in (("empty", int(np.argmax(volumes))),
                             ("fill", int(np.argmin(volumes)))):
            volume = self.constants.volume(phase)
            beyond = volumes[index] - volume if phase == "empty" else volume - volumes[index]
            if beyond > LOST:
                stop = Stop(beat.times[index], beat.pressures[index], beat.raws[index], 0.0)
                self.balance.anchor(stop, volume, phase)
                self.refused = {}
                return (np.asarray(beat.raws) + self.balance.offset) / np.asarray(beat.pressures)
        return volumes

    def _close(self, time: float) -> BeatEstimate:
        beat = self.beat
        diastole = beat.diastole if math.isfinite(beat.diastole) else time
        empty, fill = beat.stops.get("empty"), beat.stops.get("fill")
        flags = self._plausibility(beat, diastole, time)
        volumes = self._volumes(beat) if flags[PRESSURE] and flags[FLOW] else None
        full_empty, full_fill, stroke = empty is not None, fill is not None, math.nan
        eject_end = empty.time if empty else diastole
        fill_end = fill.time if fill else time
        if volumes is not None:
            full_empty, full_fill, stroke, reached = self._volume_reading(
                beat, volumes, full_empty, full_fill, diastole)
            eject_end = eject_end if empty or reached["empty"] is None else reached["empty"]
            fill_end = fill_end if fill or reached["fill"] is None else reached["fill"]
        reading = BeatReading(full_fill=full_fill, full_empty=full_empty,
                              eject_time=eject_end - beat.start,
                              fill_time=fill_end - diastole, stroke_volume=stroke)
        period = time - beat.start
        return BeatEstimate(beat.start, period, reading, stroke * 60.0 / period / 1000.0,
                            flags, empty, fill)

    def _volumes(self, beat: _Beat) -> np.ndarray | None:
        """V_gas (ml) at the beat's samples, None before an anchor."""
        if self.constants is None or not self.balance.anchored or len(beat.raws) < 2:
            return None
        volumes = (np.asarray(beat.raws) + self.balance.offset) / np.asarray(beat.pressures)
        return self._project(beat, volumes)

    def _volume_reading(self, beat: _Beat, volumes: np.ndarray, full_empty: bool,
                        full_fill: bool, diastole: float
                        ) -> tuple[bool, bool, float, dict[str, float | None]]:
        """Full empty, full fill and stroke volume (ml) with the anchored balance, and the
        times (s) V_gas enters each stop's band (the fill's from the diastole on), None if
        it does not: a stop reached as the driver switches (the empty carried on past the
        systole's end) hides in the compression flow, and only the volume rule times it."""
        fill_volume = self.constants.fill_volume
        empty_volume = fill_volume + self.constants.stroke
        at_fill = volumes <= fill_volume + VOLUME_TOLERANCE
        at_empty = volumes >= empty_volume - VOLUME_TOLERANCE
        full_fill = full_fill or arrives(at_fill)
        full_empty = full_empty or arrives(at_empty, dwell=1)  # left at once in the diastole
        times = np.asarray(beat.times)
        indices = {"empty": crossing(at_empty),
                   "fill": crossing(at_fill, int(np.searchsorted(times, diastole)))}
        reached = {k: None if i is None else float(times[i]) for k, i in indices.items()}
        top = int(np.argmax(volumes))
        high = empty_volume if at_empty[top] else volumes[top]
        bottom = int(np.argmin(volumes[:top + 1]))
        low = fill_volume if at_fill[bottom] else volumes[bottom]
        return full_empty, full_fill, float(high - low), reached

    def _plausibility(self, beat: _Beat, diastole: float, end: float) -> dict[str, bool]:
        flags = {}
        for channel in self.sensors.channels:
            values = np.asarray(beat.samples[channel.name])
            flags[channel.name] = plausible(channel, values, channel.name != AMBIENT,
                                            self.limits, self.sensors.sample_rate)
        offsets = [self._offset(beat, phase, stop, diastole if phase == "empty" else end)
                   for phase, stop in beat.collapses]
        limit = self.limits.stop_offset
        off_zero = any(abs(f) > limit for f in offsets)
        both = len(offsets) >= 2 and (all(f > limit for f in offsets)
                                      or all(f < -limit for f in offsets))
        self.off_zero_beats = self.off_zero_beats + 1 if off_zero else 0
        self.flow_offset = self.flow_offset or both or self.off_zero_beats >= OFFSET_LATCH
        flags[FLOW] = flags[FLOW] and not (off_zero or self.flow_offset)
        return flags

    def _offset(self, beat: _Beat, phase: str, stop: Stop, end: float) -> float:
        """The flow sensor's offset (ml/s) seen at a collapse: its mean flow over the hold
        without constants, else the air flow that does not stay in the stop's V_gas from the
        collapse to the phase's end (hemofmu.vad.air_balance.offset_flow)."""
        if self.constants is None:
            return stop.flow
        times = np.asarray(beat.times)
        window = slice(int(np.searchsorted(times, stop.time)),
                       int(np.searchsorted(times, end)))
        volume = self.constants.volume(phase)
        flow = offset_flow(times[window], np.asarray(beat.pressures)[window],
                           np.asarray(beat.delivered)[window], volume)
        return stop.flow if flow is None else flow

    def rezero(self) -> None:
        """Clear the latched flow-offset fault (after the flow sensor was zeroed again)."""
        self.flow_offset = False


def estimate_beats(sensors: SensorSet, time: np.ndarray, systole: np.ndarray,
                   samples: Mapping[str, np.ndarray], constants: DeviceConstants | None = None,
                   stops: StopSettings | None = None,
                   limits: PlausibilityLimits | None = None) -> list[BeatEstimate]:
    """The estimates of every beat closed in a sensed sample stream: times (s, at the sensor
    rate), the driver's systole command per sample, and per sensor channel its sensed
    values (the channel's unit); `constants` from hemofmu.vad.startup.calibrate (None: the
    stops only, as in the start-up manoeuvre itself). The beat still open at the end is not
    returned."""
    estimator = BeatEstimator(sensors, constants, stops, limits)
    columns = {name: np.asarray(samples[name], dtype=float) for name in sensors.names}
    beats = []
    for k, t in enumerate(np.asarray(time, dtype=float)):
        done = estimator.update(float(t), bool(systole[k]),
                                {name: values[k] for name, values in columns.items()})
        if done is not None:
            beats.append(done)
    return beats
