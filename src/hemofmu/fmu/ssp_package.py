"""Writing a coupled system as an SSP 1.0 package (.ssp), with pyssp-standard.

The package holds, at its root, SystemStructure.ssd: one Component per FMU (source
resources/<name>.fmu, its inputs and outputs as connectors with units, a ParameterBinding
to resources/<name>.ssv), the connections (a LinearTransformation where a sign changes),
the SI definitions of the units used and the DefaultExperiment (start and stop time, and
libcosim's fixed-step annotation with the suggested communication step). Each component's
FMU is the cached kernel of its model's netlist (fmu/kernel_fmu.py); as every runner of a
kernel does, the package sets all of the model's parameters and solver settings, from the
.ssv file, so the values a kernel was first built with never decide a result.
"""

from __future__ import annotations

import functools
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path

from lxml import etree
from pyssp_standard import SSD, SSP, SSV, Connection
from pyssp_standard.common_content_ssc import Annotation, TypeReal
from pyssp_standard.ssd import Component, Connector, DefaultExperiment, ParameterBinding, System
from pyssp_standard.transformation_types import TRANSFORMATION_CHOICE_XPATH, Transformation
from pyssp_standard.unit import BaseUnit, Unit
from pyssp_standard.unit_conversion import generate_base_unit

from hemofmu.codegen.build import fmu_table
from hemofmu.codegen.variables import FmiVariable
from hemofmu.errors import InputError
from hemofmu.fmu.kernel_fmu import kernel_fmu, scenario_spec
from hemofmu.fmu.ssp_systems import SspComponent, SspConnection, SspSystem
from hemofmu.model import load_model

FMU_TYPE = "application/x-fmu-sharedlibrary"
OSP_NAMESPACE = "http://opensimulationplatform.com/SSP/OSPAnnotations"
SETTABLE_KINDS = ("parameter", "solver")  # bound from the .ssv
CONNECTED_KINDS = ("input", "output")  # declared as connectors


class SystemStructure(SSD):
    """SystemStructure.ssd in the schema's element order (pyssp-standard 0.9 writes Units
    after DefaultExperiment, which SSP 1.0's SystemStructureDescription.xsd puts before),
    with the OSP annotation namespace declared on the root: libcosim's parser reads an
    xmlns attribute on the annotation's element as one more child and rejects it."""

    def __write__(self) -> None:
        super().__write__()
        etree.cleanup_namespaces(self.root, top_nsmap={"osp": OSP_NAMESPACE})
        units = self.root.find("ssd:Units", self.namespaces)
        experiment = self.root.find("ssd:DefaultExperiment", self.namespaces)
        if units is not None and experiment is not None:
            experiment.addprevious(units)


class TransformedConnection(Connection):
    """A connection whose end value is `factor` times its start value: pyssp-standard reads
    and keeps ssc:LinearTransformation but does not write it, so this adds it."""

    def __init__(self, factor: float, **ends: str) -> None:
        super().__init__(**ends)
        self.transformation = Transformation("LinearTransformation",
                                             {"factor": factor, "offset": 0.0})

    def as_element(self) -> etree._Element:
        """The ssd:Connection element with its transformation."""
        element = super().as_element()
        element.append(self.transformation.element())
        return element


@functools.cache
def component_fmu(component: SspComponent) -> tuple[Path, tuple[FmiVariable, ...]]:
    """The FMU file of a component and its model's variable table (start values are the
    model's parameters); loaded once per process."""
    if component.fmi_version != 2:
        raise InputError("build-ssp", component.name,
                         f"FMI {component.fmi_version} components are not built yet")
    model = load_model(component.model, folder=component.folder)
    return kernel_fmu(model), tuple(fmu_table(scenario_spec(model)))


def si_unit(name: str) -> Unit:
    """An SSP unit definition: the SI base-unit exponents and factor of a model unit (pint
    parses it, through pyssp-standard)."""
    try:
        base = {} if name == "1" else generate_base_unit(name)
    except Exception as error:  # pint raises its own parse and lookup errors
        raise InputError("build-ssp", name, f"unit has no SI definition: {error}") from error
    return Unit(name, base_unit=BaseUnit(base))


def parameter_set(path: Path, set_name: str, table: Sequence[FmiVariable]) -> None:
    """Write the .ssv of one component: every parameter and solver setting with its unit.

    Every component's set carries the system's name: Ecos applies bindings only when its
    init names the set, and one name applies them all."""
    with SSV(path, mode="w") as ssv:
        ssv.ssv_elem.name = set_name  # SSV.name's setter does not reach the element in 0.9
        for variable in table:
            if variable.kind in SETTABLE_KINDS:
                ssv.add_parameter(variable.name, value=repr(variable.start),
                                  unit=variable.unit or None)
        for unit in sorted({v.unit for v in table if v.kind in SETTABLE_KINDS and v.unit}):
            ssv.units.add_unit(si_unit(unit))


def element(component: SspComponent, table: Sequence[FmiVariable]) -> Component:
    """The ssd:Component of one FMU: connectors for its inputs and outputs, its .ssv bound."""
    element = Component()
    element.name = component.name
    element.component_type = FMU_TYPE
    element.source = f"resources/{component.name}.fmu"
    element.connectors = [Connector(name=v.name, kind=v.causality, type_=TypeReal(v.unit or None))
                          for v in table if v.kind in CONNECTED_KINDS]
    element.parameter_bindings = [ParameterBinding(source=f"resources/{component.name}.ssv")]
    return element


def connection(link: SspConnection) -> Connection:
    """The ssd:Connection of one link."""
    ends = {"start_element": link.start[0], "start_connector": link.start[1],
            "end_element": link.end[0], "end_connector": link.end[1]}
    return Connection(**ends) if link.factor == 1.0 else TransformedConnection(link.factor,
                                                                               **ends)


def check_links(system: SspSystem, tables: dict[str, Sequence[FmiVariable]]) -> None:
    """Every connection joins an output to an input of the same unit (InputError if not)."""
    for link in system.connections:
        kinds = {}
        for (component, name), kind in ((link.start, "output"), (link.end, "input")):
            found = [v for v in tables[component] if v.name == name and v.kind == kind]
            if not found:
                raise InputError(f"system {system.name}", f"{component}.{name}",
                                 f"not an {kind} of {system.component(component).model}")
            kinds[kind] = found[0].unit
        if kinds["output"] != kinds["input"]:
            raise InputError(f"system {system.name}", f"{link.end[0]}.{link.end[1]}",
                             f"unit {kinds['input']} does not match {kinds['output']}")


def experiment(system: SspSystem) -> DefaultExperiment:
    """Start and stop time, and libcosim's fixed-step algorithm at the suggested step."""
    default = DefaultExperiment()
    default.start_time, default.stop_time = 0.0, system.stop_time
    annotation = Annotation("com.opensimulationplatform")
    annotation.add_element(etree.Element(etree.QName(OSP_NAMESPACE, "Algorithm"),
                                         nsmap={"osp": OSP_NAMESPACE}))
    annotation.root[0].append(etree.Element(etree.QName(OSP_NAMESPACE, "FixedStepAlgorithm"),
                                            baseStepSize=repr(system.step)))
    default.annotations.add_annotation(annotation)
    return default


def build_ssp(system: SspSystem, out: Path) -> Path:
    """Write the SSP package of `system` to `out` (copied there once it is complete)."""
    fmus = {c.name: component_fmu(c) for c in system.components}
    tables = {name: table for name, (_fmu, table) in fmus.items()}
    check_links(system, tables)
    with tempfile.TemporaryDirectory(prefix="hemofmu-ssp-") as scratch:
        staging = Path(scratch)
        for name, (fmu, table) in fmus.items():
            shutil.copyfile(fmu, staging / f"{name}.fmu")
            parameter_set(staging / f"{name}.ssv", system.name, table)
        partial = staging / "package.ssp"
        with SSP(partial, mode="w") as package:
            for name in fmus:
                package.add_resource(staging / f"{name}.fmu")
                package.add_resource(staging / f"{name}.ssv")
            package.mark_changed()
            with SystemStructure(package.get_file_temp_path("SystemStructure.ssd"),
                                 mode="w") as ssd:
                describe(ssd, system, tables)
        out.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(partial, out)
    return out


def describe(ssd: SSD, system: SspSystem, tables: dict[str, Sequence[FmiVariable]]) -> None:
    """Fill an empty SystemStructure.ssd with the system."""
    ssd.name, ssd.version = system.name, "1.0"
    ssd.base_element.description = system.description
    ssd.system = System(name=system.name)
    ssd.system.elements = [element(c, tables[c.name]) for c in system.components]
    ssd.system.connections = [connection(link) for link in system.connections]
    ssd.default_experiment = experiment(system)
    for unit in sorted({v.unit for table in tables.values() for v in table
                        if v.kind in CONNECTED_KINDS and v.unit}):
        ssd.units.add_unit(si_unit(unit))


def read_connections(ssp: Path) -> tuple[SspConnection, ...]:
    """The connections of a package's SystemStructure.ssd, with their LinearTransformation
    factors (1 where there is none)."""
    links = []
    with SSP(ssp, mode="r") as package, package.system_structure as ssd:
        for found in ssd.root.iterfind("ssd:System/ssd:Connections/ssd:Connection",
                                       ssd.namespaces):
            ends = Connection(found)
            transformations = found.xpath(TRANSFORMATION_CHOICE_XPATH, namespaces={
                prefix: uri for prefix, uri in ssd.namespaces.items() if prefix and uri})
            factor = (float(Transformation(transformation=transformations[0])
                            .transformation["factor"]) if transformations else 1.0)
            links.append(SspConnection((ends.start_element, ends.start_connector),
                                       (ends.end_element, ends.end_connector), factor))
    return tuple(links)
