"""Exact sensitivities of the beat indices at periodic steady state.

d(index)/d(parameter) includes the shift of the steady state itself: dx0*/dp from the
bordered shooting system, then the index's derivative along the beat from CasADi forward
sensitivities of the IDAS integration (state and parameters, jumps at the located events).

Only indices that are smooth functions of the trajectory are differentiated: means and
integrals over the beat (quadratures integrated with the beat, so no output grid enters),
and the ventricular end-diastolic and end-systolic volumes and ejection fractions, taken
at the located valve closures (mitral/tricuspid: end of filling, aortic/pulmonary: end of
ejection; the volume's rate is 0 there, so these are the beat's extrema). Other maxima and
minima read from the output grid (systolic, diastolic and peak pressures), the coronary
diastolic share and the pump's per-beat figures are left out (see NOT_SMOOTH).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from hemofmu.errors import InputError
from hemofmu.model import Model
from hemofmu.model.dae import Dae
from hemofmu.solve.event_sensitivity import Sensitivities
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.indices import (
    BEAT_INDICES,
    ML_S_TO_L_MIN,
    WINDOW_INDICES,
    beat_mean,
    flow_l_min,
    flow_ml_min,
    stroke_volume,
    total_flow_l_min,
)
from hemofmu.solve.reference import SimulationError, State
from hemofmu.solve.shooting import Shooting, shoot
from hemofmu.solve.steady_sensitivity import SteadyStateSensitivity, steady_state_sensitivity

# statistic -> (factor, exponent): index = factor * integral over the beat / T**exponent
SMOOTH_STATS = {beat_mean: (1.0, 1), flow_l_min: (ML_S_TO_L_MIN, 1),
                flow_ml_min: (60.0, 1), stroke_volume: (1.0, 0),
                total_flow_l_min: (ML_S_TO_L_MIN, 1)}
NOT_SMOOTH = ("maximum or minimum read from the output grid, share or per-pump-beat figure: "
              "left out (not smooth in p)")
# key -> (volume signal, valve closing at end-diastole, valve closing at end-systole): the
# netlist's symbols of the volumes and of the valves' modes
VALVE_EVENT_INDICES = {
    "lv_edv_ml": ("V_lv", "open_mi", None),
    "lv_esv_ml": ("V_lv", None, "open_ao"),
    "lv_ejection_fraction": ("V_lv", "open_mi", "open_ao"),
    "rv_ejection_fraction": ("V_rv", "open_tr", "open_pu"),
}
TORNADO_INDICES = ("cardiac_output_l_min", "aortic_mean_mmhg", "la_mean_mmhg")
NEGLIGIBLE = 1e-6  # |normalised sensitivity| below this is reported as negligible


@dataclass(frozen=True)
class SmoothIndex:
    """A summary index = factor * (integral of `integrand` over the beat) / T**exponent."""

    key: str
    integrand: ca.SX
    factor: float
    exponent: int

    def value(self, integral: float, period: float) -> float:
        """The index from its integral over the beat and the period T (s)."""
        return self.factor * integral / period ** self.exponent

    def gradient(self, integral: float, d_integral: np.ndarray, period: float,
                 d_period: np.ndarray) -> np.ndarray:
        """d(index)/dp from the integral, the period and their derivatives."""
        e = self.exponent
        return self.factor * (d_integral / period ** e
                              - e * integral * d_period / period ** (e + 1))


@dataclass(frozen=True)
class ValveEventIndex:
    """A volume at the located closure of a valve (EDV, ESV), or (EDV - ESV) / EDV."""

    key: str
    volume: ca.Function  # (x, p) -> (V, dV/dx, dV/dp)
    filling: int | None  # mode index of the valve closing at end-diastole
    ejecting: int | None  # mode index of the valve closing at end-systole

    def at_closure(self, steady: SteadyStateSensitivity, mode: int, largest: bool,
                   directions: np.ndarray) -> tuple[float, np.ndarray]:
        """The volume at the closure of valve `mode` (the largest or smallest if it closes
        more than once) and its total derivative."""
        found = []
        for event, d_state in steady.events:
            if event.before.m[mode] == 1.0 and event.modes_after[mode] == 0.0:
                v, v_x, v_p = (np.asarray(a) for a in self.volume(event.before.x,
                                                                  event.before.p))
                found.append((float(v.item()), (v_x @ d_state + v_p @ directions).ravel()))
        if not found:
            raise SimulationError(f"{self.key}: the valve never closes in the steady beat")
        return (max if largest else min)(found, key=lambda f: f[0])

    def evaluate(self, steady: SteadyStateSensitivity,
                 directions: np.ndarray) -> tuple[float, np.ndarray]:
        """The index and its derivative along `directions`."""
        if self.ejecting is None:
            return self.at_closure(steady, self.filling, True, directions)
        end_systolic, d_end_systolic = self.at_closure(steady, self.ejecting, False,
                                                       directions)
        if self.filling is None:
            return end_systolic, d_end_systolic
        end_diastolic, d_end_diastolic = self.at_closure(steady, self.filling, True,
                                                         directions)
        return 1.0 - end_systolic / end_diastolic, \
            (end_systolic * d_end_diastolic - end_diastolic * d_end_systolic) / end_diastolic**2


def valve_event_indices(dae: Dae) -> dict[str, ValveEventIndex]:
    """The EDV/ESV/EF indices the model has (volume a function of x and p only)."""
    found = {}
    for key, (signal, *closing) in VALVE_EVENT_INDICES.items():
        volume = signal_expression(dae, signal)
        filling, ejecting = (dae.symbols.get(s) if s else None for s in closing)
        named = [mode for mode, s in zip((filling, ejecting), closing, strict=True) if s]
        if volume is None or any(mode not in dae.m_names for mode in named) or \
                ca.depends_on(volume, ca.vertcat(dae.z, dae.m, dae.d, dae.t)):
            continue
        function = ca.Function(key, [dae.x, dae.p], [volume, ca.jacobian(volume, dae.x),
                                                     ca.jacobian(volume, dae.p)])
        found[key] = ValveEventIndex(key, function,
                                     dae.m_names.index(filling) if filling else None,
                                     dae.m_names.index(ejecting) if ejecting else None)
    return found


def signal_expression(dae: Dae, name: str) -> ca.SX | None:
    """The expression of an output, state or algebraic by name (None if the model lacks it)."""
    for kind in ("y", "x", "z"):
        names = getattr(dae, f"{kind}_names")
        if name in names:
            return getattr(dae, kind)[names.index(name)]
    return None


def smooth_indices(dae: Dae) -> dict[str, SmoothIndex]:
    """Every summary index of this model that is a mean or an integral over the beat."""
    found = {"heart_rate_bpm": SmoothIndex("heart_rate_bpm", ca.SX(1.0), 60.0, 2)}  # 60 T/T^2
    tables = [(key, signals, stat) for table in (BEAT_INDICES, WINDOW_INDICES)
              for key, (group, signals, stat) in table.items() if group in dae.index_groups]
    for key, signals, stat in tables:
        if stat not in SMOOTH_STATS:
            continue
        expressions = [signal_expression(dae, s) for s in signals]
        if any(e is None or ca.depends_on(e, dae.d) for e in expressions):
            continue
        factor, exponent = SMOOTH_STATS[stat]
        found[key] = SmoothIndex(key, ca.sum1(ca.vertcat(*expressions)), factor, exponent)
    return found


def default_parameters(dae: Dae) -> list[str]:
    """Every tunable parameter and blood_volume (full names)."""
    return [n for n, spec in dae.parameter_specs.items()
            if spec.tunable or n == dae.aliases.get("blood_volume", "blood_volume")]


def resolve_parameters(dae: Dae, names: list[str]) -> list[str]:
    """Full parameter names; an unknown one is an InputError naming it."""
    return [dae.parameter_name(name, "--parameters") for name in names]


Index = SmoothIndex | ValveEventIndex


def available_indices(dae: Dae) -> dict[str, Index]:
    """Every index of this model whose sensitivity is computed."""
    return {**smooth_indices(dae), **valve_event_indices(dae)}


def resolve_indices(dae: Dae, names: list[str]) -> list[Index]:
    """The smooth indices named; an unknown or non-smooth one is an InputError naming it."""
    available = available_indices(dae)
    chosen = []
    for name in names:
        if name not in available:
            known = name in BEAT_INDICES or name in WINDOW_INDICES
            raise InputError("--indices", name, NOT_SMOOTH if known else
                             f"unknown index (smooth ones: {', '.join(available)})")
        chosen.append(available[name])
    return chosen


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


def top_table(study: SensitivityStudy, keys: tuple[str, ...] = TORNADO_INDICES,
              count: int = 8) -> str:
    """A markdown table: the largest normalised sensitivities of each index in `keys`."""
    keys = tuple(k for k in keys if k in study.indices)
    ranked = {k: study.ranked(k, count) for k in keys}
    lines = ["| rank | " + " | ".join(f"{k} (p/y dy/dp)" for k in keys) + " |",
             "|---:|" + "---|" * len(keys)]
    for r in range(count):
        cells = [f"{ranked[k][r][0]} {ranked[k][r][1]:+.3f}" for k in keys]
        lines.append(f"| {r + 1} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def floquet_text(study: SensitivityStudy) -> str:
    """One sentence on the Floquet multipliers of the study's steady state."""
    facts = study.shooting.summary()
    moduli = ", ".join(f"{m:.3g}" for m in facts["floquet_moduli"][:5])
    return (f"Shooting converged in {facts['shooting_iterations']} Newton steps (scaled "
            f"residual {facts['shooting_residual']:.1e}); the largest Floquet multipliers "
            f"(trivial volume mode left out) have moduli {moduli}: a perturbation decays "
            f"1000-fold in {facts['perturbation_decay_beats']:.1f} beats.")


def write_csv(study: SensitivityStudy, path: Path) -> None:
    """sensitivity.csv: one row per (index, parameter)."""
    import csv

    rows = study.rows()
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def plot_heat_map(study: SensitivityStudy, path: Path) -> None:
    """Normalised sensitivities, parameters x indices, on a symmetric colour scale."""
    import matplotlib.pyplot as plt
    from matplotlib.colors import SymLogNorm

    norm = np.nan_to_num(study.normalised.T)
    limit = max(float(np.abs(norm).max()), 1e-12)
    fig, ax = plt.subplots(figsize=(1.0 + 0.55 * len(study.indices),
                                    1.5 + 0.2 * len(study.parameters)))
    image = ax.imshow(norm, cmap="RdBu_r", aspect="auto",
                      norm=SymLogNorm(1e-2, vmin=-limit, vmax=limit))
    ax.set_xticks(range(len(study.indices)), study.indices, rotation=60, ha="right",
                  fontsize=7)
    ax.set_yticks(range(len(study.parameters)), study.parameters, fontsize=6)
    fig.colorbar(image, ax=ax, label="p/y dy/dp (linear within +-0.01)")
    ax.set_title(f"{study.scenario}: normalised sensitivities at periodic steady state",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_tornado(study: SensitivityStudy, path: Path, count: int = 12) -> None:
    """The largest normalised sensitivities of cardiac output, mean aortic and mean LA
    pressure (those of them the study holds), one panel each."""
    import matplotlib.pyplot as plt

    keys = [k for k in TORNADO_INDICES if k in study.indices] or study.indices[:1]
    fig, axes = plt.subplots(1, len(keys), figsize=(4.2 * len(keys), 0.35 * count + 1.2))
    for ax, key in zip(np.atleast_1d(axes), keys, strict=True):
        ranked = study.ranked(key, count)[::-1]
        values = [v for _, v in ranked]
        ax.barh(range(len(ranked)), values, color=["tab:red" if v > 0 else "tab:blue"
                                                   for v in values])
        ax.set_yticks(range(len(ranked)), [n for n, _ in ranked], fontsize=7)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_title(key, fontsize=9)
        ax.set_xlabel("p/y dy/dp")
    fig.suptitle(f"{study.scenario}: largest normalised sensitivities", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
