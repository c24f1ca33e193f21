"""Rendering the variable table: modelDescription.xml and the generated C header hm_model.h."""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

from hemofmu import __version__
from hemofmu.codegen.variables import (
    DEFAULT_STEP,
    REALTIME_SWITCH,
    SETTINGS,
    STEP_BOUNDS,
    FmiVariable,
    offsets,
)

# A state's typical magnitude in its unit, the absolute part of its local error scale
# error_tolerance (typical + |x|); 1 for every unit not listed. Flows: 100 ml/s, a cardiac
# output of 6 l/min. With 1 ml/s an inertance flow passing through zero after a valve
# event was held to 1e-3 ml/s, and its decaying transient set 64 % of the `lvad` steps.
TYPICAL_MAGNITUDE = {"ml/s": 100.0}


def bound_attributes(var: FmiVariable) -> list[str]:
    """A variable's declared min and max as XML attributes (FMI 2.0 and 3.0 alike); a
    positive parameter or solver setting is at least 0."""
    attrs = []
    if var.positive and var.kind in ("parameter", "solver"):
        attrs.append(f'min="{max(0.0, var.minimum)!r}"')
    elif math.isfinite(var.minimum):
        attrs.append(f'min="{var.minimum!r}"')
    if math.isfinite(var.maximum):
        attrs.append(f'max="{var.maximum!r}"')
    return attrs


def _real(var: FmiVariable) -> str:
    attrs = []
    if var.start is not None:
        attrs.append(f'start="{var.start!r}"')
    if var.unit:
        attrs.append(f"unit={quoteattr(var.unit)}")
    if var.derivative_of is not None:
        attrs.append(f'derivative="{var.derivative_of}"')
    return "<Real " + " ".join(attrs + bound_attributes(var)) + "/>"


def model_description(table: list[FmiVariable], identifier: str, guid: str, description: str,
                      fmi_types: tuple[str, ...], n_events: int) -> str:
    """The modelDescription.xml text."""
    caps = ('providesDirectionalDerivative="true" canGetAndSetFMUstate="true" '
            'canSerializeFMUstate="true"')
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="2.0" modelName="{identifier}" guid="{guid}"',
             f"  description={quoteattr(description)} generationTool=\"hemofmu {__version__}\"",
             f'  variableNamingConvention="structured" numberOfEventIndicators="{n_events}">']
    if "me" in fmi_types:
        lines.append(f'  <ModelExchange modelIdentifier="{identifier}" {caps}/>')
    if "cs" in fmi_types:
        lines.append(f'  <CoSimulation modelIdentifier="{identifier}" '
                     f'canHandleVariableCommunicationStepSize="true" {caps}/>')
    lines.append("  <UnitDefinitions>")
    lines += [f"    <Unit name={quoteattr(u)}/>" for u in sorted({v.unit for v in table if v.unit})]
    lines += ["  </UnitDefinitions>", "  <LogCategories>",
              '    <Category name="logStatusError"/>', '    <Category name="logAll"/>',
              "  </LogCategories>",
              f'  <DefaultExperiment startTime="0" stopTime="10" '
              f'stepSize="{DEFAULT_STEP}"/>',
              "  <ModelVariables>"]
    for var in table:
        initial = f' initial="{var.initial}"' if var.initial else ""
        lines.append(f"    <ScalarVariable name={quoteattr(var.name)} valueReference=\"{var.vr}\" "
                     f"causality=\"{var.causality}\" variability=\"{var.variability}\"{initial} "
                     f"description={quoteattr(var.description)}>{_real(var)}</ScalarVariable>")
    lines += ["  </ModelVariables>", "  <ModelStructure>"]
    for section, kinds in (("Outputs", ("output",)), ("Derivatives", ("derivative",)),
                           ("InitialUnknowns", ("output", "state", "derivative"))):
        members = [v for v in table if v.kind in kinds]
        if members:
            lines.append(f"    <{section}>")
            lines += [f'      <Unknown index="{v.vr + 1}"/>' for v in members]
            lines.append(f"    </{section}>")
    lines += ["  </ModelStructure>", "</fmiModelDescription>", ""]
    return "\n".join(lines)


def c_array(ctype: str, name: str, values: list[str]) -> str:
    """A static const C array definition (one 0 if empty)."""
    body = ", ".join(values) if values else "0"
    return f"static const {ctype} {name}[] = {{{body}}};"


def _c_double(value: float) -> str:
    if math.isinf(value):
        return "INFINITY" if value > 0 else "-INFINITY"
    return repr(float(value))


def solver_settings_macro(solver: dict[str, FmiVariable]) -> str:
    """HM_SOLVER_SETTINGS(X): X(field, value reference, start value) per solver setting, in
    the table's order; the runtime declares, defaults and looks up the settings with it."""
    entries = [f"X({SETTINGS[name].field}, {var.vr}, {var.start!r})"
               for name, var in solver.items()]
    return "#define HM_SOLVER_SETTINGS(X) " + " ".join(entries)


def model_header(table: list[FmiVariable], sizes: dict[str, int], guid: str,
                 fmi_types: tuple[str, ...], radau_c: tuple[float, ...],
                 constraints: tuple[str, ...], algebraics: tuple[str, ...],
                 modes: tuple[str, ...] = (), fmi_version: int = 2) -> str:
    """hm_model.h: FMI version, sizes, value-reference blocks, parameter metadata, GUID (the
    instantiation token in FMI 3.0), method nodes,
    the states' typical magnitudes (error scale), the names of the implicit algebraics and
    of the modes (for the runtime's messages)."""
    first = offsets(table)
    params = [v for v in table if v.kind == "parameter"]
    inputs = [v for v in table if v.kind == "input"]
    solver = {v.name: v for v in table if v.kind == "solver"}
    typical = [repr(TYPICAL_MAGNITUDE.get(v.unit, 1.0)) for v in table if v.kind == "state"]
    names = [f'"{v.name}"' for v in table]
    lines = ["/* generated by hemofmu from the flat DAE: do not edit */",
             "#ifndef HM_MODEL_H", "#define HM_MODEL_H", "#include <math.h>",
             f"#define HM_FMI_VERSION {fmi_version}", f'#define HM_GUID "{guid}"',
             f'#define HM_ALGEBRAICS "{", ".join(algebraics) or "none"}"']
    lines += [f"#define HM_{key.upper()} {value}" for key, value in sizes.items()]
    statistics = [v for v in table if v.kind == "statistic"]
    lines += [f"#define HM_STAT_{v.name.removeprefix('solver.').upper()} {k}"
              for k, v in enumerate(statistics)]
    lines += [f"#define HM_NSTATS {len(statistics)}",
              f"#define HM_HAS_CS {int('cs' in fmi_types)}",
              f"#define HM_HAS_ME {int('me' in fmi_types)}",
              "#define HM_RADAU_C {" + ", ".join(repr(c) for c in radau_c) + "}",
              "#define HM_X_TYPICAL {" + (", ".join(typical) or "0.0") + "}"]
    lines += [f"#define HM_VR_P {first['parameter']}", f"#define HM_VR_SOLVER {first['solver']}",
              f"#define HM_VR_U {first['input']}",
              f"#define HM_VR_Y {first['output']}", f"#define HM_VR_X {first['state']}",
              f"#define HM_VR_DX {first['derivative']}",
              f"#define HM_VR_STATS {first['statistic']}", f"#define HM_VR_END {first['end']}",
              solver_settings_macro(solver),
              f"#define HM_VR_BOUND_LOW {solver[STEP_BOUNDS[0]].vr}",
              f"#define HM_VR_BOUND_HIGH {solver[STEP_BOUNDS[1]].vr}",
              f"#define HM_VR_REALTIME {solver[REALTIME_SWITCH].vr}",
              c_array("double", "HM_P_START", [_c_double(v.start) for v in params]),
              c_array("double", "HM_P_MAX", [_c_double(v.maximum) for v in params]),
              c_array("double", "HM_P_MIN", [_c_double(v.minimum) for v in params]),
              c_array("int", "HM_P_POSITIVE", [str(int(v.positive)) for v in params]),
              c_array("int", "HM_P_TUNABLE", [str(int(v.variability == "tunable"))
                                               for v in params]),
              c_array("double", "HM_U_START", [_c_double(v.start) for v in inputs]),
              c_array("char *const", "HM_VR_NAMES", names),
              c_array("char *const", "HM_MODE_NAMES", [f'"{m}"' for m in modes]),
              f"#define HM_NCONSTRAINT {len(constraints)}",
              c_array("char *const", "HM_CONSTRAINT_MSGS",
                      ['"' + m.replace('"', "'") + '"' for m in constraints]),
              "#endif", ""]
    return "\n".join(lines)
