"""The kernel cache: one compiled FMU per flat model, reused until the model changes.

Scenarios that share a netlist differ only in parameter values and timed events, which the
FMU takes at run time (fmi2SetReal), so they share one kernel. A kernel is stored as
`CACHE/IDENTIFIER-KEY.fmu`, KEY a hash of the flat model's functions, names and parameter
declarations, of the runtime's C sources, of this package's code generators and of the
casadi and fmpy versions: a changed
equation, netlist or runtime builds a new kernel, anything else reuses the stored one.

The folder is $HEMOFMU_CACHE if set, else $XDG_CACHE_HOME/hemofmu, else ~/.cache/hemofmu;
`hemofmu cache --clear` empties it. The parameter values inside a cached FMU (the
modelDescription's start values) are those of the first scenario that built it: a runner
sets every parameter before initialization, so they never decide a result.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import casadi as ca
import fmpy

from hemofmu import __version__
from hemofmu.codegen.build import RUNTIME, FmuSpec, build_fmu
from hemofmu.model.dae import Dae

CODEGEN = Path(__file__).parent


def cache_folder() -> Path:
    """Where built kernels are kept (module docstring)."""
    if os.environ.get("HEMOFMU_CACHE"):
        return Path(os.environ["HEMOFMU_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "hemofmu"


def model_key(dae: Dae, identifier: str, fmi_types: tuple[str, ...]) -> str:
    """A hash of everything a kernel is generated from except parameter values."""
    versions = f"{__version__} casadi {ca.__version__} fmpy {fmpy.__version__}"
    digest = hashlib.sha256(f"{versions} {identifier} {fmi_types}".encode())
    for function in (dae.f_dae, dae.f_guard, dae.f_output, dae.f_latch, dae.f_start,
                     dae.f_constraint):
        digest.update(function.serialize().encode())
    digest.update(repr((dae.x_names, dae.z_names, dae.u_names, dae.u_start, dae.p_names,
                        dae.m_names, dae.y_names, dae.d_names, dae.d_start,
                        sorted(dae.units.items()), sorted(dae.aliases.items()),
                        [dae.parameter_specs[n] for n in dae.p_names],
                        dae.constraint_messages)).encode())
    for source in sorted([*RUNTIME.iterdir(), *CODEGEN.glob("*.py")]):
        digest.update(source.read_bytes())
    return digest.hexdigest()[:20]


def cached_fmu(spec: FmuSpec) -> Path:
    """The FMU of `spec` from the cache, built (once) if it is not there."""
    key = model_key(spec.dae, spec.identifier, spec.fmi_types)
    path = cache_folder() / f"{spec.identifier}-{key}.fmu"
    if not path.exists():
        build_fmu(spec, path)
    return path


def cached_kernels() -> list[Path]:
    """The kernels in the cache folder."""
    folder = cache_folder()
    return sorted(folder.glob("*.fmu")) if folder.is_dir() else []


def clear_cache() -> int:
    """Remove every cached kernel; returns how many were removed."""
    kernels = cached_kernels()
    for path in kernels:
        path.unlink()
    return len(kernels)
