"""One vad-bench patient: the plant run once through its pump beats at 1 kHz, then the
driver-side estimator fed with that run's signals through the sensors at each noise level.

    settle SETTLE_TIME s (one step) at the first start-up setting
    start-up manoeuvre: STARTUP_BEATS beats at each of STARTUP_SETTINGS (hemofmu.vad.startup)
    every driver setting in the patient's own seeded order: `settle` + `scored` pump beats

The FMU is stepped at the sensors' sample rate and the physical driver-side signals
(`P_pn`, `Q_pn`), the driver's phase and the chamber volume are recorded; a new setting is
sent at each pump-beat onset, where the monitor's latches (the truth of the beat that just
ended) are read. Recording once and sensing afterwards is the same as sensing while
stepping (the stream depends only on the physical samples and its seed), and it lets every
noise level see the same plant run and the same normal draws. The estimator is called only
through its public API (BeatEstimator.update, startup.calibrate), so an improved estimator
drops in unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from fmpy.fmi1 import FMICallException

from hemofmu.codegen.variables import fmi_name
from hemofmu.errors import InputError
from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.run_fmu import parameter_values
from hemofmu.model import Model
from hemofmu.studies.vad_bench_design import PUMP, SETTING_NAMES, BenchDesign, BenchPatient
from hemofmu.vad.beat_estimator import BeatEstimate, BeatEstimator
from hemofmu.vad.sensor_set import SensorSet
from hemofmu.vad.sensor_stream import SensorStream
from hemofmu.vad.startup import STARTUP_SETTINGS, calibrate

SETTLE_TIME = 30.0  # s: the circulation settles at the first start-up setting, one FMU step
STARTUP_BEATS = 3  # beats per start-up setting (as hemofmu.vad.estimated_beats)
LATCHES = ("full_fill_beat", "full_empty_beat", "stroke_volume_beat", "eject_time_beat",
           "fill_time_beat")


@dataclass(frozen=True)
class PlannedBeat:
    """A pump beat of the plan: its setting, the setting's index in the design (-1 for the
    start-up manoeuvre) and its role ("startup", "settle" or "scored")."""

    setting: tuple[float, float, float, float]
    index: int
    role: str


@dataclass
class Recording:
    """A patient's run: sample times (s), driver-side signals, the driver's phase fraction
    and systole command, chamber volume (ml), onset sample indices, the monitor's latches of
    each finished beat (LATCHES order), the stops' volumes (ml), and how the run ended."""

    times: np.ndarray
    pressure: np.ndarray
    flow: np.ndarray
    systole: np.ndarray
    volume: np.ndarray
    onsets: list[int]
    latches: list[np.ndarray]
    v_max: float
    v_min: float
    status: str = "ok"
    message: str = ""


def beat_plan(design: BenchDesign, patient: BenchPatient) -> list[PlannedBeat]:
    """The start-up beats, then every setting of the design in the patient's seeded order."""
    plan = [PlannedBeat(s, -1, "startup") for s in STARTUP_SETTINGS for _ in range(STARTUP_BEATS)]
    order = np.random.default_rng(patient.seed).permutation(len(design.settings))
    for k in order:
        plan += [PlannedBeat(design.settings[k], int(k), "settle")] * design.settle
        plan += [PlannedBeat(design.settings[k], int(k), "scored")] * design.scored
    return plan


def record_patient(runner: FmuInstance, model: Model, plan: list[PlannedBeat],
                   sample_rate: float) -> Recording:
    """Run the plan on `runner` (restarted with `model`'s values) at `sample_rate` (Hz); a
    run the FMU stops is kept up to there, status "failed" with the time and message."""
    dae = model.dae
    setting_names = [fmi_name(dae, f"{PUMP}.driver.{n}") for n in SETTING_NAMES]
    signals = ["P_pn", "Q_pn", fmi_name(dae, f"{PUMP}.driver.phase"),
               fmi_name(dae, f"{PUMP}.chamber.V")]
    latches = [fmi_name(dae, f"{PUMP}.monitor.{n}") for n in LATCHES]
    interval = 1.0 / sample_rate
    rows: list[np.ndarray] = []
    sys_command: list[float] = []
    onsets: list[int] = []
    found: list[np.ndarray] = []
    status, message = "ok", ""

    def send(setting: tuple[float, float, float, float]) -> None:
        for name, value in zip(setting_names, setting, strict=True):
            runner.set(name, value)

    v_max = v_min = math.nan
    try:
        runner.restart(parameter_values(model))
        v_max, v_min = runner.get([fmi_name(dae, f"{PUMP}.chamber.V_{k}")
                                   for k in ("max", "min")])
        send(plan[0].setting)
        runner.step_to(SETTLE_TIME)
        beat = math.floor(runner.get(signals[2:3])[0])
        while len(onsets) <= len(plan):
            runner.step_to(SETTLE_TIME + (len(rows) + 1) * interval)
            row = runner.get(signals)
            if math.floor(row[2]) > beat:
                beat = math.floor(row[2])
                if onsets:
                    found.append(runner.get(latches))
                onsets.append(len(rows))
                if len(onsets) <= len(plan):
                    send(plan[len(onsets) - 1].setting)
            rows.append(row)
            sys_command.append(plan[min(max(len(onsets) - 1, 0), len(plan) - 1)].setting[1])
    except FMICallException as exc:
        status, message = "failed", f"t = {runner.time:.4f} s: {exc}"
    data = np.array(rows).reshape(-1, len(signals))
    times = SETTLE_TIME + interval * np.arange(1, len(data) + 1)
    systole = (data[:, 2] % 1.0) < np.array(sys_command)
    return Recording(times, data[:, 0], data[:, 1], systole, data[:, 3], onsets, found,
                     float(v_max), float(v_min), status, message)


def estimate_recording(recording: Recording, sensors: SensorSet, noise: float, seed: int,
                       startup_beats: int) -> tuple[dict[int, BeatEstimate], str]:
    """The estimator's beats (beat number -> estimate) on the recording sensed at `noise`;
    the device constants from the first `startup_beats` beats; and a note ("" or why the
    start-up calibration failed)."""
    stream = SensorStream(sensors, seed, noise_scale=noise)
    sensed = stream.sense(recording.times, {"P_pn": recording.pressure,
                                            "Q_pn": recording.flow})
    names = list(sensed)
    columns = np.column_stack([sensed[n] for n in names])
    beat_of = {k: i for i, k in enumerate(recording.onsets)}
    estimator = BeatEstimator(sensors)
    estimates: dict[int, BeatEstimate] = {}
    note = ""
    for k, t in enumerate(recording.times):
        estimate = estimator.update(float(t), bool(recording.systole[k]),
                                    dict(zip(names, columns[k], strict=True)))
        ended = beat_of.get(k)  # onset `ended` closes beat `ended - 1`
        if estimate is None or not ended:
            continue  # no beat closed, or the part-beat before the first onset
        estimates[ended - 1] = estimate
        if ended == startup_beats and estimator.constants is None:
            try:
                estimator.constants = calibrate([estimates[i] for i in range(startup_beats)
                                                 if i in estimates])
            except InputError as exc:
                note = f"start-up calibration failed: {exc.message}"
    return estimates, note
