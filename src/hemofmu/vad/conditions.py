"""Supply and load conditions of the rig series: the design file that says which series
`hemofmu rig-data` simulates, and the metadata table beside the stored series that the
identification selects its training, verification and held-out series by.

Design file (models/rigs/designs/polvad_conditions.toml): `seed` (the noise seed), a
`[defaults]` table of driver settings and record length, `[loads.NAME]` tables (each gives
every LOAD key) and one `[series.NAME]` table per series with its `role` (ROLES), its
`load` and the settings in which it differs from the defaults. Every value is a
`{value, unit}` table in the unit of SETTINGS. The metadata table (CONDITIONS_FILE beside
the series) has the same `[series.NAME]` tables with every setting resolved, its `file`
and no defaults: what a series was recorded at, in one place.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hemofmu.errors import InputError
from hemofmu.model.parameters import normalise_unit, parse_entry, read_toml
from hemofmu.model.scenarios import models_root

DESIGN = models_root() / "rigs" / "designs" / "polvad_conditions.toml"
CONDITIONS_FILE = "conditions.toml"
ROLES = ("train", "verify", "held-out")
DRIVER = {"P_max": "mmHg", "P_min": "mmHg", "SYS": "1", "BPM": "1/min"}
LOAD = {"R_afterload": "mmHg*s/ml", "C_afterload": "ml/mmHg", "P_preload": "mmHg"}
SETTINGS = {**DRIVER, **LOAD, "duration": "s"}
POSITIVE = ("SYS", "BPM", "R_afterload", "C_afterload", "duration")


@dataclass(frozen=True)
class Condition:
    """What one series is recorded at: role, load name and every SETTINGS value (in the
    units of SETTINGS); `origin` names the file and table it came from."""

    name: str
    role: str
    load: str
    values: dict[str, float]
    origin: str

    @property
    def set_difference(self) -> float:
        """The driver's set pressure difference P_max - P_min (mmHg)."""
        return self.values["P_max"] - self.values["P_min"]


def settings(table: dict, origin: str, key: str, allowed: dict[str, str]) -> dict[str, float]:
    """The `{value, unit}` entries of a table, each key in `allowed` and in its unit."""
    found = {}
    for name, raw in table.items():
        where = f"{key}.{name}"
        if name not in allowed:
            raise InputError(origin, where, f"unknown setting; expected {', '.join(allowed)}")
        entry = parse_entry(raw, origin, where)
        if normalise_unit(entry.unit) != normalise_unit(allowed[name]):
            raise InputError(origin, where, f"unit {entry.unit!r}, expected {allowed[name]!r}")
        if name in POSITIVE and entry.value <= 0.0:
            raise InputError(origin, where, f"must be > 0, got {entry.value:g}")
        found[name] = entry.value
    return found


def table_of(data: dict, origin: str, key: str) -> dict:
    """A sub-table that must be there."""
    value = data.get(key)
    if not isinstance(value, dict) or not value:
        raise InputError(origin, key, "missing table")
    return value


def series_condition(name: str, raw: object, origin: str, base: dict[str, float],
                     loads: dict[str, dict[str, float]] | None) -> Condition:
    """One `[series.NAME]` table over `base`, with its load's values from `loads` (None: the
    table gives them itself, as the metadata table does); every SETTINGS key must be set."""
    key = f"series.{name}"
    if not isinstance(raw, dict):
        raise InputError(origin, key, "expected a table")
    role, load = raw.get("role"), raw.get("load")
    if role not in ROLES:
        raise InputError(origin, f"{key}.role", f"got {role!r}; expected one of "
                         f"{', '.join(ROLES)}")
    if loads is not None and load not in loads:
        raise InputError(origin, f"{key}.load", f"got {load!r}; the design's loads are "
                         f"{', '.join(loads)}")
    if not isinstance(load, str):
        raise InputError(origin, f"{key}.load", f"expected a load name, got {load!r}")
    own = {k: v for k, v in raw.items() if k not in ("role", "load", "file")}
    values = {**base, **(loads[load] if loads is not None else {}),
              **settings(own, origin, key, SETTINGS)}
    missing = [k for k in SETTINGS if k not in values]
    if missing:
        raise InputError(origin, key, f"missing setting(s) {', '.join(missing)}")
    if values["P_min"] >= values["P_max"]:
        raise InputError(origin, key, f"P_min {values['P_min']:g} mmHg must be below P_max "
                         f"{values['P_max']:g} mmHg")
    return Condition(name, role, load, {k: values[k] for k in SETTINGS}, f"{origin} [{key}]")


def read_design(path: Path = DESIGN) -> tuple[int, list[Condition]]:
    """(noise seed, the series' conditions in file order) of a design file."""
    origin = str(path)
    data = read_toml(path)
    seed = data.get("seed")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(origin, "seed", f"expected a non-negative integer, got {seed!r}")
    unknown = set(data) - {"description", "seed", "defaults", "loads", "series"}
    if unknown:
        raise InputError(origin, ", ".join(sorted(unknown)), "unknown key(s); expected "
                         "description, seed, defaults, loads, series")
    base = settings(table_of(data, origin, "defaults"), origin, "defaults",
                    {**DRIVER, "duration": "s"})
    loads = {}
    for name, raw in table_of(data, origin, "loads").items():
        if not isinstance(raw, dict):
            raise InputError(origin, f"loads.{name}", "expected a table")
        loads[name] = settings(raw, origin, f"loads.{name}", LOAD)
        missing = [k for k in LOAD if k not in loads[name]]
        if missing:
            raise InputError(origin, f"loads.{name}", f"missing {', '.join(missing)}")
    return seed, [series_condition(name, raw, origin, base, loads)
                  for name, raw in table_of(data, origin, "series").items()]


def read_conditions(folder: Path) -> dict[str, Condition]:
    """The metadata table of a folder of series by series name; {} if it has none (a user's
    measured folder)."""
    path = folder / CONDITIONS_FILE
    if not path.exists():
        return {}
    origin = str(path)
    return {name: series_condition(name, raw, origin, {}, None)
            for name, raw in table_of(read_toml(path), origin, "series").items()}


def conditions_text(conditions: list[Condition], files: list[str], header: list[str]) -> str:
    """The metadata table (TOML) of the series written to `files`, with comment `header`."""
    lines = [f"# {text}" for text in header]
    for condition, file in zip(conditions, files, strict=True):
        lines += ["", f"[series.{condition.name}]", f'file = "{file}"',
                  f'role = "{condition.role}"', f'load = "{condition.load}"']
        lines += [f'{k} = {{ value = {v!r}, unit = "{SETTINGS[k]}" }}'
                  for k, v in condition.values.items()]
    return "\n".join(lines) + "\n"
