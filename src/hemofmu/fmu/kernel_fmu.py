"""The compiled kernel of a model: its netlist's FMU from the kernel cache."""

from __future__ import annotations

from pathlib import Path

from hemofmu.codegen.build import FmuSpec
from hemofmu.codegen.cache import cached_fmu
from hemofmu.errors import InputError
from hemofmu.model import Model

FMI_TYPE_CHOICES = {"cs": ("cs",), "me": ("me",), "both": ("cs", "me")}


def kernel_spec(model: Model, fmi_types: tuple[str, ...] = ("cs",)) -> FmuSpec:
    """The FmuSpec of a model's netlist kernel (identifier hemofmu_<netlist name>): what the
    cached FMU and the browser's WebAssembly module (hemofmu.web) are built from."""
    netlist = model.scenario.netlist.stem
    return FmuSpec(model.dae, model.parameters, f"hemofmu_{netlist}",
                   f"hemofmu kernel of netlist {netlist}", fmi_types)


def kernel_fmu(model: Model, fmi_types: tuple[str, ...] = ("cs",)) -> Path:
    """The cached FMU of a model's netlist (identifier hemofmu_<netlist name>), built once."""
    return cached_fmu(kernel_spec(model, fmi_types))


def scenario_spec(model: Model, fmi_type: str = "both") -> FmuSpec:
    """The FmuSpec of a loaded scenario: identifier hemofmu_<scenario>."""
    if fmi_type not in FMI_TYPE_CHOICES:
        raise InputError("build-fmu", "--fmi-type", f"{fmi_type!r}: choose cs, me or both")
    name = model.scenario.name
    return FmuSpec(model.dae, model.parameters, f"hemofmu_{name}",
                   f"hemofmu {name}: {model.scenario.description}", FMI_TYPE_CHOICES[fmi_type])
