"""The air-volume balance over the driveline and the chamber's air space, and end-stop
detection from the collapse of the air flow, on the driver's sensed samples.

Ideal gas, isothermal (the estimator's model; the bench plants differ from it): the air
between the driver and the membrane holds an amount N = P_abs V_gas (mmHg*ml), fed through the
driver outlet,

    dN/dt = P_abs Q_drv,      P_abs = P_amb + P_drv,      V_gas = N / P_abs,

so the blood volume moves as -V_gas: the stroke is the rise of V_gas over a beat (the anchor
study's idea, BioMed Eng OnLine 15:100, 2016, "derived from the ideal gas equation ... using
two external pressure sensors"). N is known up to a constant; it is re-anchored at each
detected end stop, where V_gas is a device constant: `fill_volume` at the fill stop,
`fill_volume + stroke` at the empty stop (hemofmu.vad.startup measures both on the sensed
signals). The pressure drop along the line is neglected (a few mmHg in 900 absolute).

An end stop ends the blood flow, and with the driver's pressure on its plateau the air flow
collapses: a stop is the first sample of `hold` s with |Q_drv| < `stop_flow` and the mean
absolute pressure of the hold's second half within `plateau` mmHg of its first half's (a
plateau, read through the sensor's noise), after the phase's flow has exceeded `arm` times
the threshold (so the quiet start of a phase does not count, nor a flow that passes through
zero while the pressure still falls or rises).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DRIFT_GAIN = 0.5  # of the drift rate seen between two anchors, taken per anchor
OFFSET_WINDOW = 24  # samples at least, from a stop to its phase's end, to read an offset
OFFSET_ENDS = 5  # samples averaged at each end of that window


@dataclass(frozen=True)
class StopSettings:
    """Flow-collapse detection: threshold (ml/s), hold (s), arming factor (1), plateau
    band (mmHg), and the shorter hold (s) that counts when the phase ends during it."""

    stop_flow: float = 25.0
    hold: float = 0.012
    end_hold: float = 0.004
    arm: float = 4.0
    plateau: float = 3.0


@dataclass(frozen=True)
class Stop:
    """A detected end stop: time (s), absolute pressure (mmHg) and the raw air integral
    (mmHg*ml) at its first quiet sample, and the mean flow over the hold (ml/s)."""

    time: float
    pressure: float
    amount: float
    flow: float


class StopDetector:
    """Flow-collapse detector for one phase (systole or diastole); `reset` at phase start."""

    def __init__(self, settings: StopSettings, interval: float) -> None:
        self.settings, self.interval = settings, interval
        self.needed = max(round(settings.hold / interval), 1)
        self.reset()

    def reset(self) -> None:
        """A new phase: nothing seen yet."""
        self.peak = 0.0
        self.candidate: Stop | None = None
        self.quiet: list[float] = []
        self.pressures: list[float] = []
        self.found: Stop | None = None

    def finish(self) -> Stop | None:
        """The phase ends: a collapse quiet for at least `end_hold` is its stop (a stop
        reached just before the switch has no time for the whole hold)."""
        c = self.candidate
        if self.found is not None or c is None or len(self.quiet) * self.interval < (
                self.settings.end_hold - 1e-9):
            return None
        self.found = Stop(c.time, c.pressure, c.amount, sum(self.quiet) / len(self.quiet))
        return self.found

    def resume(self) -> None:
        """The stop found was a pause (the flow came back): look for the next one."""
        self.candidate, self.quiet, self.pressures, self.found = None, [], [], None

    def update(self, time: float, flow: float, pressure: float, amount: float) -> Stop | None:
        """Feed one valid sample; returns the stop once, when its hold is complete."""
        if self.found is not None:
            return None
        self.peak = max(self.peak, abs(flow))
        armed = self.peak > self.settings.arm * self.settings.stop_flow
        if not armed or abs(flow) >= self.settings.stop_flow:
            self.candidate, self.quiet, self.pressures = None, [], []
            return None
        if self.candidate is None:
            self.candidate = Stop(time, pressure, amount, math.nan)
        self.quiet.append(flow)
        self.pressures.append(pressure)
        if len(self.quiet) < self.needed:
            return None
        half = len(self.pressures) // 2
        early, late = self.pressures[:half], self.pressures[half:]
        if abs(sum(late) / len(late) - sum(early) / max(len(early), 1)) > self.settings.plateau:
            self.candidate, self.quiet, self.pressures = None, [], []  # not yet on the plateau
            return None
        c = self.candidate
        self.found = Stop(c.time, c.pressure, c.amount, sum(self.quiet) / len(self.quiet))
        return self.found


class AirBalance:
    """The integral of P_abs Q_drv dt less the estimated drift (`raw`, mmHg*ml) and the offset
    that makes it N.

    Air the driver delivers that does not stay in the air space (a leak, a flow sensor's
    offset, air warmed in the chamber) makes N drift. At each anchor the offset jumps by the
    drift since the last anchor at the same stop; `drift` (mmHg*ml/s) follows that rate by
    DRIFT_GAIN per anchor and is taken off the integral between anchors.
    """

    def __init__(self, interval: float) -> None:
        self.interval = interval
        self.raw = 0.0
        self.delivered = 0.0  # the integral of P_abs Q_drv dt alone (mmHg*ml)
        self.offset = 0.0
        self.drift = 0.0
        self.anchored = False
        self.last: dict[str, tuple[float, float]] = {}  # stop kind -> (time, offset)

    def update(self, pressure: float, flow: float) -> float:
        """Integrate one sample (absolute pressure mmHg, flow ml/s); returns the raw integral."""
        self.raw += (pressure * flow - self.drift) * self.interval
        self.delivered += pressure * flow * self.interval
        return self.raw

    def anchor(self, stop: Stop, volume: float, kind: str, move: bool = True) -> None:
        """Set the offset so that V_gas was `volume` (ml) at the stop of `kind` ("fill",
        "empty"; `stop.amount` is the raw integral there), and update the drift rate; with
        `move` False only the drift rate (a stop too far from the balance to anchor it, whose
        change from the last stop of its kind still shows the drift)."""
        offset = stop.pressure * volume - stop.amount
        if kind in self.last and stop.time > self.last[kind][0]:
            then, before = self.last[kind]
            self.drift -= DRIFT_GAIN * (offset - before) / (stop.time - then)
        self.last[kind] = (stop.time, offset)
        if move:
            self.offset = offset
            self.anchored = True

    def volume(self, pressure: float, raw: float) -> float:
        """V_gas (ml) at an absolute pressure (mmHg) and raw integral (mmHg*ml)."""
        return (raw + self.offset) / pressure


def offset_flow(times: np.ndarray, pressures: np.ndarray, delivered: np.ndarray,
                volume: float) -> float | None:
    """The flow (ml/s) that does not stay in V_gas = `volume` (ml) while the membrane rests
    at a stop, from the balance's samples (s, absolute mmHg, the integral of P_abs Q_drv
    mmHg*ml without the drift's correction): at the stop V_gas is constant, so the air delivered
    is volume * (P_b - P_a) and the rest, per mean pressure and time, is the sensor's offset
    (or a leak). The compression flow of a pressure still on its way to the plateau is not
    an offset. None for fewer than OFFSET_WINDOW samples."""
    if len(times) < OFFSET_WINDOW:
        return None
    def ends(values: np.ndarray) -> tuple[float, float]:
        return float(np.mean(values[:OFFSET_ENDS])), float(np.mean(values[-OFFSET_ENDS:]))

    (t_a, t_b), (p_a, p_b), (n_a, n_b) = ends(times), ends(pressures), ends(delivered)
    return (n_b - n_a - volume * (p_b - p_a)) / (float(np.mean(pressures)) * (t_b - t_a))
