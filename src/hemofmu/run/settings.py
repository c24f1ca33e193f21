"""`--set NAME=VALUE[UNIT]`: parameter changes and kernel solver settings from the command line.

NAME is a parameter's dotted path, its short alias (HR, Emax_lv, BPM ...), a unique dotted
suffix of a path (`mitral_valve.R`), or a kernel solver setting (`solver.step_min`). VALUE
is a number; UNIT, if given, must be the parameter's unit (`HR=90 1/min`, `HR=90[1/min]`).
"""

from __future__ import annotations

import math
import re

from hemofmu.codegen.variables import SOLVER_SETTINGS, STEP_BOUNDS, step_bounds_error
from hemofmu.errors import InputError
from hemofmu.model.dae import Dae
from hemofmu.model.parameters import normalise_unit

ORIGIN = "--set"
ASSIGNMENT = re.compile(r"^\s*([^=\s]+)\s*=\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)"
                        r"\s*\[?([^\]]*)\]?\s*$")
SOLVER_UNITS = {setting.name: setting.unit for setting in SOLVER_SETTINGS}


def parse_settings(items: list[str], dae: Dae) -> tuple[dict[str, float], dict[str, float]]:
    """(parameter changes by full name, solver settings by FMI name) from --set items."""
    changes: dict[str, float] = {}
    solver: dict[str, float] = {}
    for item in items:
        match = ASSIGNMENT.match(item)
        if not match:
            name = item.split("=", 1)[0].strip() or item
            raise InputError(ORIGIN, name, f"expected NAME=VALUE[UNIT] with a number, got "
                             f"{item!r}")
        name, value, unit = match.group(1), float(match.group(2)), match.group(3).strip()
        if not math.isfinite(value):
            raise InputError(ORIGIN, name, f"value must be finite, got {value}")
        if name in SOLVER_UNITS:
            expected, target = SOLVER_UNITS[name], solver
        else:
            name = dae.parameter_name(name, ORIGIN, "unknown parameter or solver setting")
            expected, target = dae.parameter_specs[name].unit, changes
        if unit and normalise_unit(unit) != normalise_unit(expected):
            raise InputError(ORIGIN, name, f"unit {unit!r}, expected {expected!r}")
        target[name] = value
    check_step_bounds(solver)
    return changes, solver


def check_step_bounds(solver: dict[str, float]) -> None:
    """The step bounds as the FMU checks them (codegen/variables.py STEP_BOUNDS)."""
    problem = step_bounds_error(solver)
    if problem:
        raise InputError(ORIGIN, STEP_BOUNDS[0], problem)
