"""Co-simulation of two FMUs: the left-heart-failure circulation and the POLVAD pump.

Builds the `lhf_vad_ports` and `polvad` unit FMUs and the monolithic `lvad` FMU, couples the
first two (P_la, P_as -> pump; Q_in, Q_out -> circulation) at several communication steps,
and reports the coupled indices against the monolithic FMU.

    python cosim/couple_lvad.py [--out out/cosim] [--duration 60]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hemofmu.codegen.build import build_fmu
from hemofmu.fmu.coupling import Fmus, compare
from hemofmu.fmu.kernel_fmu import scenario_spec
from hemofmu.model import load_model
from hemofmu.model.scenarios import UNITS
from hemofmu.solve.periodic import common_period_beats


def main() -> None:
    """Build the FMUs, run the comparison, write coupled_lvad.json."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="out/cosim")
    parser.add_argument("--duration", type=float, default=60.0)
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    lvad = load_model("lvad")
    fmus = Fmus(
        circulation=build_fmu(scenario_spec(load_model("lhf_vad_ports", folder=UNITS)),
                              out / "lhf_vad_ports.fmu"),
        pump=build_fmu(scenario_spec(load_model("polvad", folder=UNITS)), out / "polvad.fmu"),
        monolithic=build_fmu(scenario_spec(lvad), out / "lvad.fmu"),
    )
    report = compare(fmus, args.duration, (1e-3, 2e-3, 5e-3, 1e-2),
                     common_period_beats(lvad.dae, lvad.parameters) or 1)
    (out / "coupled_lvad.json").write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report, indent=2))


if __name__ == "__main__":
    main()
