"""The `hemofmu build-ssp` command: a coupled system as an SSP 1.0 package."""

from __future__ import annotations

import argparse
from pathlib import Path

from hemofmu.fmu.ssp_systems import SYSTEMS


def cmd_build_ssp(args: argparse.Namespace) -> int:
    """Write the SSP package of one system (its unit FMUs and parameter sets inside)."""
    from hemofmu.fmu.ssp_package import build_ssp
    from hemofmu.fmu.ssp_systems import ssp_system

    system = ssp_system(args.system)
    out = Path(args.out) if args.out else Path("out") / f"{system.name}.ssp"
    build_ssp(system, out)
    names = ", ".join(f"{c.name} ({c.model}, FMI {c.fmi_version}.0)" for c in system.components)
    print(f"wrote {out}: {names}; {len(system.connections)} connections")
    return 0


def add_ssp_commands(sub: argparse._SubParsersAction) -> None:
    """Register build-ssp on the `hemofmu` subcommand parser."""
    ssp = sub.add_parser("build-ssp", help="package a coupled system of FMUs as SSP 1.0")
    ssp.add_argument("system", help=f"one of: {', '.join(SYSTEMS)}")
    ssp.add_argument("--out", help="the .ssp file (default out/SYSTEM.ssp)")
    ssp.set_defaults(func=cmd_build_ssp)
