"""The demo report: every scenario simulated, the paper's figures and a table of indices."""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from hemofmu.demo.fig5 import fig5
from hemofmu.demo.morris import DEMO_INDEX, morris_demo, morris_markdown
from hemofmu.demo.pump_control import (
    PumpControlStudy,
    control_markdown,
    plot_pump_control,
    pump_control_study,
)
from hemofmu.demo.vad_bench_demo import vad_bench_section
from hemofmu.demo.vad_identification import identification_section
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.model import load_model
from hemofmu.model.scenarios import scenario_names
from hemofmu.output.files import write_outputs
from hemofmu.output.plots import plot_atrial_kick, plot_fig2, plot_panels, plot_pv_loops
from hemofmu.output.progress import bar, stage, stages
from hemofmu.run.scenario import Run, run_scenario
from hemofmu.run.writing import write_run
from hemofmu.solve.catalogue import REPORT, shown_in
from hemofmu.studies.sensitivity import sensitivity_study
from hemofmu.studies.sensitivity_output import (
    floquet_text,
    plot_heat_map,
    plot_tornado,
    top_table,
)
from hemofmu.vad.elastance_fit import fit_and_validate, plot_fit

FIG2_SCENARIOS = ("normal", "lhf", "lvad")


def _build_kernel(name: str) -> None:
    kernel_fmu(load_model(name))


def prebuild_kernels(names: list[str]) -> None:
    """Compile the kernel of every netlist the scenarios use, two netlists at a time in
    worker processes (each build also compiles its own C files side by side), so a cold
    cache costs the demo less wall time; a warm cache makes this a few file checks."""
    first_of_netlist = {load_model(name).scenario.netlist: name for name in reversed(names)}
    with ProcessPoolExecutor(max_workers=2) as pool:
        list(pool.map(_build_kernel, first_of_netlist.values()))


def side_studies(out: Path) -> tuple[dict, PumpControlStudy, str, str]:
    """The demo's studies that need no scenario run, in the order of the report: the
    method-1 fit, the pump controller with its sweeps, the identification section (its
    figures written into `out`), the small vad-bench (its section). One process runs them
    beside the scenarios, so the two cores share the demo's wall time; each study's own
    result does not change."""
    stage("method 1 fitted to method 2 (IPOPT)")
    fit = fit_and_validate()
    stage("pump controller in the loop, and the sweeps of fixed settings")
    control = pump_control_study()
    stage("POLVAD identification (fuzzy ARX, the stored structure)")
    identification = identification_section(out)
    stage("driver-side beat estimator on a small vad-bench design")
    return fit, control, identification, vad_bench_section(out)


def index_table(runs: dict[str, Run]) -> str:
    """A Markdown table: one row per index (its label and unit from the index catalogue,
    values in the unit's decimals; blank where a model lacks it), one column per scenario."""
    names = list(runs)
    lines = ["| index | " + " | ".join(names) + " |", "|---" + "|--:" * len(names) + "|"]
    for record in shown_in(REPORT):
        cells = [record.format(runs[name].summary[record.key])
                 if record.key in runs[name].summary else "" for name in names]
        lines.append(f"| {record.heading} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def fig5_markdown(table: dict[str, list[dict[str, float]]]) -> str:
    """The Fig. 5 per-level table: mean inflow, mean and minimum capillary-to-vein flow,
    venous pressure."""
    lines = ["| perfusion, mmHg | condition | Q_art mean, ml/s | Q_cap->vein mean, ml/s "
             "| min, ml/s | P_ven mean, mmHg |", "|---|---|---|---|---|---|"]
    for condition, rows in table.items():
        lines += [f"| {r['perfusion_mmhg']:.0f} | {condition} | "
                  f"{r['coronary_inflow_mean_ml_s']:.3f} | "
                  f"{r['capillary_to_vein_mean_ml_s']:.3f} | {r['capillary_to_vein_min_ml_s']:.3f}"
                  f" | {r['coronary_venous_mean_mmhg']:.2f} |" for r in rows]
    return "\n".join(lines)


def build_report(out: Path) -> Path:
    """Simulate every scenario into out/SCENARIO/ and write out/report.md with figures."""
    step = stages("demo", 6)
    step("every scenario to periodic steady state (compiled kernels); the method-1 fit, the "
         "pump controller and the identification beside it in a second process")
    prebuild_kernels(scenario_names())
    with ProcessPoolExecutor(max_workers=1) as beside:
        side = beside.submit(side_studies, out)
        runs = {name: run_scenario(name) for name in bar(scenario_names(), desc="scenarios",
                                                         unit="scenario")}
        for name, run in runs.items():
            write_run(out / name, run)
        step("Fig. 5: the coronary unit FMU driven through the perfusion levels")
        fig5_table = fig5(runs["normal"].result, out)
        step("method 1 fitted to method 2 (IPOPT), pump controller, identification: "
             "waiting for the second process")
        fit, control, identification, bench = side.result()
    fig2 = {name: runs[name].result for name in FIG2_SCENARIOS if name in runs}
    step("Morris screening of normal on a Dask LocalCluster")
    morris = morris_demo(out / "gsa_morris")
    step("sensitivities of normal (Newton shooting, forward sensitivities)")
    sensitivity = sensitivity_study(load_model("normal"))
    step("figures and report.md")
    text = "\n".join([
        "# hemofmu demo report", "",
        "Every scenario simulated with the compiled kernel of its netlist (the FMU's Radau "
        "IIA solver, valve switches located as events) to periodic steady state; indices "
        "averaged over the last 5 beats, or over whole common periods of heart and pump when "
        "an asynchronous pump runs. The reference solver's values are locked in "
        "tests/reference/ (the README's table); the kernel reproduces them within 0.5 %.",
        "", index_table(runs), "",
        "![Fig. 2: P_la and P_as](fig2_pressures.png)", "",
        "## Coronary circulation (paper Fig. 5)", "",
        "The open-loop coronary unit FMU driven by a co-simulation master: one steady beat of "
        "P_lv and of the aortic pulse from `normal`, the mean perfusion pressure stepped "
        "through 60-140 mmHg, P_ra = 4 mmHg; A normal, B sinus occlusion.", "",
        fig5_markdown(fig5_table), "",
        "![Fig. 5: capillary-to-vein flow](fig5_coronary.png)", "",
        "![PV loops](pv_loops.png)", "",
        "## Atrial contraction", "",
        "`normal_atrial` is `normal` with contracting atria (Atrium E_act: 0.08 mmHg/ml left, "
        "0.05 right; onset AV_delay = 0.16 s before the ventricles, 0.12 s long). The model "
        "was tuned with passive atria, so the kick raises the output as well as the filling "
        "(table above).", "",
        "![Atrial kick](atrial_kick.png)", "",
        "## Assist device", "",
        "POLVAD (method 2) in `lvad`: modelled pump flows, chamber volume and driver "
        "pressure (the paper's Fig. 8 sets method 2 against measured flow: see the "
        "identification section), and the LV unloaded (PV loop of `lhf` and `lvad`).", "",
        "![Pump waveforms, lvad](fig8_pump.png)", "",
        "![LV unloading](pv_unloading.png)", "",
        "Method 1 (elastance chamber) fitted to method 2 with IPOPT "
        f"({fit['ipopt_status']}): Q_out RMS {fit['fit_rms_ml_s']:.1f} ml/s with the valve "
        f"timing held, {fit['validation_rms_ml_s']:.1f} ml/s when it switches on its own "
        f"(initial guess {fit['initial_guess_rms_ml_s']:.1f}); stroke volume "
        f"{fit['method1_stroke_volume_ml']:.1f} ml against {fit['target_stroke_volume_ml']:.1f}.",
        "", "![Method-1 fit](vad_fit.png)", "",
        "## Pump controller in the loop", "",
        "`cosim/pump_control.py`: the lvad FMU started at a setting that does not fill, a "
        "per-beat controller (hemofmu.fmu.pump_controller) switched on at 20 s, reading the "
        "FMU's latched per-beat full-fill / full-empty flags, times and stroke volume (the "
        "truth source) and setting BPM, SYS and P_min through fmi2SetReal, searching both "
        "phases again when the time to full empty shows a change of demand; exercise at "
        "60 s (heart rate 75 -> 110 /min, systemic peripheral resistances -30 %). The best "
        "fixed setting comes from a sweep of the systole fraction (0.25-0.60 in steps of "
        "0.025) with bisection on the rate (to about 1 /min), each trial 25 s from one warm "
        "state and judged on its last 10 beats.", "",
        control_markdown(control), "",
        "![Pump controller](pump_control.png)", "",
        bench,
        identification,
        morris_markdown(morris, f"gsa_morris/morris_{DEMO_INDEX}.png"),
        "## Sensitivities of `normal` at periodic steady state", "",
        "Exact d(index)/d(parameter) for every tunable parameter and blood_volume (`hemofmu "
        "sensitivity normal`): periodic steady state by Newton shooting on the reference "
        "solver, the steady state's own shift from the bordered shooting system, CasADi IDAS "
        "forward sensitivities with the jumps at the located valve events. Normalised "
        "p/y dy/dp; grid maxima and minima (systolic, diastolic pressures) are left out.", "",
        floquet_text(sensitivity), "", top_table(sensitivity), "",
        "![Sensitivity heat map](sensitivity_heat_map.png)", "",
        "![Sensitivity tornado](sensitivity_tornado.png)", "",
    ])
    write_outputs(out, {
        "fig2_pressures.png": lambda p: plot_fig2(fig2, p),
        "pv_loops.png": lambda p: plot_pv_loops({n: r.result for n, r in runs.items()}, p),
        "fig8_pump.png": lambda p: plot_panels(runs["lvad"].result,
                                               runs["lvad"].model.dae.plots["pump"], p,
                                               "POLVAD in lvad: modelled output and input flow"),
        "pv_unloading.png": lambda p: plot_pv_loops(
            {n: runs[n].result for n in ("lhf", "lvad", "lvad_counter") if n in runs}, p),
        "vad_fit.png": lambda p: plot_fit(fit, p),
        "atrial_kick.png": lambda p: plot_atrial_kick(
            {n: runs[n].result for n in ("normal", "normal_atrial")}, p),
        "pump_control.png": lambda p: plot_pump_control(control, p),
        "sensitivity_heat_map.png": lambda p: plot_heat_map(sensitivity, p),
        "sensitivity_tornado.png": lambda p: plot_tornado(sensitivity, p),
        "report.md": lambda p: p.write_text(text),
    })
    return out / "report.md"
