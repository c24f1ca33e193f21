"""Failure rate at the robustness ranges (issue 12 point 4): N samples of `normal` with every
tunable parameter scaled log-uniformly in [0.5, 1.5]; counts and causes as JSON."""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from hemofmu.studies.robustness import run_robustness


def main() -> None:
    """Run the sweep and write robustness_SCENARIO.json into --out."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scenario", default="normal")
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--workers", type=int)
    parser.add_argument("--out", default="benchmarks/results")
    args = parser.parse_args()
    out = Path(args.out)
    start = time.perf_counter()
    _, summary = run_robustness(args.scenario, args.n, out / f"robustness_{args.scenario}",
                                    args.seed, workers=args.workers, chunk_size=20)
    summary["wall_time_s"] = time.perf_counter() - start
    accepted = summary["samples"] - summary["refused"]
    summary["failed_share_of_accepted"] = summary["failed"] / accepted if accepted else None
    path = out / f"robustness_{args.scenario}.json"
    path.write_text(json.dumps({"scenario": args.scenario, "seed": args.seed, **summary},
                               indent=2))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
