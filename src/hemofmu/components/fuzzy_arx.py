"""The POLVAD's fuzzy Takagi-Sugeno model with ARX local models (paper Eqs. 20-22, method 3),
a discrete-time unit sampled every Δ.

    P_in, Q_in, P_out, P_pn ──▶ [ nine ARX models, weighted by μ(Q_out(k-1)) μ(ΔP) ] ──▶ Q_out

Eq. 22 in discrete time, for rule r = (flow set, ΔP set):
    φ(k) = [Q_out(k-1) ... Q_out(k-na),  u_j(k-d_j) ... u_j(k-d_j-nb+1) for each input j, 1]
    Q_out(k) = Σ_r w_r(k) φ(k)·θ_r,   w_r = μ_flow(Q_out(k-1)) μ_ΔP(ΔP)
The flow sets (backward: valve closing; none: valve closed; forward: ejection) and the ΔP
sets (low, medium, high) are piecewise linear and sum to one, so the output is the
membership-weighted sum of the local models with no normalisation. A single (non-fuzzy)
ARX model is the special case θ_r = θ for every r.

`step_function` is the one place the equations live: the identification
(hemofmu.vad.identify) simulates it free-running, and `FuzzyArxFlow` declares the same
expressions as latches updated at a sample clock, so the FMU runs them too.

Structure (netlist options, from `hemofmu identify-vad`): na, nb, delay_P_in, delay_Q_in,
delay_P_out, delay_P_pn (samples). Parameters (models/parameters/POLVAD_fuzzy.toml):

| parameter        | unit   | meaning                                               |
|------------------|--------|-------------------------------------------------------|
| sample_time      | s      | sampling step Δ                                       |
| q_backward       | ml/s   | flow at and below which the flow is fully backward   |
| q_forward        | ml/s   | flow at and above which the flow is fully forward    |
| dP_low, dP_medium, dP_high | mmHg | centres of the ΔP sets                          |
| R{r}.a{i}        | 1      | rule r's coefficient of Q_out(k-i)                    |
| R{r}.{input}{i}  | ml/s per input unit | rule r's coefficient of input(k-delay-i)  |
| R{r}.c           | ml/s   | rule r's constant                                     |

Reference: Siewnicka, Fajdek & Janiszowski 2011, section 4, Eqs. 20-22, Fig. 9.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import casadi as ca

from hemofmu.components.base import Component, ParameterSpec, Scope

INPUTS = ("P_in", "Q_in", "P_out", "P_pn")
INPUT_UNITS = {"P_in": "mmHg", "Q_in": "ml/s", "P_out": "mmHg", "P_pn": "mmHg"}
FLOW_SETS = ("backward", "none", "forward")
DP_SETS = ("low", "medium", "high")
RULES = tuple((flow, dp) for flow in FLOW_SETS for dp in DP_SETS)
SET_PARAMETERS = ("q_backward", "q_forward", "dP_low", "dP_medium", "dP_high")


@dataclass(frozen=True)
class ArxStructure:
    """Orders and delays of the ARX regressor: na past outputs, nb samples of each input
    from its delay on (delays in samples, in INPUTS order)."""

    na: int
    nb: int
    delays: tuple[int, ...]

    def lags(self, name: str) -> range:
        """The lags (samples) of Q_out or of an input in the regressor."""
        if name == "Q_out":
            return range(1, self.na + 1)
        delay = self.delays[INPUTS.index(name)]
        return range(delay, delay + self.nb)

    @property
    def history(self) -> tuple[tuple[str, int], ...]:
        """The slots (signal, lag >= 1) of past samples the unit keeps between samples."""
        return tuple((name, lag) for name in ("Q_out", *INPUTS)
                     for lag in range(1, max(self.lags(name), default=0) + 1))

    @property
    def coefficients(self) -> tuple[tuple[str, str], ...]:
        """(name, unit) of one rule's coefficients, in regressor order."""
        names = [(f"a{i}", "1") for i in self.lags("Q_out")]
        for name in INPUTS:
            unit = "1" if name == "Q_in" else "ml/(s*mmHg)"
            names += [(f"{name}{i}", unit) for i in self.lags(name)]
        return (*names, ("c", "ml/s"))


def ramp(x: ca.SX, zero: ca.SX, one: ca.SX) -> ca.SX:
    """0 at `zero`, 1 at `one`, linear between, constant outside."""
    return ca.fmin(1.0, ca.fmax(0.0, (x - zero) / (one - zero)))


def memberships(q_prev: ca.SX, dp: ca.SX, sets: ca.SX) -> ca.SX:
    """Rule weights μ_flow(q_prev) μ_ΔP(dp) in RULES order; `sets` = SET_PARAMETERS values."""
    q_back, q_fwd, low, medium, high = (sets[k] for k in range(len(SET_PARAMETERS)))
    backward = ramp(q_prev, 0.0, q_back)
    forward = ramp(q_prev, 0.0, q_fwd)
    flow = [backward, 1.0 - backward - forward, forward]
    above_low, above_medium = ramp(dp, low, medium), ramp(dp, medium, high)
    level = [1.0 - above_low, above_low - above_medium, above_medium]
    return ca.vertcat(*[f * d for f in flow for d in level])


def regressor(structure: ArxStructure, history: ca.SX, u: ca.SX) -> ca.SX:
    """φ(k) of Eq. 22 from the kept past samples and the inputs at sample k."""
    slots = structure.history
    terms = [history[slots.index(("Q_out", lag))] for lag in structure.lags("Q_out")]
    for j, name in enumerate(INPUTS):
        terms += [u[j] if lag == 0 else history[slots.index((name, lag))]
                  for lag in structure.lags(name)]
    return ca.vertcat(*terms, 1.0)


def shifted(structure: ArxStructure, history: ca.SX, u: ca.SX, y: ca.SX) -> ca.SX:
    """The kept past samples after sample k: every slot one lag older, lag 1 the newest."""
    slots = structure.history
    newest = {"Q_out": y, **{name: u[j] for j, name in enumerate(INPUTS)}}
    return ca.vertcat(*[newest[name] if lag == 1 else history[slots.index((name, lag - 1))]
                        for name, lag in slots])


def step_expressions(structure: ArxStructure, history: ca.SX, u: ca.SX, dp: ca.SX,
                     sets: ca.SX, theta: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(history after the sample, Q_out(k) in ml/s); theta holds the rules' coefficients
    rule after rule (RULES order), each in `structure.coefficients` order."""
    phi = regressor(structure, history, u)
    per_rule = ca.reshape(theta, phi.numel(), len(RULES)).T @ phi
    y = ca.dot(memberships(history[structure.history.index(("Q_out", 1))], dp, sets),
               per_rule)
    return shifted(structure, history, u, y), y


def step_function(structure: ArxStructure) -> ca.Function:
    """fuzzy_arx_step(history, u, dP, sets, theta) -> (history_next, Q_out)."""
    history = ca.SX.sym("history", len(structure.history))
    u, dp = ca.SX.sym("u", len(INPUTS)), ca.SX.sym("dP")
    sets = ca.SX.sym("sets", len(SET_PARAMETERS))
    theta = ca.SX.sym("theta", len(RULES) * len(structure.coefficients))
    history_next, y = step_expressions(structure, history, u, dp, sets, theta)
    return ca.Function("fuzzy_arx_step", [history, u, dp, sets, theta], [history_next, y],
                       ["history", "u", "dP", "sets", "theta"], ["history_next", "Q_out"])


class FuzzyArxFlow(Component):
    """Method 3 as a sampled unit (module docstring): the kept past samples are latches set
    at a sample clock, Q_out(k) is an output of them and of the inputs held at sample k.

    The clock is a phase state dθ/dt = 1/Δ with a mode toggled where sin(π(θ - 1/2))
    crosses zero, half-way between the sample instants kΔ; both toggles update the latches
    from the inputs held since kΔ. Signal inputs P_in, Q_in, P_out, P_pn, dP.
    """

    parameters = (
        ParameterSpec("sample_time", "s", "sampling step", tunable=False),
        ParameterSpec("q_backward", "ml/s", "full backward flow", positive=False, maximum=0.0),
        ParameterSpec("q_forward", "ml/s", "full forward flow"),
        ParameterSpec("dP_low", "mmHg", "centre of the low set pressure difference"),
        ParameterSpec("dP_medium", "mmHg", "centre of the medium set pressure difference"),
        ParameterSpec("dP_high", "mmHg", "centre of the high set pressure difference"),
    )
    options: ClassVar[dict[str, float]] = {"na": 2.0, "nb": 2.0, "delay_P_in": 0.0,
                                           "delay_Q_in": 0.0, "delay_P_out": 0.0,
                                           "delay_P_pn": 0.0}

    def equations(self, c: Scope, p: dict[str, ca.SX]) -> None:
        o = c.options
        structure = ArxStructure(round(o["na"]), round(o["nb"]),
                                 tuple(round(o[f"delay_{name}"]) for name in INPUTS))
        c.constraint(p["dP_medium"] - p["dP_low"], "dP_medium must exceed dP_low")
        c.constraint(p["dP_high"] - p["dP_medium"], "dP_high must exceed dP_medium")
        c.constraint(-p["q_backward"], "q_backward must be < 0")
        theta = ca.vertcat(*[c.param(ParameterSpec(f"R{r}.{name}", unit, f"rule {r} ({flow} "
                                                   f"flow, {dp} dP) coefficient {name}",
                                                   positive=False))
                             for r, (flow, dp) in enumerate(RULES)
                             for name, unit in structure.coefficients])
        u = ca.vertcat(*[c.signal_in(name, INPUT_UNITS[name]) for name in INPUTS])
        dp = c.signal_in("dP", "mmHg")
        history = ca.vertcat(*[c.latch(f"{name}_{lag}", INPUT_UNITS.get(name, "ml/s"), 0.0,
                                       f"{name} {lag} sample(s) back")
                               for name, lag in structure.history])
        sets = ca.vertcat(*[p[name] for name in SET_PARAMETERS])
        history_next, y = step_expressions(structure, history, u, dp, sets, theta)
        phase = c.state("clock", "1", 0.0, "samples since the start", periodic=False)
        c.der(phase, 1.0 / p["sample_time"])
        clock = c.mode("clock_mode", "toggles half-way between samples")
        c.guard(clock, ca.sin(ca.pi * (phase - 0.5)))
        for k in range(history.numel()):
            c.on(clock, history[k], history_next[k])
            c.on(1.0 - clock, history[k], history_next[k])
        c.output("Q_out", y, "ml/s", "outlet flow predicted by the fuzzy ARX model at this sample")
