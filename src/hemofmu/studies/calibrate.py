"""Calibration to measured indices: bounded Levenberg-Marquardt with exact sensitivities.

The targets file (TOML) holds measured indices with units and uncertainties, optionally in
further conditions of the same patient, and optionally the parameters to estimate:

    [targets]                          # the condition as measured ("measured")
    cardiac_output_l_min = { value = 3.65, unit = "L/min", sigma = 0.2 }
    [[conditions]]                     # e.g. a preload reduction
    name = "preload_reduced"
    change = { blood_volume = { by = -500.0, unit = "ml" } }   # or { value = ..., unit }
    [conditions.targets]
    cardiac_output_l_min = { value = 3.16, unit = "L/min", sigma = 0.2 }
    [estimate]
    parameters = ["Emax_lv", "LH.ventricle.V0", "blood_volume"]   # else: chosen by
    candidates = ["Emax_lv", ...]      # identifiability among these (default: all tunable)

A condition's `by` change is added to the parameter's value (estimated or not: the
estimate shifted), a `value` sets it (such a parameter cannot be estimated). One steady
beat at one load probes the LV's end-systolic pressure-volume relation at one point only, so
Emax and V0 compensate each other; a second load (the clinical preload reduction) separates
them, as a family of PV loops does at catheterisation.

Each step needs every condition's steady-state indices and their sensitivities
(studies/sensitivity.py); the residuals are (y - measured) / sigma, the parameters are
scaled by their start values and kept within their declared bounds. Confidence intervals
come from the Fisher information J^T J at the estimate (J: d residual / d parameter), i.e.
the linearised covariance (J^T J)^-1.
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
from hemofmu.model.parameters import normalise_unit, read_toml, toml_number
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


BASELINE = "measured"  # the name of the condition in [targets]


@dataclass(frozen=True)
class Condition:
    """One measured state of the patient: parameter changes from the model, the indices
    measured in that state (keys, values and uncertainties in the indices' units)."""

    name: str
    shifts: dict[str, float]  # full parameter name -> change added to its value
    settings: dict[str, float]  # full parameter name -> value
    keys: list[str]
    values: np.ndarray
    sigmas: np.ndarray

    def applied(self, model: Model) -> Model:
        """The model in this condition: shifts added to the model's values, settings set."""
        changes = {n: model.value(n) + d for n, d in self.shifts.items()} | self.settings
        return model.with_values(changes) if changes else model

    @property
    def labels(self) -> list[str]:
        """The keys as reported: bare for the baseline, `condition.key` for the others."""
        return self.keys if self.name == BASELINE else [f"{self.name}.{k}" for k in self.keys]


@dataclass(frozen=True)
class Targets:
    """Measured indices, in one or more conditions; what to fit."""

    conditions: list[Condition]  # the baseline first
    parameters: list[str] | None  # None: choose by identifiability
    candidates: list[str] | None

    @property
    def keys(self) -> list[str]:
        """Every target's label, conditions in order."""
        return [label for c in self.conditions for label in c.labels]

    @property
    def values(self) -> np.ndarray:
        """Every measured value, in the order of `keys`."""
        return np.concatenate([c.values for c in self.conditions])

    @property
    def sigmas(self) -> np.ndarray:
        """Every uncertainty, in the order of `keys`."""
        return np.concatenate([c.sigmas for c in self.conditions])

    @property
    def fixed(self) -> set[str]:
        """Parameters some condition sets to a value: they cannot be estimated."""
        return {n for c in self.conditions for n in c.settings}


def _read_targets(path: Path, table: object, where: str, dae: Dae
                  ) -> tuple[list[str], np.ndarray, np.ndarray]:
    """The `{index = {value, unit, sigma}}` table at `where` in the file."""
    if not isinstance(table, dict) or not table:
        raise InputError(str(path), where, "missing or empty table of measured indices")
    known = available_indices(dae)
    keys, values, sigmas = [], [], []
    for key, raw in table.items():
        name = f"{where}.{key}"
        if key not in known:
            raise InputError(str(path), name, "unknown index or not differentiable (known: "
                             f"{', '.join(known)})")
        if not isinstance(raw, dict) or not {"value", "unit", "sigma"} <= set(raw):
            raise InputError(str(path), name, "expected {value = ..., unit = ..., sigma = ...}")
        if normalise_unit(str(raw["unit"])) != normalise_unit(index_unit(key)):
            raise InputError(str(path), name, f"unit {raw['unit']!r}, expected "
                             f"{index_unit(key)!r}")
        value = toml_number(str(path), name, raw["value"])
        sigma = toml_number(str(path), f"{name}.sigma", raw["sigma"], "sigma")
        if sigma <= 0:
            raise InputError(str(path), f"{name}.sigma", f"must be > 0, got {sigma}")
        keys.append(key)
        values.append(value)
        sigmas.append(sigma)
    return keys, np.array(values), np.array(sigmas)


def _read_changes(path: Path, table: object, where: str, dae: Dae
                  ) -> tuple[dict[str, float], dict[str, float]]:
    """A condition's `change` table: NAME = {by = ..., unit = ...} (added to the value) or
    NAME = {value = ..., unit = ...} (set), in the parameter's unit."""
    if not isinstance(table, dict) or not table:
        raise InputError(str(path), where, "missing or empty table of parameter changes")
    shifts, settings = {}, {}
    for key, raw in table.items():
        name = f"{where}.{key}"
        try:
            full = resolve_parameters(dae, [key])[0]
        except InputError as exc:
            raise InputError(str(path), name, exc.message) from None
        kinds = {"by", "value"} & set(raw) if isinstance(raw, dict) else set()
        if not isinstance(raw, dict) or len(kinds) != 1 or set(raw) - kinds != {"unit"}:
            raise InputError(str(path), name, "expected {by = ..., unit = ...} or "
                             "{value = ..., unit = ...}")
        unit = dae.parameter_specs[full].unit
        if normalise_unit(str(raw["unit"])) != normalise_unit(unit):
            raise InputError(str(path), name, f"unit {raw['unit']!r}, expected {unit!r}")
        kind = kinds.pop()
        number = toml_number(str(path), f"{name}.{kind}", raw[kind], kind)
        (shifts if kind == "by" else settings)[full] = number
    return shifts, settings


def _read_conditions(path: Path, data: dict, dae: Dae) -> list[Condition]:
    """The baseline ([targets]) and the further measured conditions ([[conditions]])."""
    conditions = [Condition(BASELINE, {}, {}, *_read_targets(path, data.get("targets"),
                                                             "targets", dae))]
    extra = data.get("conditions", [])
    if not isinstance(extra, list):
        raise InputError(str(path), "conditions", "expected an array of tables [[conditions]]")
    for i, raw in enumerate(extra):
        where = f"conditions[{i}]"
        name = raw.get("name") if isinstance(raw, dict) else None
        if not isinstance(name, str) or not name.isidentifier():
            raise InputError(str(path), f"{where}.name", "expected a name (letters, digits, _)")
        if name in {c.name for c in conditions}:
            raise InputError(str(path), f"{where}.name", f"{name!r} is taken ({BASELINE!r} is "
                             "[targets]'s)")
        unknown = set(raw) - {"name", "description", "change", "targets"}
        if unknown:
            raise InputError(str(path), where, f"unknown field(s) {sorted(unknown)}")
        shifts, settings = _read_changes(path, raw.get("change"), f"{where}.change", dae)
        conditions.append(Condition(name, shifts, settings,
                                    *_read_targets(path, raw.get("targets"),
                                                   f"{where}.targets", dae)))
    return conditions


def load_targets(path: Path, dae: Dae) -> Targets:
    """Read and check a targets file; every problem is an InputError naming file and key."""
    data = read_toml(path)
    conditions = _read_conditions(path, data, dae)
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
    targets = Targets(conditions, lists["parameters"], lists["candidates"])
    clash = sorted(targets.fixed & set(targets.parameters or []))
    if clash:
        raise InputError(str(path), "estimate.parameters", f"{', '.join(clash)} set to a "
                         "value in a condition (use `by` to change an estimated parameter)")
    return targets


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


def scenario_text(calibration: Calibration, targets_path: Path) -> str:
    """A scenario file: the start scenario's parameter files, its overrides (events folded
    in) and the estimates as overrides - usable as a scenario base in models/scenarios/."""
    model = calibration.model
    scenario = model.scenario
    dae, origin = model.dae, str(scenario.path)
    names = dict.fromkeys([dae.parameter_name(k, origin) for k in scenario.overrides]
                          + [dae.parameter_name(e.name, origin) for e in scenario.events]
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
