"""Running an SSP package in other co-simulation tools: libcosim, Ecos and fmpy.ssp.

Each runner takes the package, a communication step (s), a number of steps and the
variables to record as (component, name) pairs, and returns one row per communication
point t_1 ... t_n (after each step), so the rows of two tools line up. The tools are the
dev extras (libcosimpy, ecospy; fmpy is a main dependency) and are imported when a runner
is called; Ecos also needs the system library libtbb.so.12 (`ecos_unavailable` says why it
cannot load).

What each does with the package: libcosim and Ecos apply the .ssv bindings (Ecos only when
its init names the parameter set: every set is named after the system) and the
LinearTransformation; fmpy.ssp ignores both (its own `parameter_set` argument aside), starts
every input at 0 for the first step and takes only the SSD's connectors.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hemofmu.fmu.coupling import Fmus, run_coupled
from hemofmu.fmu.ssp_package import component_fmu
from hemofmu.fmu.ssp_systems import LVAD_TWO_FMU

Probe = tuple[str, str]  # (component, variable)
NANOSECONDS = 1e9  # libcosim counts time in integer nanoseconds


def ecos_unavailable() -> str | None:
    """None if ecospy loads, else one line saying why not (e.g. libtbb.so.12 missing)."""
    try:
        import ecospy  # noqa: F401
    except (ImportError, OSError) as error:
        return (f"Ecos cannot load ({error}): ecospy is a dev extra and needs libtbb.so.12, "
                "which `make system-libs` installs (Debian's libtbb12, as root)")
    return None


def run_libcosim(ssp: Path, step: float, steps: int, probes: list[Probe]) -> np.ndarray:
    """Rows of the probes after each of `steps` fixed steps of libcosim's master."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.ERROR)
    execution = CosimExecution.from_ssp_file(ssp_path=str(ssp),
                                             step_size=round(step * NANOSECONDS))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer=observer)
    slaves = {name: execution.slave_index_from_instance_name(name) for name, _ in probes}
    references = {name: {v.name.decode(): v.reference for v in execution.slave_variables(index)}
                  for name, index in slaves.items()}
    rows = []
    for _ in range(steps):
        execution.step(1)
        rows.append([observer.last_real_values(slaves[c], [references[c][v]])[0]
                     for c, v in probes])
    return np.array(rows)


def run_ecos(ssp: Path, step: float, steps: int, probes: list[Probe],
             parameter_set: str) -> np.ndarray:
    """Rows of the probes after each of `steps` fixed steps of Ecos, with the named
    parameter set applied at initialization."""
    from ecospy import EcosSimulation

    simulation = EcosSimulation(step_size=step, ssp_path=str(ssp))
    try:
        simulation.init(parameter_set=parameter_set)
        rows = []
        for _ in range(steps):
            simulation.step()
            rows.append([simulation.get_real(f"{c}::{v}") for c, v in probes])
        simulation.terminate()
    finally:
        simulation.free()
    return np.array(rows)


def run_fmpy_ssp(ssp: Path, step: float, steps: int, probes: list[Probe]) -> np.ndarray:
    """Rows of the probes (connectors of the SSD) after each of `steps` steps of
    fmpy.ssp.simulate_ssp. fmpy labels each row with the time before its step; the values
    are those after it."""
    from fmpy.ssp.simulation import simulate_ssp

    result = simulate_ssp(str(ssp), stop_time=(steps - 0.5) * step, step_size=step)
    return np.column_stack([result[f"{c}.{v}"] for c, v in probes])


def run_couple_lvad(step: float, steps: int, probes: list[Probe]) -> np.ndarray:
    """The same rows from the master of cosim/couple_lvad.py (fmu/coupling.run_coupled) on
    the LVAD package's own FMUs, with their start values (the units' parameters)."""
    circulation, pump = (component_fmu(c)[0] for c in LVAD_TWO_FMU.components)
    # run_coupled steps only the two unit FMUs; the monolithic one is for coupling.compare
    result = run_coupled(Fmus(circulation, pump, monolithic=circulation), steps * step, step, 1)
    return np.column_stack([result[name][1:] for _component, name in probes])
