"""The LVAD SSP package in libcosim, Ecos and fmpy.ssp against the master of couple_lvad.py.

Builds `hemofmu build-ssp lvad_two_fmu`, runs it in each tool at one communication step and
prints (and writes to ssp_lvad.json) the largest difference of each pressure and pump flow
from fmu/coupling.run_coupled on the same FMUs and grid.

    python cosim/ssp_lvad.py [--out out/ssp] [--duration 10] [--step 0.001]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from hemofmu.fmu.ssp_masters import (
    ecos_unavailable,
    run_couple_lvad,
    run_ecos,
    run_fmpy_ssp,
    run_libcosim,
)
from hemofmu.fmu.ssp_package import build_ssp
from hemofmu.fmu.ssp_systems import LVAD_TWO_FMU

PROBES = [*(("circulation", n) for n in ("P_lv", "P_la", "P_as", "P_rv", "P_ra", "P_ap")),
          ("pump", "P_pn"), ("pump", "Q_in"), ("pump", "Q_out")]


def main() -> None:
    """Build the package, run the tools, write ssp_lvad.json."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="out/ssp")
    parser.add_argument("--duration", type=float, default=10.0)
    parser.add_argument("--step", type=float, default=1e-3)
    args = parser.parse_args()
    out = Path(args.out)
    package = build_ssp(LVAD_TWO_FMU, out / "lvad_two_fmu.ssp")
    steps = round(args.duration / args.step)
    ours = run_couple_lvad(args.step, steps, PROBES)
    runs = {"libcosim": lambda: run_libcosim(package, args.step, steps, PROBES),
            "fmpy.ssp": lambda: run_fmpy_ssp(package, args.step, steps, PROBES)}
    skipped = ecos_unavailable()
    if skipped is None:
        runs["ecos"] = lambda: run_ecos(package, args.step, steps, PROBES, LVAD_TWO_FMU.name)
    report: dict[str, object] = {"duration_s": args.duration, "step_s": args.step,
                                 "ecos_skipped": skipped}
    for tool, run in runs.items():
        largest = np.abs(run() - ours).max(axis=0)
        report[tool] = {f"{c}.{v}": float(d) for (c, v), d in zip(PROBES, largest, strict=True)}
    (out / "ssp_lvad.json").write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
