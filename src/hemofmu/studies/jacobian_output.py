"""What the Jacobian study draws: every time constant of the linearised DAE over the beat."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hemofmu.output.plots import finish, plt
from hemofmu.studies.jacobian import BeatLinearisation, decay_rates


def plot_time_constants(lin: BeatLinearisation, path: Path) -> None:
    """Every time constant (s, log scale) over the beat, and the 2 ms kernel step."""
    fig, ax = plt.subplots(figsize=(9, 5))
    for k, eigenvalues in enumerate(lin.eigenvalues):
        taus = 1.0 / decay_rates(eigenvalues)
        ax.semilogy(np.full(taus.size, lin.t[k]), taus, ".", ms=2, color="C0")
    ax.axhline(2e-3, color="r", lw=1, label="kernel step 2 ms")
    ax.plot([], [], ".", color="C0", label="time constants 1/|Re lambda|")
    ax.set_xlabel("time in the beat (s)")
    ax.set_ylabel("time constant (s)")
    ax.set_title("Linearised DAE over one beat (algebraics eliminated)")
    finish(fig, [ax], path)
