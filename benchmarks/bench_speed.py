"""Speed benchmark, side by side in one run: FMU kernel, fmpy, CasADi IDAS, svZeroDSolver.

Figures are simulated seconds per wall second (x real time) of the `normal` scenario (and
the kernel of `lvad`, the same loop with the POLVAD; the kernels at their default fixed
2 ms steps and with error control on (steps 1e-5 to 10 ms), with their solver counters), each
the median of several repeats (min and max reported, so the noise of a shared machine is
visible), the jobs run in turn round after round, plus the ratios between them (medians of
the ratios within a round), the FMU build time and the memory of one instance,
and the accuracy of both kernel settings against IDAS at rtol 1e-9 (beat indices on a
0.25 ms output grid and on the default 2 ms one, states at a beat start).

    python benchmarks/bench_speed.py [--out benchmarks/results] [--repeats 5]
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import platform
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import svzerod
from fmpy import simulate_fmu

from hemofmu.codegen.build import build_fmu
from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.kernel_fmu import kernel_fmu, scenario_spec
from hemofmu.fmu.run_fmu import parameter_values
from hemofmu.fmu.run_fmu import run_fmu as simulate_kernel
from hemofmu.model import load_model
from hemofmu.output.files import json_writer, write_outputs
from hemofmu.output.locked import NOT_LOCKED
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.indices import summarize
from hemofmu.solve.reference import run_reference

# svZeroDSolver's two closed-loop test cases (BSD licence beside them), kept in the repository
# so that every clone times them
SVZEROD_CASES = Path(__file__).resolve().parent / "svzerod_cases"
SIMULATED = 60.0  # s of the normal scenario per timing
ADAPTIVE = {"solver.step_min": 1e-5, "solver.step_max": 1e-2}
ACCURACY_SECONDS = 8.0  # 10 beats at 75 bpm: ends on a beat start
FINE_GRID = 2.5e-4  # s: the output grid on which kernel and IDAS indices are compared
COUNTERS = ("solver.steps", "solver.newton_iterations", "solver.factorizations",
            "solver.mode_switches")


Job = Callable[[], tuple[float, float]]


def stopwatch(work: Callable[[], float]) -> tuple[float, float]:
    """(simulated seconds returned by `work`, wall seconds it took)."""
    start = time.perf_counter()
    simulated = work()
    return simulated, time.perf_counter() - start


def summary(speeds: list[float]) -> dict[str, float]:
    """x real time as median, min, max and relative spread of repeated runs."""
    median = statistics.median(speeds)
    return {"x_real_time": median, "min": min(speeds), "max": max(speeds),
            "spread": (max(speeds) - min(speeds)) / median, "repeats": len(speeds)}


def interleaved(jobs: dict[str, tuple[Job, int]]) -> dict[str, list[float]]:
    """x real time of each run of each job (name: (job, repeats)), the jobs in turn round
    after round (a job with fewer repeats only in the first rounds), so that a slow phase
    of a shared machine hits every job alike rather than the ones timed during it."""
    speeds: dict[str, list[float]] = {name: [] for name in jobs}
    for round_ in range(max(repeats for _, repeats in jobs.values())):
        for name, (job, repeats) in jobs.items():
            if round_ < repeats:
                simulated, wall = job()
                speeds[name].append(simulated / wall)
    return speeds


def paired_ratio(faster: list[float], slower: list[float]) -> float:
    """Median over rounds of the ratio of two interleaved jobs' speeds in the same round."""
    return statistics.median(a / b for a, b in zip(faster, slower, strict=False))


def kernel_job(fmu: Path, start_values: dict[str, float] | None = None) -> Job:
    """One fmi2DoStep over SIMULATED seconds (the compiled kernel alone, after init)."""
    def job() -> tuple[float, float]:
        runner = FmuInstance(fmu, start_values=start_values)
        figures = stopwatch(lambda: runner.step_to(SIMULATED) or SIMULATED)
        runner.close()
        return figures
    return job


def kernel_counters(fmu: Path, settings: dict[str, float] | None = None) -> dict[str, float]:
    """The solver statistics per simulated second of one SIMULATED-second fmi2DoStep."""
    runner = FmuInstance(fmu, start_values=settings)
    runner.step_to(SIMULATED)
    values = runner.get(list(COUNTERS)) / SIMULATED
    runner.close()
    return {f"{name}_per_s": float(v) for name, v in zip(COUNTERS, values, strict=True)}


def fmpy_job(fmu: Path) -> Job:
    """fmpy.simulate_fmu in co-simulation with a 10 ms output interval (all of it)."""
    def work() -> float:
        simulate_fmu(str(fmu), fmi_type="CoSimulation", stop_time=SIMULATED,
                     output_interval=0.01, output=["P_as", "P_lv", "Q_ao"])
        return SIMULATED
    return lambda: stopwatch(work)


def reference_job() -> Job:
    """The CasADi IDAS reference solver with located valve events."""
    model = load_model("normal")

    def work() -> float:
        run_reference(model, Experiment(duration=SIMULATED, until_periodic=False))
        return SIMULATED
    return lambda: stopwatch(work)


def svzerod_job(case: str, points_per_cycle: int) -> Job:
    """svZeroDSolver on one of its own closed-loop heart cases (set-up and run)."""
    config = json.loads((SVZEROD_CASES / f"{case}.json").read_text())
    config = copy.deepcopy(config)
    config["simulation_parameters"]["number_of_time_pts_per_cardiac_cycle"] = points_per_cycle

    cycles = config["simulation_parameters"]["number_of_cardiac_cycles"]
    period = config["closed_loop_blocks"][0]["cardiac_cycle_period"]

    def work() -> float:
        svzerod.Solver(config).run()
        return cycles * period  # it integrates every cycle; its result holds only the last
    return lambda: stopwatch(work)


def worst_deviation(found: dict, expected: dict) -> tuple[float, str, dict[str, float]]:
    """Largest relative deviation of the beat indices `found` from `expected`, its index,
    and the absolute differences of the blood-volume drifts (near 0, compared absolutely)."""
    worst, where, drift = 0.0, "", {}
    for key, value in expected.items():
        if key in NOT_LOCKED or isinstance(value, bool | str):
            continue
        if key.endswith("_drift_ml"):
            drift[key] = abs(found[key] - value)
            continue
        deviation = abs(found[key] - value) / max(abs(value), 1e-12)
        if deviation > worst:
            worst, where = deviation, key
    return worst, where, drift


def index_deviation(name: str, settings: dict[str, float]) -> dict[str, float | str]:
    """Largest relative deviation of the kernel's beat indices (last beat of
    ACCURACY_SECONDS s of scenario `name`) from the IDAS reference's at rtol 1e-9, both on
    the same fine output grid (FINE_GRID), and on the default 2 ms grid. The grid indices
    (means by the trapezoid rule, extrema, the diastolic share) carry the grid's sampling
    error, and the reference's output also holds its located event instants, the kernel's
    (communication points) does not; so the fine grid measures the solver, the default
    grid what a default run reports."""
    model = load_model(name)
    report: dict[str, float | str] = {}
    for label, interval in (("", FINE_GRID), ("_default_grid", Experiment.output_interval)):
        experiment = Experiment(duration=ACCURACY_SECONDS, until_periodic=False,
                                output_interval=interval)
        kernel = summarize(simulate_kernel(model, kernel_fmu(model), experiment, None, settings),
                           model.dae.index_groups)
        reference = summarize(run_reference(model, experiment), model.dae.index_groups)
        worst, where, drift = worst_deviation(kernel, reference)
        report |= {f"max_relative_index_deviation{label}": worst, f"at{label}": where,
                   f"drift_difference_ml{label}": drift}
    return report


def beat_start_error(name: str, settings: dict[str, float]) -> float:
    """Largest state error |x - x_ref| / (1 + |x_ref|) of the kernel after ACCURACY_SECONDS
    s (a beat start) of one fmi2DoStep, against IDAS at rtol 1e-9."""
    model = load_model(name)
    reference = run_reference(model, Experiment(duration=ACCURACY_SECONDS, until_periodic=False))
    expected = np.array([reference.signals[x][-1] for x in model.dae.x_names])
    runner = FmuInstance(kernel_fmu(model), start_values={**parameter_values(model), **settings})
    runner.step_to(ACCURACY_SECONDS)
    states = runner.get(model.dae.x_names)
    runner.close()
    return float(np.max(np.abs(states - expected) / (1.0 + np.abs(expected))))


def accuracy(settings: dict[str, float]) -> dict[str, dict]:
    """Beat indices and beat-start states of `normal` and `lvad` against IDAS (targets:
    indices within 0.1 %, states within 1e-5 relative)."""
    return {name: {**index_deviation(name, settings),
                   "beat_start_state_error": beat_start_error(name, settings)}
            for name in ("normal", "lvad")}


def rss_kib() -> int:
    """Resident set size of this process (KiB)."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def instance_memory(fmu: Path, count: int = 50) -> dict[str, float]:
    """Memory of one FMU instance: RSS growth per instance and the serialized state size."""
    first = FmuInstance(fmu)
    state_bytes = len(first.slave.serializeFMUstate(first.slave.getFMUstate()))
    before = rss_kib()
    runners = [FmuInstance(fmu, f"i{k}") for k in range(count)]
    per_instance = (rss_kib() - before) / count
    for runner in [first, *runners]:
        runner.close()
    return {"rss_growth_kib_per_instance": per_instance, "fmu_state_bytes": state_bytes,
            "note": "RSS growth includes fmpy's Python-side objects per instance"}


def main() -> None:
    """Measure everything in one run and write bench_speed.json."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        start = time.perf_counter()
        fmu = build_fmu(scenario_spec(load_model("normal")), Path(scratch) / "normal.fmu")
        build_seconds = time.perf_counter() - start
        lvad = build_fmu(scenario_spec(load_model("lvad")), Path(scratch) / "lvad.fmu")
        half = max(1, args.repeats // 2)
        speeds = interleaved({
            "kernel_one_dostep_60s": (kernel_job(fmu), args.repeats),
            "kernel_adaptive_one_dostep_60s": (kernel_job(fmu, ADAPTIVE), args.repeats),
            "kernel_lvad_one_dostep_60s": (kernel_job(lvad), args.repeats),
            "kernel_lvad_adaptive_one_dostep_60s": (kernel_job(lvad, ADAPTIVE), args.repeats),
            "fmpy_simulate_fmu_cs_10ms": (fmpy_job(fmu), args.repeats),
            "casadi_idas_reference": (reference_job(), half),
            "svzerod_closed_loop_coronary_1000pts": (
                svzerod_job("closedLoopHeart_withCoronaries", 1000), args.repeats),
            "svzerod_closed_loop_single_vessel_1000pts": (
                svzerod_job("closedLoopHeart_singleVessel", 1000), args.repeats),
        })
        counters = {"normal": kernel_counters(fmu),
                    "normal_adaptive": kernel_counters(fmu, ADAPTIVE),
                    "lvad": kernel_counters(lvad),
                    "lvad_adaptive": kernel_counters(lvad, ADAPTIVE)}
        memory = instance_memory(fmu)
    errors = {"fixed_2ms": accuracy({}), "adaptive": accuracy(ADAPTIVE)}
    figures = {name: summary(values) for name, values in speeds.items()}
    kernel = speeds["kernel_one_dostep_60s"]
    ratios = {f"kernel_over_{key}": paired_ratio(kernel, values)
              for key, values in speeds.items() if not key.startswith("kernel_")}
    for name, fixed in (("normal", "kernel_one_dostep_60s"),
                        ("lvad", "kernel_lvad_one_dostep_60s")):
        adaptive = fixed.replace("one_dostep", "adaptive_one_dostep")
        ratios[f"{name}_adaptive_over_fixed_2ms"] = paired_ratio(speeds[adaptive], speeds[fixed])
    report = {"machine": {"python": platform.python_version(), "cpu_count": os.cpu_count(),
                          "processor": platform.processor() or platform.machine()},
              "scenario": "normal", "simulated_seconds_per_timing": SIMULATED,
              "fmu_build_seconds": build_seconds, "speed": figures, "ratios": ratios,
              "solver_counters": counters,
              "accuracy_against_idas_rtol_1e-9": {"simulated_seconds": ACCURACY_SECONDS,
                                                  **errors},
              "memory": memory}
    write_outputs(Path(args.out), {"bench_speed.json": json_writer(report)})
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
