"""Figures of runs: the panels a netlist names ([plots]), PV loops, the paper's Fig. 2 and the
atrial kick (PNG via matplotlib Agg)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from hemofmu.solve.result import Result


def finish(fig: plt.Figure, axes: list, path: Path, legend_loc: str = "upper right") -> None:
    """Grid and legend on every axis, tight layout, write the PNG (110 dpi), close."""
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc=legend_loc)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def label_stack(axes: list, ylabels: tuple[str, ...], xlabel: str, title: str) -> None:
    """Y labels of stacked panels, the x label of the bottom one, the title of the top one."""
    for ax, label in zip(axes, ylabels, strict=True):
        ax.set_ylabel(label)
    axes[-1].set_xlabel(xlabel)
    axes[0].set_title(title)


def _last(result: Result, beats: int) -> tuple:
    a, b = result.last_beats(beats)
    mask = result.window(a, b)
    return result.t[mask] - a, mask


def plot_panels(result: Result, panels: dict[str, tuple[str, ...]], path: Path, title: str,
                beats: int = 3) -> None:
    """Stacked panels over the last `beats` beats, one per entry (label -> the symbols drawn
    in it, a netlist's [plots.NAME]); each y label is the panel's and its signals' unit."""
    t, mask = _last(result, beats)
    fig, axes = plt.subplots(len(panels), 1, figsize=(8, 1.5 + 2.5 * len(panels)), sharex=True,
                             squeeze=False)
    axes = list(axes[:, 0])
    for ax, symbols in zip(axes, panels.values(), strict=True):
        for name in symbols:
            ax.plot(t, result[name][mask], label=name)
    ylabels = tuple(f"{label}, {result.units.get(symbols[0]) or '-'}"
                    for label, symbols in panels.items())
    label_stack(axes, ylabels, "time in window, s", title)
    axes[0].title.set(fontsize=9, wrap=True)  # a scenario's description can be long
    finish(fig, axes, path)


def plot_pv_loops(results: dict[str, Result], path: Path) -> None:
    """Left and right ventricular pressure-volume loops of the last beat, one line per run."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    for label, result in results.items():
        _, mask = _last(result, 1)
        axes[0].plot(result["V_lv"][mask], result["P_lv"][mask], label=label)
        axes[1].plot(result["V_rv"][mask], result["P_rv"][mask], label=label)
    for ax, side in zip(axes, ("left", "right"), strict=True):
        ax.set_xlabel(f"{side} ventricular volume, ml")
        ax.set_ylabel(f"{side} ventricular pressure, mmHg")
    finish(fig, axes, path, "best")


def plot_fig2(results: dict[str, Result], path: Path, beats: int = 3) -> None:
    """The paper's Fig. 2: atrial P_la and arterial P_as pressure (mmHg) for each condition."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for label, result in results.items():
        t, mask = _last(result, beats)
        axes[0].plot(t, result["P_la"][mask], label=label)
        axes[1].plot(t, result["P_as"][mask], label=label)
    axes[0].set_ylabel("P_la, mmHg")
    axes[1].set_ylabel("P_as, mmHg")
    axes[1].set_xlabel("time in window, s")
    axes[0].set_title("Atrial and arterial pressure (paper Fig. 2)")
    finish(fig, axes, path)


def plot_atrial_kick(results: dict[str, Result], path: Path) -> None:
    """Left atrial pressure (mmHg), mitral flow (ml/s) and LV volume (ml) over the last beat,
    one line per run; the atrial contraction shaded."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 7.5), sharex=True)
    for label, result in results.items():
        t, mask = _last(result, 1)
        for ax, name in zip(axes, ("P_la", "Q_mi", "V_lv"), strict=True):
            ax.plot(t, result[name][mask], label=f"{name} {label}")
        contracting = result["e_atrial"][mask] > 0.0
        if contracting.any():
            for ax in axes:
                ax.axvspan(t[contracting][0], t[contracting][-1], color="tab:orange",
                           alpha=0.12)
    label_stack(axes, ("left atrium, mmHg", "mitral flow, ml/s", "LV volume, ml"),
                "time in the last beat, s (shaded: atrial systole)",
                "The atrial kick: passive and contracting atria")
    finish(fig, axes, path, "best")
