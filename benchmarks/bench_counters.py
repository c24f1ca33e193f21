"""CI benchmark of the generated kernel: machine-independent solver counters per simulated
second, per scenario, against a committed baseline; wall-clock ratios alongside.

Each scenario's kernel (the cached FMU of its netlist, every parameter set) runs COUNTED
simulated seconds from its start state in one fmi2DoStep; the FMU's solver statistics
(steps, Newton iterations, factorisations, residual evaluations, mode switches: whatever
`solver.*` statistics the runtime declares) are divided by the simulated time. A counter
more than TOLERANCE above its baseline fails the run (exit 1); one more than TOLERANCE below
prints a reminder to update the baseline (`--write-baseline`). The wall-clock speed of the
kernel, the IDAS reference and svZeroDSolver's coronary case are measured in the same run,
in turn round after round, and written to the JSON as ratios; they never fail the run
(shared machines are noisy).

    python benchmarks/bench_counters.py [--baseline benchmarks/baseline.json]
                                        [--out benchmarks/results] [--write-baseline]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

from bench_speed import (
    SVZEROD_CASES,
    interleaved,
    kernel_job,
    paired_ratio,
    reference_job,
    svzerod_job,
)

from hemofmu.codegen.variables import SOLVER_STATISTICS
from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.fmu.run_fmu import parameter_values
from hemofmu.model import load_model
from hemofmu.output.files import json_writer, write_outputs

SCENARIOS = ("normal", "lhf", "rhf", "cso", "lvad", "lvad_counter", "rvad", "bivad")
COUNTED = 20.0  # s simulated per scenario
TOLERANCE = 0.10
COUNTERS = tuple(name for name, _ in SOLVER_STATISTICS)


def counters_per_second(name: str) -> dict[str, float]:
    """The kernel's solver statistics per simulated second over COUNTED s of a scenario."""
    model = load_model(name)
    runner = FmuInstance(kernel_fmu(model), start_values=parameter_values(model))
    try:
        runner.step_to(COUNTED)
        values = runner.get(list(COUNTERS))
    finally:
        runner.close()
    return {counter: float(value) / COUNTED for counter, value in zip(COUNTERS, values,
                                                                        strict=True)}


def compare(current: dict, baseline: dict) -> tuple[list[str], list[str]]:
    """(regressions beyond TOLERANCE, improvements beyond it), one line each."""
    worse, better = [], []
    for scenario, counts in current.items():
        for counter, value in counts.items():
            base = baseline.get(scenario, {}).get(counter)
            if base is None:
                worse.append(f"{scenario} {counter}: no baseline (run --write-baseline)")
            elif value > base * (1.0 + TOLERANCE):
                worse.append(f"{scenario} {counter}: {value:.1f}/s, baseline {base:.1f}/s "
                             f"(+{100 * (value / base - 1):.0f} %)")
            elif value < base * (1.0 - TOLERANCE):
                better.append(f"{scenario} {counter}: {value:.1f}/s, baseline {base:.1f}/s "
                              f"({100 * (value / base - 1):.0f} %)")
    return worse, better


def wall_clock() -> dict[str, float | str]:
    """x real time of the kernel (normal), IDAS and svZeroDSolver's coronary case (when its
    case file is in benchmarks/svzerod_cases), timed in turn (bench_speed.interleaved), and
    the ratios (medians of the ratios within a round)."""
    model = load_model("normal")
    case = "closedLoopHeart_withCoronaries"
    jobs = {"kernel": (kernel_job(kernel_fmu(model), parameter_values(model)), 3),
            "idas": (reference_job(), 1)}
    if (SVZEROD_CASES / f"{case}.json").exists():
        jobs["svzerod"] = (svzerod_job(case, 1000), 3)
    speeds = interleaved(jobs)
    report: dict[str, float | str] = {
        "kernel_normal": statistics.median(speeds["kernel"]),
        "idas_reference_normal": statistics.median(speeds["idas"]),
        "kernel_over_idas": paired_ratio(speeds["kernel"], speeds["idas"])}
    if "svzerod" not in speeds:
        return {**report, "svzerod": f"not timed: {SVZEROD_CASES / case}.json not found"}
    return {**report, "svzerod_coronary_1000pts": statistics.median(speeds["svzerod"]),
            "kernel_over_svzerod": paired_ratio(speeds["kernel"], speeds["svzerod"])}


def main() -> int:
    """Count, compare with the baseline, time; write bench_counters.json; exit 1 if worse."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--baseline", default="benchmarks/baseline.json")
    parser.add_argument("--out", default="benchmarks/results")
    parser.add_argument("--write-baseline", action="store_true")
    args = parser.parse_args()
    current = {name: counters_per_second(name) for name in SCENARIOS}
    baseline_path = Path(args.baseline)
    if args.write_baseline:
        baseline_path.write_text(json.dumps(current, indent=2, sort_keys=True) + "\n")
        print(f"wrote {baseline_path}")
    baseline = json.loads(baseline_path.read_text()) if baseline_path.exists() else {}
    worse, better = compare(current, baseline)
    report = {"simulated_seconds": COUNTED, "tolerance": TOLERANCE, "counters": current,
              "regressions": worse, "improvements": better, "wall_clock": wall_clock()}
    write_outputs(Path(args.out), {"bench_counters.json": json_writer(report)})
    print(json.dumps(report["wall_clock"], indent=2))
    for line in better:
        print(f"better than the baseline, update it (--write-baseline): {line}")
    for line in worse:
        print(f"REGRESSION: {line}")
    print(f"kernel counters: {len(worse)} regressions, {len(better)} improvements beyond "
          f"{TOLERANCE:.0%} of {baseline_path}")
    return 1 if worse else 0


if __name__ == "__main__":
    sys.exit(main())
