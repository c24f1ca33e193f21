"""Calibration to measured indices: bounded Levenberg-Marquardt with exact sensitivities.

The targets file (TOML) holds measured indices with units and uncertainties, and optionally
the parameters to estimate:

    [targets]
    cardiac_output_l_min = { value = 3.65, unit = "L/min", sigma = 0.2 }
    [estimate]
    parameters = ["Emax_lv", "LH.ventricle.V0", "blood_volume"]   # else: chosen by
    candidates = ["Emax_lv", ...]      # identifiability among these (default: all tunable)

Each step needs the steady-state indices and their sensitivities (studies/sensitivity.py);
the residuals are (y - measured) / sigma, the parameters are scaled by their start values
and kept within their declared bounds. Confidence intervals come from the Fisher
information J^T J at the estimate (J: d residual / d parameter), i.e. the linearised
covariance (J^T J)^-1.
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
from hemofmu.model.parameters import normalise_unit, read_toml
from hemofmu.solve.reference import SimulationError, State
from hemofmu.studies.identifiability import MIN_IMPORTANCE, analyse, collinearity_index
from hemofmu.studies.sensitivity import (
    SensitivityStudy,
    available_indices,
    default_parameters,
    resolve_parameters,
    sensitivity_study,
    steady_model,
)

# index key suffix -> unit of the index
INDEX_UNITS = (("_l_min", "L/min"), ("_ml_min", "ml/min"), ("_mmhg", "mmHg"), ("_ml", "ml"),
               ("_bpm", "1/min"), ("_fraction", "1"))
MAX_ITERATIONS = 30
STEP_TOLERANCE = 1e-7  # largest relative parameter step at convergence
COST_TOLERANCE = 1e-6  # chi2 gain of a step below which the fit has converged
MAX_STEP = 0.3  # largest relative change of a parameter in one step (a trust region: far
#                 steps reach hearts the shooting cannot settle in reasonable time)
Z95 = 1.959964  # two-sided 95 % normal quantile


def index_unit(key: str) -> str:
    """The unit of a summary index, from its key's suffix."""
    for suffix, unit in INDEX_UNITS:
        if key.endswith(suffix):
            return unit
    return "1"


@dataclass(frozen=True)
class Targets:
    """Measured indices: keys, values and uncertainties in the indices' units; what to fit."""

    keys: list[str]
    values: np.ndarray
    sigmas: np.ndarray
    parameters: list[str] | None  # None: choose by identifiability
    candidates: list[str] | None


def load_targets(path: Path, dae: Dae) -> Targets:
    """Read and check a targets file; every problem is an InputError naming file and key."""
    data = read_toml(path)
    table = data.get("targets")
    if not isinstance(table, dict) or not table:
        raise InputError(str(path), "targets", "missing or empty [targets] table")
    known = available_indices(dae)
    keys, values, sigmas = [], [], []
    for key, raw in table.items():
        name = f"targets.{key}"
        if key not in known:
            raise InputError(str(path), name, "unknown index or not differentiable (known: "
                             f"{', '.join(known)})")
        if not isinstance(raw, dict) or not {"value", "unit", "sigma"} <= set(raw):
            raise InputError(str(path), name, "expected {value = ..., unit = ..., sigma = ...}")
        if normalise_unit(str(raw["unit"])) != normalise_unit(index_unit(key)):
            raise InputError(str(path), name, f"unit {raw['unit']!r}, expected "
                             f"{index_unit(key)!r}")
        value, sigma = raw["value"], raw["sigma"]
        if not all(isinstance(v, int | float) and math.isfinite(v) for v in (value, sigma)):
            raise InputError(str(path), name, "value and sigma must be finite numbers")
        if sigma <= 0:
            raise InputError(str(path), f"{name}.sigma", f"must be > 0, got {sigma}")
        keys.append(key)
        values.append(float(value))
        sigmas.append(float(sigma))
    estimate = data.get("estimate", {})
    lists = {}
    for field in ("parameters", "candidates"):
        given = estimate.get(field)
        if given is not None and (not isinstance(given, list) or not given):
            raise InputError(str(path), f"estimate.{field}", "expected a non-empty list")
        try:
            lists[field] = resolve_parameters(dae, given) if given else None
        except InputError as exc:
            raise InputError(str(path), f"estimate.{field}", exc.message + f": {exc.key}") \
                from None
    return Targets(keys, np.array(values), np.array(sigmas), lists["parameters"],
                   lists["candidates"])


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


def choose_parameters(model: Model, targets: Targets, path: Path) -> tuple[list[str], dict]:
    """The parameters to estimate: the estimable ones among the candidates, or those given
    (refused if one of them does not move the targets; their collinearity is reported)."""
    candidates = targets.parameters or targets.candidates or default_parameters(model.dae)
    study = sensitivity_study(model, candidates, targets.keys)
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
    return names, summary


def calibrate(model: Model, targets: Targets, path: Path,
              progress: Callable[[int, float, dict[str, float]], None] | None = None
              ) -> Calibration:
    """Fit the chosen parameters to the targets from the model's values (bounded
    Levenberg-Marquardt in parameters scaled by their start values); `progress(iteration,
    chi2, values)` after each accepted step."""
    model = steady_model(model)
    names, identifiability = choose_parameters(model, targets, path)
    start = np.array([model.value(n) for n in names])
    scale = np.where(start != 0.0, np.abs(start), 1.0)
    lower, upper = bounds(model.dae, names)
    current, damping = start.copy(), 1e-3
    study = _study(model, names, targets.keys, None)
    cost = _cost(study, targets)
    iterations = 0
    while iterations < MAX_ITERATIONS:
        iterations += 1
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
            candidate = _study(model.with_values(dict(zip(names, trial, strict=True))), names,
                               targets.keys, study.shooting.state)
            trial_cost = _cost(candidate, targets)
        except (SimulationError, InputError):
            trial_cost = math.inf
        if trial_cost < cost:
            gain = cost - trial_cost
            current, study, cost, damping = trial, candidate, trial_cost, damping / 3
            if progress:
                progress(iterations, cost, dict(zip(names, map(float, current), strict=True)))
            if gain < COST_TOLERANCE:
                break
        else:
            damping *= 10
    jac = study.absolute / targets.sigmas[:, None]
    covariance = np.linalg.pinv(jac.T @ jac)
    sd = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    correlation = covariance / np.outer(np.maximum(sd, 1e-300), np.maximum(sd, 1e-300))
    at_bound = [bool(np.isclose(v, lo) or np.isclose(v, hi))
                for v, lo, hi in zip(current, lower, upper, strict=True)]
    return Calibration(model.scenario.name, names, start, current, sd, correlation, at_bound,
                       targets, study.values, iterations, identifiability,
                       model.with_values(dict(zip(names, current, strict=True))))


def _cost(study: SensitivityStudy, targets: Targets) -> float:
    return float(np.sum(((study.values - targets.values) / targets.sigmas) ** 2))


def scenario_text(calibration: Calibration, targets_path: Path) -> str:
    """A scenario file: the start scenario's parameter files, its overrides (events folded
    in) and the estimates as overrides - usable as a scenario base in models/scenarios/."""
    model = calibration.model
    scenario = model.scenario
    dae = model.dae
    names = dict.fromkeys([dae.aliases.get(k, k) for k in scenario.overrides]
                          + [dae.aliases.get(e.name, e.name) for e in scenario.events]
                          + calibration.parameters)
    base = ", ".join(f'"{f.stem}"' for f in scenario.parameter_files)
    lines = [f'description = "{scenario.name} calibrated to {targets_path.name} '
             f'(hemofmu calibrate)"', f"parameters = [{base}]",
             f'netlist = "{scenario.netlist.stem}"', f"duration = {scenario.duration}", "",
             "[overrides]"]
    for name in names:
        source = (f"calibrated to {targets_path.name}" if name in calibration.parameters
                  else f"scenario {scenario.name}")
        lines.append(f'"{name}" = {{ value = {model.value(name)!r}, unit = '
                     f'"{dae.parameter_specs[name].unit}", source = "{source}" }}')
    return "\n".join(lines) + "\n"
