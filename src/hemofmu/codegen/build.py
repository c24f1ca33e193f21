"""Building the FMU: generate C from the Dae, compile the shared object, zip the .fmu.

One digest of everything the FMU is made from but the parameters' start values (fmu_digest)
is the kernel cache's key (codegen/cache.py) and the first 20 hex digits of the GUID; the
GUID's last 12 are a digest of the start values (fmu_guid), so two FMUs whose
modelDescription.xml or binary differ never share a GUID, while the scenarios of one netlist
still share a kernel.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import fmpy
import numpy as np

from hemofmu import __version__
from hemofmu.codegen.kernel import RADAU_C, SEPARATE_FILES, generate_kernel, kernel_functions
from hemofmu.codegen.render import model_description, model_header
from hemofmu.codegen.render3 import build_description, model_description_3
from hemofmu.codegen.stage_lu import stage_lu
from hemofmu.codegen.stage_lu_c import stage_lu_header, stage_lu_source
from hemofmu.codegen.variables import FmiVariable, variable_table
from hemofmu.errors import InputError
from hemofmu.model.dae import Dae

CODEGEN = Path(__file__).parent
RUNTIME = CODEGEN / "runtime"
# the standard's headers, from fmpy (BSD-2-Clause, their licence text inside), per FMI version
FMI_HEADERS = {2: ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
               3: ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}
# binaries/<platform>/IDENTIFIER.so: FMI 2.0's and FMI 3.0's names for 64-bit Linux
PLATFORM = {2: "linux64", 3: "x86_64-linux"}
CFLAGS = ("-O2", "-Wall", "-Wextra", "-Wno-unused-parameter", "-fPIC",
          "-fvisibility=hidden", "-DCASADI_SYMBOL_EXPORT=",
          "-std=c99", "-D_DEFAULT_SOURCE")
# the -D flags as NAME: VALUE, for an FMI 3.0 FMU's buildDescription.xml
DEFINITIONS = dict(flag[2:].partition("=")[::2] for flag in CFLAGS if flag.startswith("-D"))
# The generated straight-line LU compiles to the same code at -O1 (449 M against 448 M
# instructions per minute of `normal`) in less than half of -O2's time (2.2 s against 5 s for
# `bivad`'s); the directional derivatives (kernel.SEPARATE_FILES) are not on the step's path.
FILE_CFLAGS = {"hm_stage_lu.c": ("-O1",)} | {f"{stem}.c": ("-O1",)
                                             for stem in SEPARATE_FILES.values()}


class BuildError(RuntimeError):
    """The generated C did not compile (the compiler's message is attached)."""


@dataclass(frozen=True)
class FmuSpec:
    """What to build: a DAE with its parameter values, a name, the FMI types and version
    (2: FMI 2.0, 3: FMI 3.0)."""

    dae: Dae
    parameters: np.ndarray
    identifier: str
    description: str
    fmi_types: tuple[str, ...] = ("cs", "me")
    fmi_version: int = 2


def kernel_sizes(functions: list[ca.Function]) -> dict[str, int]:
    """Array sizes for hm_model.h, including the CasADi work-array maxima."""
    by_name = {f.name(): f for f in functions}
    start, output = by_name["hm_start"], by_name["hm_output"]
    return {
        "nx": start.size1_out("x0"), "nz": start.size1_out("z0"),
        "nu": output.size1_in("u"), "np": output.size1_in("p"), "nm": output.size1_in("m"),
        "nd": output.size1_in("d"), "ny": output.size1_out("y"),
        "nstage": len(RADAU_C),
        "sz_arg": max(f.sz_arg() for f in functions), "sz_res": max(f.sz_res() for f in functions),
        "sz_iw": max(f.sz_iw() for f in functions), "sz_w": max(f.sz_w() for f in functions),
    }


def fmu_table(spec: FmuSpec) -> list[FmiVariable]:
    """The FMI variable table of `spec` (modelDescription.xml and hm_model.h)."""
    return variable_table(spec.dae, spec.parameters,
                          dict(zip(spec.dae.u_names, spec.dae.u_start, strict=True)))


@functools.cache
def compiler_version() -> str:
    """The C compiler's name and full version (`gcc -dumpfullversion`), part of every
    kernel's digest: a kernel compiled by another gcc is rebuilt, not reused."""
    try:
        found = subprocess.run(["gcc", "-dumpfullversion"], capture_output=True, text=True,
                               check=True)
    except (OSError, subprocess.CalledProcessError) as error:
        raise InputError(f"gcc: cannot run the C compiler that builds the kernels ({error})"
                         ) from error
    return f"gcc {found.stdout.strip()}"


def fmu_digest(spec: FmuSpec) -> str:
    """SHA-256 (hex) of everything the FMU of `spec` is generated from, but the parameters'
    start values: the flat model's functions and metadata, the whole variable table
    (names, units, descriptions, bounds, input starts, solver settings), identifier,
    description, FMI types and version, this package's code generators and flags, the runtime's C
    sources, the hemofmu, casadi, fmpy and gcc versions. Parameter values are left out
    because a runner sets every parameter before initialization (codegen/cache.py), so that the
    scenarios of one netlist share one kernel."""
    dae = spec.dae
    digest = hashlib.sha256(f"hemofmu {__version__} casadi {ca.__version__} fmpy "
                            f"{fmpy.__version__} {compiler_version()} {spec.identifier} "
                            f"{spec.description!r} {spec.fmi_types} "
                            f"FMI {spec.fmi_version}".encode())
    for function in (dae.f_dae, dae.f_guard, dae.f_output, dae.f_latch, dae.f_start,
                     dae.f_constraint):
        digest.update(function.serialize().encode())
    table = [dataclasses.replace(v, start=None) if v.kind == "parameter" else v
             for v in fmu_table(spec)]
    digest.update(repr((table, dae.z_names, dae.m_names, dae.d_names, dae.d_start,
                        sorted(dae.aliases.items()),
                        [dae.parameter_specs[n] for n in dae.p_names],
                        dae.constraint_messages)).encode())
    for source in sorted([*RUNTIME.iterdir(), *CODEGEN.glob("*.py")]):
        digest.update(source.name.encode())
        digest.update(source.read_bytes())
    return digest.hexdigest()


def fmu_guid(spec: FmuSpec) -> str:
    """The FMU's GUID: 20 hex digits of fmu_digest (the kernel key), then 12 of a digest of
    the parameters' start values, which modelDescription.xml and hm_model.h also hold."""
    values = hashlib.sha256(np.asarray(spec.parameters, dtype="<f8").tobytes()).hexdigest()
    return "{" + str(uuid.UUID(fmu_digest(spec)[:20] + values[:12])) + "}"


def runtime_sources(fmi_version: int) -> list[Path]:
    """The runtime's files for an FMI `fmi_version` FMU: the solver and values, and the
    interface layer of that version (hm_fmi2*.c or hm_fmi3*.c)."""
    other = "hm_fmi3" if fmi_version == 2 else "hm_fmi2"
    return sorted(p for p in RUNTIME.iterdir() if not p.name.startswith(other))


def description_xml(spec: FmuSpec, table: list[FmiVariable] | None = None,
                    guid: str | None = None) -> str:
    """The modelDescription.xml text of `spec`'s FMU (FMI 2.0 or 3.0), from its variable table
    and GUID (computed unless given)."""
    table = fmu_table(spec) if table is None else table
    guid = fmu_guid(spec) if guid is None else guid
    if spec.fmi_version == 3:
        return model_description_3(table, spec.identifier, guid, spec.description,
                                   spec.fmi_types, spec.dae.m_names)
    return model_description(table, spec.identifier, guid, spec.description, spec.fmi_types,
                             spec.dae.m.numel())


def write_sources(spec: FmuSpec, folder: Path) -> tuple[str, str]:
    """Write all C sources into `folder`; returns (guid, modelDescription text)."""
    if spec.fmi_version not in FMI_HEADERS:
        raise InputError("build-fmu", "--fmi-version", f"{spec.fmi_version}: choose 2 or 3")
    folder.mkdir(parents=True, exist_ok=True)
    functions = kernel_functions(spec.dae, spec.fmi_version)
    generate_kernel(functions, str(folder))
    table = fmu_table(spec)
    guid = fmu_guid(spec)
    (folder / "hm_model.h").write_text(model_header(table, kernel_sizes(functions), guid,
                                                    spec.fmi_types, RADAU_C,
                                                    spec.dae.constraint_messages,
                                                    spec.dae.z_names, spec.dae.m_names,
                                                    spec.fmi_version))
    stage_jac = next(f for f in functions if f.name() == "hm_stage_jac")
    lu = stage_lu(stage_jac.sparsity_out(0), len(RADAU_C))
    (folder / "hm_stage_lu.h").write_text(stage_lu_header(lu))
    (folder / "hm_stage_lu.c").write_text(stage_lu_source(lu))
    for source in runtime_sources(spec.fmi_version):
        shutil.copy(source, folder / source.name)
    for header in FMI_HEADERS[spec.fmi_version]:
        shutil.copy(Path(fmpy.__file__).parent / "c-code" / header, folder / header)
    return guid, description_xml(spec, table, guid)


def compile_shared(sources: Path, target: Path) -> None:
    """gcc the sources into a shared object exporting only the fmi2 (fmi3) functions: each file
    compiled in a process of its own, side by side, then linked."""
    target.parent.mkdir(parents=True, exist_ok=True)
    files = sorted(sources.glob("*.c"))
    compilers = [subprocess.Popen(["gcc", *CFLAGS, *FILE_CFLAGS.get(path.name, ()),
                                   f"-I{sources}", "-c", str(path), "-o",
                                   str(path.with_suffix(".o"))],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
                 for path in files]
    failures = [stderr for compiler in compilers
                for _, stderr in [compiler.communicate()] if compiler.returncode != 0]
    if not failures:
        linked = subprocess.run(["gcc", "-shared", *[str(p.with_suffix(".o")) for p in files],
                                 "-o", str(target), "-lm"],
                                capture_output=True, text=True, check=False)
        failures = [linked.stderr] if linked.returncode != 0 else []
    for path in files:
        path.with_suffix(".o").unlink(missing_ok=True)
    if failures:
        raise BuildError("C compilation failed:\n" + "\n".join(failures))


def build_fmu(spec: FmuSpec, out: Path) -> Path:
    """Generate, compile and zip the FMU to `out` (written only when complete)."""
    if not spec.identifier.isidentifier():
        raise InputError("build-fmu", spec.identifier, "model identifier must be a C identifier")
    with tempfile.TemporaryDirectory(prefix="hemofmu-fmu-") as scratch:
        root = Path(scratch)
        _guid, xml = write_sources(spec, root / "sources")
        (root / "modelDescription.xml").write_text(xml)
        if spec.fmi_version == 3:
            (root / "sources" / "buildDescription.xml").write_text(build_description(
                spec.identifier, sorted(p.name for p in (root / "sources").glob("*.c")),
                DEFINITIONS))
        compile_shared(root / "sources", root / "binaries" / PLATFORM[spec.fmi_version]
                       / f"{spec.identifier}.so")
        out.parent.mkdir(parents=True, exist_ok=True)
        # a partial file of this build's own, renamed into place when complete: processes
        # that build the same kernel at once (test workers, the demo's prebuild) each write
        # their own, and `out` is always one whole FMU
        with tempfile.NamedTemporaryFile(dir=out.parent, prefix=f"{out.name}.",
                                         suffix=".part", delete=False) as handle:
            partial = Path(handle.name)
        try:
            with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
                for path in sorted(root.rglob("*")):
                    if path.is_file():
                        archive.write(path, path.relative_to(root).as_posix())
            partial.replace(out)
        finally:
            partial.unlink(missing_ok=True)
    return out

