"""The pump-control experiment fed with estimates: the controller's beat readings from the
driver-side estimator (hemofmu.vad.estimated_beats), the monitor's latches recorded beside
for scoring only (by the master's recorder, outside the control path).

    start-up manoeuvre (fresh instance, sensed signals) -> DeviceConstants
    controlled run at the sensors' 1 kHz master step, source EstimatedBeats
    each beat scored on the monitor's latches at its end (full fill, full empty, stroke)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hemofmu.codegen.variables import fmi_name
from hemofmu.fmu.beat_source import MonitorTruth, PumpPort, SourceFactory
from hemofmu.fmu.pump_control_loop import RECORDED, BeatRecord, ControlRun
from hemofmu.model.dae import Dae
from hemofmu.vad.beat_estimator import DeviceConstants
from hemofmu.vad.estimated_beats import (
    SAMPLE_STEP,
    estimated_source,
    startup_constants,
)
from hemofmu.vad.sensor_set import sensor_set

SENSORS = "polpdu_driver"


def estimate_inputs(dae: Dae, fmu: Path, values: dict[str, float], port: PumpPort,
                    seed: int = 1
                    ) -> tuple[SourceFactory, DeviceConstants, tuple[str, ...], float]:
    """The estimate-fed source factory, the constants of its start-up manoeuvre, the signals
    to record (the monitor's latches added, for scoring) and the master step (s)."""
    sensors = sensor_set(SENSORS)
    constants = startup_constants(fmu, values, port, sensors,
                                  fmi_name(dae, f"{port.pump}.driver.P_max"), seed)
    recorded = (*RECORDED, *MonitorTruth(port).inputs)
    return estimated_source(sensors, constants, seed), constants, recorded, SAMPLE_STEP


def truth_beats(run: ControlRun, port: PumpPort) -> list[BeatRecord]:
    """The run's beats with their readings replaced by the monitor's latches at each beat's
    end (the recorder steps exactly to it)."""
    truth = MonitorTruth(port)
    columns = np.column_stack([run.signals[name] for name in truth.inputs])
    beats = []
    for beat in run.beats[port.pump]:
        row = int(np.argmin(np.abs(run.t - beat.time)))
        beats.append(BeatRecord(beat.time, beat.setting, truth.reading(beat.time, columns[row])))
    return beats


def agreement(estimated: list[BeatRecord], truth: list[BeatRecord], start: float) -> dict:
    """How the estimates the controller ran on compare with the truth, beats after `start`."""
    pairs = [(e, t) for e, t in zip(estimated, truth, strict=True) if e.time > start]
    stroke = [abs(e.reading.stroke_volume - t.reading.stroke_volume) / t.reading.stroke_volume
              for e, t in pairs if t.reading.stroke_volume > 0.0]
    return {"beats": len(pairs),
            "fill_flag_agreement": float(np.mean([e.reading.full_fill == t.reading.full_fill
                                                  for e, t in pairs])),
            "empty_flag_agreement": float(np.mean([e.reading.full_empty
                                                   == t.reading.full_empty for e, t in pairs])),
            **{f"{what}_{said}_when_{true}": sum(
                getattr(e.reading, f"full_{what}") == (said == "full")
                and getattr(t.reading, f"full_{what}") == (true == "full") for e, t in pairs)
               for what in ("fill", "empty") for said, true in (("full", "partial"),
                                                                ("partial", "full"))},
            "stroke_error_median": float(np.nanmedian(stroke)),
            "stroke_error_p95": float(np.nanpercentile(stroke, 95))}


def constants_summary(constants: DeviceConstants) -> dict:
    """The start-up manoeuvre's constants (ml) for the report."""
    return {"fill_volume_ml": constants.fill_volume, "stroke_ml": constants.stroke,
            "sensors": SENSORS, "sample_rate_hz": 1.0 / SAMPLE_STEP}
