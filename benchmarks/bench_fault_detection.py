"""The sensor-fault injection study (issue 22 point 6): every fault class injected mid-run
into the estimate-fed controller with its detector and safe fallback, on patients of the
heart-failure cohort (hemofmu.vad.fault_study). Prints the per-class counts and writes the
records, the summary and the run's cost to OUT/fault_detection.json.

    python benchmarks/bench_fault_detection.py [--out benchmarks/fault_detection_results]
                                               [--patients 3] [--times 12 17] [--noise 1]
                                               [--classes stuck drift dropout spikes]

Measured: fault_detection.json (default noise) and fault_detection_noise2.json (--noise 2, written
with --out to a scratch folder and copied).
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from dataclasses import replace
from pathlib import Path

from hemofmu.vad.fault_injections import CLASSES
from hemofmu.vad.fault_study import FaultStudyDesign, run_fault_study


def finite(value: object) -> object:
    """JSON has no inf or NaN (those become strings) nor numpy scalars (plain numbers)."""
    if hasattr(value, "item") and not isinstance(value, dict | list | tuple):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite(v) for v in value]
    return value


def main() -> None:
    """Run the study and write its JSON."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="benchmarks/fault_detection_results")
    parser.add_argument("--patients", type=int, default=FaultStudyDesign.patients)
    parser.add_argument("--times", type=float, nargs="+", default=FaultStudyDesign.times)
    parser.add_argument("--noise", type=float, default=FaultStudyDesign.noise_scale)
    parser.add_argument("--classes", nargs="+", default=CLASSES, choices=CLASSES)
    args = parser.parse_args()
    design = replace(FaultStudyDesign(), patients=args.patients, times=tuple(args.times),
                     noise_scale=args.noise, classes=tuple(args.classes))
    start = time.perf_counter()
    study = run_fault_study(design, progress=print)
    wall = time.perf_counter() - start
    study["cost"] = {"wall_s": wall, "runs": len(study["runs"]),
                     "machine": platform.platform(), "python": platform.python_version()}
    for kind, row in study["summary"]["classes"].items():
        print(f"{kind:8s} {row['within_target']}/{row['injections']} within "
              f"{study['summary']['target_beats']:g} beats, detected {row['detected']}, "
              f"class matched {row['class_matched']}, fallback {row['fallback']}, "
              f"beats median {row['beats_to_detection_median']:.2f} "
              f"max {row['beats_to_detection_max']:.2f}, total flow "
              f"{100 * row['total_flow_change_median']:+.1f} %, P_la "
              f"{row['p_la_change_mmhg_median']:+.2f} mmHg")
    print(f"false alarms {study['summary']['false_alarms']} in "
          f"{study['summary']['fault_free_runs']} fault-free runs; out-of-range beats "
          f"{study['summary']['out_of_range_beats']}; {wall:.0f} s")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "fault_detection.json").write_text(json.dumps(finite(study), indent=2) + "\n")


if __name__ == "__main__":
    main()
