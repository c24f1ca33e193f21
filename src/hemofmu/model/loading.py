"""A model ready to run: the flat DAE of a scenario's netlist plus checked parameter values."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np

from hemofmu.errors import InputError
from hemofmu.model.dae import Dae
from hemofmu.model.netlist import Netlist, load_netlist
from hemofmu.model.network import flatten
from hemofmu.model.parameters import check_entry, check_value, load_parameter_files, resolve_values
from hemofmu.model.scenarios import SCENARIOS, Event, Scenario, load_scenario


@dataclass(frozen=True)
class _ParsedNetlist:
    """A parsed netlist keyed by its content (what it resolves to, not where it lies)."""

    content: str
    netlist: Netlist = field(compare=False, hash=False)


@lru_cache(maxsize=32)  # more than the netlists under models/ (13)
def _flattened(parsed: _ParsedNetlist) -> Dae:
    return flatten(parsed.netlist)


def dae_of_netlist(path: Path) -> Dae:
    """Flatten a netlist file. The DAE is frozen and depends only on what the file and its
    bases and templates resolve to, so a netlist is flattened once per content: a copy of
    models/ elsewhere (a test's, a user's) reuses it. A netlist that fails is not cached."""
    netlist = load_netlist(path)
    return _flattened(_ParsedNetlist(repr(dataclasses.replace(netlist, source="")), netlist))


@dataclass(frozen=True)
class Model:
    """A scenario's DAE, its parameter vector (in `dae.p_names` order) and its events."""

    scenario: Scenario
    dae: Dae
    parameters: np.ndarray

    def value(self, name: str) -> float:
        """Current value of a parameter (full name, alias or unique dotted suffix)."""
        return float(self.parameters[self.dae.parameter_index(name, "Model.value")])

    def with_values(self, changes: dict[str, float]) -> Model:
        """A copy with some parameters changed (names as `Dae.parameter_name`), checked like a
        file."""
        values = self.parameters.copy()
        for name, value in changes.items():
            values[checked_index(self.dae, name, value, "Model.with_values")] = value
        problem = self.dae.violated(values)
        if problem:
            raise InputError("Model.with_values", ", ".join(changes), problem)
        return Model(self.scenario, self.dae, values)

    @property
    def events(self) -> tuple[Event, ...]:
        """Timed parameter changes of the scenario."""
        return self.scenario.events

    def parameters_after_events(self) -> np.ndarray:
        """The parameter vector once every timed event has been applied in time order (what a
        run's last beats and its periodic steady state run with; `dae.p_names` order)."""
        values = self.parameters.copy()
        for event in sorted(self.events, key=lambda e: e.time):
            values[self.dae.parameter_index(event.name, event.entry.origin)] = event.entry.value
        return values


def checked_index(dae: Dae, name: str, value: float, source: str) -> int:
    """Index of parameter `name` after checking that `value` is allowed for it."""
    index = dae.parameter_index(name, source)
    check_value(source, name, value, dae.parameter_specs[dae.p_names[index]])
    return index


def load_model(scenario_name: str, root: Path | None = None, folder: str = SCENARIOS) -> Model:
    """Load and check a scenario (or a unit), its netlist and parameters; flatten the model."""
    scenario = load_scenario(scenario_name, root, folder)
    dae = dae_of_netlist(scenario.netlist)
    entries = load_parameter_files(scenario.parameter_files)
    entries.update(scenario.overrides)
    values = resolve_values(entries, dae, " + ".join(str(f) for f in scenario.parameter_files))
    for event in scenario.events:
        name = dae.parameter_name(event.name, event.entry.origin, "unknown parameter in event")
        if not dae.parameter_specs[name].tunable:
            raise InputError(event.entry.origin, event.name, "cannot change during a run "
                             "(set it in the scenario's overrides)")
        check_entry(event.name, event.entry, dae.parameter_specs[name])
    vector = np.array([values[name] for name in dae.p_names])
    problem = dae.violated(vector)
    if problem:
        files = ", ".join(f.name for f in scenario.parameter_files)
        raise InputError(str(scenario.path), problem.split(":")[0],
                         f"{problem} (values from {files} and the scenario's overrides)")
    return Model(scenario, dae, vector)
