"""Output-error (free-run) estimation of the fuzzy ARX model and of the single ARX baseline.

Least squares (hemofmu.vad.identify) minimises the one-step (equation) error; a model for
simulation should instead minimise the error of its free run, fed its own past Q_out:

    min_x  Σ_s ||y_s - ŷ_s(x)||² / ||y_s - mean y_s||²  +  ridge Σ_r ||D (θ_r - θ_prior,r)||² / s_y²

over the training series s (every training condition: rates, systoles, loads), ŷ_s the
free run of the component's step function (hemofmu.components.fuzzy_arx.step_function)
accumulated over the series with CasADi's `mapaccum`, so the Jacobian of the residuals is
CasADi's exact derivative of the whole recursion. Rules may share a local model (`groups`):
SINGLE (one ARX on every rule: the baseline), OPEN (two: outlet valve open, i.e. the
forward flow set, or not), FLOW (one per flow set: the valve states backward, none,
forward; the ΔP rules tied) or FUZZY (one per rule). x holds each local
model's coefficients, the AR part as reflection parameters (hemofmu.vad.stable_ar, bounded
so every local model is strictly stable by construction), and, with more than one local
model, the sets' breakpoints within set_bounds. D is the RMS of each regressor over the
training data and s_y the spread of Q_out, so the ridge weighs a coefficient change by the
flow (ml/s) it moves. Solved by scipy's trust-region reflective Gauss-Newton on that
Jacobian (bounds on the breakpoints and reflection parameters; optional exact linear ties,
shut_valve_ties, which hemofmu.vad.condition_validation weighs: the procedure uses none).

Procedure (output_error_models): the single ARX from its least-squares estimate, the
GROUPINGS (OPEN, FLOW) from the single model on every rule, then the nine-rule model for
each of OE_RIDGES towards the valve-state (FLOW) model; all fitted on the first
ESTIMATION_SHARE of each training series and scored by the mean free-run fit on the
held-back parts and on the verification series (other dP levels at the training
conditions). The best candidate (one with more local
models must beat the best simpler one by MIN_GAIN) is refitted on the whole training
series from its parts' fit.
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
from scipy.optimize import least_squares
from threadpoolctl import threadpool_limits

from hemofmu.components.fuzzy_arx import (
    INPUTS,
    RULES,
    SET_PARAMETERS,
    ArxStructure,
    step_expressions,
)
from hemofmu.output.progress import stage
from hemofmu.vad.identify import (
    ESTIMATION_SHARE,
    ArxModel,
    decimated,
    estimate,
    free_run_on_series,
    inputs,
    measured_history,
    regression,
    split,
)
from hemofmu.vad.measurements import Series
from hemofmu.vad.metrics import fit_percent
from hemofmu.vad.stable_ar import theta_bounds, theta_expression, theta_function, theta_unknowns

OE_RIDGES = (1e-2, 1e-3)  # pull of the nine rules towards the valve-state model
SINGLE = (0,) * len(RULES)  # one ARX model on every rule
FLOW = tuple(k // 3 for k in range(len(RULES)))  # one local model per flow set
FUZZY = tuple(range(len(RULES)))  # one per rule
OPEN = tuple(int(k >= 6) for k in range(len(RULES)))  # outlet valve shut (or closing), open
GROUPINGS = {"valve_open": OPEN, "valve_state": FLOW}  # fewer local models first
SHUT_SETS = ("backward", "none")  # flow sets of the outlet valve shut or closing (Fig. 9a)
LEVEL_FREE = ("P_in", "P_out")  # pressures whose steady level moves no flow past a shut valve
MIN_GAIN = 0.1  # fit points a candidate with more local models must gain to be chosen
MAX_EVALUATIONS = 60  # Gauss-Newton iterations (Jacobian evaluations) per fit
Q_BOUNDS = {"q_backward": (-60.0, -1.0), "q_forward": (2.0, 60.0)}  # ml/s, see set_bounds
DP_SHARE = 0.45  # a ΔP centre moves at most this share of the spacing of the training levels


def set_bounds(sets: np.ndarray, dp_levels: int) -> tuple[np.ndarray, np.ndarray]:
    """(lower, upper) bounds of the breakpoints (SET_PARAMETERS order) around the
    least-squares sets: flows within Q_BOUNDS (forward at most 60 ml/s, so "forward" means
    the outlet valve open, as in the paper's Fig. 9a; with 400 the set became one of large
    flow and the free run ran away at conditions not trained on); ΔP centres within
    DP_SHARE of the smallest spacing of the training levels (so they stay ordered), or
    fixed (lower = upper) when the data hold no more set-pressure levels than there are
    ΔP sets (or the ΔP rules are tied): with every series at one level the rules'
    coefficients absorb any move of a centre between levels, so the data cannot place it."""
    centres = sets[2:]
    reach = DP_SHARE * max(float(np.min(np.diff(centres))), 1.0)
    reach *= dp_levels > len(centres)
    lower = np.r_[Q_BOUNDS["q_backward"][0], Q_BOUNDS["q_forward"][0], centres - reach]
    upper = np.r_[Q_BOUNDS["q_backward"][1], Q_BOUNDS["q_forward"][1], centres + reach]
    return lower, upper


def shut_valve_ties(structure: ArxStructure, groups: tuple[int, ...]) -> np.ndarray | None:
    """Rows T of T x_theta = 0 (None if there are none): in every local model whose rules
    all lie in SHUT_SETS, the coefficients of each of LEVEL_FREE sum to zero, so a steady
    level of that pressure adds no flow through the shut (or closing) outlet valve, while
    its changes still act. x_theta holds each group's coefficients in structure order (the
    AR ones as reflection parameters, the input ones as they are: the rows are exact)."""
    names = [name for name, _ in structure.coefficients]
    rows = []
    for g in range(max(groups) + 1):
        if all(RULES[r][0] in SHUT_SETS for r in range(len(RULES)) if groups[r] == g):
            for pressure in LEVEL_FREE:
                row = np.zeros(len(names) * (max(groups) + 1))
                row[[g * len(names) + names.index(f"{pressure}{lag}")
                     for lag in structure.lags(pressure)]] = 1.0
                rows.append(row)
    return np.array(rows) if rows else None


def pole_radii(model: ArxModel) -> np.ndarray:
    """The largest pole modulus of each rule's local ARX model (1: at the unit circle)."""
    na, n = model.structure.na, len(model.structure.coefficients)
    return np.array([np.max(np.abs(np.roots(np.r_[1.0, -theta[:na]])))
                     for theta in model.theta.reshape(len(RULES), n)])


def stable(model: ArxModel) -> bool:
    """True if every local model's poles lie inside the unit circle."""
    return bool(np.all(pole_radii(model) < 1.0))


def regressor_scale(series: list[Series], model: ArxModel) -> np.ndarray:
    """RMS of each regressor over the series (D of the module docstring), 1 where 0."""
    phi = np.concatenate([regression(s, model.structure, model.sets, slice(None))[0]
                          for s in series])
    scale = np.sqrt(np.mean(phi ** 2, axis=0))
    return np.where(scale > 0.0, scale, 1.0)


def sensitivity_step(structure: ArxStructure, groups: tuple[int, ...]) -> ca.Function:
    """One sample of the free run and of its forward sensitivity, CasADi's exact
    derivative of the component's step: (history, S, u, dP, x, sets) -> (history_next,
    S_next, Q_out, dQ_out/dx), S = d(Q_out(k-1) ... Q_out(k-na))/dx flattened row by row.
    Rule r has the coefficients of group groups[r]; x = [the groups' unknowns
    (theta_expression), the breakpoints (unless one group: the sets do not matter)]."""
    n, na, count = len(structure.coefficients), structure.na, unknown_count(structure, groups)
    history, x = ca.SX.sym("history", len(structure.history)), ca.SX.sym("x", count)
    u, dp = ca.SX.sym("u", len(INPUTS)), ca.SX.sym("dP")
    sets = ca.SX.sym("sets", len(SET_PARAMETERS))
    sensitivity = ca.SX.sym("S", na * count)
    width = n * (max(groups) + 1)
    per_group = theta_expression(structure, x[:width], max(groups) + 1)
    theta = ca.vertcat(*[per_group[g * n:(g + 1) * n] for g in groups])
    history_next, y = step_expressions(structure, history, u, dp,
                                       x[width:] if count > width else sets, theta)
    slots = [structure.history.index(("Q_out", lag)) for lag in range(1, na + 1)]
    past = ca.reshape(sensitivity, count, na).T
    dy = ca.jacobian(y, x) + ca.jacobian(y, history)[:, slots] @ past
    sensitivity_next = ca.vec(ca.vertcat(dy, past[:na - 1, :]).T)
    return ca.Function("free_run_sensitivity_step", [history, sensitivity, u, dp, x, sets],
                       [history_next, sensitivity_next, y, dy.T])


def unknown_count(structure: ArxStructure, groups: tuple[int, ...]) -> int:
    """Length of x: every group's coefficients, and the breakpoints if groups differ."""
    count = len(structure.coefficients) * (max(groups) + 1)
    return count + (len(SET_PARAMETERS) if max(groups) > 0 else 0)


class FreeRunProblem:
    """The residuals of the module docstring and their exact Jacobian (the forward
    sensitivity of the free run) as functions of x (sensitivity_step) for rules tied in
    `groups` (SINGLE: one ARX model; FLOW: one per flow set; FUZZY: one per rule)."""

    def __init__(self, series: list[Series], structure: ArxStructure, sets: np.ndarray,
                 groups: tuple[int, ...]) -> None:
        self.structure, self.sets, self.groups = structure, sets, groups
        self.step = sensitivity_step(structure, groups)
        self.series = series
        self.dp_levels = len(np.unique(np.round(np.concatenate([s["dP"] for s in series]))))
        self.runs = {len(s.t): self.step.mapaccum("free_run", len(s.t), 2) for s in series}
        # each series' residuals are scaled by the fit % denominator, ||y - mean(y)|| (ml/s)
        self.spreads = [float(np.linalg.norm(s["Q_out"] - s["Q_out"].mean())) for s in series]

    @property
    def group_count(self) -> int:
        """Number of distinct local models."""
        return max(self.groups) + 1

    @property
    def uses_dp(self) -> bool:
        """True if rules of one flow set differ (the ΔP centres matter)."""
        flows = np.reshape(self.groups, (-1, len(RULES) // 3))
        return bool(np.any(flows != flows[:, :1]))

    def __call__(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(residuals, Jacobian) at x."""
        residuals, jacobians = [], []
        for s, spread in zip(self.series, self.spreads, strict=True):
            _, _, y, dy = self.runs[len(s.t)](measured_history(s, self.structure)[:, 0],
                              np.zeros(self.step.size1_in(1)), inputs(s), s["dP"][None, :],
                              x, self.sets)
            residuals.append((np.asarray(y).ravel() - s["Q_out"]) / spread)
            jacobians.append(np.asarray(dy).T / spread)
        return np.concatenate(residuals), np.vstack(jacobians)

    def model(self, x: np.ndarray, factor: int, method: str) -> ArxModel:
        """The ArxModel of a parameter vector."""
        n = len(self.structure.coefficients)
        width = n * self.group_count
        per_group = np.asarray(theta_function(self.structure, self.group_count)(
            x[:width])[0]).reshape(self.group_count, n)
        sets = x[width:] if len(x) > width else self.sets
        return ArxModel(self.structure, sets, per_group[list(self.groups)].ravel(), method,
                        factor)

    def start(self, model: ArxModel) -> np.ndarray:
        """x_theta of a model: each group's coefficients the mean of its rules'."""
        n = len(self.structure.coefficients)
        rules = model.theta.reshape(len(RULES), n)
        groups = np.array(self.groups)
        mean = np.concatenate([rules[groups == g].mean(axis=0)
                               for g in range(self.group_count)])
        return theta_unknowns(self.structure, mean)


def fit(problem: FreeRunProblem, start: ArxModel, prior: ArxModel | None = None,
        ridge: float = 0.0, scale: np.ndarray | None = None, spread: float = 1.0,
        method: str = "global_oe", ties: np.ndarray | None = None) -> tuple[ArxModel, dict]:
    """Gauss-Newton on the free-run residuals (plus the ridge's, towards `prior`) from
    `start`, the `ties`' rows T of T x_theta = 0 held exactly (shut_valve_ties: each row's
    first coefficient is minus the sum of its others); (the fitted model, solver facts)."""
    n, groups = len(problem.structure.coefficients), problem.group_count
    reach = theta_bounds(problem.structure, groups)
    x0, lower, upper = problem.start(start), -reach, reach
    if groups > 1:
        low, high = set_bounds(start.sets, problem.dp_levels if problem.uses_dp else 0)
        x0 = np.r_[x0, np.clip(start.sets, low, high)]
        lower, upper = np.r_[lower, low], np.r_[upper, high]
    free = lower < upper  # the fixed breakpoints are no unknowns
    # x = x0 on the fixed entries, x = E x_free on the others (a tie's first entry dependent)
    rows = np.zeros((0, len(x0))) if ties is None else ties
    dependent = [int(np.flatnonzero(row)[0]) for row in rows]
    free[dependent] = False
    expansion = np.eye(len(x0))[:, free]
    for row, k in zip(rows, dependent, strict=True):
        expansion[k] = -np.delete(row, k) @ np.delete(expansion[:len(row)], k, axis=0)
        x0[k] = x0[k] - row @ x0[:len(row)]
    moved = expansion.any(axis=1)

    def full(x_free: np.ndarray) -> np.ndarray:
        return np.where(moved, expansion @ x_free, x0)
    weight = (np.sqrt(ridge) * np.tile(scale, len(RULES)) / spread
              if ridge > 0.0 and groups > 1 else None)
    expand = np.kron(np.eye(groups)[list(problem.groups)], np.eye(n))  # θ of rules from groups'

    def residuals(x_free: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = full(x_free)
        r, jac = problem(x)
        if weight is not None:
            theta, dtheta = theta_function(problem.structure, groups)(x[:n * groups])
            r = np.r_[r, weight * (expand @ np.asarray(theta).ravel() - prior.theta)]
            jac = np.vstack([jac, np.hstack([weight[:, None] * (expand @ np.asarray(dtheta)),
                                             np.zeros((len(weight), len(x) - n * groups))])])
        return np.where(np.isfinite(r), r, 1e6), (jac[:, free] if ties is None
                                                  else jac[:, moved] @ expansion[moved])

    cache: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
    def evaluate(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = x.tobytes()
        if key not in cache:
            cache.clear()
            cache[key] = residuals(x)
        return cache[key]

    solution = least_squares(lambda x: evaluate(x)[0], x0[free],
                             jac=lambda x: evaluate(x)[1], bounds=(lower[free], upper[free]),
                             method="trf", x_scale="jac", max_nfev=MAX_EVALUATIONS)
    model = problem.model(full(solution.x), start.factor, method)
    return model, {"cost_start": float(0.5 * np.sum(evaluate(x0[free])[0] ** 2)),
                   "cost": float(solution.cost), "evaluations": int(solution.nfev),
                   "status": int(solution.status), "message": str(solution.message),
                   "max_pole_radius": float(np.max(pole_radii(model)))}


def mean_fit(model: ArxModel, parts: list[Series]) -> float:
    """Mean free-run fit % over series at the data's step."""
    fits = [fit_percent(s["Q_out"], free_run_on_series(model, s)) for s in parts]
    return float(np.mean(fits)) if np.all(np.isfinite(fits)) else -np.inf


def fit_candidates(training: list[Series], least_squares_models: dict[str, ArxModel],
                   ridges: tuple[float, ...], validation: list[Series],
                   starts: dict[str, ArxModel] | None = None
                   ) -> tuple[dict[str, ArxModel], dict]:
    """Output-error single ARX and the fuzzy candidates on the training series (module
    docstring): each of GROUPINGS from the single model on every rule, then the nine-rule
    model per ridge towards the valve-state model, warm-started; `starts` (a fit on parts
    of the series) replace those starts. The candidate that free-runs best on `validation`,
    a richer one only if it gains MIN_GAIN, is the fuzzy model. (models, facts)."""
    global_ls, single_ls = least_squares_models["global"], least_squares_models["single"]
    starts = starts or {}
    data = [decimated(s, global_ls.factor) for s in training]
    single, single_facts = fit(FreeRunProblem(data, single_ls.structure, single_ls.sets,
                                              SINGLE), starts.get("single_oe", single_ls),
                               method="single_oe")
    tiled = replace(single, sets=global_ls.sets, method="global_oe")
    models, trials, best = {"single_oe": single}, [], (-np.inf, "")
    def judge(name: str, model: ArxModel, facts: dict) -> None:
        nonlocal best
        models[name] = model
        score = mean_fit(model, validation)
        trials.append({"candidate": name, "score_fit_percent": score, **facts})
        if np.isfinite(score) and score > best[0] + (MIN_GAIN if best[1] else 0.0):
            best = (score, name)
    for name, groups in GROUPINGS.items():
        judge(name, *fit(FreeRunProblem(data, global_ls.structure, global_ls.sets, groups),
                         starts.get(name, tiled)))
    problem = FreeRunProblem(data, global_ls.structure, global_ls.sets, FUZZY)
    scale, spread = regressor_scale(data, global_ls), float(np.std(np.concatenate(
        [s["Q_out"] for s in data])))
    prior = start = models["valve_state"]
    for ridge in ridges:
        name = f"nine_rules_ridge_{ridge:g}"
        judge(name, *fit(problem, starts.get(name, start), prior, ridge, scale, spread))
        start = models[name] if np.isfinite(trials[-1]["score_fit_percent"]) else start
    models["global_oe"] = models[best[1]]
    return models, {"single": single_facts, "fuzzy_trials": trials, "choice": best[1]}


@threadpool_limits.wrap(limits=1)
def output_error_models(training: list[Series], least_squares_models: dict[str, ArxModel],
                        validation: list[Series], ridges: tuple[float, ...] = OE_RIDGES,
                        ) -> tuple[dict[str, ArxModel], dict]:
    """The module docstring's procedure: the candidates fitted on the estimation parts of
    the training series and scored on their held-back parts and on the `validation`
    series; the groupings and the chosen ridge refitted on the whole training series from
    the parts' fits."""
    stage(f"identify: output-error fits ({len(GROUPINGS) + len(ridges)} candidates on the "
          "estimation parts, then the chosen one on the whole training series)")
    halves = [split(s, ESTIMATION_SHARE) for s in training]
    model = least_squares_models["global"]
    first = [decimated(a, model.factor) for a, _ in halves]
    parts_ls = {m: estimate([(s, slice(None)) for s in first], model.structure, model.sets,
                            m, 0.0, model.factor) for m in ("global", "single")}
    part_models, part_facts = fit_candidates([a for a, _ in halves], parts_ls, ridges,
                                             [b for _, b in halves] + validation)
    chosen = tuple(r for r in ridges if part_facts["choice"] == f"nine_rules_ridge_{r:g}")
    models, facts = fit_candidates(training, least_squares_models, chosen, training,
                                   starts=part_models)
    facts["choice"] = part_facts["choice"]
    return ({"global_oe": models[facts["choice"]], "single_oe": models["single_oe"]},
            {"selection": part_facts, "final": facts})
