"""Calibration to measured indices: bounded Levenberg-Marquardt with exact sensitivities.

One steady beat at one load probes the LV's end-systolic pressure-volume relation at one
point only, so Emax and V0 compensate each other; a second load (the clinical preload
reduction, a further condition of the targets file: hemofmu.studies.calibration_targets)
separates them, as a family of PV loops does at catheterisation.

Each step needs every condition's steady-state indices and their sensitivities
(studies/sensitivity.py); the residuals are (y - measured) / sigma, the parameters are
scaled by their start values and kept within their declared bounds. Confidence intervals
come from the Fisher information J^T J at the estimate (J: d residual / d parameter), i.e.
the linearised covariance (J^T J)^-1. The calibrated scenario file:
hemofmu.studies.calibrated_scenario.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hemofmu.errors import InputError
from hemofmu.model import Model
from hemofmu.model.dae import Dae
from hemofmu.solve.reference import SimulationError, State
from hemofmu.studies.calibration_targets import Targets, load_targets
from hemofmu.studies.identifiability import MIN_IMPORTANCE, analyse, collinearity_index
from hemofmu.studies.sensitivity import (
    SensitivityStudy,
    default_parameters,
    sensitivity_study,
    steady_model,
)

__all__ = ["Calibration", "Fit", "bounds", "calibrate", "choose_parameters", "load_targets"]
# load_targets re-exported: reading the targets and fitting them are the calibration's
# two entry points (hemofmu.studies.calibrate.load_targets, .calibrate)

MAX_ITERATIONS = 30
STEP_TOLERANCE = 1e-7  # largest relative parameter step at convergence
COST_TOLERANCE = 1e-6  # chi2 gain of a step below which the fit has converged
MAX_STEP = 0.3  # largest relative change of a parameter in one step (a trust region: far
#                 steps reach hearts the shooting cannot settle in reasonable time)
Z95 = 1.959964  # two-sided 95 % normal quantile


@dataclass(frozen=True)
class Calibration:
    """The estimate, its uncertainty and the fit."""

    scenario: str
    parameters: list[str]
    start: np.ndarray
    estimate: np.ndarray
    sd: np.ndarray  # standard deviations from the Fisher information
    correlation: np.ndarray
    at_bound: list[bool]
    targets: Targets
    fitted: np.ndarray
    iterations: int
    identifiability: dict
    model: Model  # the calibrated model (events folded in)

    @property
    def cost(self) -> float:
        """Sum of squared normalised residuals (chi^2)."""
        return float(np.sum(((self.fitted - self.targets.values) / self.targets.sigmas) ** 2))

    def to_json(self) -> dict:
        """Everything for calibration.json."""
        return {
            "scenario": self.scenario,
            "iterations": self.iterations,
            "chi2": self.cost,
            "degrees_of_freedom": len(self.targets.keys) - len(self.parameters),
            "parameters": {name: {"start": float(self.start[j]),
                                  "estimate": float(self.estimate[j]),
                                  "sd": float(self.sd[j]),
                                  "ci95": [float(self.estimate[j] - Z95 * self.sd[j]),
                                           float(self.estimate[j] + Z95 * self.sd[j])],
                                  "at_bound": self.at_bound[j]}
                           for j, name in enumerate(self.parameters)},
            "correlation": self.correlation.tolist(),
            "fit": {key: {"measured": float(self.targets.values[i]),
                          "sigma": float(self.targets.sigmas[i]),
                          "fitted": float(self.fitted[i]),
                          "residual_sigmas": float((self.fitted[i] - self.targets.values[i])
                                                   / self.targets.sigmas[i])}
                    for i, key in enumerate(self.targets.keys)},
            "identifiability": self.identifiability,
        }


def bounds(dae: Dae, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Declared [minimum, maximum] of each parameter (positive ones kept > 0)."""
    lower, upper = [], []
    for name in names:
        spec = dae.parameter_specs[name]
        low = spec.minimum
        if spec.positive:
            low = max(low, 0.0)
        lower.append(low)
        upper.append(spec.maximum)
    return np.array(lower), np.array(upper)


def _study(model: Model, names: list[str], keys: list[str],
           start: State | None) -> SensitivityStudy:
    """The sensitivity study, shooting from `start`; from warm-up beats if that fails."""
    try:
        return sensitivity_study(model, names, keys, start=start)
    except SimulationError:
        if start is None:
            raise
        return sensitivity_study(model, names, keys)


@dataclass(frozen=True)
class Fit:
    """The indices of every condition and their sensitivities, at one parameter point."""

    studies: list[SensitivityStudy]  # one per condition, in the targets' order

    @classmethod
    def at(cls, model: Model, targets: Targets, names: list[str],
           previous: Fit | None = None) -> Fit:
        """Shoot every condition of `model` (from the previous fit's steady states)."""
        starts = [s.shooting.state for s in previous.studies] if previous else \
            [None] * len(targets.conditions)
        return cls([_study(c.applied(model), names, c.keys, start)
                    for c, start in zip(targets.conditions, starts, strict=True)])

    def stacked(self, targets: Targets) -> SensitivityStudy:
        """One study over every condition's indices (labelled), derivatives with respect
        to the baseline's parameters (a condition's shift does not change them)."""
        base = self.studies[0]
        return SensitivityStudy(base.scenario, base.parameters, base.parameter_values,
                                targets.keys, np.concatenate([s.values for s in self.studies]),
                                np.vstack([s.absolute for s in self.studies]), base.shooting)

    def cost(self, targets: Targets) -> float:
        """chi^2: the sum of squared normalised residuals over every condition."""
        values = np.concatenate([s.values for s in self.studies])
        return float(np.sum(((values - targets.values) / targets.sigmas) ** 2))


def choose_parameters(model: Model, targets: Targets, path: Path
                      ) -> tuple[list[str], dict, Fit]:
    """The parameters to estimate: the estimable ones among the candidates, or those given
    (refused if one of them does not move the targets; their collinearity is reported),
    and the fit over the candidates at the model's values. Parameters that a condition sets
    to a value are not candidates."""
    candidates = [n for n in targets.parameters or targets.candidates
                  or default_parameters(model.dae) if n not in targets.fixed]
    fit = Fit.at(model, targets, candidates)
    study = fit.stacked(targets)
    report = analyse(study, targets.sigmas)
    names = targets.parameters or report.estimable
    if not names:
        raise InputError(str(path), "targets", "no identifiable parameter: none of "
                         f"{', '.join(candidates)} moves these targets by "
                         f">= {MIN_IMPORTANCE} sigma (RMS) for a 100 % change")
    weak = [n for n, w in zip(study.parameters, report.importance, strict=True)
            if n in names and w < MIN_IMPORTANCE]
    if weak:
        raise InputError(str(path), "estimate.parameters", "not identifiable from these "
                         f"targets: {', '.join(weak)} (moves them by < {MIN_IMPORTANCE} sigma "
                         "for a 100 % change)")
    summary = report.to_json()
    summary["collinearity_index_of_estimated"] = collinearity_index(
        report.scaled, [study.parameters.index(n) for n in names])
    return names, summary, fit


def calibrate(model: Model, targets: Targets, path: Path,
              progress: Callable[[int, float, dict[str, float]], None] | None = None
              ) -> Calibration:
    """Fit the chosen parameters to the targets of every condition from the model's values
    (bounded Levenberg-Marquardt in parameters scaled by their start values);
    `progress(iteration, chi2, values)` after each accepted step."""
    model = steady_model(model)
    names, identifiability, fit = choose_parameters(model, targets, path)
    if fit.studies[0].parameters != names:
        fit = Fit.at(model, targets, names, fit)
    start = np.array([model.value(n) for n in names])
    scale = np.where(start != 0.0, np.abs(start), 1.0)
    lower, upper = bounds(model.dae, names)
    current, damping = start.copy(), 1e-3
    cost = fit.cost(targets)
    iterations = 0
    while iterations < MAX_ITERATIONS:
        iterations += 1
        study = fit.stacked(targets)
        jac = study.absolute * scale[None, :] / targets.sigmas[:, None]
        residual = (study.values - targets.values) / targets.sigmas
        normal = jac.T @ jac
        step = np.linalg.solve(normal + damping * np.diag(np.diag(normal) + 1e-12),
                               -jac.T @ residual)
        step *= min(1.0, MAX_STEP / max(float(np.max(np.abs(step * scale / current))), 1e-300))
        trial = np.clip(current + step * scale, lower, upper)
        if np.max(np.abs(trial - current) / scale) < STEP_TOLERANCE:
            break
        try:
            candidate = Fit.at(model.with_values(dict(zip(names, trial, strict=True))),
                               targets, names, fit)
            trial_cost = candidate.cost(targets)
        except (SimulationError, InputError):
            trial_cost = math.inf
        if trial_cost < cost:
            gain = cost - trial_cost
            current, fit, cost, damping = trial, candidate, trial_cost, damping / 3
            if progress:
                progress(iterations, cost, dict(zip(names, map(float, current), strict=True)))
            if gain < COST_TOLERANCE:
                break
        else:
            damping *= 10
    study = fit.stacked(targets)
    jac = study.absolute / targets.sigmas[:, None]
    covariance = np.linalg.pinv(jac.T @ jac)
    sd = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    correlation = covariance / np.outer(np.maximum(sd, 1e-300), np.maximum(sd, 1e-300))
    at_bound = [bool(np.isclose(v, lo) or np.isclose(v, hi))
                for v, lo, hi in zip(current, lower, upper, strict=True)]
    return Calibration(model.scenario.name, names, start, current, sd, correlation, at_bound,
                       targets, study.values, iterations, identifiability,
                       model.with_values(dict(zip(names, current, strict=True))))
