"""The sensor faults the injection study injects, and the stated size from which each one's
time to detection is counted.

- stuck: P_drv, Q_drv; counted from the fault's start;
- drift: P_drv at +30 and -90 mmHg/min, Q_drv at +60 and -180 ml/s per min; counted from
  the offset reaching 5 mmHg / 10 ml/s (start + size / rate);
- dropout: P_drv and Q_drv to NaN and to 0, P_amb to NaN; counted from the fault's start;
- spikes: P_drv +20 mmHg every 0.25 s and -40 mmHg every 0.7 s, Q_drv +200 ml/s every
  0.25 s and -400 ml/s every 0.7 s, P_amb +10 mmHg every 0.5 s; counted from the first
  spike (the fault's start).

5 mmHg is the issue's example for a pressure offset; 10 ml/s of air flow is about 0.4 % of
the flow's swing in use (-1600..+1700 ml/s), far below the issue's example of 10 % of the
flow range, and of the order of the estimator's own end-stop flow limit (12 ml/s,
hemofmu.vad.plausibility). The barometer is injected only with the faults its own samples
show (dropout, spikes): a stuck or drifting barometer is invisible without a second one,
and 5 mmHg of it moves the absolute pressures of the gas balance by 0.7 %.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hemofmu.vad.sensor_faults import SensorFault

DRIFT_SIZES = {"P_drv": 5.0, "Q_drv": 10.0}  # mmHg, ml/s: the stated offsets
CLASSES = ("stuck", "drift", "dropout", "spikes")


@dataclass(frozen=True)
class Injection:
    """One injected fault and its stated size (the channel's unit; 0: any)."""

    fault: SensorFault
    size: float = 0.0

    @property
    def exceeds_at(self) -> float:
        """Time (s) the fault exceeds its stated size: a drift's offset reaching it, else
        the fault's start."""
        f = self.fault
        if f.kind != "drift":
            return f.start
        return f.start + self.size / abs(f.rate) * 60.0

    @property
    def label(self) -> str:
        """A short name: channel, kind and variant."""
        f = self.fault
        variant = {"drift": f"{f.rate:+g}/min", "dropout": f.value,
                   "spikes": f"{f.size:+g} every {f.period:g} s"}.get(f.kind, "")
        return " ".join(part for part in (f.channel, f.kind, variant) if part)


def _drift(channel: str, rate: float, start: float) -> Injection:
    return Injection(SensorFault(channel, "drift", start, rate=rate), DRIFT_SIZES[channel])


def _spikes(channel: str, size: float, period: float, start: float) -> Injection:
    return Injection(SensorFault(channel, "spikes", start, size=size, period=period),
                     abs(size))


def injections(start: float, classes: tuple[str, ...] = CLASSES) -> tuple[Injection, ...]:
    """Every variant of the named fault classes (module docstring), starting at `start` (s)."""
    design = {
        "stuck": [Injection(SensorFault(channel, "stuck", start)) for channel in
                  ("P_drv", "Q_drv")],
        "drift": [_drift("P_drv", 30.0, start), _drift("P_drv", -90.0, start),
                  _drift("Q_drv", 60.0, start), _drift("Q_drv", -180.0, start)],
        "dropout": [Injection(SensorFault(channel, "dropout", start, value=value))
                    for channel, value in (("P_drv", "nan"), ("P_drv", "zero"),
                                           ("Q_drv", "nan"), ("Q_drv", "zero"),
                                           ("P_amb", "nan"))],
        "spikes": [_spikes("P_drv", 20.0, 0.25, start), _spikes("P_drv", -40.0, 0.7, start),
                   _spikes("Q_drv", 200.0, 0.25, start), _spikes("Q_drv", -400.0, 0.7, start),
                   _spikes("P_amb", 10.0, 0.5, start)],
    }
    unknown = [c for c in classes if c not in design]
    if unknown:
        raise ValueError(f"unknown fault classes {unknown}, expected some of {CLASSES}")
    return tuple(injection for c in classes for injection in design[c])


def beats_between(start: float, end: float, onsets: list[float], period: float) -> float:
    """Pump beats from `start` to `end` (s): whole beats by the onsets between, the parts
    before the first and after the last by `period` (s); 0 if `end` <= `start`."""
    if not end > start:
        return 0.0
    inside = [t for t in onsets if start < t <= end]
    if not inside:
        return (end - start) / period
    return len(inside) - 1 + (inside[0] - start + end - inside[-1]) / period


def detection_beats(injection: Injection, alarm_time: float, onsets: list[float],
                    period: float) -> float:
    """Time to detection in pump beats from the moment the fault exceeds its stated size
    (0 if raised before; inf if never)."""
    if not math.isfinite(alarm_time):
        return math.inf
    return beats_between(injection.exceeds_at, alarm_time, onsets, period)
