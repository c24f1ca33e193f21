"""Leave-one-condition-out validation of the fuzzy model's output-error candidates among
the training conditions (hemofmu.vad.condition_validation) on the stored rig data, with
the stored structure (the search's outcome): per left-out condition and in the mean,
every candidate's free-run fit %, and the wall time (JSON)."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from hemofmu.components.fuzzy_arx import INPUTS, ArxStructure
from hemofmu.output.files import json_writer, write_outputs
from hemofmu.vad.condition_validation import leave_one_condition_out
from hemofmu.vad.conditions import read_conditions
from hemofmu.vad.fuzzy_unit import stored_identification
from hemofmu.vad.identification_study import split_folder
from hemofmu.vad.identify import Setup
from hemofmu.vad.measurements import load_folder
from hemofmu.vad.rig import DATA


def main() -> None:
    """Run the validation once and write bench_identify_loco.json."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="benchmarks/results")
    args = parser.parse_args()
    facts = stored_identification()
    s = facts["structure"]
    setup = Setup(ArxStructure(s["na"], s["nb"], tuple(s[f"delay_{n}"] for n in INPUTS)),
                  facts["factor"], facts["ridge"])
    training, verification, _ = split_folder(DATA, load_folder(DATA))
    started = time.perf_counter()
    report = leave_one_condition_out(training, verification, read_conditions(DATA), setup)
    report["seconds"] = time.perf_counter() - started
    write_outputs(Path(args.out), {"bench_identify_loco.json": json_writer(report)})
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
