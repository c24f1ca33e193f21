"""Hybrid-mode timing at a set rate (JSON): the paced patient runner (this process) against
the device emulator (a second process), optionally with a CPU-bound load beside them.

Measures period jitter (wake-up lateness), compute time per period (receive + step + send),
round trip through the emulator (percentiles p50/p99/p99.9/max, us) and deadline misses per
10^5 periods. The issue's figures need 10 minutes on an otherwise quiet machine:

    python benchmarks/bench_realtime.py --duration 600            # runner and emulator only
    python benchmarks/bench_realtime.py --duration 600 --load 1   # one CPU-bound process beside

`--runner c` paces the loop in C (realtime/c_runner.py; the kernel in its real-time mode
unless `--kernel-realtime off`); the JSON is then bench_realtime_c[_fifo][_load].json
(`_fifo`: with `--priority N`, the C loop and the emulator under SCHED_FIFO).
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.model import load_model
from hemofmu.model.scenarios import UNITS
from hemofmu.output.files import json_writer, write_outputs
from hemofmu.realtime.c_runner import COptions, run_patient_c
from hemofmu.realtime.handshake import open_socket
from hemofmu.realtime.pacing import fifo_priority
from hemofmu.realtime.patient_runner import RunnerConfig, run_patient

BUSY_LOOP = "while True: pass"


def free_port() -> int:
    """A UDP port free on loopback a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def main() -> None:
    """Run the loop once for --duration seconds and write bench_realtime[_load].json."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--duration", type=float, default=600.0, help="seconds")
    parser.add_argument("--rate", type=int, default=1000, help="Hz")
    parser.add_argument("--load", type=int, default=0, help="CPU-bound processes beside")
    parser.add_argument("--runner", choices=("python", "c"), default="python")
    parser.add_argument("--kernel-realtime", choices=("on", "off"), default="on",
                        help="C runner: the kernel's real-time mode")
    parser.add_argument("--spin", type=float, default=100.0, help="C runner: spin, us")
    parser.add_argument("--priority", type=int, default=0, help="SCHED_FIFO priority of the "
                        "C runner and the emulator (0: the normal scheduler)")
    parser.add_argument("--out", default="benchmarks/realtime_results")
    args = parser.parse_args()
    options = COptions(args.kernel_realtime == "on", args.spin, args.priority)
    patient = kernel_fmu(load_model("lhf_vad_ports", folder=UNITS))
    kernel_fmu(load_model("polvad", folder=UNITS))  # cached before the emulator starts
    port = free_port()
    sock = open_socket("127.0.0.1", port)
    loads = [subprocess.Popen([sys.executable, "-c", BUSY_LOOP]) for _ in range(args.load)]
    emulator = subprocess.Popen([sys.executable, "-m", "hemofmu.cli", "device-emulator",
                                 "--runner", f"127.0.0.1:{port}", "--rate", str(args.rate),
                                 "--pressure-lag", "0", "--probe-lag", "0",
                                 "--priority", str(args.priority), "--quiet"])
    load_average = os.getloadavg()
    try:
        started = time.monotonic()
        config = RunnerConfig(args.rate, args.duration)
        if args.runner == "c":
            run = run_patient_c(patient, config, sock, options)
        else:  # the C runner asks for its own scheduler
            scheduling = fifo_priority(args.priority)
            run = run_patient(patient, config, sock)
            run.scheduling = scheduling
        seconds = time.monotonic() - started
    finally:
        sock.close()
        emulator.wait(timeout=30)
        for process in loads:
            process.terminate()
            process.wait()
    report = {"runner": args.runner, "kernel_realtime": args.runner == "c" and
              options.realtime_kernel, "spin_us": args.spin, "priority": args.priority,
              "scheduling": run.scheduling,
              "rate_hz": args.rate, "duration_s": args.duration, "wall_s_with_startup": seconds,
              "cpu_bound_load_processes": args.load, "cores": os.cpu_count(),
              "load_average_1_5_15_before": load_average,
              "load_average_1_5_15_after": os.getloadavg(), "ended": run.ended,
              "timing": run.record.timing_summary(), "counters": run.counters.as_dict(),
              "targets": {"missed_per_1e5_at_most": 10, "compute_p99.9_us_below":
                          1e6 / args.rate / 3}}
    name = (f"bench_realtime{'_c' if args.runner == 'c' else ''}"
            f"{'_fifo' if args.priority else ''}{'_load' if args.load else ''}.json")
    write_outputs(Path(args.out), {name: json_writer(report)})
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
