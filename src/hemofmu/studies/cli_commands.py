"""The study commands of `hemofmu`: `gsa` (Sobol / Morris), `cohort` (virtual patients) and
`vad-bench` (hemofmu.studies.vad_bench_cli)."""

from __future__ import annotations

import argparse
from pathlib import Path

from hemofmu.studies.study_options import COHORT_INDICES, DEFAULT_INDICES, METHODS
from hemofmu.studies.vad_bench_cli import add_vad_bench_command


def cmd_gsa(args: argparse.Namespace) -> int:
    """Global sensitivity analysis of a scenario on Dask; writes OUT/indices.json and figures."""
    from hemofmu.studies.gsa import run_gsa, study_from_args

    study = study_from_args(args.scenario, args.method, args.n,
                            Path(args.ranges) if args.ranges else None, tuple(args.indices),
                            args.seed)
    report = run_gsa(study, Path(args.out), args.scheduler, args.workers, args.chunk)
    c = report["counts"]
    print(f"{c['samples']} samples: {c['ok']} ok, {c['refused']} refused, {c['failed']} failed, "
          f"{c['no_cycle']} without steady cycle; {c['blocks_used']} of {c['blocks']} blocks "
          f"analysed; wrote {args.out}/indices.json, samples.csv, {args.method}_*.png")
    return 0


def cmd_cohort(args: argparse.Namespace) -> int:
    """A virtual cohort of a scenario on Dask; writes OUT/patients.csv, cohort.json, figures."""
    from hemofmu.studies.cohort import run_cohort

    report = run_cohort(args.scenario, args.n, Path(args.distributions), Path(args.out),
                        tuple(args.indices), tuple(args.criterion), args.seed,
                        scheduler=args.scheduler, workers=args.workers, chunk_size=args.chunk)
    print(f"{report['patients']} patients: {report['ok']} ok, {report['refused']} refused, "
          f"{report['failed']} failed, {report['no_cycle']} without steady cycle; "
          f"{report['meeting_criteria']} meet {' and '.join(args.criterion) or 'no criterion'}; "
          f"wrote {args.out}/patients.csv, cohort.json, histograms.png, scatter.png")
    return 0


def engine_arguments(command: argparse.ArgumentParser) -> None:
    """--scheduler, --workers, --chunk, --out of a study command."""
    command.add_argument("--scheduler", help="address of a running Dask scheduler "
                         "(tcp://host:8786); default: a LocalCluster on this machine")
    command.add_argument("--workers", type=int, help="LocalCluster workers (default: one per "
                         "core, each single-threaded)")
    command.add_argument("--chunk", type=int, default=10, help="samples per task (default 10)")
    command.add_argument("--out", required=True, help="output folder (an interrupted run "
                         "resumes from its finished chunks)")


def add_study_commands(sub: argparse._SubParsersAction) -> None:
    """Register `gsa` and `cohort` on the top-level subparsers."""
    gsa = sub.add_parser("gsa", help="global sensitivity analysis (SALib Sobol or Morris) on Dask")
    gsa.add_argument("scenario")
    gsa.add_argument("--method", required=True, choices=METHODS)
    gsa.add_argument("--n", type=int, default=16, help="base samples (Sobol, a power of 2) or "
                     "trajectories (Morris); default 16")
    gsa.add_argument("--ranges", help="ranges TOML (hemofmu.studies.ranges); default: about "
                     "15 parameters of the scenario +-25 %%")
    gsa.add_argument("--indices", nargs="+", default=list(DEFAULT_INDICES),
                     help="summary indices to analyse")
    gsa.add_argument("--seed", type=int, default=1)
    engine_arguments(gsa)
    gsa.set_defaults(func=cmd_gsa)
    cohort = sub.add_parser("cohort", help="a virtual cohort: patients drawn from distributions")
    cohort.add_argument("scenario")
    cohort.add_argument("--n", type=int, required=True, help="patients")
    cohort.add_argument("--distributions", required=True, help="distributions TOML "
                        "(hemofmu.studies.cohort)")
    cohort.add_argument("--indices", nargs="+", default=list(COHORT_INDICES),
                        help="summary indices (the first two are scattered)")
    cohort.add_argument("--criterion", action="append", default=[], metavar="INDEX>=VALUE",
                        help="count the patients meeting it (repeatable: all must hold)")
    cohort.add_argument("--seed", type=int, default=1)
    engine_arguments(cohort)
    cohort.set_defaults(func=cmd_cohort)
    add_vad_bench_command(sub)
