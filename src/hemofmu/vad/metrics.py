"""Figures of merit of a modelled against a measured flow (ml/s), as in the identification
literature: fit %, VAF %, RMSE and the stroke-volume error."""

from __future__ import annotations

import numpy as np


def fit_percent(y: np.ndarray, y_model: np.ndarray) -> float:
    """100 (1 - ||y - ŷ|| / ||y - mean(y)||); -inf for a diverged (non-finite) model."""
    if not np.all(np.isfinite(y_model)):
        return -np.inf
    with np.errstate(over="ignore"):  # a diverging free run: a huge but finite error
        error = np.linalg.norm(y - y_model)
    return float(100.0 * (1.0 - error / np.linalg.norm(y - y.mean())))


def vaf_percent(y: np.ndarray, y_model: np.ndarray) -> float:
    """Variance accounted for: 100 (1 - var(y - ŷ) / var(y))."""
    if not np.all(np.isfinite(y_model)):
        return -np.inf
    return float(100.0 * (1.0 - np.var(y - y_model) / np.var(y)))


def rmse(y: np.ndarray, y_model: np.ndarray) -> float:
    """Root-mean-square error (units of y)."""
    return float(np.sqrt(np.mean((y - y_model) ** 2)))


def rises(t: np.ndarray, signal: np.ndarray, level: float) -> np.ndarray:
    """Times (s) of the upward crossings of `level`, linearly interpolated."""
    k = np.flatnonzero((signal[:-1] <= level) & (signal[1:] > level))
    return t[k] + (level - signal[k]) / (signal[k + 1] - signal[k]) * (t[k + 1] - t[k])


def beat_period(t: np.ndarray, driver_pressure: np.ndarray) -> float:
    """The pump beat period (s): mean interval between the first and the last upward
    crossing of the driver pressure through its mean."""
    crossings = rises(t, driver_pressure, float(driver_pressure.mean()))
    if len(crossings) < 2:
        raise ValueError("fewer than two pump beats in the series")
    return float((crossings[-1] - crossings[0]) / (len(crossings) - 1))


def scores(t: np.ndarray, y: np.ndarray, y_model: np.ndarray, period: float) -> dict[str, float]:
    """fit %, VAF %, RMSE (ml/s) and stroke volume (mean flow x beat period) error (ml)."""
    stroke = float(np.mean(y) * period)
    return {"fit_percent": fit_percent(y, y_model), "vaf_percent": vaf_percent(y, y_model),
            "rmse_ml_s": rmse(y, y_model), "stroke_volume_ml": stroke,
            "stroke_volume_error_ml": float(np.mean(y_model) * period) - stroke}
