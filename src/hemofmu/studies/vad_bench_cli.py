"""The `hemofmu vad-bench` command: the driver-side estimator scored over the design
(hemofmu.studies.vad_bench) on Dask, on this machine or a cluster (--scheduler)."""

from __future__ import annotations

import argparse
from pathlib import Path

from hemofmu.studies.vad_bench_design import NOISE_LEVELS


def cmd_vad_bench(args: argparse.Namespace) -> int:
    """Run the design; write OUT/vad_bench.json, beats.csv and the figures; print a summary."""
    from hemofmu.studies.vad_bench import run_vad_bench
    from hemofmu.studies.vad_bench_design import bench_design

    design = bench_design(args.settings, args.patients, tuple(args.noise), args.settle,
                          args.scored, args.seed,
                          Path(args.distributions) if args.distributions else None)
    report = run_vad_bench(design, Path(args.out), args.scheduler, args.workers,
                           control=args.control)
    c = report["counts"]
    print(f"{c['patients']} patients ({c['ok']} ok, {c['failed']} failed, {c['refused']} "
          f"refused) x {c['settings']} settings: {c['scored_beats_per_noise']} scored beats "
          f"per noise level, {c['pump_beats_run']} pump beats run in "
          f"{report['cost']['wall_s']:.0f} s")
    for level, scores in report["scores"].items():
        s = scores["all"]
        fill, empty, stroke = s["full_fill"], s["full_empty"], s["stroke_volume"]["relative"]
        print(f"noise x{level}: fill sens/spec {rate(fill['sensitivity'])}/"
              f"{rate(fill['specificity'])}, empty {rate(empty['sensitivity'])}/"
              f"{rate(empty['specificity'])}, SV error median/p95 {rate(stroke['median'])}/"
              f"{rate(stroke['p95'])}")
    if "control" in report:
        k = report["control"]
        print(f"controller over {k['patients']} patients, output against each one's best "
              f"fixed setting (median): truth-fed "
              f"{rate(k['truth']['gap_to_best_fixed_median'])}, estimate-fed "
              f"{rate(k['estimate']['gap_to_best_fixed_median'])}")
    print(f"wrote {args.out}/vad_bench.json, beats.csv, confusion.png, bland_altman.png, "
          f"noise.png{', control_traces.png' if 'control' in report else ''}")
    return 0


def rate(value: float | None) -> str:
    """A fraction as a percentage with one decimal."""
    return "n/a" if value is None else f"{100 * value:.1f} %"


def add_vad_bench_command(sub: argparse._SubParsersAction) -> None:
    """Register `vad-bench` on the top-level subparsers."""
    bench = sub.add_parser("vad-bench", help="score the driver-side beat estimator over driver "
                           "settings x virtual patients x sensor noise, on Dask")
    bench.add_argument("--settings", type=int, default=60, help="driver settings (Latin "
                       "hypercube; default 60)")
    bench.add_argument("--patients", type=int, default=24, help="virtual patients (default 24)")
    bench.add_argument("--noise", type=float, nargs="+", default=list(NOISE_LEVELS),
                       help="noise levels, times the sensor file's RMS noise (default 1 2 4)")
    bench.add_argument("--settle", type=int, default=2, help="beats per setting before the "
                       "scored ones (default 2)")
    bench.add_argument("--scored", type=int, default=4, help="scored beats per setting "
                       "(default 4)")
    bench.add_argument("--distributions", help="cohort distributions TOML (default "
                       "models/studies/vad_bench_cohort.toml)")
    bench.add_argument("--control", type=int, default=4, help="patients (the design's first) "
                       "also run under the per-beat controller, fed with the truth and with "
                       "the estimates, against their best fixed setting (default 4; 0: none)")
    bench.add_argument("--seed", type=int, default=1)
    bench.add_argument("--scheduler", help="address of a running Dask scheduler "
                       "(tcp://host:8786); default: a LocalCluster on this machine")
    bench.add_argument("--workers", type=int, help="LocalCluster workers (default: one per "
                       "core, each single-threaded; 0: in this process, no Dask)")
    bench.add_argument("--out", required=True, help="output folder (an interrupted run "
                       "resumes from its finished patients)")
    bench.set_defaults(func=cmd_vad_bench)
