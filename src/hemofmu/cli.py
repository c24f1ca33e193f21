"""The `hemofmu` command: list scenarios, simulate one, run the demo report."""

from __future__ import annotations

import argparse
import math
import shlex
import sys
from pathlib import Path

from fmpy.fmi1 import FMICallException

from hemofmu.codegen.build import BuildError
from hemofmu.errors import InputError
from hemofmu.fmu.ssp_cli import add_ssp_commands
from hemofmu.model.scenarios import SCENARIOS, UNITS, load_scenario, scenario_names
from hemofmu.output import progress
from hemofmu.realtime.cli_commands import add_realtime_commands
from hemofmu.solve.catalogue import CLI_TABLE, shown_in
from hemofmu.solve.reference import SimulationError
from hemofmu.studies.cli_commands import add_study_commands
from hemofmu.vad.cli_commands import add_vad_commands
from hemofmu.web.cli_commands import add_web_commands


def format_table(summary: dict) -> str:
    """A short text table of the main indices of one summary (labels and units from the
    index catalogue)."""
    records = [r for r in shown_in(CLI_TABLE) if r.key in summary]
    lines = [f"{r.label:<30} {r.format(summary[r.key]):>10} {r.unit if r.unit != '1' else ''}"
             .rstrip() for r in records]
    lines.append(f"{'periodic steady state':<30} {summary['periodic_steady_state']!s:>10} "
                 f"({summary['beats_simulated']} beats)")
    return "\n".join(lines)


def cmd_scenarios(args: argparse.Namespace) -> int:
    """Print every scenario with its description."""
    for name in scenario_names():
        print(f"{name:<10} {load_scenario(name).description}")
    for name in scenario_names(folder=UNITS):
        print(f"{name:<10} (unit, for build-fmu) {load_scenario(name, folder=UNITS).description}")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    """Simulate one scenario and write its outputs."""
    from hemofmu.run.scenario import run_scenario
    from hemofmu.run.writing import write_run

    run = run_scenario(args.scenario, args.duration, solver=args.solver,
                       settings=tuple(args.set), steady=args.steady)
    out = Path(args.out) if args.out else Path("out") / args.scenario
    write_run(out, run)
    print(format_table(run.summary))
    print(f"wrote {out}/summary.json, timeseries.csv, waveforms.png, pv_loops.png")
    return 0


def cmd_build_fmu(args: argparse.Namespace) -> int:
    """Generate, compile and zip the FMU of a scenario."""
    from hemofmu.codegen.build import build_fmu
    from hemofmu.fmu.kernel_fmu import scenario_spec
    from hemofmu.model import load_model

    folder = UNITS if args.scenario in scenario_names(folder=UNITS) else SCENARIOS
    spec = scenario_spec(load_model(args.scenario, folder=folder), args.fmi_type,
                         int(args.fmi_version))
    path = build_fmu(spec, Path(args.out))
    print(f"wrote {path} ({spec.identifier}, FMI {spec.fmi_version}.0 "
          f"{'+'.join(spec.fmi_types)})")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """Simulate every scenario and write the report under the output folder."""
    from hemofmu.demo.report import build_report

    report = build_report(Path(args.out))
    print(f"wrote {report}")
    return 0


def cmd_jacobian(args: argparse.Namespace) -> int:
    """Linearise a scenario over its last steady beat; write jacobian.json and the figure."""
    from hemofmu.output.files import json_writer, write_outputs
    from hemofmu.run.scenario import run_scenario
    from hemofmu.studies.jacobian import linearise_last_beat, summary
    from hemofmu.studies.jacobian_output import plot_time_constants

    linearisation = linearise_last_beat(run_scenario(args.scenario, solver=args.solver))
    figures = summary(linearisation)
    out = Path(args.out)
    write_outputs(out, {"jacobian.json": json_writer({"scenario": args.scenario, **figures}),
                        "time_constants.png": lambda p: plot_time_constants(linearisation, p)})
    print(f"fastest time constant {figures['fastest_time_constant_ms']:.3f} ms, stiffness "
          f"ratio {figures['stiffness_ratio_min']:.3g}-{figures['stiffness_ratio_max']:.3g}, "
          f"{figures['mode_combinations_met']} mode combinations; wrote {out}")
    return 0


def cmd_sensitivity(args: argparse.Namespace) -> int:
    """Exact index sensitivities at periodic steady state; json, csv, heat map, tornado."""
    from hemofmu.model import load_model
    from hemofmu.output.files import json_writer, write_outputs
    from hemofmu.studies.sensitivity import sensitivity_study
    from hemofmu.studies.sensitivity_output import plot_heat_map, plot_tornado, write_csv

    study = sensitivity_study(load_model(args.scenario), args.parameters, args.indices)
    out = Path(args.out)
    write_outputs(out, {"sensitivity.json": json_writer(study.to_json()),
                        "sensitivity.csv": lambda p: write_csv(study, p),
                        "heat_map.png": lambda p: plot_heat_map(study, p),
                        "tornado.png": lambda p: plot_tornado(study, p)})
    key = "cardiac_output_l_min" if "cardiac_output_l_min" in study.indices else study.indices[0]
    top = ", ".join(f"{name} {value:+.3f}" for name, value in study.ranked(key, 3))
    print(f"{len(study.indices)} indices x {len(study.parameters)} parameters; {key}: {top}; "
          f"wrote {out}")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    """Fit parameters to measured indices; write calibration.json and a scenario file."""
    from hemofmu.model import load_model
    from hemofmu.output.files import json_writer, write_outputs
    from hemofmu.studies.calibrate import Z95, calibrate, load_targets
    from hemofmu.studies.calibrated_scenario import scenario_text

    model = load_model(args.scenario)
    path = Path(args.targets)
    progress.stage(f"calibrate {args.scenario}: sensitivities of the candidates at periodic "
                   "steady state, then Levenberg-Marquardt steps")
    fit = calibrate(model, load_targets(path, model.dae), path, lambda k, chi2, _: progress.stage(
        f"calibrate {args.scenario}: step {k} accepted, chi2 {chi2:.4g}"))
    out = Path(args.out)
    write_outputs(out, {"calibration.json": json_writer(fit.to_json()),
                        "calibrated.toml": lambda p: p.write_text(scenario_text(fit, path))})
    for j, name in enumerate(fit.parameters):
        print(f"{name:<34} {fit.start[j]:>11.5g} -> {fit.estimate[j]:>11.5g} "
              f"+- {Z95 * fit.sd[j]:.3g} (95 %)")
    gamma = fit.identifiability["collinearity_index_of_estimated"]
    print(f"chi2 {fit.cost:.3g} over {len(fit.targets.keys)} targets, {fit.iterations} "
          f"iterations; collinearity index of the estimated set {gamma:.3g}"
          f"{' (> 10: poorly identifiable)' if gamma > 10 else ''}; wrote "
          f"{out}/calibration.json, calibrated.toml")
    return 0


def cmd_cache(args: argparse.Namespace) -> int:
    """Show the kernel cache (folder, kernels, size), or empty it with --clear."""
    from hemofmu.codegen.cache import cache_folder, cached_kernels, clear_cache

    if args.clear:
        print(f"removed {clear_cache()} kernels from {cache_folder()}")
        return 0
    kernels = cached_kernels()
    size = sum(path.stat().st_size for path in kernels)
    print(f"{cache_folder()}: {len(kernels)} kernels, {size / 1e6:.1f} MB")
    for path in kernels:
        print(f"  {path.name}")
    return 0


def cmd_lock_references(args: argparse.Namespace) -> int:
    """Re-run scenarios with the reference solver; store their summaries and the docs' table."""
    from hemofmu.model.scenarios import models_root
    from hemofmu.output.locked import (
        TABLE_PAGE,
        load_locked,
        measured_table,
        replace_between_markers,
        write_locked,
    )
    from hemofmu.run.scenario import run_scenario

    names = args.scenarios or scenario_names()
    unknown = sorted(set(names) - set(scenario_names()))
    if unknown:
        raise InputError("lock-references", unknown[0], "unknown scenario")
    folder = models_root().parent / "tests" / "reference"
    for name in names:
        path = write_locked(folder, name, run_scenario(name, solver="reference").summary,
                            "reference (CasADi IDAS, rtol 1e-9, events located)")
        print(f"wrote {path}")
    page = models_root().parent / TABLE_PAGE
    page.write_text(replace_between_markers(page.read_text(), measured_table(load_locked(folder))))
    print(f"updated {page}")
    return 0


def parser() -> argparse.ArgumentParser:
    """The argument parser of the `hemofmu` command."""
    top = argparse.ArgumentParser(prog="hemofmu", description=__doc__)
    sub = top.add_subparsers(dest="command", required=True)
    sub.add_parser("scenarios", help="list the scenarios").set_defaults(func=cmd_scenarios)
    sim = sub.add_parser("simulate", help="simulate a scenario")
    sim.add_argument("scenario")
    sim.add_argument("--duration", type=float, help="simulate exactly S seconds (default: "
                     "until periodic steady state, at most the scenario's duration)")
    sim.add_argument("--out", help="output folder (default out/SCENARIO)")
    sim.add_argument("--solver", choices=("kernel", "reference"),
                     help="kernel (default with --steady beats): the compiled FMU of the "
                     "netlist (cached); reference (required by --steady shooting): "
                     "CasADi IDAS with every event located")
    sim.add_argument("--steady", default="beats", choices=("beats", "shooting"),
                     help="beats: simulate beat after beat to periodic steady state; "
                     "shooting: Newton shooting on the map over the common period of "
                     "heart and pumps (exact monodromy, Floquet multipliers in the "
                     "summary), then 5 beats from it (whole common periods)")
    sim.add_argument("--set", action="append", default=[], metavar="NAME=VALUE[UNIT]",
                     help="change a parameter (path, short name or unique suffix) or a "
                     "kernel solver setting; repeatable")
    sim.set_defaults(func=cmd_simulate)
    fmu = sub.add_parser("build-fmu", help="build the FMI 2.0 (or 3.0) FMU of a scenario")
    fmu.add_argument("scenario", help="a scenario, or a unit of models/units/")
    fmu.add_argument("--out", required=True, help="the .fmu file to write")
    fmu.add_argument("--fmi-type", default="both", choices=("cs", "me", "both"))
    fmu.add_argument("--fmi-version", default="2", choices=("2", "3"),
                     help="FMI 2.0 (default) or FMI 3.0 (docs/guide/fmu.md)")
    fmu.set_defaults(func=cmd_build_fmu)
    jac = sub.add_parser("jacobian", help="eigenvalues of the linearised DAE over one beat")
    jac.add_argument("scenario")
    jac.add_argument("--out", required=True)
    jac.add_argument("--solver", default="kernel", choices=("kernel", "reference"))
    jac.set_defaults(func=cmd_jacobian)
    sens = sub.add_parser("sensitivity", help="exact d(index)/d(parameter) at periodic "
                          "steady state (shooting, CasADi forward sensitivities)")
    sens.add_argument("scenario")
    sens.add_argument("--parameters", nargs="+", metavar="NAME",
                      help="default: every tunable parameter and blood_volume")
    sens.add_argument("--indices", nargs="+", metavar="KEY",
                      help="default: every smooth summary index (means, integrals)")
    sens.add_argument("--out", required=True)
    sens.set_defaults(func=cmd_sensitivity)
    cal = sub.add_parser("calibrate", help="fit parameters to measured indices (exact "
                         "sensitivities, Fisher-information intervals)")
    cal.add_argument("scenario", help="the starting scenario")
    cal.add_argument("--targets", required=True, help="TOML: [targets] index = {value, unit, "
                     "sigma}; optional [estimate] parameters or candidates")
    cal.add_argument("--out", required=True)
    cal.set_defaults(func=cmd_calibrate)
    cache = sub.add_parser("cache", help="show the compiled-kernel cache; --clear empties it")
    cache.add_argument("--clear", action="store_true")
    cache.set_defaults(func=cmd_cache)
    lock = sub.add_parser("lock-references", help="store the reference solver's summaries in "
                          "tests/reference/ and the table of indices in docs/measured.md")
    lock.add_argument("scenarios", nargs="*", help="default: every scenario")
    lock.set_defaults(func=cmd_lock_references)
    demo = sub.add_parser("demo", help="simulate every scenario and write a report")
    demo.add_argument("--out", default="out")
    demo.set_defaults(func=cmd_demo)
    add_vad_commands(sub)
    add_realtime_commands(sub)
    add_ssp_commands(sub)
    add_study_commands(sub)
    add_web_commands(sub)
    for command in sub.choices.values():
        command.add_argument("--quiet", action="store_true",
                             help="no progress on stderr (stage lines, bars)")
    return top


def main(argv: list[str] | None = None) -> int:
    """Entry point: exit code 0 on success, 2 on bad input (one message, nothing written),
    130 when interrupted (one line: what was kept, how to resume)."""
    argv = sys.argv[1:] if argv is None else argv
    args = parser().parse_args(argv)
    progress.configure(quiet=args.quiet)
    duration = getattr(args, "duration", None)
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        print("hemofmu: error: --duration: must be a positive number of seconds", file=sys.stderr)
        return 2
    try:
        return args.func(args)
    except InputError as exc:
        print(f"hemofmu: error: {exc}", file=sys.stderr)
        return 2
    except (SimulationError, FMICallException, BuildError) as exc:
        print(f"hemofmu: failed: {exc}", file=sys.stderr)
        return 1
    except progress.Interrupted as exc:
        print(f"hemofmu: interrupted: {exc}; to resume, run the same command again: "
              f"hemofmu {shlex.join(argv)}", file=sys.stderr)
        return 130
    except KeyboardInterrupt:
        print("hemofmu: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
