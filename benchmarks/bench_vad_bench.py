"""Cost of the vad-bench (issue 22 point 8): the design run through `run_vad_bench` on a
LocalCluster, wall time, the workers' task time, simulated seconds, and the headline scores
(JSON in benchmarks/vad_bench_results/). The machine's load average is recorded at the start
and the end: on a machine shared with other jobs the wall time is not the design's own.

    python benchmarks/bench_vad_bench.py --out OUT [--settings 60 --patients 24 --control 4]
                                         [--workers 2] [--tag full]
    python benchmarks/bench_vad_bench.py --existing OUT --tag full   # a finished run's report

`--existing` reads OUT/vad_bench.json as the run wrote it (its cost is that run's); the load
average is then the one given with --load (measured with uptime at the run's start) or null.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

from hemofmu.studies.vad_bench import run_vad_bench
from hemofmu.studies.vad_bench_design import NOISE_LEVELS, bench_design

RESULTS = Path(__file__).parent / "vad_bench_results"


def headline(report: dict) -> dict:
    """The cost, counts and the default noise level's figures of a vad-bench report."""
    scores = {}
    for level, by_plant in report["scores"].items():
        s = by_plant["all"]
        scores[level] = {
            "full_fill": {k: s["full_fill"][k] for k in ("sensitivity", "specificity",
                                                         "borderline")},
            "full_empty": {k: s["full_empty"][k] for k in ("sensitivity", "specificity",
                                                           "borderline")},
            "stroke_error_median": s["stroke_volume"]["relative"]["median"],
            "stroke_error_p95": s["stroke_volume"]["relative"]["p95"],
            "no_stroke_estimate": s["stroke_volume"]["no_stroke_estimate"],
            "pump_output_error_median": s["pump_output"]["median"],
            "pump_output_error_p95": s["pump_output"]["p95"]}
    counts = {k: report["counts"][k] for k in ("patients", "ok", "failed", "settings",
                                               "pump_beats_run", "scored_beats_per_noise")}
    return {"design": report["design"], "counts": counts, "cost": report["cost"],
            "scores": scores, "control": report.get("control")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, help="output folder of the run")
    parser.add_argument("--existing", type=Path, help="a finished run's folder (no run)")
    parser.add_argument("--settings", type=int, default=60)
    parser.add_argument("--patients", type=int, default=24)
    parser.add_argument("--control", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--tag", default="full")
    parser.add_argument("--note", default="", help="what the run was (stored in the JSON)")
    parser.add_argument("--load", type=float, nargs=3, help="with --existing: the load "
                        "average (1, 5, 15 min) measured at that run's start (uptime)")
    args = parser.parse_args()
    if args.existing:
        report = json.loads((args.existing / "vad_bench.json").read_text())
        load = {"start": args.load, "end": None} if args.load else None
    else:
        before = os.getloadavg()
        report = run_vad_bench(bench_design(args.settings, args.patients, NOISE_LEVELS),
                               args.out, workers=args.workers, control=args.control)
        load = {"start": before, "end": os.getloadavg()}
    result = {"note": args.note, **headline(report), "load_average_1_5_15_min": load,
              "cpu_count": os.cpu_count()}
    RESULTS.mkdir(exist_ok=True)
    path = RESULTS / f"bench_vad_bench_{args.tag}.json"
    path.write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps(result["cost"]), "->", path)


if __name__ == "__main__":
    main()
