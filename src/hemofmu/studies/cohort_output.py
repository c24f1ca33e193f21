"""What a virtual cohort draws: histograms of the indices and a scatter of the first two over
the patients that reached a steady state, labelled from the index catalogue."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from hemofmu.output.plots import plt
from hemofmu.solve.catalogue import index_record


def plot_cohort(table: pd.DataFrame, indices: tuple[str, ...], title: str, out: Path) -> None:
    """histograms.png (one panel per index, ok patients) and scatter.png (first two)."""
    ok = table[table["status"] == "ok"]
    fig, axes = plt.subplots(1, len(indices), figsize=(4 * len(indices), 3.2), squeeze=False)
    for ax, index in zip(axes[0], indices, strict=True):
        ax.hist(ok[index], bins=25)
        ax.set_xlabel(index_record(index).heading)
        ax.set_ylabel("patients")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(out / "histograms.png", dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.scatter(ok[indices[0]], ok[indices[1]], s=10)
    ax.set_xlabel(index_record(indices[0]).heading)
    ax.set_ylabel(index_record(indices[1]).heading)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "scatter.png", dpi=110)
    plt.close(fig)
