"""Component library: every block family in its own module; `REGISTRY` maps netlist type names."""

from hemofmu.components.base import Component
from hemofmu.components.coronary import CoronaryCirculation
from hemofmu.components.fuzzy_arx import FuzzyArxFlow
from hemofmu.components.heart import Pacemaker, Ventricle
from hemofmu.components.pump_monitor import PumpBeatMonitor
from hemofmu.components.vad import (
    CannulaValve,
    ElastanceChamber,
    PneumaticChamber,
    PneumaticDriver,
    SynchronizedDriver,
)
from hemofmu.components.valves import Valve
from hemofmu.components.vessels import (
    Atrium,
    Compliance,
    FlowSource,
    Inertance,
    PressureSource,
    Resistor,
)

REGISTRY: dict[str, type[Component]] = {
    cls.__name__: cls
    for cls in (Compliance, Atrium, Resistor, Inertance, Valve, Ventricle, Pacemaker,
                PressureSource, FlowSource, CoronaryCirculation, PneumaticDriver,
                SynchronizedDriver, PneumaticChamber, ElastanceChamber, CannulaValve,
                PumpBeatMonitor, FuzzyArxFlow)
}
