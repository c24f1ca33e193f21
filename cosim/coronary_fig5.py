"""Co-simulation master for the paper's Fig. 5: drive the open-loop coronary unit FMU.

Simulates `normal` (reference solver) for one steady beat of P_lv and P_as, builds the
coronary unit FMU (inputs P_il, P_lv, P_ra), steps the perfusion pressure through
60-140 mmHg with the sinus open and occluded, and writes fig5_coronary.png and a JSON table.

    python cosim/coronary_fig5.py [--out out/fig5]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hemofmu.demo.fig5 import fig5
from hemofmu.run.scenario import run_scenario


def main() -> None:
    """Run the experiment and print the per-level table."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="out/fig5")
    args = parser.parse_args()
    out = Path(args.out)
    table = fig5(run_scenario("normal").result, out)
    (out / "fig5_coronary.json").write_text(json.dumps(table, indent=2) + "\n")
    print(json.dumps(table, indent=2))


if __name__ == "__main__":
    main()
