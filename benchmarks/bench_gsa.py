"""Study engine throughput (issue 12 point 7): the same 200 samples of `normal` (default ranges,
uniform at random) as a plain serial loop on one FMU instance, and on a Dask LocalCluster with
1 and 2 single-threaded workers; samples per second and Dask's overhead (JSON).

The Dask times include starting the cluster and each worker's model load; `*_run_s` leaves
the cluster start out. On a machine shared with other jobs the numbers are noisy: the load
average at the start is recorded.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.fmu.run_fmu import parameter_values
from hemofmu.model import load_model
from hemofmu.output.files import json_writer, write_outputs
from hemofmu.studies.engine import Job, dask_client, run_design
from hemofmu.studies.ranges import load_ranges
from hemofmu.studies.sample_run import run_sample
from hemofmu.studies.study_options import DEFAULT_INDICES


def design(n: int, seed: int) -> tuple[tuple[str, ...], np.ndarray]:
    """N samples uniform in the default ranges of `normal`."""
    ranges = load_ranges(load_model("normal"), None)
    unit = np.random.default_rng(seed).random((n, len(ranges)))
    low = np.array([r.lower for r in ranges])
    high = np.array([r.upper for r in ranges])
    return tuple(r.name for r in ranges), low + unit * (high - low)


def serial(names: tuple[str, ...], values: np.ndarray) -> float:
    """Wall time (s) of a plain loop over the samples on one FMU instance."""
    started = time.perf_counter()
    model = load_model("normal")
    messages: list[str] = []
    runner = FmuInstance(kernel_fmu(model), start_values=parameter_values(model), messages=messages)
    for row in values:
        run_sample(runner, messages, model, dict(zip(names, row, strict=True)), DEFAULT_INDICES)
    runner.close()
    return time.perf_counter() - started


def on_dask(names: tuple[str, ...], values: np.ndarray, workers: int) -> dict[str, float]:
    """Wall times (s) on a LocalCluster of `workers`: total, and the run without the start."""
    started = time.perf_counter()
    with dask_client(None, workers) as client:
        up = time.perf_counter()
        with tempfile.TemporaryDirectory() as folder:
            run_design(Job("normal", names, DEFAULT_INDICES), values, Path(folder),
                       scheduler=client.scheduler.address, chunk_size=10, show_progress=False)
        done = time.perf_counter()
    return {"total_s": done - started, "run_s": done - up, "cluster_start_s": up - started}


def main() -> None:
    """Run the three variants and write bench_gsa.json into --out."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--n", type=int, default=200)
    parser.add_argument("--out", default="benchmarks/results")
    args = parser.parse_args()
    names, values = design(args.n, seed=5)
    load = os.getloadavg()[0]
    serial_s = serial(names, values)
    results: dict = {"samples": args.n, "parameters": len(names), "cpu_count": os.cpu_count(),
                     "load_average_1min_at_start": load, "serial_s": serial_s,
                     "serial_samples_per_s": args.n / serial_s}
    for workers in (1, 2):
        times = on_dask(names, values, workers)
        results[f"dask_{workers}_workers"] = {
            **times, "samples_per_s": args.n / times["total_s"],
            "samples_per_s_without_start": args.n / times["run_s"]}
    results["dask_1_worker_overhead_vs_serial"] = (
        results["dask_1_workers"]["total_s"] / serial_s - 1.0)
    results["speedup_2_vs_1_workers"] = (results["dask_1_workers"]["run_s"]
                                         / results["dask_2_workers"]["run_s"])
    write_outputs(Path(args.out), {"bench_gsa.json": json_writer(results)})
    print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
