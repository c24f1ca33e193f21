"""Hemodynamic indices per beat, averaged over the last beats of a run."""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np

from hemofmu.errors import InputError
from hemofmu.model import Model
from hemofmu.solve.periodic import whole_beat_starts
from hemofmu.solve.result import Result

ML_S_TO_L_MIN = 60.0 / 1000.0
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


EJECTION_FLOW = 1e-3  # ml/s: aortic flow above this is ejection, below it a closed-valve leak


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


# summary key -> (index group, signals, per-beat statistic); a netlist names the groups it
# supports (`indices = [...]`) and must offer every signal of each as a symbol in [outputs]
BEAT_INDICES: dict[str, tuple[str, tuple[str, ...], BeatStat]] = {
    "cardiac_output_l_min": ("heart", ("Q_ao",), flow_l_min),
    "stroke_volume_ml": ("heart", ("Q_ao",), stroke_volume),
    "lv_ejection_fraction": ("heart", ("V_lv",), ejection_fraction),
    "lv_edv_ml": ("heart", ("V_lv",), beat_max),
    "lv_esv_ml": ("heart", ("V_lv",), beat_min),
    "lv_peak_pressure_mmhg": ("heart", ("P_lv",), beat_max),
    "rv_ejection_fraction": ("heart", ("V_rv",), ejection_fraction),
    "rv_output_l_min": ("heart", ("Q_pu",), flow_l_min),
    "aortic_systolic_mmhg": ("heart", ("P_as",), beat_max),
    "aortic_diastolic_mmhg": ("heart", ("P_as",), beat_min),
    "aortic_mean_mmhg": ("heart", ("P_as",), beat_mean),
    "la_mean_mmhg": ("heart", ("P_la",), beat_mean),
    "ra_mean_mmhg": ("heart", ("P_ra",), beat_mean),
    "pa_systolic_mmhg": ("heart", ("P_ap",), beat_max),
    "pa_diastolic_mmhg": ("heart", ("P_ap",), beat_min),
    "pa_mean_mmhg": ("heart", ("P_ap",), beat_mean),
    "coronary_flow_ml_min": ("coronary", ("Q_art",), flow_ml_min),
    "coronary_diastolic_fraction": ("coronary", ("Q_art", "P_lv", "P_la", "Q_ao"),
                                    diastolic_fraction),
    "coronary_venous_mean_mmhg": ("coronary", ("P_ven",), beat_mean),
    "coronary_venous_max_mmhg": ("coronary", ("P_ven",), beat_max),
    "capillary_to_vein_min_ml_s": ("coronary", ("Q_cv",), beat_min),
}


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


# summary key -> (index group, signals, statistic over the whole averaging window)
WINDOW_INDICES: dict[str, tuple[str, tuple[str, ...], BeatStat]] = {
    "vad_flow_l_min": ("pump", ("Q_out",), flow_l_min),
    "vad_stroke_volume_ml": ("pump", ("Q_out", "phi_vad"), pump_stroke_volume),
    "vad_fill_fraction": ("pump", ("fill_vad", "phi_vad"), per_pump_beat_max),
    "vad_full_fill_beat_fraction": ("pump", ("full_fill_vad", "phi_vad"), per_pump_beat_max),
    "vad_full_empty_beat_fraction": ("pump", ("full_empty_vad", "phi_vad"), per_pump_beat_max),
    "total_systemic_flow_l_min": ("coronary", ("Q_sa", "Q_art"), total_flow_l_min),
}
INDEX_GROUPS = ("heart", "coronary", "pump")


def group_signals(group: str) -> set[str]:
    """The symbols the indices of an index group read."""
    return {name for table in (BEAT_INDICES, WINDOW_INDICES)
            for g, signals, _ in table.values() if g == group for name in signals}


def missing_signals(groups: tuple[str, ...], available: set[str]) -> list[str]:
    """"group: problem" for each unknown group or each signal of a group not `available`."""
    problems = [f"{g}: unknown index group (known: {', '.join(INDEX_GROUPS)})"
                for g in groups if g not in INDEX_GROUPS]
    problems += [f"{g}: needs the signal {name!r}" for g in groups if g in INDEX_GROUPS
                 for name in sorted(group_signals(g) - available)]
    return problems


def per_beat(result: Result, signals: tuple[str, ...], stat: BeatStat,
             beats: int) -> list[float]:
    """The statistic of `signals` in each of the last `beats` complete beats."""
    starts = result.beat_starts[-beats - 1:]
    values = []
    for a, b in itertools.pairwise(starts):
        mask = result.window(a, b)
        values.append(stat(result.t[mask], *(result[s][mask] for s in signals)))
    return values


def check_index_groups(model: Model) -> None:
    """Before a run: every index group the netlist names is known and has its symbols."""
    dae = model.dae
    problems = missing_signals(dae.index_groups, set(dae.y_names) | set(dae.x_names))
    if problems:
        raise InputError(str(model.scenario.netlist), "indices", problems[0])


def summarize(result: Result, groups: tuple[str, ...],
              beats: int = 5) -> dict[str, float | bool | int]:
    """The summary.json indices of the index `groups` (a Dae's `index_groups`), averaged
    over the last `beats` complete beats; a signal a group needs and the result lacks is an
    error.

    With an asynchronous pump the average covers whole common periods of heart and pump
    (`result.common_period_beats`; `beats` rounded up to a multiple, as many as the run
    holds), so every phase relation is weighted equally and the window holds whole pump beats.
    """
    problems = missing_signals(groups, set(result.signals))
    if problems:
        raise ValueError(f"the result lacks index signals: {'; '.join(problems)}")
    complete = len(result.beat_starts) - 1
    if complete < 1:
        raise ValueError("the run holds no complete beat; simulate at least one heartbeat")
    period = result.common_period_beats
    beats = min(-(-beats // period), max(complete // period, 1)) * period
    beats = min(beats, complete)
    a, b = result.last_beats(beats)
    summary: dict[str, float | bool | int] = {"heart_rate_bpm": 60.0 * beats / (b - a)}
    for key, (group, signals, stat) in BEAT_INDICES.items():
        if group in groups:
            summary[key] = float(np.mean(per_beat(result, signals, stat, beats)))
    mask = result.window(a, b)
    for key, (group, signals, stat) in WINDOW_INDICES.items():
        if group in groups:
            summary[key] = stat(result.t[mask], *(result[s][mask] for s in signals))
    volume = result["V_total"]
    summary["blood_volume_ml"] = float(volume[-1])
    summary["blood_volume_drift_ml"] = float(volume[-1] - volume[0])
    summary["periodic_steady_state"] = bool(result.periodic_steady_state)
    summary["periodic_change"] = float(result.periodic_change)
    summary["beats_simulated"] = complete
    summary["beats_averaged"] = beats
    summary["mode_events_located"] = result.events_located
    return summary
