"""Parameter files: every value with its unit and source, checked before anything is built."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from hemofmu.components.base import ParameterSpec
from hemofmu.errors import InputError

if TYPE_CHECKING:
    from hemofmu.model.dae import Dae


@dataclass(frozen=True)
class Entry:
    """One parameter value: number, unit string, where it came from."""

    value: float
    unit: str
    source: str
    origin: str


def normalise_unit(unit: str) -> str:
    """Unit string without white space, for comparison."""
    return "".join(unit.split())


def read_toml(path: Path) -> dict:
    """Parse a TOML file; a missing or malformed file is an InputError naming it."""
    try:
        with path.open("rb") as handle:
            return tomllib.load(handle)
    except FileNotFoundError:
        raise InputError(str(path), "-", "file not found") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(str(path), "-", f"malformed TOML: {exc}") from None


def toml_number(origin: str, key: str, raw: object, what: str = "value") -> float:
    """A TOML value that must be a finite number (a bool is not one); else an InputError
    naming the file and key."""
    if isinstance(raw, bool) or not isinstance(raw, int | float) or not math.isfinite(raw):
        raise InputError(origin, key, f"{what} must be a finite number, got {raw!r}")
    return float(raw)


def parse_entry(raw: object, origin: str, key: str) -> Entry:
    """Check one `{value, unit, source}` table and return it as an Entry."""
    if not isinstance(raw, dict) or "value" not in raw:
        raise InputError(origin, key, "expected a table {value = ..., unit = ..., source = ...}")
    unknown = set(raw) - {"value", "unit", "source"}
    if unknown:
        raise InputError(origin, key, f"unknown field(s) {sorted(unknown)}")
    value = toml_number(origin, key, raw["value"])
    unit = raw.get("unit")
    if not isinstance(unit, str) or not unit.strip():
        raise InputError(origin, key, "missing unit")
    return Entry(value, unit, str(raw.get("source", "")), origin)


def flatten_entries(table: dict, origin: str, prefix: str = "") -> dict[str, Entry]:
    """Collect `{value, unit}` tables from nested or dotted TOML tables into name -> Entry."""
    entries: dict[str, Entry] = {}
    for key, raw in table.items():
        name = f"{prefix}{key}"
        if isinstance(raw, dict) and "value" not in raw:
            entries.update(flatten_entries(raw, origin, f"{name}."))
        else:
            entries[name] = parse_entry(raw, origin, name)
    return entries


def load_parameter_file(path: Path) -> dict[str, Entry]:
    """Read a parameter file: its `[values]` table holds the entries."""
    data = read_toml(path)
    if "values" not in data or not isinstance(data["values"], dict):
        raise InputError(str(path), "values", "missing [values] table")
    return flatten_entries(data["values"], str(path))


def split_prefix(path: Path) -> tuple[Path, str]:
    """`models/parameters/POLVAD@LVAD.toml` -> (`.../POLVAD.toml`, "LVAD."): a parameter set
    written for one block template, applied to the block instance named after the @."""
    stem, _, prefix = path.stem.partition("@")
    return path.with_name(f"{stem}.toml"), f"{prefix}." if prefix else ""


def load_parameter_files(paths: tuple[Path, ...]) -> dict[str, Entry]:
    """Merge several parameter files; a name given in two of them is an error.

    A name `SET@BLOCK` reads SET.toml with every key prefixed by `BLOCK.`.
    """
    entries: dict[str, Entry] = {}
    for given in paths:
        path, prefix = split_prefix(given)
        for key, entry in load_parameter_file(path).items():
            name = prefix + key
            if name in entries:
                raise InputError(str(path), name, f"also set in {entries[name].origin}")
            entries[name] = entry
    return entries


def check_value(source: str, name: str, value: float, spec: ParameterSpec) -> None:
    """Sign and range checks of one value against the parameter's declaration."""
    if not math.isfinite(value):
        raise InputError(source, name, f"value must be finite, got {value}")
    if spec.positive and value <= 0.0:
        raise InputError(source, name, f"{spec.description} must be > 0, got {value}")
    if value > spec.maximum:
        raise InputError(source, name, f"{spec.description} must be <= {spec.maximum}, got {value}")
    if value < spec.minimum:
        raise InputError(source, name, f"{spec.description} must be >= {spec.minimum}, got {value}")


def check_entry(name: str, entry: Entry, spec: ParameterSpec) -> None:
    """Unit, sign and range checks of one entry against what the model declares."""
    if normalise_unit(entry.unit) != normalise_unit(spec.unit):
        raise InputError(entry.origin, name, f"unit {entry.unit!r}, expected {spec.unit!r}")
    check_value(entry.origin, name, entry.value, spec)


def resolve_values(entries: dict[str, Entry], dae: Dae, origin: str) -> dict[str, float]:
    """Check a full parameter set against the model: no unknown, none missing, units right.

    `origin` (the base parameter file) is named when a parameter is missing.
    """
    specs = dae.parameter_specs
    values: dict[str, float] = {}
    for key, entry in entries.items():
        name = dae.parameter_name(key, entry.origin)
        check_entry(key, entry, specs[name])
        values[name] = entry.value
    missing = [name for name in specs if name not in values]
    if missing:
        raise InputError(origin, missing[0], f"missing value ({len(missing)} missing)")
    return values
