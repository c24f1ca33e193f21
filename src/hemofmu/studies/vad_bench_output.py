"""The vad-bench's figures: confusion matrices per noise level, the Bland-Altman plot of the
stroke volume, and how the scores degrade with noise."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from hemofmu.output.plots import plt

FLAGS = (("full_fill", "full fill"), ("full_empty", "full empty"))


def percent(value: float | None) -> str:
    """A rate as a percentage (n/a without cases)."""
    return "n/a" if value is None else f"{100 * value:.1f} %"


def plot_confusion(scores: dict, path: Path) -> None:
    """One 2x2 matrix (truth x estimate, counts) per flag and noise level."""
    levels = list(scores)
    fig, axes = plt.subplots(len(levels), 2, figsize=(7.0, 3.0 * len(levels)), squeeze=False)
    for row, level in zip(axes, levels, strict=True):
        for ax, (key, label) in zip(row, FLAGS, strict=True):
            c = scores[level]["all"][key]
            matrix = np.array([[c["tp"], c["fn"]], [c["fp"], c["tn"]]])
            ax.imshow(matrix, cmap="Blues")
            for (i, j), value in np.ndenumerate(matrix):
                ax.text(j, i, str(value), ha="center", va="center")
            ax.set_xticks([0, 1], ["est. full", "est. not"])
            ax.set_yticks([0, 1], ["true full", "true not"])
            ax.set_title(f"{label}, noise x{level}: sens {percent(c['sensitivity'])}, "
                         f"spec {percent(c['specificity'])}\n({c['borderline']} borderline "
                         f"left out)", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_bland_altman(frame: pd.DataFrame, scores: dict, path: Path) -> None:
    """Estimated minus true stroke volume against their mean (ml), one panel per noise
    level, bias and 95 % limits of agreement drawn."""
    levels = list(scores)
    fig, axes = plt.subplots(1, len(levels), figsize=(4.2 * len(levels), 3.6), squeeze=False,
                             sharey=True)
    for ax, level in zip(axes[0], levels, strict=True):
        beats = frame[(frame["noise"] == float(level)) & np.isfinite(frame["est_stroke"])]
        for plant, group in beats.groupby("plant"):
            mean = (group["est_stroke"] + group["true_stroke"]) / 2.0
            ax.scatter(mean, group["est_stroke"] - group["true_stroke"], s=3, alpha=0.4,
                       label=plant)
        agreement = scores[level]["all"]["stroke_volume"]["bland_altman_ml"]
        for key, style in (("bias", "-"), ("lower", "--"), ("upper", "--")):
            if agreement[key] is not None:
                ax.axhline(agreement[key], color="k", ls=style, lw=0.8)
        ax.set_title(f"noise x{level}: bias {agreement['bias'] or 0:.2f} ml", fontsize=9)
        ax.set_xlabel("mean of estimated and true stroke volume (ml)")
        ax.legend(fontsize=7, markerscale=3)
    axes[0][0].set_ylabel("estimated - true stroke volume (ml)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_noise(scores: dict, path: Path) -> None:
    """Sensitivity and specificity (%) and the stroke and output errors (%) against noise."""
    levels = [float(level) for level in scores]
    fig, (left, right) = plt.subplots(1, 2, figsize=(9.0, 3.4))
    for key, label in FLAGS:
        for rate in ("sensitivity", "specificity"):
            values = [scores[f"{v:g}"]["all"][key][rate] for v in levels]
            left.plot(levels, [np.nan if v is None else 100 * v for v in values], "o-",
                      label=f"{label} {rate}")
    left.set_ylabel("%")
    left.legend(fontsize=7)
    for label, pick in (("SV median", ("stroke_volume", "relative", "median")),
                        ("SV p95", ("stroke_volume", "relative", "p95")),
                        ("output median", ("pump_output", "median")),
                        ("output p95", ("pump_output", "p95"))):
        values = []
        for v in levels:
            item = scores[f"{v:g}"]["all"]
            for part in pick:
                item = item[part]
            values.append(np.nan if item is None else 100 * item)
        right.plot(levels, values, "o-", label=label)
    right.set_ylabel("|error| (%)")
    right.legend(fontsize=7)
    for ax in (left, right):
        ax.set_xlabel("sensor noise (x the sensor file's RMS)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_bench(frame: pd.DataFrame, scores: dict, out: Path) -> None:
    """confusion.png, bland_altman.png and noise.png in OUT."""
    plot_confusion(scores, out / "confusion.png")
    plot_bland_altman(frame, scores, out / "bland_altman.png")
    plot_noise(scores, out / "noise.png")


def plot_control(results: list[dict], path: Path) -> None:
    """Controller traces over the cohort: each patient's pump output (TRACE_STEP means of the true
    outflow) as a fraction of its best fixed setting, and the rate and systole it was set
    to per beat, fed with the truth (solid) and with the estimates (dashed)."""
    fig, axes = plt.subplots(3, 1, figsize=(9.0, 8.5), sharex=True)
    for k, result in enumerate(results):
        colour = f"C{k % 10}"
        for source, style in (("truth", "-"), ("estimate", "--")):
            run = result["runs"][source]
            if result["best_fixed_l_min"]:
                axes[0].plot(run["trace_t"], np.array(run["trace_l_min"])
                             / result["best_fixed_l_min"], style, color=colour, lw=0.8)
            axes[1].step(run["beat_t"], run["bpm"], style, color=colour, lw=0.8, where="post")
            axes[2].step(run["beat_t"], 100 * np.array(run["sys"]), style, color=colour,
                         lw=0.8, where="post")
    axes[0].axhline(1.0, color="k", lw=0.8)
    axes[0].set_ylabel("output / best fixed")
    axes[1].set_ylabel("BPM (1/min)")
    axes[2].set_ylabel("SYS (%)")
    axes[2].set_xlabel("time (s)")
    axes[0].set_title("Controller over the cohort: truth-fed (solid), estimate-fed (dashed), "
                      "one colour per patient", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
