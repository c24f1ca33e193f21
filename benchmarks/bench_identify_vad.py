"""Wall time of the POLVAD identification experiment (`hemofmu identify-vad` on the stored
rig data: search, identification, methods 1 and 2, table and figures) against its 60 s
target, and the verification fits it reaches (JSON)."""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from hemofmu.output.files import json_writer, write_outputs
from hemofmu.vad.figures import write_figures
from hemofmu.vad.identification_study import mean_scores, run_identification_study

TARGET_SECONDS = 60.0


def main() -> None:
    """Run the experiment once (kernels cached beforehand by a first run) and write
    bench_identify_vad.json."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="benchmarks/results")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="hemofmu-bench-") as scratch:
        run_identification_study(None, Path(scratch) / "warm")  # compiles the unit kernels once
        started = time.perf_counter()
        run = run_identification_study(None, Path(scratch) / "timed")
        write_figures(run, Path(scratch))
        seconds = time.perf_counter() - started
    report = {"seconds": seconds, "target_seconds": TARGET_SECONDS,
              "within_target": seconds < TARGET_SECONDS,
              "verification_fit_percent": {method: mean_scores(run, method, "verification")[
                  "fit_percent"] for method in run["scores"]}}
    write_outputs(Path(args.out), {"bench_identify_vad.json": json_writer(report)})
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
