"""The calibration targets file (TOML): measured indices with units and uncertainties,
optionally in further conditions of the same patient, and optionally the parameters to
estimate:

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

A target's unit must be its index's unit in hemofmu.solve.catalogue; only indices with an
exact derivative (hemofmu.studies.index_derivatives) can be targets. A condition's `by`
change is added to the parameter's value (estimated or not: the estimate shifted), a
`value` sets it (such a parameter cannot be estimated).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hemofmu.errors import InputError
from hemofmu.model import Model
from hemofmu.model.dae import Dae
from hemofmu.model.parameters import normalise_unit, read_toml, toml_number
from hemofmu.solve.catalogue import index_record
from hemofmu.studies.index_derivatives import available_indices
from hemofmu.studies.sensitivity import resolve_parameters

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
        unit = index_record(key).unit
        if normalise_unit(str(raw["unit"])) != normalise_unit(unit):
            raise InputError(str(path), name, f"unit {raw['unit']!r}, expected {unit!r}")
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
