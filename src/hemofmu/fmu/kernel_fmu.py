"""The compiled kernel of a model: its netlist's FMU from the kernel cache."""

from __future__ import annotations

from pathlib import Path

from hemofmu.codegen.build import FmuSpec
from hemofmu.codegen.cache import cached_fmu
from hemofmu.errors import InputError
from hemofmu.model import Model

FMI_TYPE_CHOICES = {"cs": ("cs",), "me": ("me",), "both": ("cs", "me")}


def kernel_spec(model: Model, fmi_types: tuple[str, ...] = ("cs",),
                fmi_version: int = 2) -> FmuSpec:
    """The FmuSpec of a model's netlist kernel (identifier hemofmu_<netlist name>, FMI
    `fmi_version`): what the cached FMU and the browser's WebAssembly module (hemofmu.web)
    are built from."""
    netlist = model.scenario.netlist.stem
    return FmuSpec(model.dae, model.parameters, f"hemofmu_{netlist}",
                   f"hemofmu kernel of netlist {netlist}", fmi_types, fmi_version)


def kernel_fmu(model: Model, fmi_types: tuple[str, ...] = ("cs",), fmi_version: int = 2) -> Path:
    """The cached FMU (FMI `fmi_version`) of a model's netlist (identifier hemofmu_<netlist
    name>), built once."""
    return cached_fmu(kernel_spec(model, fmi_types, fmi_version))


def scenario_spec(model: Model, fmi_type: str = "both", fmi_version: int = 2) -> FmuSpec:
    """The FmuSpec of a loaded scenario: identifier hemofmu_<scenario>, FMI `fmi_version`."""
    if fmi_type not in FMI_TYPE_CHOICES:
        raise InputError("build-fmu", "--fmi-type", f"{fmi_type!r}: choose cs, me or both")
    name = model.scenario.name
    return FmuSpec(model.dae, model.parameters, f"hemofmu_{name}",
                   f"hemofmu {name}: {model.scenario.description}", FMI_TYPE_CHOICES[fmi_type],
                   fmi_version)
