"""The demo's small vad-bench (issue 22 point 8): a few driver settings times two patients
(one bench plant, one rig specimen) at the default sensor noise, through the same code as
`hemofmu vad-bench`, in the demo's own process (`--workers 0`: a LocalCluster would cost more
than the design); the report's section."""

from __future__ import annotations

from pathlib import Path

from hemofmu.studies.vad_bench import run_vad_bench
from hemofmu.studies.vad_bench_design import bench_design

DEMO_DESIGN = {"settings": 4, "patients": 2, "noise_levels": (1.0,), "settle": 1, "scored": 2}


def percent(value: float | None) -> str:
    """A fraction as a percentage (n/a without cases)."""
    return "n/a" if value is None else f"{100 * value:.1f} %"


def vad_bench_section(out: Path, folder: str = "vad_bench") -> str:
    """Run the small design into OUT/FOLDER; the report's Markdown section."""
    report = run_vad_bench(bench_design(**DEMO_DESIGN), out / folder, workers=0,
                           show_progress=False)
    c, s = report["counts"], report["scores"]["1"]["all"]
    rows = []
    for key, label in (("full_fill", "full fill"), ("full_empty", "full empty")):
        m = s[key]
        rows.append(f"| {label} | {m['tp']}/{m['tn']}/{m['fp']}/{m['fn']} ({m['borderline']}) "
                    f"| {percent(m['sensitivity'])} | {percent(m['specificity'])} |")
    stroke, output = s["stroke_volume"], s["pump_output"]
    return "\n".join([
        "## Driver-side beat estimator on the bench", "",
        f"`hemofmu vad-bench` in small: {c['settings']} driver settings (Latin hypercube over "
        f"BPM 40-120, SYS 0.30-0.60, P_max 150-250, P_min -60 to -10 mmHg) x {c['patients']} "
        "virtual patients (lhf-like hearts, each pump its own specimen: the bench plant with "
        "a compliant, leaking driveline and polytropic air, and the rig's), "
        f"{c['scored_beats_per_noise']} scored pump beats at the default sensor noise; the "
        "estimator sees only the driver's sensed pressure and air flow, the pump monitor "
        f"is the truth. {report['cost']['wall_s']:.0f} s. The full design (60 x 24, three "
        "noise levels) and its figures: docs/guide/vad-bench.md.", "",
        "| flag | TP/TN/FP/FN (borderline) | sensitivity | specificity |", "|---|---|---|---|",
        *rows, "",
        f"Stroke volume: error median {percent(stroke['relative']['median'])}, 95th "
        f"percentile {percent(stroke['relative']['p95'])} ({stroke['relative']['n']} beats "
        f"over 20 ml; {stroke['no_stroke_estimate']} beats without a stroke estimate); pump "
        f"output per patient and setting: median {percent(output['median'])}.", "",
        f"![Bland-Altman, stroke volume]({folder}/bland_altman.png)", "",
    ])
