"""The study commands of `hemofmu`: `gsa` (Sobol / Morris) and `cohort` (virtual patients)."""

from __future__ import annotations

import argparse
from pathlib import Path

from hemofmu.studies.choices import DEFAULT_INDICES, METHODS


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
