"""Sensor faults found on the driver's sample stream, one sample at a time (the form a
driver's firmware takes), from what the firmware knows: its sensed samples, its own
systole command and its set pressures. No second sensor of the same quantity is needed.

Per channel (thresholds from hemofmu.vad.fault_limits, in the channel's unit):

- dropout: a sample not finite, or `zero_run` of samples exactly 0; raised at that sample;
- stuck: the channel swings less than `response` within `response_time` of a driver switch
  (the driver pressure steps, the air flow surges); raised at the window's end;
- spikes: `spike_count` samples within `spike_window`, each off both neighbours by more than
  `spike` while the neighbours agree within half of it (a lone spike is a glitch: counted,
  not raised); raised at the neighbour after the last;
- drift: at the ends of both kinds of phase (the last `plateau` of systole and of diastole),
  settled (the last two plateau windows within `settled`) and within `recognise` of their
  reference, the residual (pressure: sensed - set pressure; flow: sensed, 0 at an end stop)
  off its reference by more than `offset`, with the same sign at both; raised at the switch
  that ends the second; and for the air flow, its net value over `balance_beats` pump beats
  from the air balance (`BalanceWatch`) off its value at start by more than `balance`,
  raised at a systole onset. Under the controller, which ends each phase close to its stop,
  settled ends of both kinds are rare, and the balance is what finds a flow drift.

The residual's reference per kind of phase end is the median of its first `reference_phases`
settled ends after start. An offset of the sensor moves both ends alike; what else moves a
phase end (the driver pressure still settling, a fill or an ejection still under way) moves
the two kinds in opposite directions, or leaves the end unsettled or far from its
reference. Each channel raises at most once; `alarms` keeps them in order and `on_alarm`
(a master's callback) is called with each as it is raised.

Bad input: a sample time that does not advance by 1 / sample_rate (a gap), a missing
channel: one InputError naming it.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from hemofmu.errors import InputError
from hemofmu.vad.beat_estimator import AMBIENT, FLOW, PRESSURE
from hemofmu.vad.fault_limits import ChannelLimits, FaultLimits
from hemofmu.vad.sensor_set import SensorSet

SOURCE = "fault detector"
CLOCK_TOLERANCE = 1e-3  # of a sample interval
PHASES = ("systole", "diastole")


@dataclass(frozen=True)
class FaultAlarm:
    """A sensor fault raised at `time` (s) on one channel: its kind and what was seen."""

    time: float
    channel: str
    kind: str
    detail: str

    def __str__(self) -> str:
        return f"t = {self.time:.3f} s: sensor fault on {self.channel}: {self.kind} ({self.detail})"


class ChannelWatch:
    """The checks of one channel (module docstring); `sample` and `switch` return a found
    fault as (kind, detail), else None."""

    def __init__(self, limits: ChannelLimits, common: FaultLimits, interval: float) -> None:
        self.limits, self.common, self.interval = limits, common, interval
        self.zero_needed = max(round(common.zero_run / interval), 1)
        self.plateau = max(round(common.plateau / interval), 1)
        self.response_samples = max(round(common.response_time / interval), 1)
        self.zeros = 0
        self.recent: deque[float] = deque(maxlen=3)
        self.spikes: deque[float] = deque()
        self.ends: deque[float] = deque(maxlen=2 * self.plateau)  # residuals of the phase
        self.response: list[float] | None = None  # values since the last switch
        self.references: dict[str, list[float]] = {phase: [] for phase in PHASES}
        self.deviations: dict[str, float | None] = dict.fromkeys(PHASES)

    def sample(self, time: float, value: float, level: float) -> tuple[str, str] | None:
        """One sample (the channel's unit) and the level its residual is taken from."""
        if not math.isfinite(value):
            return "dropout", f"{value} sensed"
        self.zeros = self.zeros + 1 if value == 0.0 else 0
        if self.zeros >= self.zero_needed:
            return "dropout", f"{self.zeros} samples of exactly 0"
        self.ends.append(value - level)
        found = self._spikes(time, value)
        if found or self.response is None:
            return found
        self.response.append(value)
        if len(self.response) < self.response_samples:
            return None
        swing, self.response = float(np.ptp(self.response)), None
        if swing < self.limits.response:
            return "stuck", (f"swing {swing:.3g} within {self.common.response_time:g} s of a "
                             f"driver switch, expected at least {self.limits.response:g}")
        return None

    def _spikes(self, time: float, value: float) -> tuple[str, str] | None:
        self.recent.append(value)
        size = self.limits.spike
        if size is None or len(self.recent) < 3:
            return None
        before, middle, after = self.recent
        off = abs(middle - before) > size and abs(middle - after) > size
        if not (off and abs(after - before) < size / 2):
            return None
        self.spikes.append(time - self.interval)
        while self.spikes[0] < time - self.common.spike_window:
            self.spikes.popleft()
        if len(self.spikes) < self.common.spike_count:
            return None
        return "spikes", (f"{len(self.spikes)} samples off their neighbours by more than "
                          f"{size:g} within {self.common.spike_window:g} s")

    def switch(self, ended: str) -> tuple[str, str] | None:
        """The driver switched: the phase `ended` ("systole", "diastole") is judged at its
        end, and the response window opens."""
        self.response = [] if self.limits.response is not None else None
        ends, self.ends = np.asarray(self.ends), deque(maxlen=2 * self.plateau)
        lim = self.limits
        if lim.offset is None or len(ends) < 2 * self.plateau:
            return None
        first, last = float(np.mean(ends[:self.plateau])), float(np.mean(ends[self.plateau:]))
        if abs(last - first) > lim.settled:
            return None
        references = self.references[ended]
        if len(references) < self.common.reference_phases:
            references.append(last)
            return None
        deviation = last - float(np.median(references))
        self.deviations[ended] = deviation if abs(deviation) <= lim.recognise else None
        devs = list(self.deviations.values())
        if any(d is None for d in devs) or not all(abs(d) > lim.offset for d in devs):
            return None
        if np.sign(devs[0]) != np.sign(devs[1]):
            return None
        return "drift", (f"phase ends off their reference by {devs[0]:+.3g} (systole), "
                         f"{devs[1]:+.3g} (diastole), limit {lim.offset:g}")


class BalanceWatch:
    """The air flow's offset from the air balance: over a pump beat (onset to onset) the
    amount of air the driver delivers, the integral of P_abs Q_drv, is what the chamber's air
    gained, near 0 beat after beat; its mean over the beat divided by the mean P_abs is the
    flow's offset (ml/s) plus what the chamber's state moved. The reference is the median
    of the beat values of the `references` beats after the first (the run's own start; at
    the held start setting, before a controller moves it); the mean over the last `beats`
    beats, where the state's moves average out, off the reference by more than `limit` is
    a drift. It stops once the pressure or the barometer it needs has raised an alarm."""

    def __init__(self, beats: int, limit: float, references: int) -> None:
        self.limit, self.skip, self.wanted = limit, 1, references
        self.nets: deque[float] = deque(maxlen=beats)
        self.sums = [0.0, 0.0]  # sum of P_abs Q, sum of P_abs
        self.references: list[float] = []

    def sample(self, absolute: float, flow: float) -> None:
        """One sample's absolute pressure (mmHg) and air flow (ml/s)."""
        if math.isfinite(absolute) and math.isfinite(flow):
            self.sums[0] += absolute * flow
            self.sums[1] += absolute

    def onset(self) -> tuple[str, str] | None:
        """A pump beat ended: its net flow enters the window."""
        amount, pressure = self.sums
        self.sums = [0.0, 0.0]
        if self.skip > 0 or not pressure > 0.0:
            self.skip = max(self.skip - 1, 0)
            return None
        net = amount / pressure
        if len(self.references) < self.wanted:
            self.references.append(net)
            return None
        self.nets.append(net)
        if len(self.nets) < (self.nets.maxlen or 1):
            return None
        mean, reference = float(np.mean(self.nets)), float(np.median(self.references))
        if abs(mean - reference) <= self.limit:
            return None
        return "drift", (f"net air flow over {len(self.nets)} beats {mean:+.3g} ml/s, "
                         f"{reference:+.3g} at start, limit {self.limit:g}")


class FaultDetector:
    """The detector over a sensor set (module docstring)."""

    def __init__(self, sensors: SensorSet, limits: FaultLimits,
                 on_alarm: Callable[[FaultAlarm], None] | None = None) -> None:
        self.sensors, self.limits, self.on_alarm = sensors, limits, on_alarm
        self.interval = 1.0 / sensors.sample_rate
        self.watches = {name: ChannelWatch(limits.channels.get(name, ChannelLimits()), limits,
                                           self.interval) for name in sensors.names}
        flow = limits.channels.get(FLOW, ChannelLimits()).balance
        self.balance = (BalanceWatch(limits.balance_beats, flow, limits.reference_phases)
                        if flow is not None
                        and {PRESSURE, FLOW, AMBIENT} <= set(sensors.names) else None)
        self.alarms: list[FaultAlarm] = []
        self.in_systole: bool | None = None
        self.time = math.nan

    @property
    def faulty(self) -> frozenset[str]:
        """The channels that raised an alarm."""
        return frozenset(alarm.channel for alarm in self.alarms)

    def update(self, time: float, systole: bool, sample: Mapping[str, float],
               set_pressure: float) -> list[FaultAlarm]:
        """One sensed sample at `time` (s) with the driver's systole command and its set
        pressure now (mmHg); returns the alarms it raised."""
        self._check_time(time)
        raised = []
        switched = self.in_systole is not None and systole != self.in_systole
        if switched:
            ended = "systole" if self.in_systole else "diastole"
            for name, watch in self.watches.items():
                raised += self._raise(time, name, watch.switch(ended))
            if systole and self.balance is not None and not self.faulty & {PRESSURE, AMBIENT}:
                raised += self._raise(time, FLOW, self.balance.onset())
        self.in_systole = systole
        for name, watch in self.watches.items():
            if name not in sample:
                raise InputError(SOURCE, name, f"no sample of sensor {name!r} at t = "
                                               f"{time:.6f} s (given: {sorted(sample)})")
            level = set_pressure if name == PRESSURE else 0.0
            raised += self._raise(time, name, watch.sample(time, float(sample[name]), level))
        if self.balance is not None and not self.faulty & {PRESSURE, AMBIENT}:
            self.balance.sample(float(sample[PRESSURE]) + float(sample[AMBIENT]),
                                float(sample[FLOW]))
        return raised

    def _check_time(self, time: float) -> None:
        if math.isfinite(self.time):
            step = time - self.time
            if abs(step - self.interval) > CLOCK_TOLERANCE * self.interval:
                raise InputError(SOURCE, "time", f"sample at t = {time:.6f} s follows the last "
                                 f"by {step:.6g} s, expected 1 / sample_rate = "
                                 f"{self.interval:.6g} s (a gap or a wrong clock)")
        elif not math.isfinite(time):
            raise InputError(SOURCE, "time", f"{time} is not a time")
        self.time = time

    def _raise(self, time: float, name: str, found: tuple[str, str] | None) -> list[FaultAlarm]:
        if found is None or name in self.faulty:
            return []
        alarm = FaultAlarm(time, name, *found)
        self.alarms.append(alarm)
        if self.on_alarm is not None:
            self.on_alarm(alarm)
        return [alarm]
