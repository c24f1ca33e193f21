"""Exact sensitivities of the beat indices at periodic steady state: the study.

d(index)/d(parameter) includes the shift of the steady state itself: dx0*/dp from the
bordered shooting system, then the index's derivative along the beat from CasADi forward
sensitivities of the IDAS integration (state and parameters, jumps at the located events).
Which indices are differentiated and how: hemofmu.studies.index_derivatives; the study's
CSV, tables and figures: hemofmu.studies.sensitivity_output.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from hemofmu.model import Model
from hemofmu.model.dae import Dae
from hemofmu.output import progress
from hemofmu.solve.event_sensitivity import Sensitivities
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.reference import State
from hemofmu.solve.shooting import Shooting, shoot
from hemofmu.solve.steady_sensitivity import steady_state_sensitivity
from hemofmu.studies.index_derivatives import (
    NOT_SMOOTH,
    Index,
    SmoothIndex,
    available_indices,
    resolve_indices,
)


def default_parameters(dae: Dae) -> list[str]:
    """Every tunable parameter and blood_volume (full names)."""
    return [n for n, spec in dae.parameter_specs.items()
            if spec.tunable or n == dae.aliases.get("blood_volume", "blood_volume")]


def resolve_parameters(dae: Dae, names: list[str]) -> list[str]:
    """Full parameter names; an unknown one is an InputError naming it."""
    return [dae.parameter_name(name, "--parameters") for name in names]


def steady_model(model: Model) -> Model:
    """The model with its scenario events folded into the parameters (no events left)."""
    scenario = dataclasses.replace(model.scenario, events=())
    return Model(scenario, model.dae, model.parameters_after_events())


@dataclass(frozen=True)
class SensitivityStudy:
    """Indices at periodic steady state and their exact parameter sensitivities."""

    scenario: str
    parameters: list[str]
    parameter_values: np.ndarray
    indices: list[str]
    values: np.ndarray
    absolute: np.ndarray  # d index / d parameter, indices x parameters, in their units
    shooting: Shooting

    @property
    def normalised(self) -> np.ndarray:
        """p / y * dy/dp (dimensionless; nan where the index is 0)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return self.absolute * self.parameter_values[None, :] / self.values[:, None]

    def ranked(self, index: str, count: int) -> list[tuple[str, float]]:
        """The `count` parameters with the largest |normalised| sensitivity of an index."""
        row = self.normalised[self.indices.index(index)]
        order = np.argsort(-np.nan_to_num(np.abs(row)))[:count]
        return [(self.parameters[j], float(row[j])) for j in order]

    def rows(self) -> list[dict[str, str | float]]:
        """One row per (index, parameter) for sensitivity.csv."""
        norm = self.normalised
        return [{"index": key, "parameter": name, "index_value": float(self.values[i]),
                 "parameter_value": float(self.parameter_values[j]),
                 "absolute": float(self.absolute[i, j]), "normalised": float(norm[i, j])}
                for i, key in enumerate(self.indices) for j, name in enumerate(self.parameters)]

    def to_json(self) -> dict:
        """Everything for sensitivity.json."""
        norm = self.normalised
        return {
            "scenario": self.scenario,
            "method": "exact: CasADi IDAS forward sensitivities with event jumps, steady-state "
                      "shift from the bordered shooting system",
            "left_out": NOT_SMOOTH,
            "indices": {key: float(v) for key, v in zip(self.indices, self.values, strict=True)},
            "parameters": {n: float(v) for n, v in zip(self.parameters, self.parameter_values,
                                                      strict=True)},
            "absolute": {key: dict(zip(self.parameters, map(float, self.absolute[i]),
                                       strict=True)) for i, key in enumerate(self.indices)},
            "normalised": {key: dict(zip(self.parameters, map(float, norm[i]), strict=True))
                           for i, key in enumerate(self.indices)},
            "shooting": self.shooting.summary(),
        }


def _directions(dae: Dae, p: np.ndarray, parameters: list[str]) -> np.ndarray:
    """Columns selecting `parameters` in the full parameter vector, each scaled by the
    parameter's magnitude (relative changes keep IDAS's sensitivity error test balanced)."""
    directions = np.zeros((dae.p.numel(), len(parameters)))
    for j, name in enumerate(parameters):
        k = dae.index("p", name)
        directions[k, j] = parameter_scale(p[k])
    return directions


def parameter_scale(value: float) -> float:
    """The size of a parameter's unit change in the sensitivity directions: |p| (1 for 0)."""
    return abs(value) if value != 0.0 else 1.0


def _steady(model: Model, directions: np.ndarray, chosen: list[Index],
            experiment: Experiment, start: State | None = None
            ) -> tuple[Shooting, np.ndarray, np.ndarray]:
    """Shoot, then one beat with sensitivities: the shooting, the indices and their
    derivatives along `directions` (indices x directions)."""
    found, solver = shoot(model, experiment, start=start)
    smooth = [c for c in chosen if isinstance(c, SmoothIndex)]
    sens = Sensitivities(solver, directions, ca.vertcat(*[c.integrand for c in smooth]))
    steady = steady_state_sensitivity(model, found, solver, sens, experiment)
    position = {c.key: i for i, c in enumerate(smooth)}
    values, gradients = [], []
    for c in chosen:
        if isinstance(c, SmoothIndex):
            i = position[c.key]
            q, dq = steady.quadratures[i], steady.d_quadratures[i]
            values.append(c.value(q, steady.period))
            gradients.append(c.gradient(q, dq, steady.period, steady.d_period))
        else:
            value, gradient = c.evaluate(steady, directions)
            values.append(value)
            gradients.append(gradient)
    return found, np.array(values), np.array(gradients).reshape(len(chosen), -1)


def sensitivity_study(model: Model, parameters: list[str] | None = None,
                      indices: list[str] | None = None,
                      experiment: Experiment | None = None,
                      start: State | None = None) -> SensitivityStudy:
    """Indices and d(index)/d(parameter) at periodic steady state (reference solver),
    shooting from `start` if given (else from a few simulated beats).

    Defaults: every tunable parameter and blood_volume; every smooth index of the model.
    The scenario's events are applied first (the steady state of the final parameters).
    """
    dae, model = model.dae, steady_model(model)
    names = resolve_parameters(dae, parameters or default_parameters(dae))
    chosen = resolve_indices(dae, indices or list(available_indices(dae)))
    progress.stage(f"sensitivity {model.scenario.name}: {len(chosen)} indices x {len(names)} "
                   "parameters, Newton shooting and forward sensitivities (reference solver)")
    experiment = experiment or Experiment(duration=math.inf)
    p = model.parameters
    scales = np.array([parameter_scale(p[dae.index("p", n)]) for n in names])
    found, values, scaled = _steady(model, _directions(dae, p, names), chosen, experiment,
                                    start)
    absolute = scaled / scales[None, :]
    return SensitivityStudy(model.scenario.name, names,
                            np.array([p[dae.index("p", n)] for n in names]),
                            [c.key for c in chosen], values, absolute,
                            found)


def steady_indices(model: Model, indices: list[str], start: State | None = None,
                   experiment: Experiment | None = None) -> np.ndarray:
    """The smooth indices at periodic steady state (shooting, from `start` if given, plus
    one beat of quadratures)."""
    model = steady_model(model)
    chosen = resolve_indices(model.dae, indices)
    experiment = experiment or Experiment(duration=math.inf)
    return _steady(model, np.zeros((model.dae.p.numel(), 0)), chosen, experiment, start)[1]


def central_differences(model: Model, parameter: str, indices: list[str],
                        relative_step: float = 1e-3, start: State | None = None) -> np.ndarray:
    """d(index)/d(parameter) by central differences of the whole pipeline (perturb the
    parameter, shoot to the new steady state - from `start` if given -, recompute the
    indices): validation only."""
    base = steady_model(model)
    value = base.value(parameter)
    step = relative_step * parameter_scale(value)
    plus = steady_indices(base.with_values({parameter: value + step}), indices, start)
    minus = steady_indices(base.with_values({parameter: value - step}), indices, start)
    return (plus - minus) / (2 * step)


