"""The kernel's compute time per period (JSON): each unit of the hybrid loop stepped by the C
runner back to back (no clock, no socket), its inputs replayed from the in-process coupling
(fmu/coupling.py, 1 ms exchanges), with the kernel's real-time mode off (the default FMU) and
on (solver.realtime = 1).

Per unit and mode: the compute time of a period (set the inputs, step, get the outputs) on
the monotonic clock and in CPU time of the runner's thread (which leaves out the time the
scheduler gave other processes: on a loaded machine the clock's tail is theirs), and of the
step alone, p50/p99/p99.9/max in us; the same with the refresh of the new inputs (the
consistent-mode check of hm_refresh, timed by an fmi2GetReal of nothing before the step)
timed apart; the same with the inputs held (no refresh: what changing inputs cost); the
kernel's real-time bound hits. The issue's figures are over 10 minutes of periods:

    python benchmarks/bench_rt_kernel.py --duration 600
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from hemofmu.fmu.coupling import Fmus, run_coupled
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.model import load_model
from hemofmu.model.scenarios import UNITS
from hemofmu.output.files import json_writer, write_outputs
from hemofmu.realtime.c_runner import COptions, free_run
from hemofmu.realtime.record import PeriodRecord

QUANTILES = (("p50", 50), ("p99", 99), ("p99.9", 99.9), ("max", 100))


def percentiles(record: PeriodRecord, column: str) -> dict[str, float]:
    """Percentiles (us) of one ns column, the first period (no step) left out."""
    values = record.column(column)[1:] / 1e3
    values = values[np.isfinite(values)]
    return {label: round(float(np.percentile(values, q)), 3) if values.size else float("nan")
            for label, q in QUANTILES}


def unit_figures(fmu: Path, inputs: dict[str, np.ndarray], outputs: list[str], rate: int,
                 periods: int) -> dict[str, dict]:
    """Both modes of one unit: changing inputs, the refresh apart, inputs held."""
    held = {name: values[:1] for name, values in inputs.items()}
    figures = {}
    for mode, realtime in (("default", False), ("realtime", True)):
        options = COptions(realtime_kernel=realtime)
        started = time.monotonic()
        changing = free_run(fmu, inputs, outputs, rate, periods, options)
        split = free_run(fmu, inputs, outputs, rate, periods, options, split=True)
        constant = free_run(fmu, held, outputs, rate, periods, options)
        figures[mode] = {
            "compute_us": percentiles(changing, "compute_ns"),
            "compute_cpu_us": percentiles(changing, "cpu_ns"),
            "step_us": percentiles(changing, "step_ns"),
            "split_refresh_us": percentiles(split, "refresh_ns"),
            "split_step_us": percentiles(split, "step_ns"),
            "inputs_held_compute_us": percentiles(constant, "compute_ns"),
            "inputs_held_compute_cpu_us": percentiles(constant, "cpu_ns"),
            "bound_hits": float(changing.column("bound_hits")[-1]),
            "wall_s": round(time.monotonic() - started, 1)}
    return figures


def main() -> None:
    """Record the inputs once, then measure each unit in both modes."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=600.0, help="periods' worth, s")
    parser.add_argument("--rate", type=int, default=1000, help="Hz")
    parser.add_argument("--record", type=float, default=10.0, help="coupling replayed, s")
    parser.add_argument("--out", default="benchmarks/realtime_results")
    args = parser.parse_args()
    patient = kernel_fmu(load_model("lhf_vad_ports", folder=UNITS))
    pump = kernel_fmu(load_model("polvad", folder=UNITS))
    coupled = run_coupled(Fmus(patient, pump, monolithic=patient), args.record, 1 / args.rate,
                          1)
    periods = round(args.duration * args.rate) + 1
    load_average = os.getloadavg()
    units = {
        "lhf_vad_ports": unit_figures(patient, {"Q_vad_inlet": -coupled["Q_in"],
                                                "Q_vad_outlet": coupled["Q_out"]},
                                      ["P_la", "P_as"], args.rate, periods),
        "polvad": unit_figures(pump, {"P_in": coupled["P_la"],
                                      "P_out": coupled["P_as"]},
                               ["Q_in", "Q_out"], args.rate, periods)}
    report = {"rate_hz": args.rate, "periods": periods, "inputs_replayed_s": args.record,
              "cores": os.cpu_count(), "load_average_1_5_15_before": load_average,
              "load_average_1_5_15_after": os.getloadavg(), "units": units}
    write_outputs(Path(args.out), {"bench_rt_kernel.json": json_writer(report)})
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
