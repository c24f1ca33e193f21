"""The sensor-fault injection study: patients from the cohort engine, each fault class
injected mid-run into the estimate-fed, guarded controller (hemofmu.vad.guarded_beats),
scored on detection, fallback, the driver's ranges and the haemodynamic cost.

Per patient (heart-failure cohort, models/studies/heart_failure_cohort.toml, its pump a
specimen within ±DEVICE_SPREAD, hemofmu.studies.device_spread): the start-up manoeuvre, one
fault-free run, then one run per injection (hemofmu.vad.fault_injections) and injection time.
Every run starts at START, the controller on from CONTROL_FROM, and lasts until TAIL s after
the fault exceeds its stated size. Per run:
- detected: the first alarm is on the faulted channel, at or after the fault's start
  (an alarm before it, or on another channel, is a false alarm and counts as missed);
- beats to detection from the moment the fault exceeds its stated size;
- fallback: every beat from the second onset after the alarm ran at the safe setting;
- out of range: beats whose setting lies outside the FMU's declared ranges (any run);
- haemodynamic cost: mean total systemic flow (Q_sa, L/min) and mean left-atrial pressure
  (mmHg) over the last COST_WINDOW s, against the fault-free run over the same window.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from hemofmu.codegen.variables import fmi_name
from hemofmu.errors import InputError
from hemofmu.fmu.beat_source import PumpPort, pump_ports
from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.fmu.pump_control_loop import (
    RECORDED,
    ControlPlan,
    ControlRun,
    declared_ranges,
    run_pump_control,
)
from hemofmu.fmu.pump_controller import ControllerSettings, DriverSetting
from hemofmu.fmu.run_fmu import parameter_values
from hemofmu.model import Model, load_model
from hemofmu.model.scenarios import models_root
from hemofmu.solve.beat_statistics import ML_S_TO_L_MIN
from hemofmu.studies.cohort import Distribution, load_distributions
from hemofmu.studies.device_spread import device_ranges
from hemofmu.vad.estimated_beats import SAMPLE_STEP, startup_constants
from hemofmu.vad.fault_detector import FaultAlarm
from hemofmu.vad.fault_injections import CLASSES, Injection, detection_beats, injections
from hemofmu.vad.fault_limits import fault_limits
from hemofmu.vad.guarded_beats import GuardedPump
from hemofmu.vad.sensor_set import sensor_set

SCENARIO = "lvad"
SENSORS = "polpdu_driver"
COHORT = "heart_failure_cohort"
DEVICE_SPREAD = 0.2
START = DriverSetting(70.0, 0.45, -40.0)  # the lvad scenario's setting
CONTROL_FROM = 4.0  # s
TAIL = 10.0  # s after the fault exceeds its stated size
COST_WINDOW = 6.0  # s at the end of a run
DETECTION_BEATS = 5.0  # the target: detected within this many pump beats


@dataclass(frozen=True)
class FaultStudyDesign:
    """Patients drawn with `seed`, injection times (s), fault classes (every variant of
    each, or with `one_per_class` its first), the stream's noise scale and seed."""

    patients: int = 3
    times: tuple[float, ...] = (12.0, 17.0)
    classes: tuple[str, ...] = CLASSES
    seed: int = 1
    noise_scale: float = 1.0
    stream_seed: int = 1
    one_per_class: bool = False

    def cases(self) -> list[Injection]:
        """The injections of one patient, in order."""
        if self.one_per_class:
            return [injections(t, (c,))[0] for t in self.times for c in self.classes]
        return [i for t in self.times for i in injections(t, self.classes)]


SMALL = FaultStudyDesign(patients=1, times=(10.0,), one_per_class=True)  # the demo's size


@dataclass
class Patient:
    """One patient's model values, kernel, pump port and start-up constants."""

    index: int
    values: dict[str, float]
    pump: GuardedPump
    fmu: Path
    port: PumpPort
    declared: dict[str, tuple[float, float]] = field(default_factory=dict)


def cohort_patients(base: Model, n: int, seed: int) -> list[tuple[int, Model]]:
    """The first `n` accepted patients of the heart-failure cohort with device spread."""
    drawn = load_distributions(base, models_root() / "studies" / f"{COHORT}.toml")
    spread = {"blocks": ["LVAD"], "spread": {"value": DEVICE_SPREAD, "unit": "1"}}
    drawn += [Distribution(name, "uniform", low, high) for name, (low, high)
              in device_ranges(base, "fault study", spread).items()]
    rng = np.random.default_rng(seed)
    design = np.column_stack([d.draw(rng, 4 * n) for d in drawn])
    accepted = []
    for k, row in enumerate(design):
        try:
            accepted.append((k, base.with_values({d.name: float(x)
                                                  for d, x in zip(drawn, row, strict=True)})))
        except InputError:
            continue  # refused by a declared bound or constraint, as the cohort engine does
        if len(accepted) == n:
            break
    return accepted


def _patient(index: int, model: Model, design: FaultStudyDesign) -> Patient:
    sensors = sensor_set(SENSORS)
    fmu, values = kernel_fmu(model), parameter_values(model)
    port = pump_ports(model.dae)[0]
    p_max = fmi_name(model.dae, f"{port.pump}.driver.P_max")
    constants = startup_constants(fmu, values, port, sensors, p_max, design.stream_seed)
    pump = GuardedPump(p_max, sensors, fault_limits(SENSORS, sensors), constants,
                       design.stream_seed, design.noise_scale)
    runner = FmuInstance(fmu, start_values=values)
    try:
        declared = declared_ranges(runner, port)
    finally:
        runner.close()
    return Patient(index, values, pump, fmu, port, declared)


def guarded_run(patient: Patient, injection: Injection | None, duration: float
                ) -> tuple[ControlRun, list[FaultAlarm]]:
    """One run of the guarded controller with the injection (None: fault-free)."""
    alarms: list[FaultAlarm] = []
    faults = (injection.fault,) if injection is not None else ()
    pump = replace(patient.pump, faults=faults, on_alarm=alarms.append)
    plan = ControlPlan(patient.fmu, (pump.plan(patient.port, START, ControllerSettings()),),
                       duration, CONTROL_FROM, (), patient.values, RECORDED, SAMPLE_STEP)
    return run_pump_control(plan), alarms


def out_of_range(run: ControlRun, declared: dict[str, tuple[float, float]]) -> int:
    """Beats whose setting lies outside the driver's declared ranges."""
    bad = 0
    for beats in run.beats.values():
        for beat in beats:
            s = beat.setting
            for name, value in (("BPM", s.bpm), ("SYS", s.sys), ("P_min", s.p_min)):
                low, high = declared.get(name, (-math.inf, math.inf))
                bad += bool(value < low or value > high) if math.isfinite(low) else 0
    return bad


def haemodynamics(run: ControlRun, end: float) -> dict[str, float]:
    """Mean total systemic flow (L/min) and left-atrial pressure (mmHg) over the last
    COST_WINDOW s before `end`."""
    window = (run.t > end - COST_WINDOW) & (run.t <= end)
    return {"total_flow_l_min": float(np.mean(run.signals["Q_sa"][window]) * ML_S_TO_L_MIN),
            "mean_p_la_mmhg": float(np.mean(run.signals["P_la"][window]))}


def fell_back(run: ControlRun, alarm: FaultAlarm, safe: DriverSetting) -> bool:
    """Every beat from the second onset after the alarm ran at the safe setting (SYS, P_min;
    BPM where the driver sets it)."""
    beats = [b for b in next(iter(run.beats.values())) if b.time > alarm.time]
    later = beats[1:]
    return bool(later) and all(math.isclose(b.setting.sys, safe.sys, rel_tol=1e-6)
                               and math.isclose(b.setting.p_min, safe.p_min, rel_tol=1e-6)
                               and math.isclose(b.setting.bpm, safe.bpm, rel_tol=1e-6)
                               for b in later)


def score(patient: Patient, injection: Injection, run: ControlRun,
          alarms: list[FaultAlarm], reference: ControlRun, end: float) -> dict:
    """One injection run's record (module docstring)."""
    first = alarms[0] if alarms else None
    fault = injection.fault
    detected = (first is not None and first.channel == fault.channel
                and first.time >= fault.start)
    beats = next(iter(run.beats.values()))
    onsets = [b.time for b in beats]
    before = [b for b in beats if b.time <= injection.exceeds_at]
    period = (before[-1] if before else beats[0]).setting.period
    cost, fault_free = haemodynamics(run, end), haemodynamics(reference, end)
    return {
        "patient": patient.index, "fault": injection.label, "class": fault.kind,
        "channel": fault.channel, "start_s": fault.start, "stated_size": injection.size,
        "exceeds_at_s": injection.exceeds_at, "detected": detected,
        "alarm": str(first) if first else "", "alarm_kind": first.kind if first else "",
        "beats_to_detection": (detection_beats(injection, first.time, onsets, period)
                               if detected else math.inf),
        "fallback": bool(first) and fell_back(run, first, patient.pump.limits.safe),
        "out_of_range_beats": out_of_range(run, patient.declared),
        "haemodynamics": cost, "fault_free": fault_free,
        "total_flow_change": cost["total_flow_l_min"] / fault_free["total_flow_l_min"] - 1.0,
        "p_la_change_mmhg": cost["mean_p_la_mmhg"] - fault_free["mean_p_la_mmhg"]}


def run_fault_study(design: FaultStudyDesign = FaultStudyDesign(),
                    progress: Callable[[str], None] | None = None) -> dict:
    """Run the design (module docstring): the per-run records and their summary."""
    base = load_model(SCENARIO)
    records = []
    for index, model in cohort_patients(base, design.patients, design.seed):
        patient = _patient(index, model, design)
        cases = design.cases()
        ends = [i.exceeds_at + TAIL for i in cases]
        reference, alarms = guarded_run(patient, None, max(ends))
        records.append({"patient": index, "fault": "none", "false_alarms": len(alarms),
                        "alarm": str(alarms[0]) if alarms else "",
                        "out_of_range_beats": out_of_range(reference, patient.declared)})
        for injection, end in zip(cases, ends, strict=True):
            run, alarms = guarded_run(patient, injection, end)
            records.append(score(patient, injection, run, alarms, reference, end))
            if progress is not None:
                progress(f"patient {index}: {injection.label} at {injection.fault.start:g} s: "
                         f"{records[-1]['alarm'] or 'no alarm'}")
    return {"design": {**design.__dict__, "scenario": SCENARIO, "sensors": SENSORS,
                       "cohort": COHORT, "device_spread": DEVICE_SPREAD,
                       "start": START.__dict__, "control_from_s": CONTROL_FROM},
            "summary": summarise(records), "runs": records}


def summarise(records: list[dict]) -> dict:
    """Counts per fault class: injections, detected, within DETECTION_BEATS, with the
    fallback, the median and largest beats to detection, the median haemodynamic cost;
    false alarms of the fault-free runs and out-of-range beats of every run."""
    injected = [r for r in records if r["fault"] != "none"]
    per_class = {}
    for kind in sorted({r["class"] for r in injected}):
        rows = [r for r in injected if r["class"] == kind]
        beats = [r["beats_to_detection"] for r in rows if r["detected"]]
        per_class[kind] = {
            "injections": len(rows), "detected": sum(bool(r["detected"]) for r in rows),
            "within_target": sum(bool(r["beats_to_detection"] <= DETECTION_BEATS)
                                 for r in rows),
            "class_matched": sum(r["alarm_kind"] == kind for r in rows if r["detected"]),
            "fallback": sum(bool(r["fallback"]) for r in rows),
            "beats_to_detection_median": float(np.median(beats)) if beats else math.nan,
            "beats_to_detection_max": float(np.max(beats)) if beats else math.nan,
            "total_flow_change_median": float(np.median([r["total_flow_change"]
                                                         for r in rows])),
            "p_la_change_mmhg_median": float(np.median([r["p_la_change_mmhg"] for r in rows]))}
        per_class[kind]["within_target_fraction"] = (per_class[kind]["within_target"]
                                                     / len(rows))
    return {"target_beats": DETECTION_BEATS, "classes": per_class,
            "fault_free_runs": sum(r["fault"] == "none" for r in records),
            "false_alarms": sum(r.get("false_alarms", 0) for r in records),
            "out_of_range_beats": sum(r["out_of_range_beats"] for r in records)}
