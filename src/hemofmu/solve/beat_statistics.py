"""Statistics of signals over one beat or an averaging window (numpy, on the output grid).

Each is a `Statistic`: a name, the function (t in s, then the signals) and, for those that
are a constant times the integral of the signals' sum over the beat divided by a power of
the period, that factor and power - the smooth ones, which hemofmu.studies differentiates.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from hemofmu.solve.periodic import whole_beat_starts

ML_S_TO_L_MIN = 60.0 / 1000.0
EJECTION_FLOW = 1e-3  # ml/s: aortic flow above this is ejection, below it a closed-valve leak
BeatStat = Callable[..., float]


def beat_mean(t: np.ndarray, v: np.ndarray) -> float:
    """Time average over the beat (trapezoid rule on the possibly uneven grid)."""
    return float(np.trapezoid(v, t) / (t[-1] - t[0]))


def beat_max(t: np.ndarray, v: np.ndarray) -> float:
    """Largest value in the beat."""
    return float(np.max(v))


def beat_min(t: np.ndarray, v: np.ndarray) -> float:
    """Smallest value in the beat."""
    return float(np.min(v))


def ejection_fraction(t: np.ndarray, v: np.ndarray) -> float:
    """(EDV - ESV) / EDV from a ventricular volume trace (ml)."""
    return float((np.max(v) - np.min(v)) / np.max(v))


def stroke_volume(t: np.ndarray, v: np.ndarray) -> float:
    """Volume (ml) passed in the beat by a flow trace (ml/s)."""
    return float(np.trapezoid(v, t))


def flow_l_min(t: np.ndarray, v: np.ndarray) -> float:
    """Mean flow over the beat in L/min from ml/s."""
    return beat_mean(t, v) * ML_S_TO_L_MIN


def flow_ml_min(t: np.ndarray, v: np.ndarray) -> float:
    """Mean flow over the beat in ml/min from ml/s."""
    return beat_mean(t, v) * 60.0


def diastolic_fraction(t: np.ndarray, flow: np.ndarray, p_lv: np.ndarray, p_la: np.ndarray,
                       q_ao: np.ndarray) -> float:
    """Share of the beat's `flow` volume that passes in diastole.

    Systole is the textbook S1-S2 interval: from mitral closure (P_lv first rises above P_la)
    to aortic closure (the last sample of forward aortic flow); diastole is the rest.
    """
    closing = np.flatnonzero(p_lv > p_la)
    ejecting = np.flatnonzero(q_ao > EJECTION_FLOW)
    systole = np.zeros(len(t), dtype=bool)
    if len(closing) and len(ejecting):
        systole[closing[0]: ejecting[-1] + 1] = True
    return float(np.trapezoid(np.where(systole, 0.0, flow), t) / np.trapezoid(flow, t))


def pump_beats(phase: np.ndarray) -> list[np.ndarray]:
    """Index ranges of the complete pump beats in a window (the pump phase in beats)."""
    return [np.arange(a, b + 1) for a, b in itertools.pairwise(whole_beat_starts(phase))]


def pump_stroke_volume(t: np.ndarray, flow: np.ndarray, phase: np.ndarray) -> float:
    """Volume pumped per pump beat (ml): outflow volume over the window / pump beats in it."""
    return float(np.trapezoid(flow, t) / (phase[-1] - phase[0]))


def per_pump_beat_max(t: np.ndarray, value: np.ndarray, phase: np.ndarray) -> float:
    """The largest value in each complete pump beat, averaged over the pump beats."""
    beats = pump_beats(phase)
    return float(np.mean([np.max(value[k]) for k in beats])) if beats else float("nan")


def total_flow_l_min(t: np.ndarray, *flows: np.ndarray) -> float:
    """Mean of the summed flows (ml/s) in L/min."""
    return beat_mean(t, np.sum(flows, axis=0)) * ML_S_TO_L_MIN


def beat_rate(t: np.ndarray) -> float:
    """Beats per minute of one beat from its duration (s)."""
    return 60.0 / (t[-1] - t[0])


@dataclass(frozen=True)
class Statistic:
    """A statistic of signals; `integral` = (factor, power) when it equals
    factor * (integral of the signals' sum over the beat, 1 without signals) / T**power."""

    name: str
    function: BeatStat
    integral: tuple[float, int] | None = None

    @property
    def smooth(self) -> bool:
        """A mean or an integral over the beat: a smooth function of the trajectory."""
        return self.integral is not None


MEAN = Statistic("mean", beat_mean, (1.0, 1))
MAXIMUM = Statistic("maximum", beat_max)
MINIMUM = Statistic("minimum", beat_min)
EJECTION_FRACTION = Statistic("ejection fraction", ejection_fraction)
VOLUME = Statistic("volume passed", stroke_volume, (1.0, 0))
FLOW_L_MIN = Statistic("mean flow, L/min", flow_l_min, (ML_S_TO_L_MIN, 1))
FLOW_ML_MIN = Statistic("mean flow, ml/min", flow_ml_min, (60.0, 1))
TOTAL_FLOW_L_MIN = Statistic("summed mean flow, L/min", total_flow_l_min, (ML_S_TO_L_MIN, 1))
DIASTOLIC_FRACTION = Statistic("diastolic share", diastolic_fraction)
PUMP_STROKE_VOLUME = Statistic("volume per pump beat", pump_stroke_volume)
PER_PUMP_BEAT_MAX = Statistic("maximum per pump beat", per_pump_beat_max)
RATE = Statistic("rate", beat_rate, (60.0, 2))  # 60 T / T^2
