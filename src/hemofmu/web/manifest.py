"""What the page knows about the models, rendered as JSON from the one source of each fact.

- a module's variable table: codegen.build.fmu_table, the table modelDescription.xml and
  hm_model.h are rendered from (names, value references, units, bounds, descriptions);
- a scenario: every parameter's value by FMI name (what a runner sets before
  initialization, fmu.run_fmu.parameter_values), its timed events (the scenario file's,
  by FMI name), its duration, the heart's phase state and its derivative (where beats
  end), its netlist's plot panels, the page's controls;
- the per-beat indices: the index catalogue's records (solve/catalogue.py) with their
  statistic as data: the smooth ones as (factor, power) of factor * integral / T^power, the
  others by name (the page computes maximum, minimum and ejection fraction), plus the pump
  monitor's latched per-pump-beat outputs.
"""

from __future__ import annotations

import math

from hemofmu.codegen.build import FmuSpec, fmu_guid, fmu_table
from hemofmu.codegen.variables import fmi_name
from hemofmu.fmu.run_fmu import parameter_values
from hemofmu.model import Model
from hemofmu.model.dae import Dae
from hemofmu.solve.catalogue import INDICES, RUN, UNITS, IndexRecord

# the page's controls: the heart's, then every pump driver's settings (issue 25)
HEART_CONTROLS = ("HR", "Emax_lv", "Emax_rv", "blood_volume")
DRIVER_SETTINGS = ("P_max", "P_min", "SYS", "BPM")
# the statistics without an integral form that the page's indices.js computes, by name
NAMED_STATISTICS = ("maximum", "minimum", "ejection fraction")
PV_LOOP = ("V_lv", "P_lv")  # the pressure-volume loop's x and y symbols
MONITOR = ".monitor."  # the pump templates' PumpBeatMonitor block: its outputs are latched


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def module_table(spec: FmuSpec) -> dict:
    """The variable table of a module (by value reference), with its identifier and GUID."""
    variables = [{"name": v.name, "vr": v.vr, "kind": v.kind, "variability": v.variability,
                  "unit": v.unit, "description": v.description, "start": v.start,
                  "positive": v.positive, "min": _finite(v.minimum),
                  "max": _finite(v.maximum)} for v in fmu_table(spec)]
    return {"identifier": spec.identifier, "guid": fmu_guid(spec), "variables": variables}


def control_names(dae: Dae) -> list[str]:
    """FMI names of the page's controls present in `dae`: HEART_CONTROLS, then every
    parameter `*.driver.S` for S in DRIVER_SETTINGS."""
    heart = [fmi_name(dae, dae.parameter_name(name, "web controls")) for name in HEART_CONTROLS]
    drivers = [fmi_name(dae, name) for name in dae.p_names
               if name.split(".")[-2:-1] == ["driver"] and name.split(".")[-1] in DRIVER_SETTINGS]
    return heart + drivers


def scenario_record(model: Model, identifier: str) -> dict:
    """A scenario as the page runs it (module docstring)."""
    dae, scenario = model.dae, model.scenario
    events = [{"time": e.time, "name": fmi_name(dae, dae.parameter_name(e.name, e.entry.origin,
                                                                        "event")),
               "value": e.entry.value} for e in sorted(model.events, key=lambda e: e.time)]
    return {"name": scenario.name, "description": scenario.description, "module": identifier,
            "duration": scenario.duration, "values": parameter_values(model), "events": events,
            "heart_clock": {"phase": dae.heart_phase, "rate": f"der({dae.heart_phase})"},
            "controls": control_names(dae), "panels": dae.plots, "pv_loop": list(PV_LOOP),
            "beat_outputs": [y for y in dae.y_names if MONITOR in y]}


def page_computes(record: IndexRecord, dae: Dae) -> bool:
    """The page can compute `record` per heart beat from `dae`'s outputs."""
    statistic = record.statistic
    return (statistic is not None and record.group in (RUN, *dae.index_groups)
            and (statistic.integral is not None or statistic.name in NAMED_STATISTICS)
            and all(name in dae.y_names for name in record.signals))


def index_record(record: IndexRecord) -> dict:
    """A catalogue record as the page reads it: key, heading, unit, format, signals,
    statistic (integral (factor, power), or a name)."""
    statistic = record.statistic
    return {"key": record.key, "label": record.label, "unit": record.unit,
            "format": record.fmt or UNITS.get(record.unit, (0, ".3g"))[1],
            "signals": list(record.signals),
            "integral": list(statistic.integral) if statistic.integral else None,
            "statistic": statistic.name}


def index_records(daes: list[Dae]) -> list[dict]:
    """The catalogue records the page computes for at least one of `daes`, in catalogue
    order (a scenario shows those whose signals it has)."""
    return [index_record(r) for r in INDICES if any(page_computes(r, dae) for dae in daes)]
