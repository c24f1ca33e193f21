"""What a sensitivity study writes: sensitivity.csv, the Markdown tables and its figures
(heat map, tornado), labelled from the index catalogue."""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import SymLogNorm

from hemofmu.solve.catalogue import CATALOGUE
from hemofmu.studies.sensitivity import SensitivityStudy

TORNADO_INDICES = ("cardiac_output_l_min", "aortic_mean_mmhg", "la_mean_mmhg")


def index_label(key: str) -> str:
    """The catalogue's label of an index; a calibration condition's `condition.key` keeps its
    prefix; a key the catalogue lacks stays as it is."""
    condition, _, bare = key.rpartition(".")
    record = CATALOGUE.get(bare)
    if record is None:
        return key
    return f"{condition}: {record.label}" if condition else record.label


def top_table(study: SensitivityStudy, keys: tuple[str, ...] = TORNADO_INDICES,
              count: int = 8) -> str:
    """A markdown table: the largest normalised sensitivities of each index in `keys`."""
    keys = tuple(k for k in keys if k in study.indices)
    ranked = {k: study.ranked(k, count) for k in keys}
    lines = ["| rank | " + " | ".join(f"{index_label(k)} (p/y dy/dp)" for k in keys) + " |",
             "|---:|" + "---|" * len(keys)]
    for r in range(count):
        cells = [f"{ranked[k][r][0]} {ranked[k][r][1]:+.3f}" for k in keys]
        lines.append(f"| {r + 1} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def floquet_text(study: SensitivityStudy) -> str:
    """One sentence on the Floquet multipliers of the study's steady state."""
    facts = study.shooting.summary()
    moduli = ", ".join(f"{m:.3g}" for m in facts["floquet_moduli"][:5])
    return (f"Shooting converged in {facts['shooting_iterations']} Newton steps (scaled "
            f"residual {facts['shooting_residual']:.1e}); the largest Floquet multipliers "
            f"(trivial volume mode left out) have moduli {moduli}: a perturbation decays "
            f"1000-fold in {facts['perturbation_decay_beats']:.1f} beats.")


def write_csv(study: SensitivityStudy, path: Path) -> None:
    """sensitivity.csv: one row per (index, parameter)."""
    rows = study.rows()
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def plot_heat_map(study: SensitivityStudy, path: Path) -> None:
    """Normalised sensitivities, parameters x indices, on a symmetric colour scale."""
    norm = np.nan_to_num(study.normalised.T)
    limit = max(float(np.abs(norm).max()), 1e-12)
    fig, ax = plt.subplots(figsize=(1.0 + 0.55 * len(study.indices),
                                    1.5 + 0.2 * len(study.parameters)))
    image = ax.imshow(norm, cmap="RdBu_r", aspect="auto",
                      norm=SymLogNorm(1e-2, vmin=-limit, vmax=limit))
    ax.set_xticks(range(len(study.indices)), [index_label(k) for k in study.indices],
                  rotation=60, ha="right",
                  fontsize=7)
    ax.set_yticks(range(len(study.parameters)), study.parameters, fontsize=6)
    fig.colorbar(image, ax=ax, label="p/y dy/dp (linear within +-0.01)")
    ax.set_title(f"{study.scenario}: normalised sensitivities at periodic steady state",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_tornado(study: SensitivityStudy, path: Path, count: int = 12) -> None:
    """The largest normalised sensitivities of cardiac output, mean aortic and mean LA
    pressure (those of them the study holds), one panel each."""
    keys = [k for k in TORNADO_INDICES if k in study.indices] or study.indices[:1]
    fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 0.35 * count + 1.2))
    for ax, key in zip(np.atleast_1d(axes), keys, strict=True):
        ranked = study.ranked(key, count)[::-1]
        values = [v for _, v in ranked]
        ax.barh(range(len(ranked)), values, color=["tab:red" if v > 0 else "tab:blue"
                                                   for v in values])
        ax.set_yticks(range(len(ranked)), [n for n, _ in ranked], fontsize=7)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_title(index_label(key), fontsize=9)
        ax.set_xlabel("p/y dy/dp")
    fig.suptitle(f"{study.scenario}: largest normalised sensitivities", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
