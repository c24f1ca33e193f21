"""Identification of the fuzzy ARX POLVAD model (method 3) and of a single ARX baseline.

The equations are hemofmu.components.fuzzy_arx's CasADi functions; this module only
arranges measured samples, solves least squares (numpy) and simulates free-running:

- Regression (series-parallel): φ(k) and the rule weights w_r(k) from the measured past
  Q_out, as the paper estimates θ (Eq. 22).
- `global` (the paper's): one least-squares problem for all nine local models at once,
  regressors w_r(k) φ(k), minimising the error of the weighted sum. `local`: each rule by
  its own weighted least squares (weights w_r). `single`: one ARX model for all data.
- Free run (the score): the CasADi step function accumulated over the series, fed its
  own past Q_out from the measured history at the first sample on.
- Structure search (training series only): each training series is split at
  ESTIMATION_SHARE; the coefficients are estimated on the first parts and the structure
  scored by the mean free-run fit % on the second parts. Coordinate search from
  START: na, nb and each input's delay in turn over its CANDIDATES, keeping a change only
  if it raises the score, until a full pass changes nothing (at most PASSES passes);
  then the ridge (least_squares) among RIDGES, 0 being the paper's plain least squares.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cache

import casadi as ca
import numpy as np
import scipy.linalg
from threadpoolctl import threadpool_limits

from hemofmu.components.fuzzy_arx import (
    INPUTS,
    RULES,
    SET_PARAMETERS,
    ArxStructure,
    memberships,
    regressor,
    step_function,
)
from hemofmu.vad.measurements import Series
from hemofmu.vad.metrics import fit_percent

START = ArxStructure(3, 3, (0, 0, 0, 0))
CANDIDATES = {"na": (2, 3, 4), "nb": (2, 3, 4), "delay": (0, 1, 2)}
PASSES = 2
RIDGES = (0.0, 1e-3, 1e-2)  # pull of the fuzzy coefficients towards the single ARX
ESTIMATION_SHARE = 2.0 / 3.0
Q_BACKWARD = -10.0  # ml/s: fully backward flow (valve closing) at and below
Q_FORWARD = 20.0  # ml/s: fully forward flow (ejection) at and above
METHODS = ("global", "local", "single")
CHUNK = 1000  # samples per call of the accumulated step function


@dataclass(frozen=True)
class ArxModel:
    """An identified model: structure, fuzzy sets (SET_PARAMETERS order), coefficients
    (RULES x structure.coefficients, rule after rule) and how they were estimated."""

    structure: ArxStructure
    sets: np.ndarray
    theta: np.ndarray
    method: str


def fuzzy_sets(training: list[Series]) -> np.ndarray:
    """The sets: flow breakpoints Q_BACKWARD, Q_FORWARD; ΔP centres at the low, medium and
    high training levels."""
    levels = sorted(s.set_difference for s in training)
    return np.array([Q_BACKWARD, Q_FORWARD, levels[0], levels[len(levels) // 2], levels[-1]])


def measured_history(series: Series, structure: ArxStructure) -> np.ndarray:
    """The kept past samples at every sample (slots x samples), from the measured signals;
    before the first sample the first value is repeated."""
    rows = []
    for name, lag in structure.history:
        signal = series[name]
        rows.append(np.concatenate([np.full(lag, signal[0]), signal[:len(signal) - lag]]))
    return np.array(rows).reshape(len(structure.history), len(series.t))


def inputs(series: Series) -> np.ndarray:
    """Inputs x samples in INPUTS order."""
    return np.array([series[name] for name in INPUTS])


@cache
def regression_functions(structure: ArxStructure) -> tuple[ca.Function, ca.Function]:
    """(history, u) -> φ and (q_prev, dP, sets) -> rule weights, the component's own."""
    history = ca.SX.sym("history", len(structure.history))
    u = ca.SX.sym("u", len(INPUTS))
    q_prev, dp, sets = ca.SX.sym("q_prev"), ca.SX.sym("dP"), ca.SX.sym("sets", 5)
    return (ca.Function("phi", [history, u], [regressor(structure, history, u)]),
            ca.Function("weights", [q_prev, dp, sets], [memberships(q_prev, dp, sets)]))


def regression(series: Series, structure: ArxStructure, sets: np.ndarray,
               rows: slice) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(φ samples x regressors, weights samples x rules, measured Q_out) over `rows`."""
    phi_fn, weight_fn = regression_functions(structure)
    history = measured_history(series, structure)[:, rows]
    count = history.shape[1]
    phi = np.asarray(phi_fn.map(count)(history, inputs(series)[:, rows])).T
    q_prev = history[structure.history.index(("Q_out", 1))]
    weights = np.asarray(weight_fn.map(count)(q_prev, series["dP"][rows], sets)).T
    return phi, weights, series["Q_out"][rows]


def solve_normal(gram: np.ndarray, rhs: np.ndarray, prior: np.ndarray | None = None,
                 ridge: float = 0.0) -> np.ndarray:
    """argmin ||A x - b||^2 + ridge ||S (x - prior)||^2 from gram = A'A and rhs = A'b, S
    the column norms of A (so ridge is relative to each column's data); with ridge 0 the
    minimum-norm least squares (coefficients no sample weighs are 0). The normal equations
    of the column-scaled problem are solved by SVD."""
    scale = np.sqrt(np.diag(gram))
    scale[scale == 0.0] = 1.0
    gram, rhs = gram / np.outer(scale, scale), rhs / scale
    if ridge > 0.0:
        gram = gram + ridge * np.eye(len(scale))
        rhs = rhs + ridge * scale * prior
    return scipy.linalg.lstsq(gram, rhs, lapack_driver="gelsd")[0] / scale


def weighted_gram(phi: np.ndarray, weights: np.ndarray, y: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """A'A and A'y of the global problem, A = [w_1 φ ... w_9 φ], block by block over the
    samples where both rules weigh (most blocks and samples are zero)."""
    n, rules = phi.shape[1], weights.shape[1]
    gram, rhs = np.zeros((rules * n, rules * n)), np.zeros(rules * n)
    for r in range(rules):
        rhs[r * n:(r + 1) * n] = phi.T @ (weights[:, r] * y)
        for s in range(r, rules):
            both = (weights[:, r] > 0.0) & (weights[:, s] > 0.0)
            if both.any():
                block = (phi[both] * (weights[both, r] * weights[both, s])[:, None]).T @ phi[both]
                gram[r * n:(r + 1) * n, s * n:(s + 1) * n] = block
                gram[s * n:(s + 1) * n, r * n:(r + 1) * n] = block.T
    return gram, rhs


def estimate(parts: list[tuple[Series, slice]], structure: ArxStructure, sets: np.ndarray,
             method: str, ridge: float = 0.0) -> ArxModel:
    """Least-squares coefficients of `method` (module docstring) on the given samples; the
    fuzzy ones pulled towards the single ARX model by `ridge` (see solve_normal)."""
    phi, weights, y = (np.concatenate(a) for a in zip(
        *(regression(s, structure, sets, rows) for s, rows in parts), strict=True))
    single = solve_normal(phi.T @ phi, phi.T @ y)
    if method == "global":
        theta = solve_normal(*weighted_gram(phi, weights, y), np.tile(single, len(RULES)),
                             ridge)
    elif method == "local":
        theta = np.concatenate([solve_normal((phi * w[:, None]).T @ phi, phi.T @ (w * y),
                                             single, ridge) for w in weights.T])
    elif method == "single":
        theta = np.tile(single, len(RULES))
    else:
        raise ValueError(f"unknown estimation method {method!r}; choose {', '.join(METHODS)}")
    return ArxModel(structure, sets, theta, method)


@cache
def free_run_chunk(structure: ArxStructure) -> ca.Function:
    """The step function accumulated over CHUNK samples."""
    return step_function(structure).mapaccum("free_run", CHUNK)


def free_run(model: ArxModel, series: Series, start: np.ndarray | None = None) -> np.ndarray:
    """Q_out (ml/s) simulated free-running over the series from the kept past samples
    `start` (default: the measured ones at the first sample), CHUNK samples per call (the
    last chunk padded with its last input, which no earlier output depends on)."""
    history = measured_history(series, model.structure)[:, 0] if start is None else start
    count = len(series.t)
    padded = -(-count // CHUNK) * CHUNK
    drive = np.vstack([inputs(series), series["dP"][None, :]])
    drive = np.hstack([drive, np.repeat(drive[:, -1:], padded - count, axis=1)])
    run, outputs = free_run_chunk(model.structure), []
    for k in range(0, padded, CHUNK):
        histories, y = run(history, drive[:-1, k:k + CHUNK], drive[-1:, k:k + CHUNK],
                           model.sets, model.theta)
        history = np.asarray(histories)[:, -1]
        outputs.append(np.asarray(y).ravel())
    y = np.concatenate(outputs)[:count]
    return np.where(np.isfinite(y), y, np.nan)


def split(series: Series, share: float) -> tuple[Series, Series]:
    """The series cut at `share` of its samples into two series."""
    cut = round(share * len(series.t))
    def part(rows: slice) -> Series:
        return Series(series.name, series.t[rows], {k: v[rows] for k, v in series.signals.items()})
    return part(slice(0, cut)), part(slice(cut, None))


def structure_score(structure: ArxStructure, training: list[Series], sets: np.ndarray,
                    method: str, ridge: float = 0.0) -> float:
    """Mean free-run fit % on the held-back parts of the training series."""
    halves = [split(s, ESTIMATION_SHARE) for s in training]
    model = estimate([(first, slice(None)) for first, _ in halves], structure, sets, method,
                     ridge)
    fits = [fit_percent(second["Q_out"], free_run(model, second)) for _, second in halves]
    return float(np.mean(fits)) if np.all(np.isfinite(fits)) else -np.inf


def neighbours(structure: ArxStructure) -> list[list[ArxStructure]]:
    """The coordinate lines of the search through `structure`: na, nb, each delay."""
    lines = [[replace(structure, na=v) for v in CANDIDATES["na"]],
             [replace(structure, nb=v) for v in CANDIDATES["nb"]]]
    for j in range(len(INPUTS)):
        lines.append([replace(structure, delays=(*structure.delays[:j], v,
                                                 *structure.delays[j + 1:]))
                      for v in CANDIDATES["delay"]])
    return lines


@threadpool_limits.wrap(limits=1)
def search_structure(training: list[Series], method: str = "global"
                     ) -> tuple[ArxStructure, float, list[dict]]:
    """The search of the module docstring; (best structure, ridge, every trial)."""
    sets = fuzzy_sets(training)
    scores: dict[ArxStructure, float] = {}
    def score(s: ArxStructure) -> float:
        if s not in scores:
            scores[s] = structure_score(s, training, sets, method)
        return scores[s]

    best = START
    for _ in range(PASSES):
        before = best
        for line in neighbours(best):
            candidate = max(line, key=lambda s: (score(s), -len(s.coefficients)))
            if score(candidate) > score(best):
                best = candidate
        if best == before:
            break
    ridges = {ridge: structure_score(best, training, sets, method, ridge) if ridge else
              score(best) for ridge in RIDGES}
    trials = [{"na": s.na, "nb": s.nb, "delays": dict(zip(INPUTS, s.delays, strict=True)),
               "ridge": 0.0, "fit_percent": v} for s, v in scores.items()]
    trials += [{"na": best.na, "nb": best.nb, "delays": dict(zip(INPUTS, best.delays,
                                                                strict=True)),
                "ridge": ridge, "fit_percent": v} for ridge, v in ridges.items() if ridge]
    return best, max(ridges, key=ridges.get), trials


@threadpool_limits.wrap(limits=1)
def identify(training: list[Series], structure: ArxStructure, ridge: float
             ) -> dict[str, ArxModel]:
    """The three estimates (METHODS) of `structure` on the whole training series."""
    sets = fuzzy_sets(training)
    parts = [(s, slice(None)) for s in training]
    return {method: estimate(parts, structure, sets, method, ridge) for method in METHODS}


def parameter_values(model: ArxModel) -> dict[str, float]:
    """The model's FuzzyArxFlow parameters by name (without sample_time)."""
    values = dict(zip(SET_PARAMETERS, model.sets.tolist(), strict=True))
    names = [f"R{r}.{name}" for r in range(len(RULES)) for name, _ in
             model.structure.coefficients]
    return {**values, **dict(zip(names, model.theta.tolist(), strict=True))}
