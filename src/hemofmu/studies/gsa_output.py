"""What a global sensitivity analysis draws: one bar figure per index, labelled from the index
catalogue."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hemofmu.output.plots import plt
from hemofmu.solve.catalogue import index_record


def plot_indices(scenario: str, method: str, names: list[str], results: dict,
                 out: Path) -> list[Path]:
    """OUT/METHOD_INDEX.png per analysed index: S1 and ST (Sobol) or mu* and sigma (Morris)
    of each parameter in `names`, with their 95 % intervals."""
    first, second = (("S1", "ST"), ("mu_star", "sigma"))[method == "morris"]
    paths = []
    for index, s in results.items():
        fig, ax = plt.subplots(figsize=(8, 4))
        x = np.arange(len(names))
        errors = (s.get(f"{first}_conf"), s.get(f"{second}_conf"))
        ax.bar(x - 0.2, s[first], 0.4, yerr=errors[0], label=first, capsize=2)
        ax.bar(x + 0.2, s[second], 0.4, yerr=errors[1], label=second, capsize=2)
        ax.set_xticks(x, names, rotation=60, ha="right", fontsize=7)
        ax.set_title(f"{scenario}: {method} indices of {index_record(index).heading}")
        ax.legend()
        fig.tight_layout()
        path = out / f"{method}_{index}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)
    return paths
