"""Hemodynamic indices per beat, averaged over the last beats of a run.

What each index is (signals, statistic, unit, group) is its record in hemofmu.solve.catalogue;
this module computes a summary from those records.
"""

from __future__ import annotations

import itertools

import numpy as np

from hemofmu.errors import InputError
from hemofmu.model import Model
from hemofmu.solve.beat_statistics import BeatStat
from hemofmu.solve.catalogue import HEART_PHASE, INDEX_GROUPS, INDICES, RUN, group_signals
from hemofmu.solve.result import Result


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
    """Before a run: every index group the netlist names is known and has its symbols, and
    a heart's beat clock is the output HEART_PHASE (what masters record to find the beats)."""
    dae = model.dae
    problems = missing_signals(dae.index_groups, set(dae.y_names) | set(dae.x_names))
    if problems:
        raise InputError(str(model.scenario.netlist), "indices", problems[0])
    if dae.heart_phase is not None and dae.symbols.get(HEART_PHASE) != dae.heart_phase:
        raise InputError(str(model.scenario.netlist), f"outputs.{HEART_PHASE}",
                         f"must name the heart's phase state {dae.heart_phase!r}")


def averaged_beats(result: Result, beats: int) -> int:
    """The beats to average: `beats` rounded up to whole common periods of heart and pump
    (as many as the run holds), at least one."""
    complete = len(result.beat_starts) - 1
    if complete < 1:
        raise ValueError("the run holds no complete beat; simulate at least one heartbeat")
    period = result.common_period_beats
    beats = min(-(-beats // period), max(complete // period, 1)) * period
    return min(beats, complete)


def run_facts(result: Result, beats: int) -> dict[str, float | bool | int]:
    """The summary's RUN records: heart rate (1/min) over the averaged beats, blood volume
    (ml) and its drift over the run, the periodic test and the counts."""
    a, b = result.last_beats(beats)
    volume = result["V_total"]
    return {"heart_rate_bpm": 60.0 * beats / (b - a),
            "blood_volume_ml": float(volume[-1]),
            "blood_volume_drift_ml": float(volume[-1] - volume[0]),
            "periodic_steady_state": bool(result.periodic_steady_state),
            "periodic_change": float(result.periodic_change),
            "beats_simulated": len(result.beat_starts) - 1,
            "beats_averaged": beats,
            "mode_events_located": result.events_located}


def summarize(result: Result, groups: tuple[str, ...],
              beats: int = 5) -> dict[str, float | bool | int]:
    """The summary.json indices of the index `groups` (a Dae's `index_groups`), averaged
    over the last `beats` complete beats, in catalogue order; a signal a group needs and the
    result lacks is an error.

    With an asynchronous pump the average covers whole common periods of heart and pump
    (`result.common_period_beats`; `beats` rounded up to a multiple, as many as the run
    holds), so every phase relation is weighted equally and the window holds whole pump beats.
    """
    problems = missing_signals(groups, set(result.signals))
    if problems:
        raise ValueError(f"the result lacks index signals: {'; '.join(problems)}")
    beats = averaged_beats(result, beats)
    facts = run_facts(result, beats)
    mask = result.window(*result.last_beats(beats))
    summary: dict[str, float | bool | int] = {}
    for record in INDICES:
        if record.group == RUN:
            summary[record.key] = facts[record.key]
        elif record.group in groups and record.over_window:
            summary[record.key] = record.statistic.function(
                result.t[mask], *(result[s][mask] for s in record.signals))
        elif record.group in groups:
            summary[record.key] = float(np.mean(per_beat(result, record.signals,
                                                         record.statistic.function, beats)))
    return summary
