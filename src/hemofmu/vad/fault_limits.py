"""The sensor-fault detector's thresholds and the controller's safe setting, as data
(models/sensors/detectors/NAME.toml, for the sensor set models/sensors/NAME.toml):

    [detector]                                   # times in s or ms, counts in "1"
    response_time = { value = 50.0, unit = "ms", source = "..." }
    zero_run, plateau, reference_phases, spike_count, spike_window, balance_beats

    [channels.P_drv]                             # in the channel's unit; each optional
    response = ...   # least swing within response_time of a driver switch (stuck)
    spike = ...      # one sample off both agreeing neighbours by more (spikes)
    settled = ...    # a phase end whose last two plateau windows differ by less is settled
    offset = ...     # both kinds of phase end off their reference by more, same sign (drift)
    recognise = ...  # a phase end farther from its reference is not a plateau
    balance = ...    # air flow only: the net flow over balance_beats beats off its start

    [safe_setting]                               # what the controller falls back to
    BPM = { value = 60.0, unit = "1/min" }; SYS = ...; P_min = ...

`offset` needs `settled` and `recognise` beside it. A missing or unknown key, a wrong unit,
a channel the sensor set does not have, a non-positive threshold: one InputError naming the
file and key.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from hemofmu.errors import InputError
from hemofmu.fmu.pump_controller import DriverSetting
from hemofmu.model.parameters import normalise_unit, parse_entry, read_toml
from hemofmu.model.scenarios import models_root
from hemofmu.vad.sensor_set import SENSORS, SensorSet

DETECTORS = "detectors"  # folder under models/sensors/
TIME_UNITS = {"s": 1.0, "ms": 1e-3}
DETECTOR_KEYS = {"response_time": TIME_UNITS, "zero_run": TIME_UNITS, "plateau": TIME_UNITS,
                 "spike_window": TIME_UNITS, "reference_phases": {"1": 1.0},
                 "spike_count": {"1": 1.0}, "balance_beats": {"1": 1.0}}
CHANNEL_KEYS = ("response", "spike", "settled", "offset", "recognise", "balance")
SAFE_KEYS = {"BPM": "1/min", "SYS": "1", "P_min": "mmHg"}


@dataclass(frozen=True)
class ChannelLimits:
    """One channel's thresholds (its unit); None where the check does not apply."""

    response: float | None = None
    spike: float | None = None
    settled: float | None = None
    offset: float | None = None
    recognise: float | None = None
    balance: float | None = None


@dataclass(frozen=True)
class FaultLimits:
    """The detector's thresholds (times in s) per channel, and the safe setting."""

    source: str
    response_time: float
    zero_run: float
    plateau: float
    spike_window: float
    reference_phases: int
    spike_count: int
    balance_beats: int
    channels: dict[str, ChannelLimits]
    safe: DriverSetting


def _number(source: str, key: str, raw: object, units: dict[str, float]) -> float:
    """A positive {value, unit, source} entry in one of `units` (unit -> factor)."""
    entry = parse_entry(raw, source, key)
    factor = units.get(normalise_unit(entry.unit))
    if factor is None:
        raise InputError(source, key, f"unit {entry.unit!r}, expected {' or '.join(units)}")
    if not entry.value > 0.0:
        raise InputError(source, key, f"must be > 0, got {entry.value}")
    return entry.value * factor


def _table(source: str, data: dict, key: str, allowed: set[str], required: bool) -> dict:
    raw = data.get(key, {})
    if not isinstance(raw, dict) or (required and not raw):
        raise InputError(source, key, "expected a table")
    unknown = sorted(set(raw) - allowed)
    if unknown:
        raise InputError(source, f"{key}.{unknown[0]}", f"unknown key (expected one of "
                                                        f"{sorted(allowed)})")
    return raw


def _channel(source: str, name: str, raw: object, sensors: SensorSet) -> ChannelLimits:
    key = f"channels.{name}"
    if name not in sensors.names:
        raise InputError(source, key, f"not a sensor of {sensors.source} "
                                      f"{list(sensors.names)}")
    raw = _table(source, {key: raw}, key, set(CHANNEL_KEYS), required=True)
    unit = next(c.unit for c in sensors.channels if c.name == name)
    values = {k: _number(source, f"{key}.{k}", raw[k], {unit: 1.0}) for k in raw}
    if "offset" in values and not {"settled", "recognise"} <= set(values):
        raise InputError(source, f"{key}.offset", "needs settled and recognise beside it")
    return ChannelLimits(**values)


def _safe(source: str, raw: dict) -> DriverSetting:
    missing = sorted(set(SAFE_KEYS) - set(raw))
    if missing:
        raise InputError(source, f"safe_setting.{missing[0]}", "missing")
    values = {}
    for name, unit in SAFE_KEYS.items():
        entry = parse_entry(raw[name], source, f"safe_setting.{name}")
        if normalise_unit(entry.unit) != unit:
            raise InputError(source, f"safe_setting.{name}", f"unit {entry.unit!r}, "
                                                             f"expected {unit!r}")
        values[name] = entry.value
    return DriverSetting(values["BPM"], values["SYS"], values["P_min"])


def load_fault_limits(path: Path, sensors: SensorSet) -> FaultLimits:
    """Read and check a detector file against its sensor set (module docstring)."""
    source = str(path)
    data = read_toml(path)
    _table(source, {"": data}, "", {"title", "detector", "channels", "safe_setting"}, True)
    detector = _table(source, data, "detector", set(DETECTOR_KEYS), required=True)
    missing = sorted(set(DETECTOR_KEYS) - set(detector))
    if missing:
        raise InputError(source, f"detector.{missing[0]}", "missing")
    times = {k: _number(source, f"detector.{k}", detector[k], units)
             for k, units in DETECTOR_KEYS.items()}
    channels = _table(source, data, "channels", set(sensors.names), required=True)
    return FaultLimits(
        source, times["response_time"], times["zero_run"], times["plateau"],
        times["spike_window"], round(times["reference_phases"]), round(times["spike_count"]),
        round(times["balance_beats"]),
        {name: _channel(source, name, raw, sensors) for name, raw in channels.items()},
        _safe(source, _table(source, data, "safe_setting", set(SAFE_KEYS), required=True)))


def fault_limits(name: str, sensors: SensorSet, root: Path | None = None) -> FaultLimits:
    """The detector file models/sensors/detectors/NAME.toml for `sensors`."""
    path = (root or models_root()) / SENSORS / DETECTORS / f"{name}.toml"
    if not path.exists():
        available = sorted(p.stem for p in path.parent.glob("*.toml"))
        raise InputError(str(path), "-", f"no detector file {name!r} (available: {available})")
    return load_fault_limits(path, sensors)
