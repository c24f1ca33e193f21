"""The vad-bench's scores: each scored pump beat's estimate against the truth, then confusion
matrices, stroke-volume and pump-output errors per noise level.

Truth of a beat (from onset i to onset i + 1): the pump monitor's latches read at onset
i + 1 (hemofmu.components.pump_monitor: full fill / full empty where the valve closed
within FULL_MARGIN of the stop; the stroke volume ejected through the outflow cannula).
Borderline (counted, reported, left out of the detection rates): a phase whose membrane came
within FULL_MARGIN + BORDER (1.5 ml) of its stop without touching it (room above TOUCHED).
A valve closing at the stop leaves room 0, so every full phase ends 0.5 ml inside the margin:
the issue's "within +-1 ml of the margin" read literally would make every full beat
borderline (as benchmarks/bench_beat_estimator.py). The empty room is the beat's least
V - V_min, the fill room the least V_max - V of its diastole (the membrane sits at the fill
stop when a beat begins after a full fill).

Stroke-volume error: relative to the beat's true stroke volume, in ml for beats under
SMALL_STROKE ml (a relative error of a near-zero stroke means nothing). Pump-output error:
the mean estimated output of a setting's scored beats against the mean true output, per
patient and setting (what a controller acts on).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from hemofmu.components.pump_monitor import FULL_MARGIN
from hemofmu.studies.vad_bench_design import SETTING_NAMES, BenchPatient
from hemofmu.studies.vad_bench_run import PlannedBeat, Recording
from hemofmu.vad.beat_estimator import BeatEstimate

BORDER = 1.0  # ml beyond the monitor's margin
TOUCHED = 0.01  # ml: a valve closing at the stop stops the membrane at room 0
SMALL_STROKE = 20.0  # ml: below it the stroke error is in ml


def rooms(recording: Recording, beat: int) -> tuple[float, float]:
    """The least room (ml) to the fill stop in the beat's diastole and to the empty stop."""
    first, last = recording.onsets[beat], recording.onsets[beat + 1]
    volume = recording.volume[first:last]
    diastole = volume[~recording.systole[first:last]]
    fill = float(np.min(recording.v_max - diastole)) if len(diastole) else math.inf
    return fill, float(np.min(volume - recording.v_min))


def borderline(room: float) -> bool:
    """The phase came near its stop without touching it (module docstring)."""
    return TOUCHED < room <= FULL_MARGIN + BORDER


def beat_rows(recording: Recording, plan: list[PlannedBeat], estimates: dict[int, BeatEstimate],
              patient: BenchPatient, noise: float) -> list[dict]:
    """One row per scored beat that finished: the setting, the truth, the estimate."""
    rows = []
    for beat, planned in enumerate(plan):
        if planned.role != "scored" or beat >= len(recording.latches):
            continue
        fill, empty, stroke, eject_time, fill_time = (float(v) for v in recording.latches[beat])
        period = float(recording.times[recording.onsets[beat + 1]]
                       - recording.times[recording.onsets[beat]])
        fill_room, empty_room = rooms(recording, beat)
        estimate = estimates.get(beat)
        reading = estimate.reading if estimate else None
        rows.append({
            "patient": patient.index, "plant": patient.plant, "setting": planned.index,
            **dict(zip(SETTING_NAMES, planned.setting, strict=True)), "noise": noise,
            "beat": beat, "period": period,
            "true_fill": fill > 0.5, "true_empty": empty > 0.5, "true_stroke": stroke,
            "true_output": stroke * 60.0 / period / 1000.0,
            "true_eject_time": eject_time, "true_fill_time": fill_time,
            "fill_room": fill_room, "empty_room": empty_room,
            "fill_border": borderline(fill_room), "empty_border": borderline(empty_room),
            "estimated": estimate is not None,
            "est_fill": bool(reading and reading.full_fill),
            "est_empty": bool(reading and reading.full_empty),
            "est_stroke": reading.stroke_volume if reading else math.nan,
            "est_output": estimate.pump_output if estimate else math.nan,
            "est_eject_time": reading.eject_time if reading else math.nan,
            "est_fill_time": reading.fill_time if reading else math.nan,
            **{f"plausible_{name}": bool(ok)
               for name, ok in (estimate.plausible.items() if estimate else ())},
        })
    return rows


def rate(numerator: int, denominator: int) -> float | None:
    """A fraction, None without cases."""
    return numerator / denominator if denominator else None


def confusion(frame: pd.DataFrame, what: str) -> dict:
    """Confusion counts, sensitivity and specificity of one flag ("fill", "empty"),
    borderline beats and beats without an estimate counted and left out."""
    scored = frame[~frame[f"{what}_border"] & frame["estimated"]]
    said, true = scored[f"est_{what}"], scored[f"true_{what}"]
    counts = {"tp": int((said & true).sum()), "tn": int((~said & ~true).sum()),
              "fp": int((said & ~true).sum()), "fn": int((~said & true).sum())}
    return {**counts, "borderline": int(frame[f"{what}_border"].sum()),
            "no_estimate": int((~frame["estimated"]).sum()),
            "sensitivity": rate(counts["tp"], counts["tp"] + counts["fn"]),
            "specificity": rate(counts["tn"], counts["tn"] + counts["fp"])}


def spread(values: np.ndarray) -> dict:
    """Median and 95th percentile of |values|, and the count."""
    if not len(values):
        return {"n": 0, "median": None, "p95": None}
    magnitude = np.abs(values)
    return {"n": len(values), "median": float(np.median(magnitude)),
            "p95": float(np.percentile(magnitude, 95))}


def stroke_errors(frame: pd.DataFrame) -> dict:
    """Stroke-volume error: relative for true strokes >= SMALL_STROKE ml, in ml below; the
    Bland-Altman bias and 95 % limits of agreement (ml) over all beats with an estimate."""
    have = frame[np.isfinite(frame["est_stroke"])]
    error = have["est_stroke"] - have["true_stroke"]
    large = have["true_stroke"] >= SMALL_STROKE
    bias, sd = (float(error.mean()), float(error.std())) if len(error) > 1 else (None, None)
    return {"relative": spread((error[large] / have["true_stroke"][large]).to_numpy()),
            "ml_under_20ml": spread(error[~large].to_numpy()),
            "no_stroke_estimate": int(len(frame) - len(have)),
            "bland_altman_ml": {"bias": bias, "lower": None if sd is None else bias - 1.96 * sd,
                                "upper": None if sd is None else bias + 1.96 * sd}}


def output_errors(frame: pd.DataFrame) -> dict:
    """Relative error of each patient-and-setting's mean pump output (scored beats with a
    stroke estimate; settings with a true output under 0.1 L/min left out)."""
    have = frame[np.isfinite(frame["est_output"])]
    means = have.groupby(["patient", "setting"])[["est_output", "true_output"]].mean()
    means = means[means["true_output"] > 0.1]
    relative = (means["est_output"] - means["true_output"]) / means["true_output"]
    return {**spread(relative.to_numpy()),
            "bias": float(relative.mean()) if len(relative) else None}


def timing_errors(frame: pd.DataFrame) -> dict:
    """Error (s) of the times to full empty and to full fill, beats both call full."""
    result = {}
    for what, time in (("empty", "eject_time"), ("fill", "fill_time")):
        both = frame[frame[f"true_{what}"] & frame[f"est_{what}"]]
        result[time] = spread((both[f"est_{time}"] - both[f"true_{time}"]).to_numpy())
    return result


def scores(frame: pd.DataFrame) -> dict:
    """Every score of a set of beat rows."""
    return {"beats": len(frame), "truth_full_fill": int(frame["true_fill"].sum()),
            "truth_full_empty": int(frame["true_empty"].sum()),
            "full_fill": confusion(frame, "fill"), "full_empty": confusion(frame, "empty"),
            "stroke_volume": stroke_errors(frame), "pump_output": output_errors(frame),
            "timing_s": timing_errors(frame),
            "implausible_beats": implausible(frame)}


def implausible(frame: pd.DataFrame) -> dict[str, int]:
    """Beats the estimator flagged implausible, per sensor."""
    columns = [c for c in frame.columns if c.startswith("plausible_")]
    return {c.removeprefix("plausible_"): int((frame[c] == False).sum())  # noqa: E712
            for c in columns}


def bench_scores(frame: pd.DataFrame) -> dict:
    """Scores per noise level, over all patients and per plant."""
    result = {}
    for noise, beats in frame.groupby("noise"):
        result[f"{noise:g}"] = {"all": scores(beats),
                                **{plant: scores(b) for plant, b in beats.groupby("plant")}}
    return result
