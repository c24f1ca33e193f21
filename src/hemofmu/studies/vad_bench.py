"""`hemofmu vad-bench`: the driver-side beat estimator scored against the truth over the
design (hemofmu.studies.vad_bench_design) on the study engine's Dask client.

One task per patient (hemofmu.studies.vad_bench_run): the plant's FMU is built once on the
client and its bytes scattered; each worker keeps one instance (hemofmu.studies.engine). A
finished patient is written to OUT/patients/ at once, so an interrupted run resumes from the
patients already there (OUT/design.json holds the design's digest; another design in the
same folder is refused). Outputs in OUT: vad_bench.json (design, counts, cost, the scores
per noise level), beats.csv (every scored beat: setting, truth, estimate), the figures
(confusion.png, bland_altman.png, noise.png); with `control` patients, the control part
(hemofmu.studies.vad_bench_control, results in OUT/control/) and control_traces.png.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import pandas as pd
from distributed import as_completed

from hemofmu.errors import InputError
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.model import load_model
from hemofmu.output.progress import Interrupted, bar, stage
from hemofmu.studies.engine import Job, dask_client, worker_instance
from hemofmu.studies.vad_bench_control import control_patient, control_scores
from hemofmu.studies.vad_bench_design import PLANT, PLANT_FOLDER, BenchDesign, BenchPatient
from hemofmu.studies.vad_bench_output import plot_bench, plot_control
from hemofmu.studies.vad_bench_run import (
    SETTLE_TIME,
    STARTUP_BEATS,
    beat_plan,
    estimate_recording,
    record_patient,
)
from hemofmu.studies.vad_bench_score import beat_rows, bench_scores
from hemofmu.vad.sensor_set import sensor_set
from hemofmu.vad.startup import STARTUP_SETTINGS

SENSORS = "polpdu_driver"
PATIENTS, CONTROL = "patients", "control"
JOB = Job(PLANT, (), (), folder=PLANT_FOLDER)


@dataclass(frozen=True)
class Engine:
    """Where the tasks run: a scheduler address, a LocalCluster of `workers` (None: one per
    core), or this process (workers 0)."""

    scheduler: str | None
    workers: int | None
    show_progress: bool = True


def bench_patient(patient: BenchPatient, fmu: bytes, design: BenchDesign) -> dict:
    """One patient's run and its scored beats at every noise level (a Dask task)."""
    start = time.perf_counter()
    base, runner, _ = worker_instance(JOB, fmu)
    sensors = sensor_set(SENSORS)
    plan = beat_plan(design, patient)
    result = {"patient": patient.index, "plant": patient.plant, "planned_beats": len(plan),
              "notes": {}, "rows": []}
    try:
        model = base.with_values(patient.values)
    except InputError as exc:
        return {**result, "status": "refused", "message": exc.message, "beats_run": 0,
                "simulated_s": 0.0, "wall_s": time.perf_counter() - start}
    recording = record_patient(runner, model, plan, sensors.sample_rate)
    startup = len(STARTUP_SETTINGS) * STARTUP_BEATS
    for noise in design.noise_levels:
        estimates, note = estimate_recording(recording, sensors, noise, patient.seed, startup)
        if note:
            result["notes"][f"{noise:g}"] = note
        result["rows"] += beat_rows(recording, plan, estimates, patient, noise)
    simulated = float(recording.times[-1] - SETTLE_TIME) if len(recording.times) else 0.0
    return {**result, "status": recording.status, "message": recording.message,
            "beats_run": len(recording.latches), "simulated_s": SETTLE_TIME + simulated,
            "wall_s": time.perf_counter() - start}


def prepared(out: Path, design: BenchDesign) -> Path:
    """OUT/patients, with OUT/design.json written or checked (resume only the same design)."""
    folder = out / PATIENTS
    folder.mkdir(parents=True, exist_ok=True)
    path = out / "design.json"
    record = {"digest": design.digest(), **asdict(design)}
    if path.exists() and json.loads(path.read_text()).get("digest") != design.digest():
        raise InputError(str(path), "digest", "this folder holds another design: use another "
                                              "--out or remove it")
    path.write_text(json.dumps(record, indent=1))
    return folder


def patient_path(folder: Path, index: int) -> Path:
    """The result file of one patient."""
    return folder / f"patient_{index:03d}.json"


def write_result(folder: Path, result: dict) -> None:
    """One patient's result, written whole (through a .part file)."""
    path = patient_path(folder, result["patient"])
    path.with_suffix(".part").write_text(json.dumps(result))
    path.with_suffix(".part").rename(path)


def run_tasks(task: Callable[..., dict], patients: tuple[BenchPatient, ...], folder: Path,
              engine: Engine, extra: tuple = ()) -> None:
    """`task(patient, fmu bytes, *extra)` for every patient without a result file in
    `folder`, one Dask task each (in this process with workers 0 and no scheduler); each
    result written when done."""
    folder.mkdir(parents=True, exist_ok=True)
    pending = [p for p in patients if not patient_path(folder, p.index).exists()]
    if len(pending) < len(patients):
        stage(f"vad-bench: reused {len(patients) - len(pending)} patients from {folder}")
    if not pending:
        return
    fmu = kernel_fmu(load_model(PLANT, folder=PLANT_FOLDER))
    if engine.workers == 0 and not engine.scheduler:
        for patient in pending:  # in this process (the demo's small design, tests)
            write_result(folder, task(patient, fmu.read_bytes(), *extra))
        return
    try:
        with dask_client(engine.scheduler, engine.workers) as client:
            stage(f"vad-bench {folder.name}: {len(pending)} patients on "
                  f"{engine.scheduler or 'a LocalCluster'}")
            shared = client.scatter(fmu.read_bytes(), broadcast=True)
            futures = [client.submit(task, p, shared, *extra, pure=False) for p in pending]
            with bar(total=len(pending), desc=f"vad-bench {folder.name}", unit="patient",
                     enabled=engine.show_progress) as progress:
                for future in as_completed(futures):
                    write_result(folder, future.result())
                    progress.update(1)
    except KeyboardInterrupt:
        kept = sum(patient_path(folder, p.index).exists() for p in patients)
        raise Interrupted(f"{kept} of {len(patients)} patients kept in {folder}") from None


def counts(results: list[dict], design: BenchDesign) -> dict:
    """Patients by status, beats planned and run, numerical failures."""
    statuses = [r["status"] for r in results]
    planned = sum(r["planned_beats"] for r in results)
    run = sum(r["beats_run"] for r in results)
    return {"patients": len(results), **{s: statuses.count(s) for s in ("ok", "failed",
                                                                         "refused")},
            "settings": len(design.settings), "noise_levels": list(design.noise_levels),
            "pump_beats_planned": planned, "pump_beats_run": run,
            "scored_beats_per_noise": sum(len(r["rows"]) for r in results)
            // max(len(design.noise_levels), 1),
            "failed_fraction_of_beats": (planned - run) / planned if planned else None,
            "failures": {r["patient"]: r["message"] for r in results if r["status"] != "ok"},
            "calibration_notes": {r["patient"]: r["notes"] for r in results if r["notes"]}}


def run_vad_bench(design: BenchDesign, out: Path, scheduler: str | None = None,
                  workers: int | None = None, show_progress: bool = True,
                  control: int = 0) -> dict:
    """Run the design (and the control part on its first `control` patients), write
    OUT/vad_bench.json, beats.csv and the figures; the report."""
    start = time.perf_counter()
    engine = Engine(scheduler, workers, show_progress)
    folder = prepared(out, design)
    run_tasks(bench_patient, design.patients, folder, engine, (design,))
    results = [json.loads(patient_path(folder, p.index).read_text()) for p in design.patients]
    frame = pd.DataFrame([row for r in results for row in r["rows"]])
    report = {"design": {"digest": design.digest(), "settings": len(design.settings),
                         "patients": len(design.patients), "settle_beats": design.settle,
                         "scored_beats": design.scored, "seed": design.seed,
                         "sensors": SENSORS},
              "counts": counts(results, design),
              "scores": bench_scores(frame) if len(frame) else {}}
    frame.to_csv(out / "beats.csv", index=False, float_format="%.6g")
    if len(frame):
        plot_bench(frame, report["scores"], out)
    report["cost"] = {"estimator_wall_s": round(time.perf_counter() - start, 1),
                      "estimator_task_wall_s": round(sum(r["wall_s"] for r in results), 1),
                      "simulated_s": round(sum(r["simulated_s"] for r in results), 1),
                      "workers": workers or (None if scheduler else os.cpu_count())}
    if control:
        begun = time.perf_counter()
        patients = design.patients[:control]
        run_tasks(control_patient, patients, out / CONTROL, engine, (JOB,))
        controlled = [json.loads(patient_path(out / CONTROL, p.index).read_text())
                      for p in patients]
        report["control"] = control_scores(controlled)
        plot_control(controlled, out / "control_traces.png")
        report["cost"]["control_wall_s"] = round(time.perf_counter() - begun, 1)
    report["cost"]["wall_s"] = round(time.perf_counter() - start, 1)
    (out / "vad_bench.json").write_text(json.dumps(report, indent=1))
    return report
