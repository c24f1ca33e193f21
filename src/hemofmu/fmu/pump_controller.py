"""A pneumatic-pump controller sampled once per pump beat: fill fully and empty fully on
every beat, at the highest rate that allows.

The clinical rule for pneumatic pumps (POLVAD, Berlin Heart EXCOR) is to set the drive so
that the chamber fills fully in diastole and empties fully in systole on every beat; the
output is then the full stroke times the rate, so the best setting is the shortest beat
that still leaves time for both. At each pump-beat boundary the controller reads the last
beat's latched flags and times (hemofmu.components.pump_monitor) and sets the next beat:

- systole S (s): ejection goes on after the driver switches to vacuum (air and blood
  inertia), so the shortest systole that still empties fully is not observable from one
  beat; it is searched: S shrinks by `probe` per beat while the chamber empties fully, a
  beat that does not empty raises S by `stretch` and records S as failed, and S never
  again goes below the largest failed S times (1 + margin);
- beat T (s): the time from systole onset to full fill, A = S + fill time, times
  (1 + margin), plus any increase of S; T grows by `stretch` when the chamber did not fill;
- the rate moves by at most `max_bpm_step` per beat; P_min gets `vacuum_step` more vacuum
  (down to the safe limit) when the chamber did not fill although the rate is at its
  lower limit.

Every command is clamped to the driver's declared ranges (read from the FMU's
modelDescription) and to the controller's own safe P_min range; a clamped command is
logged with what was asked, and never sent as asked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace


@dataclass(frozen=True)
class BeatReading:
    """What the pump's monitor latched for the last completed pump beat."""

    full_fill: bool
    full_empty: bool
    eject_time: float   # s from systole onset to full empty (the whole systole if not reached)
    fill_time: float    # s from diastole onset to full fill (the whole diastole if not reached)
    stroke_volume: float  # ml


@dataclass(frozen=True)
class DriverSetting:
    """Rate (1/min), systole fraction (1) and diastolic driving pressure (mmHg)."""

    bpm: float
    sys: float
    p_min: float

    @property
    def period(self) -> float:
        """Pump beat length (s)."""
        return 60.0 / self.bpm


Range = tuple[float, float]


@dataclass(frozen=True)
class ControllerSettings:
    """Tuning and limits of the controller (ranges are (low, high))."""

    bpm: Range = (30.0, 150.0)
    sys: Range = (0.2, 0.8)
    p_min: Range = (-75.0, -20.0)  # mmHg: the safe vacuum (PARAMETERS.md s.5: -20..-75)
    margin: float = 0.03           # spare time over what the last beats needed
    probe: float = 0.04            # systole shortening per beat while it empties fully
    stretch: float = 0.2           # extra time for a phase whose stop was not reached
    max_bpm_step: float = 10.0     # 1/min per beat
    vacuum_step: float = 5.0       # mmHg per beat


@dataclass
class PumpController:
    """The per-beat control law (module docstring); `log` keeps every clamped command."""

    settings: ControllerSettings
    log: list[str] = field(default_factory=list)
    failed_systole: float = 0.0  # s: the longest systole that did not empty fully

    def within(self, driver: dict[str, Range]) -> PumpController:
        """The controller with its ranges narrowed to the driver's declared ranges."""
        def narrow(own: Range, declared: Range) -> Range:
            return max(own[0], declared[0]), min(own[1], declared[1])
        s = self.settings
        return PumpController(replace(s, bpm=narrow(s.bpm, driver["BPM"]),
                                      sys=narrow(s.sys, driver["SYS"]),
                                      p_min=narrow(s.p_min, driver["P_min"])), self.log,
                              self.failed_systole)

    def _clamped(self, name: str, value: float, bounds: Range, time: float) -> float:
        low, high = bounds
        if low <= value <= high:
            return value
        sent = min(max(value, low), high)
        self.log.append(f"t = {time:.3f} s: {name} = {value:.4g} asked, outside "
                        f"[{low:.4g}, {high:.4g}]; {sent:.4g} sent")
        return sent

    def _systole(self, systole: float, emptied: bool) -> float:
        """The next systole (s) from the last one and whether it emptied fully."""
        s = self.settings
        if not emptied:
            self.failed_systole = max(self.failed_systole, systole)
            return systole * (1.0 + s.stretch)
        return max(systole * (1.0 - s.probe), self.failed_systole * (1.0 + s.margin))

    def update(self, time: float, current: DriverSetting, beat: BeatReading) -> DriverSetting:
        """The setting for the next pump beat, from the last beat's reading at `time` (s)."""
        s = self.settings
        systole = current.sys * current.period
        next_systole = self._systole(systole, beat.full_empty)
        longer = max(0.0, next_systole - systole)
        if beat.full_fill:
            period = (systole + beat.fill_time) * (1.0 + s.margin) + longer
        else:
            period = current.period * (1.0 + s.stretch) + longer
        step = 60.0 / period - current.bpm
        bpm = current.bpm + math.copysign(min(abs(step), s.max_bpm_step), step)
        p_min = current.p_min
        if not beat.full_fill and current.bpm <= s.bpm[0]:
            p_min -= s.vacuum_step
        bpm = self._clamped("BPM", bpm, s.bpm, time)
        return DriverSetting(bpm, self._clamped("SYS", next_systole * bpm / 60.0, s.sys, time),
                             self._clamped("P_min", p_min, s.p_min, time))
