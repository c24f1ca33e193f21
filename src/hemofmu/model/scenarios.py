"""Scenarios: a netlist, a base parameter set, overrides and timed parameter events."""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

from hemofmu.errors import InputError
from hemofmu.model.parameters import Entry, flatten_entries, parse_entry, read_toml, toml_number

SCENARIO_KEYS = {"description", "extends", "netlist", "parameters", "duration", "overrides",
                 "events"}


@dataclass(frozen=True)
class Event:
    """At `time` (s), set parameter `name` to `entry.value`."""

    time: float
    name: str
    entry: Entry


@dataclass(frozen=True)
class Scenario:
    """Everything a run needs from the models folder, already parsed and merged."""

    name: str
    description: str
    netlist: Path
    parameter_files: tuple[Path, ...]
    duration: float
    overrides: dict[str, Entry] = field(default_factory=dict)
    events: tuple[Event, ...] = ()
    path: Path | None = None


def models_root() -> Path:
    """The models folder: $HEMOFMU_MODELS if set, else `models/` of this checkout."""
    configured = os.environ.get("HEMOFMU_MODELS")
    return Path(configured) if configured else Path(__file__).resolve().parents[3] / "models"


SCENARIOS, UNITS = "scenarios", "units"


def scenario_names(root: Path | None = None, folder: str = SCENARIOS) -> list[str]:
    """Names of the scenario files in `models/scenarios/` (or of the units in `models/units/`).

    A unit is a scenario-like file for an open-loop part (inputs instead of a closed loop),
    built as its own FMU.
    """
    return sorted(path.stem for path in ((root or models_root()) / folder).glob("*.toml"))


def parse_events(raw: object, origin: str) -> tuple[Event, ...]:
    """Check the `[[events]]` array of tables."""
    if not isinstance(raw, list):
        raise InputError(origin, "events", "expected an array of tables [[events]]")
    events = []
    for k, item in enumerate(raw):
        key = f"events[{k}]"
        if not isinstance(item, dict) or not {"time", "parameter", "value", "unit"} <= set(item):
            raise InputError(origin, key, "needs time, parameter, value and unit")
        unknown = set(item) - {"time", "parameter", "value", "unit", "source"}
        if unknown:
            raise InputError(origin, f"{key}.{sorted(unknown)[0]}", "unknown key in an event")
        time = toml_number(origin, f"{key}.time", item["time"], "time")
        if time < 0.0:
            raise InputError(origin, f"{key}.time", f"must be >= 0, got {time!r}")
        entry = parse_entry({f: item[f] for f in ("value", "unit", "source") if f in item},
                            origin, f"{key}.{item['parameter']}")
        events.append(Event(time, str(item["parameter"]), entry))
    return tuple(sorted(events, key=lambda e: e.time))


def load_scenario(name: str, root: Path | None = None, folder: str = SCENARIOS,
                  _seen: tuple[str, ...] = ()) -> Scenario:
    """Read `models/FOLDER/NAME.toml`, following `extends` to its parent."""
    root = root or models_root()
    path = root / folder / f"{name}.toml"
    if not path.is_file():
        known = ", ".join(scenario_names(root, folder))
        raise InputError(str(path), name, f"unknown {folder[:-1]} (known: {known})")
    if name in _seen:
        raise InputError(str(path), "extends", f"circular extends through {name!r}")
    data = read_toml(path)
    unknown = set(data) - SCENARIO_KEYS
    if unknown:
        raise InputError(str(path), sorted(unknown)[0], "unknown key in scenario")
    parent = (load_scenario(data["extends"], root, folder, (*_seen, name))
              if "extends" in data else None)
    overrides = dict(parent.overrides) if parent else {}
    raw_overrides = data.get("overrides", {})
    if not isinstance(raw_overrides, dict):
        raise InputError(str(path), "overrides", "expected a table of {value, unit} entries")
    overrides.update(flatten_entries(raw_overrides, str(path)))
    events = (parent.events if parent else ()) + parse_events(data.get("events", []), str(path))
    duration = toml_number(str(path), "duration",
                           data.get("duration", parent.duration if parent else 60.0), "duration")
    if duration <= 0:
        raise InputError(str(path), "duration", f"must be positive, got {duration!r}")
    netlist = data.get("netlist", parent.netlist.stem if parent else "circulation")
    parameters = data.get("parameters",
                          [f.stem for f in parent.parameter_files] if parent else None)
    if parameters is None:
        raise InputError(str(path), "parameters", "missing base parameter set")
    parameters = [parameters] if isinstance(parameters, str) else parameters
    if (not isinstance(parameters, list) or not parameters
            or not all(isinstance(name, str) for name in parameters)):
        raise InputError(str(path), "parameters", "expected a parameter-set name or a list")
    return Scenario(
        name=name,
        description=str(data.get("description", parent.description if parent else "")),
        netlist=root / f"{netlist}.toml",
        parameter_files=tuple(root / "parameters" / f"{name}.toml" for name in parameters),
        duration=float(duration),
        overrides=overrides,
        events=tuple(sorted(events, key=lambda e: e.time)),
        path=path,
    )
