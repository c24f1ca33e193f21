"""The compiled kernel of a model: its netlist's FMU from the kernel cache."""

from __future__ import annotations

from pathlib import Path

from hemofmu.codegen.build import FmuSpec
from hemofmu.codegen.cache import cached_fmu
from hemofmu.model import Model


def kernel_of(model: Model, fmi_types: tuple[str, ...] = ("cs",)) -> Path:
    """The cached FMU of a model's netlist (identifier hemofmu_<netlist name>), built once."""
    netlist = model.scenario.netlist.stem
    return cached_fmu(FmuSpec(model.dae, model.parameters, f"hemofmu_{netlist}",
                              f"hemofmu kernel of netlist {netlist}", fmi_types))
