"""The FMI 3.0 modelDescription.xml, rendered from the same variable table as FMI 2.0's.

FMI 3.0 adds two kinds of variable to the table's (codegen/variables.py), numbered after its
last value reference HM_VR_END (the C runtime's hm_fmi3_internal.h follows the same rule):
the independent variable `time` (HM_VR_END) and one event indicator per mode
(`event_indicator.MODE`, HM_VR_END + 1 + k, the hysteresis-shifted guard that
fmi3GetEventIndicators returns). Every variable is a Float64: the model has no integer,
boolean or string variables, and no clocks (module docstring of runtime/hm_fmi3.c).
"""

from __future__ import annotations

from xml.sax.saxutils import quoteattr

from hemofmu import __version__
from hemofmu.codegen.render import bound_attributes
from hemofmu.codegen.variables import DEFAULT_STEP, FmiVariable


def _attributes(var: FmiVariable) -> list[str]:
    attrs = [f'start="{var.start!r}"'] if var.start is not None else []
    if var.unit:
        attrs.append(f"unit={quoteattr(var.unit)}")
    if var.derivative_of is not None:  # FMI 3.0 names the state by value reference
        attrs.append(f'derivative="{var.derivative_of - 1}"')
    return attrs + bound_attributes(var)


def _float64(name: str, vr: int, causality: str, variability: str, description: str,
             attrs: list[str], initial: str | None = None) -> str:
    initial_attr = f' initial="{initial}"' if initial else ""
    return (f"    <Float64 name={quoteattr(name)} valueReference=\"{vr}\" "
            f"causality=\"{causality}\" variability=\"{variability}\"{initial_attr} "
            f"description={quoteattr(description)} {' '.join(attrs)}/>").replace(" />", "/>")


def _capabilities(identifier: str, fmi_types: tuple[str, ...]) -> list[str]:
    common = ('canGetAndSetFMUState="true" canSerializeFMUState="true" '
              'providesDirectionalDerivatives="true" providesAdjointDerivatives="true"')
    lines = []
    if "me" in fmi_types:
        lines.append(f'  <ModelExchange modelIdentifier="{identifier}" '
                     f'needsCompletedIntegratorStep="false" {common}/>')
    if "cs" in fmi_types:
        lines.append(f'  <CoSimulation modelIdentifier="{identifier}" '
                     f'canHandleVariableCommunicationStepSize="true" hasEventMode="true" '
                     f'mightReturnEarlyFromDoStep="true" {common}/>')
    return lines


def model_description_3(table: list[FmiVariable], identifier: str, token: str,
                        description: str, fmi_types: tuple[str, ...],
                        mode_names: tuple[str, ...]) -> str:
    """The FMI 3.0 modelDescription.xml text; `token` is the instantiation token (the
    GUID of build.fmu_guid), `mode_names` name the event indicators."""
    end = len(table)
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="3.0" modelName="{identifier}"',
             f'  instantiationToken="{token}" description={quoteattr(description)}',
             f'  generationTool="hemofmu {__version__}" variableNamingConvention="structured">',
             *_capabilities(identifier, fmi_types), "  <UnitDefinitions>"]
    units = sorted({v.unit for v in table if v.unit} | {"s"})
    lines += [f"    <Unit name={quoteattr(u)}/>" for u in units]
    lines += ["  </UnitDefinitions>", "  <LogCategories>",
              '    <Category name="logStatusError"/>', '    <Category name="logAll"/>',
              "  </LogCategories>",
              f'  <DefaultExperiment startTime="0" stopTime="10" stepSize="{DEFAULT_STEP}"/>',
              "  <ModelVariables>"]
    lines += [_float64(v.name, v.vr, v.causality, v.variability, v.description,
                       _attributes(v), v.initial) for v in table]
    lines.append(_float64("time", end, "independent", "continuous", "simulation time",
                          ['unit="s"']))
    lines += [_float64(f"event_indicator.{mode}", end + 1 + k, "local", "continuous",
                       f"event indicator of mode {mode} (its guard, shifted by the hysteresis)",
                       [], "calculated") for k, mode in enumerate(mode_names)]
    lines += ["  </ModelVariables>", "  <ModelStructure>"]
    for element, kinds in (("Output", ("output",)),
                           ("ContinuousStateDerivative", ("derivative",)),
                           ("InitialUnknown", ("output", "state", "derivative"))):
        lines += [f'    <{element} valueReference="{v.vr}"/>' for v in table if v.kind in kinds]
    lines += [f'    <EventIndicator valueReference="{end + 1 + k}"/>'
              for k in range(len(mode_names))]
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def build_description(identifier: str, sources: list[str], definitions: dict[str, str]) -> str:
    """sources/buildDescription.xml: the C files of `sources/` (C99) and the preprocessor
    definitions of the compile flags, so that an importer can rebuild the binary (a source
    FMU; fmpy's build_platform_binary does, with cmake)."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<fmiBuildDescription fmiVersion="3.0">',
             f'  <BuildConfiguration modelIdentifier="{identifier}">',
             '    <SourceFileSet language="C99">']
    lines += [f"      <SourceFile name={quoteattr(name)}/>" for name in sources]
    lines += [f"      <PreprocessorDefinition name={quoteattr(name)} value={quoteattr(value)}/>"
              for name, value in definitions.items()]
    lines += ["    </SourceFileSet>", "  </BuildConfiguration>", "</fmiBuildDescription>", ""]
    return "\n".join(lines)
