"""The coupled systems that `hemofmu build-ssp` packages: which unit FMUs, how they connect.

A system names its components (each the kernel FMU of one unit of models/units/, with that
unit's parameter values bound from a .ssv file) and its connections, output to input, with
the factor of an SSP LinearTransformation where the coupling changes a sign. The FMI version
of each component is recorded here, so that an FMI 3.0 variant of a system is one more entry
whose components say `fmi_version=3` (the package writer then picks that FMU and its
platform folder); today every component is FMI 2.0.

    lvad_two_fmu:  circulation (lhf_vad_ports) ──P_la, P_as──▶ pump (polvad)
                   circulation ◀──Q_vad_inlet = -Q_in, Q_vad_outlet = Q_out── pump
    coronary_normal: circulation (normal closed loop) ──P_as, P_lv, P_ra──▶ coronary unit
"""

from __future__ import annotations

from dataclasses import dataclass

from hemofmu.errors import InputError
from hemofmu.model.scenarios import SCENARIOS, UNITS


@dataclass(frozen=True)
class SspComponent:
    """One FMU of a system: its instance name and the model (scenario or unit) it is built
    from."""

    name: str
    model: str
    folder: str = UNITS  # models/units or models/scenarios
    fmi_version: int = 2  # the FMU kind put in the package; 3 once FMI 3.0 export exists


@dataclass(frozen=True)
class SspConnection:
    """One output-to-input connection; `factor` != 1 is written as a LinearTransformation
    (end value = factor * start value)."""

    start: tuple[str, str]  # (component, output)
    end: tuple[str, str]  # (component, input)
    factor: float = 1.0


@dataclass(frozen=True)
class SspSystem:
    """A coupled system: components, connections and its default experiment."""

    name: str
    description: str
    components: tuple[SspComponent, ...]
    connections: tuple[SspConnection, ...]
    stop_time: float = 10.0  # s, the DefaultExperiment's stop time
    step: float = 1e-3  # s, the communication step the package suggests (annotation)

    def component(self, name: str) -> SspComponent:
        """The component called `name`."""
        return next(c for c in self.components if c.name == name)


LVAD_TWO_FMU = SspSystem(
    name="lvad_two_fmu",
    description="left heart failure circulation and POLVAD as two FMUs (cosim/couple_lvad.py)",
    components=(SspComponent("circulation", "lhf_vad_ports"), SspComponent("pump", "polvad")),
    connections=(
        SspConnection(("circulation", "P_la"), ("pump", "P_in")),
        SspConnection(("circulation", "P_as"), ("pump", "P_out")),
        # the pump's Q_in is the flow it draws from the atrium; the port takes the flow
        # delivered into the circulation (fmu/coupling.py sets -Q_in)
        SspConnection(("pump", "Q_in"), ("circulation", "Q_vad_inlet"), factor=-1.0),
        SspConnection(("pump", "Q_out"), ("circulation", "Q_vad_outlet")),
    ),
)

CORONARY_NORMAL = SspSystem(
    name="coronary_normal",
    description="the open-loop coronary unit driven by the normal closed-loop circulation",
    components=(SspComponent("circulation", "normal", folder=SCENARIOS),
                SspComponent("coronary", "coronary")),
    connections=(
        SspConnection(("circulation", "P_as"), ("coronary", "P_il")),
        SspConnection(("circulation", "P_lv"), ("coronary", "P_lv")),
        SspConnection(("circulation", "P_ra"), ("coronary", "P_ra")),
    ),
)

SYSTEMS = {system.name: system for system in (LVAD_TWO_FMU, CORONARY_NORMAL)}


def ssp_system(name: str) -> SspSystem:
    """The system called `name` (an InputError naming the choices otherwise)."""
    if name not in SYSTEMS:
        raise InputError("build-ssp", name, f"no such system; choose {', '.join(SYSTEMS)}")
    return SYSTEMS[name]
