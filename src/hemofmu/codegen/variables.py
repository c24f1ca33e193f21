"""The FMI variable table: one list renders modelDescription.xml and the C header.

Value references are contiguous blocks, in this order: parameters (Dae p order), the four
solver settings, inputs u, outputs y, states x, state derivatives, solver statistics. The C
runtime only knows the block offsets, so XML and C cannot drift apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from hemofmu.model.dae import Dae


class SolverSetting(NamedTuple):
    """A kernel solver setting: FMI name, unit, start value, description; a switch takes 0
    (off) or 1 (on), any other setting a value > 0."""

    name: str
    unit: str
    start: float
    description: str
    switch: bool = False

    @property
    def field(self) -> str:
        """The hm_data field that holds it in the C runtime (hm_runtime.h)."""
        return self.name.removeprefix("solver.")


# hm_model.h's HM_SOLVER_SETTINGS renders them for the runtime: hm_data's fields, their start
# values and value references (hm_fmi2.c's settable) all follow this table.
SOLVER_SETTINGS = tuple(SolverSetting(*fields) for fields in (
    ("solver.step_min", "s", 2e-3, "smallest Radau IIA step the error control takes "
     "(= solver.step_max, the default: fixed steps, no error estimate)"),
    ("solver.step_max", "s", 2e-3, "largest Radau IIA step (steps also end on its multiples)"),
    ("solver.tolerance", "1", 1e-6, "Newton tolerance (relative and absolute)"),
    ("solver.error_tolerance", "1", 1e-3, "local error tolerance of the step-size control "
     "(relative; absolute times each state's typical magnitude: 100 ml/s for flows, else 1)"),
    ("solver.realtime", "1", 0.0, "1: bounded-cost real-time stepping (fixed steps of at most "
     "solver.step_max ending on every communication point; capped Newton iterations, "
     "halvings and event location; bounds reached are counted in "
     "solver.realtime_bound_hits); 0: off", True),
))
SETTINGS = {setting.name: setting for setting in SOLVER_SETTINGS}
# (lower, upper): the lower step bound must not exceed the upper. Checked by fmi2SetReal
# (hm_fmi2.c, through HM_VR_BOUND_LOW/HIGH in hm_model.h) and, before a run, on `--set`.
STEP_BOUNDS = ("solver.step_min", "solver.step_max")
REALTIME_SWITCH = "solver.realtime"  # hm_model.h's HM_VR_REALTIME
DEFAULT_STEP = SETTINGS["solver.step_max"].start  # s, the DefaultExperiment's stepSize
SOLVER_STATISTICS = (
    ("solver.steps", "accepted Radau IIA steps since initialization"),
    ("solver.newton_iterations", "Newton iterations since initialization"),
    ("solver.factorizations", "stage-Jacobian LU factorisations since initialization"),
    ("solver.mode_switches", "valve and flow-direction mode switches since initialization"),
    ("solver.events", "located guard zeros (steps cut at an event) since initialization"),
    ("solver.rejected_steps", "steps retried shorter for their error since initialization"),
    ("solver.residual_evaluations", "stage and algebraic residual evaluations since "
     "initialization"),
    ("solver.realtime_bound_hits", "real-time mode: bounds reached and accepted since "
     "initialization (a Newton solve stopped at its cap, a halving, a best iterate kept after "
     "the halvings, an event not located to 1e-6 s within its capped search, a mode switch "
     "left unlocated after the events allowed per communication step)"),
)


def step_bounds_error(values: dict[str, float]) -> str | None:
    """Why solver settings `values` (by FMI name, start values for those not given) break
    STEP_BOUNDS, or None if they do not."""
    low, high = (values.get(name, SETTINGS[name].start) for name in STEP_BOUNDS)
    return f"{low} s is above {STEP_BOUNDS[1]} {high} s" if low > high else None


@dataclass(frozen=True)
class FmiVariable:
    """One FMI ScalarVariable."""

    name: str
    vr: int
    kind: str  # parameter, solver, input, output, state, derivative
    causality: str
    variability: str
    unit: str
    description: str
    start: float | None = None
    initial: str | None = None
    derivative_of: int | None = None  # 1-based index of the state, for derivatives
    positive: bool = False
    maximum: float = math.inf
    minimum: float = -math.inf


def per_second(unit: str) -> str:
    """The unit of a time derivative: ml -> ml/s, ml/s -> ml/s^2, 1 -> 1/s."""
    if not unit:
        return ""
    return f"{unit}^2" if unit.endswith("/s") else f"{unit}/s"


def fmi_name(dae: Dae, name: str) -> str:
    """The FMI name of a parameter: its short alias if it has one, else its dotted path."""
    short = {target: alias for alias, target in dae.aliases.items()}
    return short.get(name, name)


def variable_table(dae: Dae, values: np.ndarray,
                   input_starts: dict[str, float]) -> list[FmiVariable]:
    """Every FMI variable of the model, in value-reference order."""
    table: list[FmiVariable] = []

    def add(**fields: object) -> None:
        table.append(FmiVariable(vr=len(table), **fields))

    for name, value in zip(dae.p_names, values, strict=True):
        spec = dae.parameter_specs[name]
        label = fmi_name(dae, name)
        add(name=label, kind="parameter", causality="parameter",
            variability="tunable" if spec.tunable else "fixed", unit=spec.unit,
            description=spec.description, start=float(value), positive=spec.positive,
            maximum=spec.maximum, minimum=spec.minimum)
    for setting in SOLVER_SETTINGS:
        add(name=setting.name, kind="solver", causality="parameter", variability="fixed",
            unit=setting.unit, description=setting.description, start=setting.start,
            positive=not setting.switch, minimum=0.0 if setting.switch else -math.inf,
            maximum=1.0 if setting.switch else math.inf)
    for name in dae.u_names:
        add(name=name, kind="input", causality="input", variability="continuous",
            unit=dae.units.get(name, ""), description=dae.descriptions.get(name, "input"),
            start=input_starts.get(name, 0.0))
    for name in dae.y_names:
        add(name=name, kind="output", causality="output", variability="continuous",
            unit=dae.units.get(name, ""), description=dae.descriptions.get(name, ""),
            initial="calculated")
    first_state = len(table)
    for name in dae.x_names:
        add(name=name, kind="state", causality="local", variability="continuous",
            unit=dae.units.get(name, ""), description=dae.descriptions.get(name, ""),
            initial="calculated")
    for k, name in enumerate(dae.x_names):
        add(name=f"der({name})", kind="derivative", causality="local", variability="continuous",
            unit=per_second(dae.units.get(name, "")), description=f"time derivative of {name}",
            initial="calculated", derivative_of=first_state + k + 1)
    for name, description in SOLVER_STATISTICS:
        add(name=name, kind="statistic", causality="local", variability="discrete", unit="",
            description=description, initial="calculated")
    return table


def offsets(table: list[FmiVariable]) -> dict[str, int]:
    """First value reference of each block, plus the end."""
    first: dict[str, int] = {}
    for var in table:
        first.setdefault(var.kind, var.vr)
    end = len(table)
    blocks = ("parameter", "solver", "input", "output", "state", "derivative", "statistic")
    result = {}
    for k, kind in enumerate(blocks):
        following = [first[b] for b in blocks[k:] if b in first]
        result[kind] = following[0] if following else end
    result["end"] = end
    return result
