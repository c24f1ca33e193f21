"""The vad-bench's control part (issue 22 point 5, over the cohort): each patient's pump
under the per-beat controller, fed with the monitor's truth and with the driver-side
estimator, against that patient's best fixed setting found by a sweep.

Per patient (one Dask task, the plant FMU and the patient's values of the design):

    best fixed setting: hemofmu.fmu.fixed_setting_sweep over SWEEP_SYS, each at its highest
      rate that fills and empties on every judged beat (P_min FAILING's), the monitor judging;
      the demo's resolution (0.025 in SYS, bisection to about 1 /min): 105 trials of 25 s
      per patient (a coarser sweep finds a lower best and flatters the controller: at 0.05
      and 2 /min, one patient's truth-fed controller came out 2.3 % above its "best")
    truth-fed run: FAILING open loop, the controller on from CONTROL_FROM s, DURATION s
    estimate-fed run: the same, the controller reading hemofmu.vad.estimated_beats (start-up
      manoeuvre first, on a fresh instance; sensors at 1 kHz, the master step 1 ms)

The controlled output of a run is the mean outflow-cannula flow (the truth, recorded beside
the control path) over its last JUDGED s; the traces keep the pump's settings per beat and
that flow in TRACE_STEP means. The experiment is today's (hemofmu.demo.pump_control: 95 bpm,
55 % systole, -40 mmHg, control at 20 s) at rest, without the exercise step.
"""

from __future__ import annotations

import hashlib
import tempfile
import time
from dataclasses import replace
from functools import cache
from pathlib import Path

import numpy as np

from hemofmu.codegen.variables import fmi_name
from hemofmu.fmu.beat_source import pump_ports
from hemofmu.fmu.fixed_setting_sweep import RateSearch, SweepCase, best_fixed_setting
from hemofmu.fmu.pump_control_loop import ControlPlan, ControlRun, PumpPlan, run_pump_control
from hemofmu.fmu.pump_controller import ControllerSettings, DriverSetting
from hemofmu.fmu.run_fmu import parameter_values
from hemofmu.solve.beat_statistics import ML_S_TO_L_MIN
from hemofmu.studies.engine import Job, worker_instance
from hemofmu.studies.vad_bench_design import PUMP, BenchPatient
from hemofmu.vad.estimated_beats import SAMPLE_STEP, estimated_source, startup_constants
from hemofmu.vad.sensor_set import sensor_set

FAILING = DriverSetting(bpm=95.0, sys=0.55, p_min=-40.0)
CONTROL_FROM = 20.0  # s
DURATION = 80.0  # s
JUDGED = 10.0  # s: the controlled output is the mean outflow over the run's last JUDGED s
SWEEP_SYS = tuple(np.round(np.arange(0.25, 0.601, 0.025), 3))  # as the demo's sweep
SWEEP_WARMUP = DriverSetting(bpm=60.0, sys=0.4, p_min=-40.0)
TRACE_STEP = 5.0  # s: several pump beats (1-s means alias the beats)
SOURCES = ("truth", "estimate")


@cache
def fmu_file(fmu: bytes) -> Path:
    """The FMU's bytes as a file of this worker process (written once)."""
    folder = Path(tempfile.mkdtemp(prefix="hemofmu-bench-"))
    path = folder / f"{hashlib.sha256(fmu).hexdigest()[:12]}.fmu"
    path.write_bytes(fmu)
    return path


def run_summary(run: ControlRun) -> dict:
    """Controlled output (L/min), the traces and the commands of one run."""
    flow = run.signals["Q_out"]
    judged = run.t > run.t[-1] - JUDGED
    edges = np.arange(0.0, run.t[-1] + TRACE_STEP, TRACE_STEP)
    which = np.digitize(run.t, edges)
    trace = [float(np.mean(flow[which == k]) * ML_S_TO_L_MIN) for k in range(1, len(edges))
             if np.any(which == k)]
    beats = run.beats[PUMP]
    return {"output_l_min": float(np.mean(flow[judged]) * ML_S_TO_L_MIN),
            "trace_t": [float(t) for t in edges[1:len(trace) + 1]], "trace_l_min": trace,
            "beat_t": [b.time for b in beats],
            "bpm": [b.setting.bpm for b in beats], "sys": [b.setting.sys for b in beats],
            "p_min": [b.setting.p_min for b in beats],
            "clamped_commands": sum("asked, outside" in line for line in run.log[PUMP])}


def control_patient(patient: BenchPatient, fmu: bytes, job: Job) -> dict:
    """The best fixed setting and both controlled runs of one patient (a Dask task)."""
    start = time.perf_counter()
    base, _, _ = worker_instance(job, fmu)
    model = base.with_values(patient.values)
    path, values = fmu_file(fmu), parameter_values(model)
    port = next(p for p in pump_ports(model.dae) if p.pump == PUMP)
    best = best_fixed_setting(SweepCase(path, port, SWEEP_WARMUP, values),
                              RateSearch(FAILING.p_min), SWEEP_SYS)
    plan = ControlPlan(path, (PumpPlan(port, FAILING, ControllerSettings()),), DURATION,
                       CONTROL_FROM, (), values)
    sensors = sensor_set("polpdu_driver")
    constants = startup_constants(path, values, port, sensors,
                                  fmi_name(model.dae, f"{PUMP}.driver.P_max"), patient.seed)
    estimated = replace(plan, pumps=(replace(plan.pumps[0], source=estimated_source(
        sensors, constants, patient.seed)),), step=SAMPLE_STEP)
    runs = {"truth": run_summary(run_pump_control(plan)),
            "estimate": run_summary(run_pump_control(estimated))}
    return {"patient": patient.index, "plant": patient.plant,
            "best_fixed_l_min": best.pump_output if best else None,
            "best_fixed_setting": [best.setting.bpm, best.setting.sys, best.setting.p_min]
            if best else None, "runs": runs,
            "constants_ml": [constants.fill_volume, constants.stroke],
            "wall_s": time.perf_counter() - start}


def control_scores(results: list[dict]) -> dict:
    """Per source: each patient's controlled output against its best fixed setting
    (relative gap), median and range; and the estimate-fed against the truth-fed."""
    scored = [r for r in results if r["best_fixed_l_min"]]
    report = {"patients": len(results), "with_a_full_fixed_setting": len(scored)}
    for source in SOURCES:
        gaps = [r["runs"][source]["output_l_min"] / r["best_fixed_l_min"] - 1.0 for r in scored]
        report[source] = {"gap_to_best_fixed_median": float(np.median(gaps)) if gaps else None,
                          "gap_min": float(np.min(gaps)) if gaps else None,
                          "gap_max": float(np.max(gaps)) if gaps else None,
                          "clamped_commands": sum(r["runs"][source]["clamped_commands"]
                                                  for r in results)}
    ratio = [r["runs"]["estimate"]["output_l_min"] / r["runs"]["truth"]["output_l_min"] - 1.0
             for r in results]
    report["estimate_vs_truth_median"] = float(np.median(ratio)) if ratio else None
    return report
