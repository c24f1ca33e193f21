"""Co-simulation master on fmpy's low-level API (FMU2Slave): branch two futures from one state.

Runs the `normal` FMU for 30 s, saves the FMU state, then
  A) switches on left heart failure (Emax_lv 2.95 -> 0.8 mmHg/ml) at t = 30 s,
  B) restores the saved state and continues healthy,
for 30 s more each, and plots aortic and left atrial pressure of both futures.

    python cosim/branch_heart_failure.py [--fmu normal.fmu] [--out out/cosim]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from hemofmu.codegen.build import build_fmu
from hemofmu.fmu.kernel_fmu import scenario_spec
from hemofmu.model import load_model
from hemofmu.output.plots import finish

COMM_STEP = 0.01  # s
SWITCH_TIME = 30.0  # s
END_TIME = 60.0  # s
SIGNALS = ("P_as", "P_la", "Q_ao")


def run(slave: FMU2Slave, vr: dict[str, int], t0: float, t1: float) -> np.ndarray:
    """doStep from t0 to t1 in COMM_STEP steps; rows of (t, *SIGNALS)."""
    rows = []
    count = round((t1 - t0) / COMM_STEP)
    for k in range(count):
        t = t0 + k * COMM_STEP
        slave.doStep(currentCommunicationPoint=t, communicationStepSize=COMM_STEP)
        rows.append([t + COMM_STEP, *slave.getReal([vr[s] for s in SIGNALS])])
    return np.array(rows)


def last_beats_mean(rows: np.ndarray, column: int, seconds: float = 4.0) -> float:
    """Mean of a signal over the last `seconds` of a branch."""
    window = rows[:, 0] >= rows[-1, 0] - seconds
    return float(np.mean(rows[window, column]))


def main() -> None:
    """Build (or take) the FMU, run the two branches, write figure and JSON."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--fmu", help="an existing normal.fmu (default: build it now)")
    parser.add_argument("--out", default="out/cosim")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fmu = Path(args.fmu) if args.fmu else build_fmu(scenario_spec(load_model("normal")),
                                                    out / "normal.fmu")
    description = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in description.modelVariables}
    folder = extract(str(fmu), unzipdir=tempfile.mkdtemp())
    slave = FMU2Slave(guid=description.guid, unzipDirectory=folder,
                      modelIdentifier=description.coSimulation.modelIdentifier,
                      instanceName="circulation")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()

    history = run(slave, vr, 0.0, SWITCH_TIME)
    saved = slave.getFMUstate()
    slave.setReal([vr["Emax_lv"]], [0.8])
    failing = run(slave, vr, SWITCH_TIME, END_TIME)
    slave.setFMUstate(saved)
    healthy = run(slave, vr, SWITCH_TIME, END_TIME)
    slave.freeFMUstate(saved)
    slave.terminate()
    slave.freeInstance()

    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for rows, label in ((history, "before the switch"), (healthy, "B: healthy"),
                        (failing, "A: left heart failure at 30 s")):
        axes[0].plot(rows[:, 0], rows[:, 1], label=label, lw=0.8)
        axes[1].plot(rows[:, 0], rows[:, 2], label=label, lw=0.8)
    axes[0].set_ylabel("P_as, mmHg")
    axes[1].set_ylabel("P_la, mmHg")
    axes[1].set_xlabel("time, s")
    axes[0].set_title("One FMU state, two futures (fmi2GetFMUstate / fmi2SetFMUstate)")
    finish(fig, axes, out / "branch_heart_failure.png", "upper left")
    summary = {branch: {"aortic_mean_mmhg": last_beats_mean(rows, 1),
                        "la_mean_mmhg": last_beats_mean(rows, 2),
                        "cardiac_output_l_min": last_beats_mean(rows, 3) * 0.06}
               for branch, rows in (("healthy", healthy), ("left_heart_failure", failing))}
    (out / "branch_heart_failure.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
