"""Scoring for the beat-estimator benchmark: a recording (estimator_recording) seen through
the driver's sensors, the start-up manoeuvre's beats calibrating the device constants, then
every later beat's estimate against the monitor's truth.

Borderline (counted, left out of the detection rates): a phase whose membrane came within
the monitor's margin + BORDER of the stop without touching it (a valve closing at the stop
leaves room 0, so every full phase ends at 0, 0.5 ml inside the margin: the issue's "within
±1 ml of the margin" read literally would discard every full beat).
"""

from __future__ import annotations

import math

import numpy as np
from estimator_recording import Recording

from hemofmu.components.pump_monitor import FULL_MARGIN
from hemofmu.vad.beat_estimator import BeatEstimate, estimate_beats
from hemofmu.vad.sensor_set import SensorSet
from hemofmu.vad.sensor_stream import SensorStream
from hemofmu.vad.startup import calibrate

BORDER = 1.0  # ml beyond the monitor's margin
TOUCHED = 0.01  # ml: a valve closing at the stop stops the membrane at room 0
SMALL_STROKE = 20.0  # ml: below, the stroke-volume error is in ml
MATCH = 3e-3  # s: an estimate's end and the monitor's onset are the same beat's


def sensed(recording: Recording, sensors: SensorSet, seed: int,
           noise: float) -> dict[str, np.ndarray]:
    """The recording's physical signals through the sensors."""
    stream = SensorStream(sensors, seed=seed, noise_scale=noise)
    return stream.sense(recording.time, {"P_pn": recording.pressure, "Q_pn": recording.flow})


def scored_beats(recording: Recording, sensors: SensorSet, seed: int = 1,
                 noise: float = 1.0) -> tuple[object, list[dict]]:
    """Device constants from the start-up beats, then one row per later beat (its
    estimate beside the truth)."""
    samples = sensed(recording, sensors, seed, noise)
    startup_end = next(b["end"] for b in reversed(recording.beats) if b["startup"])
    first = recording.time <= startup_end + 1e-9
    startup = estimate_beats(sensors, recording.time[first], recording.systole[first],
                             {k: v[first] for k, v in samples.items()})
    constants = calibrate(startup)
    estimates = estimate_beats(sensors, recording.time, recording.systole, samples,
                               constants=constants)
    ends = np.array([e.start + e.period for e in estimates])
    rows = []
    for truth in recording.beats[1:]:  # the first beat began with the run
        k = int(np.argmin(np.abs(ends - truth["end"]))) if len(ends) else -1
        if truth["startup"] or k < 0 or abs(ends[k] - truth["end"]) > MATCH:
            continue
        rows.append({**truth, "estimate": estimates[k],
                     "fill_border": TOUCHED < truth["fill_room"] <= FULL_MARGIN + BORDER,
                     "empty_border": TOUCHED < truth["empty_room"] <= FULL_MARGIN + BORDER})
    return constants, rows[1:]  # the first beat after the start-up began in it


def detection(rows: list[dict], what: str) -> dict:
    """Confusion counts and rates of one flag, borderline beats left out."""
    scored = [r for r in rows if not r[f"{what}_border"]]
    said = [bool(getattr(r["estimate"].reading, f"full_{what}")) for r in scored]
    true = [r[what] for r in scored]
    tp = sum(s and t for s, t in zip(said, true, strict=True))
    tn = sum(not s and not t for s, t in zip(said, true, strict=True))
    fp = sum(s and not t for s, t in zip(said, true, strict=True))
    fn = sum(not s and t for s, t in zip(said, true, strict=True))
    return {"tp": tp, "tn": tn, "fp": fp, "fn": fn, "borderline": len(rows) - len(scored),
            "sensitivity": tp / (tp + fn) if tp + fn else None,
            "specificity": tn / (tn + fp) if tn + fp else None}


def stroke_errors(rows: list[dict]) -> tuple[list[float], list[float]]:
    """Relative stroke-volume errors (beats of at least SMALL_STROKE ml) and errors in ml
    (smaller beats); a beat without an estimate (NaN) counts as an infinite error."""
    relative, small = [], []
    for r in rows:
        estimate: BeatEstimate = r["estimate"]
        error = estimate.reading.stroke_volume - r["stroke"]
        error = error if math.isfinite(error) else math.inf
        if r["stroke"] >= SMALL_STROKE:
            relative.append(abs(error) / r["stroke"])
        else:
            small.append(abs(error))
    return relative, small


def summary(constants: object, rows: list[dict]) -> dict:
    """Detection and stroke-volume error of one plant's beats."""
    relative, small = stroke_errors(rows)
    return {"beats": len(rows), "constants_ml": vars(constants),
            "full_fill": detection(rows, "fill"), "full_empty": detection(rows, "empty"),
            "stroke_error_median": float(np.median(relative)) if relative else None,
            "stroke_error_p95": float(np.percentile(relative, 95)) if relative else None,
            "stroke_beats": len(relative),
            "stroke_error_ml_under_20ml_max": max(small) if small else None,
            "stroke_beats_under_20ml": len(small)}
