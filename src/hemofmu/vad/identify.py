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
- Sampling step: the model runs at Δ = factor x the data's step, on block means of the
  data over `factor` samples (an anti-aliasing average: at 2 ms the output noise biases
  the ARX coefficients, whose poles sit close to 1); its output is held over each block
  and scored against the data at the data's own step.
- Search (training series only): each training series is split at ESTIMATION_SHARE; the
  coefficients are estimated on the first parts and a setup scored by the mean free-run
  fit % on the second parts. For each factor of FACTORS a coordinate search from START
  with ridge 0 (the paper's plain least squares): na, nb, each input's delay over its
  CANDIDATES and the ridge (solve_normal) over RIDGES in turn, keeping a change only if
  it raises the score, until a full pass changes nothing (at most PASSES passes); the
  best setup of all factors wins.
"""

from __future__ import annotations

from collections.abc import Callable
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
from hemofmu.output.progress import bar, stage
from hemofmu.vad.measurements import Series
from hemofmu.vad.metrics import fit_percent

START = ArxStructure(3, 3, (0, 0, 0, 0))
CANDIDATES = {"na": (2, 3, 4), "nb": (2, 3, 4), "delay": (0, 1, 2)}
PASSES = 2
RIDGES = (0.0, 1e-2, 1.0, 100.0)  # pull of the fuzzy coefficients towards the single ARX
FACTORS = (1, 2, 5)  # candidate sampling steps, in samples of the data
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
    factor: int = 1  # the model's sampling step in samples of the data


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
             method: str, ridge: float = 0.0, factor: int = 1) -> ArxModel:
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
    return ArxModel(structure, sets, theta, method, factor)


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


def decimated(series: Series, factor: int) -> Series:
    """Block means over `factor` samples (an anti-aliasing average), at the blocks' start
    times: the series at the model's sampling step factor x Δ."""
    if factor == 1:
        return series
    count = len(series.t) // factor * factor
    return Series(series.name, series.t[:count:factor],
                  {k: v[:count].reshape(-1, factor).mean(axis=1)
                   for k, v in series.signals.items()})


def free_run_on_series(model: ArxModel, series: Series) -> np.ndarray:
    """Q_out (ml/s) free-running at the model's step over a series at the data's step: each
    block's value held over its samples (the last, incomplete block holds the one before)."""
    y = np.repeat(free_run(model, decimated(series, model.factor)), model.factor)
    return np.concatenate([y, np.full(len(series.t) - len(y), y[-1])])


@dataclass(frozen=True)
class Setup:
    """One point of the search: structure, sampling factor and ridge."""

    structure: ArxStructure
    factor: int
    ridge: float


def setup_score(setup: Setup, training: list[Series], sets: np.ndarray, method: str) -> float:
    """Mean free-run fit % on the held-back parts of the training series (data's step)."""
    halves = [split(s, ESTIMATION_SHARE) for s in training]
    model = estimate([(decimated(first, setup.factor), slice(None)) for first, _ in halves],
                     setup.structure, sets, method, setup.ridge, setup.factor)
    fits = [fit_percent(second["Q_out"], free_run_on_series(model, second)) for _, second in halves]
    return float(np.mean(fits)) if np.all(np.isfinite(fits)) else -np.inf


def neighbours(setup: Setup) -> list[list[Setup]]:
    """The coordinate lines of the search through `setup`: na, nb, each delay, ridge."""
    structure = setup.structure
    lines = [[replace(structure, na=v) for v in CANDIDATES["na"]],
             [replace(structure, nb=v) for v in CANDIDATES["nb"]]]
    for j in range(len(INPUTS)):
        lines.append([replace(structure, delays=(*structure.delays[:j], v,
                                                 *structure.delays[j + 1:]))
                      for v in CANDIDATES["delay"]])
    return ([[replace(setup, structure=s) for s in line] for line in lines]
            + [[replace(setup, ridge=r) for r in RIDGES]])


def coordinate_search(start: Setup, score: Callable[[Setup], float]) -> Setup:
    """Coordinate search from `start` (module docstring)."""
    best = start
    for _ in range(PASSES):
        before = best
        for line in neighbours(best):
            candidate = max(line, key=lambda s: (score(s), -len(s.structure.coefficients),
                                                 -s.ridge))
            if score(candidate) > score(best):
                best = candidate
        if best == before:
            break
    return best


@threadpool_limits.wrap(limits=1)
def search_structure(training: list[Series], method: str = "global"
                     ) -> tuple[Setup, list[dict]]:
    """The search of the module docstring; (best setup, every trial)."""
    stage(f"identify: coordinate search of the ARX structure from {len(FACTORS)} sample "
          "times (each candidate estimated and scored by free run)")
    sets = fuzzy_sets(training)
    scores: dict[Setup, float] = {}
    def score(s: Setup) -> float:
        if s not in scores:
            scores[s] = setup_score(s, training, sets, method)
            counted.update()
        return scores[s]

    with bar(desc="structures", unit="candidate") as counted:
        best = max((coordinate_search(Setup(START, factor, 0.0), score) for factor in FACTORS),
                   key=score)
    trials = [{"factor": s.factor, "na": s.structure.na, "nb": s.structure.nb,
               "delays": dict(zip(INPUTS, s.structure.delays, strict=True)),
               "ridge": s.ridge, "fit_percent": v} for s, v in scores.items()]
    return best, trials


@threadpool_limits.wrap(limits=1)
def identify(training: list[Series], setup: Setup) -> dict[str, ArxModel]:
    """The three estimates (METHODS) of a setup on the whole training series."""
    stage(f"identify: the {len(METHODS)} estimates of the chosen structure")
    sets = fuzzy_sets(training)
    parts = [(decimated(s, setup.factor), slice(None)) for s in training]
    return {method: estimate(parts, setup.structure, sets, method, setup.ridge, setup.factor)
            for method in METHODS}


def parameter_values(model: ArxModel) -> dict[str, float]:
    """The model's FuzzyArxFlow parameters by name (without sample_time)."""
    values = dict(zip(SET_PARAMETERS, model.sets.tolist(), strict=True))
    names = [f"R{r}.{name}" for r in range(len(RULES)) for name, _ in
             model.structure.coefficients]
    return {**values, **dict(zip(names, model.theta.tolist(), strict=True))}
