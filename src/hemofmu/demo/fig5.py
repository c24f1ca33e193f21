"""The paper's Fig. 5: coronary capillary-to-vein flow under varied perfusion pressure.

The open-loop coronary unit FMU (models/units/coronary.toml) is driven by a co-simulation
master: the LV pressure P_lv(t) and the shape of the aortic pressure are one steady beat of
the closed-loop `normal` run, repeated; the perfusion (aortic) pressure P_il steps through
mean levels; P_ra is held. Panel A: normal sinus resistance; B: coronary sinus occlusion.
The per-level table averages over the whole beats of each level once the unit has settled,
so that at steady state the mean inflow equals the mean capillary-to-vein outflow.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from hemofmu.codegen.build import build_fmu
from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.kernel_fmu import scenario_spec
from hemofmu.model import load_model
from hemofmu.model.scenarios import UNITS
from hemofmu.solve.result import Result

PERFUSION_LEVELS = (60.0, 80.0, 100.0, 120.0, 140.0)  # mmHg, mean aortic pressure
SECONDS_PER_LEVEL = 8.0
SETTLE = 4.0  # s after each level step before the whole-beat averages start
COMM_STEP = 1e-3  # s: inputs are held over a communication step
RIGHT_ATRIAL = 4.0  # mmHg
OCCLUDED_R_VEN = 1e9  # mmHg*s/ml


@dataclass(frozen=True)
class DrivingBeat:
    """One steady beat of the closed loop: time from beat start (s), P_lv and P_as (mmHg)."""

    t: np.ndarray
    p_lv: np.ndarray
    p_as: np.ndarray

    @property
    def period(self) -> float:
        """Length of the repeated beat (s)."""
        return float(self.t[-1])

    def at(self, time: float) -> tuple[float, float]:
        """(P_lv, P_as - mean P_as) at `time`, the beat repeated."""
        phase = time % self.period
        lv = float(np.interp(phase, self.t, self.p_lv))
        pulse = float(np.interp(phase, self.t, self.p_as)) - float(np.mean(self.p_as))
        return lv, pulse


def steady_beat(result: Result) -> DrivingBeat:
    """The last complete beat of a closed-loop result."""
    a, b = result.last_beats(1)
    mask = result.window(a, b)
    return DrivingBeat(result.t[mask] - a, result["P_lv"][mask], result["P_as"][mask])


def drive(fmu: Path, beat: DrivingBeat, r_ven: float) -> dict[str, np.ndarray]:
    """Run the unit FMU through the perfusion levels; the recorded signals per 1 ms."""
    runner = FmuInstance(fmu, start_values={"R_ven": r_ven})
    names = ["Q_cv", "Q_art", "P_ven"]
    rows = []
    total = SECONDS_PER_LEVEL * len(PERFUSION_LEVELS)
    for k in range(round(total / COMM_STEP)):
        t = k * COMM_STEP
        level = PERFUSION_LEVELS[min(int(t // SECONDS_PER_LEVEL), len(PERFUSION_LEVELS) - 1)]
        lv, pulse = beat.at(t)
        runner.set("P_il", level + pulse)
        runner.set("P_lv", lv)
        runner.set("P_ra", RIGHT_ATRIAL)
        runner.step_to(t + COMM_STEP)
        rows.append([t + COMM_STEP, level + pulse, level, *runner.get(names)])
    runner.close()
    data = np.array(rows)
    return {"t": data[:, 0], "P_il": data[:, 1], "level": data[:, 2],
            "Q_cv": data[:, 3], "Q_art": data[:, 4], "P_ven": data[:, 5]}


def level_summary(run: dict[str, np.ndarray], period: float) -> list[dict[str, float]]:
    """Per perfusion level, over its whole beats (period s) from SETTLE s after the step:
    mean and min capillary-to-vein flow, mean inflow (ml/s), mean venous pressure (mmHg)."""
    rows = []
    for k, level in enumerate(PERFUSION_LEVELS):
        first = math.ceil((k * SECONDS_PER_LEVEL + SETTLE) / period - 1e-9) * period
        last = math.floor((k + 1) * SECONDS_PER_LEVEL / period + 1e-9) * period
        mask = (run["t"] > first + 1e-9) & (run["t"] <= last + 1e-9)
        rows.append({"perfusion_mmhg": level,
                     "capillary_to_vein_mean_ml_s": float(np.mean(run["Q_cv"][mask])),
                     "capillary_to_vein_min_ml_s": float(np.min(run["Q_cv"][mask])),
                     "coronary_inflow_mean_ml_s": float(np.mean(run["Q_art"][mask])),
                     "coronary_venous_mean_mmhg": float(np.mean(run["P_ven"][mask]))})
    return rows


def plot(runs: dict[str, dict[str, np.ndarray]], path: Path) -> None:
    """Two panels like the paper's Fig. 5: A normal, B sinus occlusion."""
    fig, axes = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    for ax, (label, run) in zip(axes, runs.items(), strict=True):
        ax.plot(run["t"], run["Q_cv"], lw=0.5, color="tab:blue")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel("Q_lcx2 + Q_lad2, ml/s")
        ax.set_title(label, fontsize=10)
        twin = ax.twinx()
        twin.plot(run["t"], run["level"], color="tab:red", lw=1.0)
        twin.set_ylabel("mean perfusion P_il, mmHg", color="tab:red")
        ax.grid(alpha=0.3)
    axes[1].set_xlabel("time, s")
    fig.suptitle("Coronary flow from the capillaries to the veins (paper Fig. 5)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig5(normal: Result, out: Path) -> dict[str, list[dict[str, float]]]:
    """Build the unit FMU, drive it for normal and occluded sinus, write fig5_coronary.png."""
    beat = steady_beat(normal)
    with tempfile.TemporaryDirectory(prefix="hemofmu-cc-") as scratch:
        fmu = build_fmu(scenario_spec(load_model("coronary", folder=UNITS)),
                        Path(scratch) / "coronary.fmu")
        runs = {"A: normal (R_ven = 1 mmHg s/ml)": drive(fmu, beat, 1.0),
                "B: coronary sinus occlusion (R_ven = 1e9)": drive(fmu, beat, OCCLUDED_R_VEN)}
    out.mkdir(parents=True, exist_ok=True)
    plot(runs, out / "fig5_coronary.png")
    normal_run, occluded_run = runs.values()
    return {"normal": level_summary(normal_run, beat.period),
            "occlusion": level_summary(occluded_run, beat.period)}
