"""A pneumatic-pump controller sampled once per pump beat: fill fully and empty fully on
every beat, at the highest rate that allows, and search again when the demand changes.

The clinical rule for pneumatic pumps (POLVAD, Berlin Heart EXCOR) is to set the drive so
that the chamber fills fully in diastole and empties fully in systole on every beat; the
output is then the full stroke times the rate, so the best setting is the shortest beat
that still leaves time for both. The law sees only a `BeatReading` per beat (from any
source: the pump monitor's latches, or an estimator on driver-side signals) and sets the
next beat's systole S (s) and diastole D (s):

- neither shortest phase is observable from one beat: blood and air inertia carry ejection
  past the switch to vacuum and filling past the switch to pressure (near the limit a full
  beat's time to full empty is longer than its systole, its time to full fill longer than
  its diastole), so each phase is searched: it shrinks by `probe` per beat while its stop
  is reached; a missed stop lengthens the phase by `stretch` and records the missed length
  as failed; a phase never again goes below its largest failed length times (1 + margin);
- a fill miss is confirmed by the stroke volume before it counts: the monitor latches a
  fill completed early in the next systole in the next beat, so the beat where a fill moves
  from inside the diastole to the next systole is flagged "not filled" although the chamber
  filled. A beat's stroke is what the diastole before it filled: a miss is confirmed when
  the next stroke falls short of the full stroke (median of the last full beats) by more
  than `stroke_tolerance`, or the next beat is flagged too, or a miss at the same length was
  retracted before; meanwhile the diastole is held;
- a change of demand is read from the time to full empty of full beats at a held setting
  (median of `window`), against its value when the setting was first held: a fall by more
  than `fall` (less afterload) forgets the failed bounds and the search starts again; a
  rise by more than `rise` lengthens the systole by the same ratio before a beat fails.
  Re-probing on a detected change, not periodically: every probe that fails costs a beat
  that breaks the clinical rule, so the law probes only when the readings say the limits
  have moved; the fall threshold lies above the circulation's slow swings of the time to
  full empty at a held setting (about 5 % in `rvad`);
- the rate moves by at most `max_bpm_step` per beat; P_min gets `vacuum_step` more vacuum
  (down to the safe limit) when the chamber did not fill although the rate is at its
  lower limit (for a pump that follows the heart, always at it).

Every command is clamped to the driver's declared ranges (read from the FMU's
modelDescription) and to the controller's own safe ranges; a clamped command is logged with
what was asked, and never sent as asked. A range of one value is a quantity the controller
cannot set (the heart's rate for a synchronised pump): held, not logged.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np


@dataclass(frozen=True)
class BeatReading:
    """One completed pump beat, as the controller sees it (from the monitor or an estimate)."""

    full_fill: bool
    full_empty: bool
    eject_time: float   # s from systole onset to full empty (the whole systole if not reached)
    fill_time: float    # s from diastole onset to full fill (the whole diastole if not reached)
    stroke_volume: float  # ml
    fault: str = ""  # a sensor fault the source has raised ("" while none has)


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

    @property
    def systole(self) -> float:
        """Pump systole (s)."""
        return self.sys * self.period

    @property
    def diastole(self) -> float:
        """Pump diastole (s)."""
        return self.period - self.systole


Range = tuple[float, float]
UNBOUNDED: Range = (-math.inf, math.inf)


@dataclass(frozen=True)
class ControllerSettings:
    """Tuning and limits of the controller (ranges are (low, high))."""

    bpm: Range = (30.0, 150.0)
    sys: Range = (0.2, 0.8)
    p_min: Range = (-75.0, -20.0)  # mmHg: the safe vacuum (PARAMETERS.md s.5: -20..-75)
    margin: float = 0.05           # spare time over the longest phase that failed
    probe: float = 0.04            # phase shortening per beat while its stop is reached
    stretch: float = 0.2           # extra time for a phase whose stop was not reached
    max_bpm_step: float = 10.0     # 1/min per beat
    vacuum_step: float = 5.0       # mmHg per beat
    rise: float = 0.03             # relative rise of the time to full empty: more demand
    fall: float = 0.08             # relative fall of it: less demand (above the circulation's
                                   # slow swings at a held setting, about 5 %)
    window: int = 3                # full beats at a held setting in that median
    stroke_tolerance: float = 0.02  # stroke shortfall that confirms a fill miss (relative)


HELD = 5e-3  # relative difference under which two phase lengths count as the same


def held_length(length: float, before: float) -> bool:
    """The same phase length (s) within HELD."""
    return abs(length / before - 1.0) < HELD


def held(setting: DriverSetting, before: DriverSetting) -> bool:
    """The same systole and diastole in both settings."""
    return (held_length(setting.systole, before.systole)
            and held_length(setting.diastole, before.diastole))


PHASES = ("systole", "diastole")


@dataclass(frozen=True)
class Verdict:
    """What the readings say of the demand: forget the failed bounds, or lengthen phases
    (phase: ratio) before they fail; `reason` for the log."""

    reason: str
    forget: bool = False
    lengthen: dict[str, float] = field(default_factory=dict)


@dataclass
class DemandWatch:
    """A change of demand, seen in the readings of full beats at a held setting: the median
    time to full empty of the last `window` of them, against its value when the setting was
    first held (ejection follows the afterload; the time to full fill of an asynchronous
    pump moves with the heart's phase from beat to beat, too much to read a trend from). A
    fall by more than `fall` (a shorter systole may now suffice, and the diastole may have
    moved too) forgets the failed bounds; a rise by more than `rise` lengthens the systole
    by the same ratio before a beat fails."""

    settings: ControllerSettings
    recent: deque[float] = field(default_factory=deque)
    reference: float | None = None  # s: median time to full empty when first held
    setting: DriverSetting | None = None  # the setting held

    def _restart(self, current: DriverSetting | None) -> None:
        self.setting, self.reference, self.recent = current, None, deque()

    def judge(self, current: DriverSetting, beat: BeatReading) -> Verdict | None:
        """The verdict after this beat, or None."""
        s = self.settings
        if self.setting is None or not held(current, self.setting):
            self._restart(current)
            return None
        if not (beat.full_fill and beat.full_empty):
            return None
        self.recent.append(beat.eject_time)
        if len(self.recent) > s.window:
            self.recent.popleft()
        if len(self.recent) < s.window:
            return None
        median = float(np.median(self.recent))
        if self.reference is None:
            self.reference = median
            return None
        ratio = median / self.reference
        if 1.0 - s.fall <= ratio <= 1.0 + s.rise:
            return None
        reason = f"time to full empty {median:.3f} s, {self.reference:.3f} s when held"
        self._restart(current)
        if ratio < 1.0:
            return Verdict(f"demand fell: {reason}", forget=True)
        return Verdict(f"demand rose: {reason}", lengthen={"systole": ratio})


@dataclass
class PumpController:
    """The per-beat control law (module docstring); `log` keeps every clamped command and
    every forgetting of the bounds."""

    settings: ControllerSettings
    declared: dict[str, Range] = field(default_factory=dict)
    log: list[str] = field(default_factory=list)
    failed: dict[str, float] = field(default_factory=lambda: dict.fromkeys(PHASES, 0.0))
    previous: DriverSetting | None = None  # the setting of the beat before the last
    pending_fill: float | None = None  # s: a flagged fill miss awaiting the next stroke
    retracted: float | None = None  # s: the last flagged miss the next stroke retracted
    full_strokes: deque[float] = field(default_factory=deque)  # ml, of the last full beats
    watch: DemandWatch | None = None

    def within(self, declared: dict[str, Range]) -> PumpController:
        """The controller, its ranges narrowed to the driver's declared ranges (BPM, SYS,
        P_min); called again when a declared range moves (the heart's rate)."""
        self.declared = dict(declared)
        return self

    def limits(self, name: str) -> Range:
        """The range a command must lie in: own range within the declared one."""
        own = {"BPM": self.settings.bpm, "SYS": self.settings.sys,
               "P_min": self.settings.p_min}[name]
        declared = self.declared.get(name, UNBOUNDED)
        return max(own[0], declared[0]), min(own[1], declared[1])

    def _clamped(self, name: str, value: float, time: float) -> float:
        low, high = self.limits(name)
        if low <= value <= high:
            return value
        sent = min(max(value, low), high)
        if low < high:
            self.log.append(f"t = {time:.3f} s: {name} = {value:.4g} asked, outside "
                            f"[{low:.4g}, {high:.4g}]; {sent:.4g} sent")
        return sent

    def _heed(self, time: float, current: DriverSetting, verdict: Verdict) -> None:
        """Forget the failed bounds, or raise them so that the phases lengthen."""
        if verdict.forget:
            self.log.append(f"t = {time:.3f} s: bounds forgotten ({verdict.reason})")
            self.failed, self.retracted = dict.fromkeys(PHASES, 0.0), None
            return
        self.log.append(f"t = {time:.3f} s: phases lengthened ({verdict.reason})")
        lengths = {"systole": current.systole, "diastole": current.diastole}
        for phase, ratio in verdict.lengthen.items():
            self.failed[phase] = max(self.failed[phase],
                                     lengths[phase] * ratio / (1.0 + self.settings.margin))

    def _confirmed_fill_failure(self, current: DriverSetting, beat: BeatReading) -> float:
        """The longest diastole (s) this reading shows to have failed to fill (0 if none).
        A beat's stroke is what the diastole before it filled, so a short stroke of a beat
        that emptied fully confirms a miss of the previous beat's diastole; a beat flagged
        not filled awaits the next reading, and is confirmed when that one's stroke is short
        or it is flagged too, or when a miss at that length was retracted before (module
        doc)."""
        s = self.settings
        short = bool(self.full_strokes) and beat.full_empty and (
            beat.stroke_volume < float(np.median(self.full_strokes)) * (1.0 - s.stroke_tolerance))
        confirmed = 0.0
        if short:
            confirmed = (self.previous or current).diastole
        if self.pending_fill is not None:
            again = self.retracted is not None and held_length(self.pending_fill,
                                                               self.retracted)
            if short or not beat.full_fill or again:
                confirmed = max(confirmed, self.pending_fill)
            else:
                self.retracted = self.pending_fill
        self.pending_fill = None if beat.full_fill else current.diastole
        if beat.full_fill and beat.full_empty:
            self.full_strokes.append(beat.stroke_volume)
            while len(self.full_strokes) > 2 * s.window:
                self.full_strokes.popleft()
        return confirmed

    def _next_systole(self, current: DriverSetting, beat: BeatReading) -> float:
        """The next systole (s): stretched after a miss (recorded), else probed down."""
        s = self.settings
        if not beat.full_empty:
            self.failed["systole"] = max(self.failed["systole"], current.systole)
            return current.systole * (1.0 + s.stretch)
        return max(current.systole * (1.0 - s.probe), self.failed["systole"] * (1.0 + s.margin))

    def _next_diastole(self, current: DriverSetting, beat: BeatReading) -> float:
        """The next diastole (s): after a confirmed miss (recorded) at least the missed
        length plus `stretch`, held after a flagged miss awaiting the next stroke, else
        probed down."""
        s = self.settings
        confirmed = self._confirmed_fill_failure(current, beat)
        if confirmed > 0.0:
            self.failed["diastole"] = max(self.failed["diastole"], confirmed)
            return max(current.diastole, confirmed * (1.0 + s.stretch))
        if self.pending_fill is not None:
            return current.diastole
        return max(current.diastole * (1.0 - s.probe), self.failed["diastole"] * (1.0 + s.margin))

    def update(self, time: float, current: DriverSetting, beat: BeatReading) -> DriverSetting:
        """The setting for the next pump beat, from the last beat's reading at `time` (s)."""
        s = self.settings
        self.watch = self.watch or DemandWatch(s)
        verdict = self.watch.judge(current, beat)
        if verdict is not None:
            self._heed(time, current, verdict)
        systole = self._next_systole(current, beat)
        diastole = self._next_diastole(current, beat)
        self.previous = current
        step = 60.0 / (systole + diastole) - current.bpm
        bpm = current.bpm + math.copysign(min(abs(step), s.max_bpm_step), step)
        bpm = self._clamped("BPM", bpm, time)
        p_min = current.p_min
        if not beat.full_fill and bpm <= self.limits("BPM")[0]:
            p_min -= s.vacuum_step
        return DriverSetting(bpm, self._clamped("SYS", systole * bpm / 60.0, time),
                             self._clamped("P_min", p_min, time))
