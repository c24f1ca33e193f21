"""The kernel built for the browser: the FMU's C sources compiled to WebAssembly by Emscripten.

The sources are exactly those of the FMU (codegen.build.write_sources: the generated kernel,
hm_model.h and the runtime with its fmi2 layer), plus one shim, hm_web.c (the logger and the
allocation callbacks, and fmi2 calls that take numbers and heap pointers only). One module
per netlist, parameters set at run time as in the FMU; no threads, no file system. The
module is one JavaScript file with the WebAssembly inside (-sSINGLE_FILE: it loads the same
way in a page, a Web Worker and node), a factory named after the FMU's identifier.

Built modules are cached beside the kernels (codegen/cache.py's folder, under `web/`), keyed
by the FMU's digest (codegen.build.fmu_digest), the shim, the flags and the emcc version.
"""

from __future__ import annotations

import functools
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from hemofmu.codegen.build import BuildError, FmuSpec, fmu_digest, write_sources
from hemofmu.codegen.cache import cache_folder
from hemofmu.errors import InputError

SHIM = Path(__file__).parent / "hm_web.c"
# the shim's functions JavaScript calls (hemofmu.web static/model.js), and the heap's
EXPORTS = ("hm_web_new", "hm_web_free", "hm_web_message", "hm_web_clear_message",
           "hm_web_start", "hm_web_reset", "hm_web_set", "hm_web_set_many",
           "hm_web_get_many", "hm_web_step", "hm_web_save", "hm_web_restore",
           "hm_web_free_state", "malloc", "free")
# -O3 for every file (one emcc call): 0.24 s per 60 s of `normal` in node against -O2's
# 0.29 s (best of 3, measured here); -msimd128 (0.31 s) and -flto (0.28-0.33 s) were no
# faster. ALLOW_MEMORY_GROWTH: FMU states are allocated on demand.
COMPILE_FLAGS = ("-O3", "-std=c99", "-D_DEFAULT_SOURCE", "-DCASADI_SYMBOL_EXPORT=")
LINK_FLAGS = ("-O3", "-sMODULARIZE=1", "-sSINGLE_FILE=1", "-sALLOW_MEMORY_GROWTH=1",
              "-sFILESYSTEM=0", "-sENVIRONMENT=web,worker,node",
              "-sEXPORTED_RUNTIME_METHODS=UTF8ToString")
EMCC_FLAGS = (*COMPILE_FLAGS, *LINK_FLAGS)
# Debian's emcc runs its JavaScript optimiser with node, which finds acorn only here
NODE_PATH = "/usr/share/nodejs"


@functools.cache
def emcc_version() -> str:
    """The first line of `emcc --version`, part of every module's cache key."""
    try:
        found = subprocess.run(["emcc", "--version"], capture_output=True, text=True,
                               check=True, env=emcc_environment())
    except (OSError, subprocess.CalledProcessError) as error:
        raise InputError("hemofmu web", "emcc", "cannot run Emscripten's compiler (Debian: "
                         f"apt-get install emscripten node-acorn) ({error})") from error
    return found.stdout.splitlines()[0].strip()


def emcc_environment() -> dict[str, str]:
    """The environment emcc runs in: NODE_PATH extended so that its optimiser finds acorn."""
    paths = [p for p in (os.environ.get("NODE_PATH", ""), NODE_PATH) if p]
    return {**os.environ, "NODE_PATH": os.pathsep.join(paths)}


def module_digest(spec: FmuSpec) -> str:
    """SHA-256 (hex) of what the module of `spec` is made from: the FMU's digest (its
    sources but the parameter values, gcc's version included), the shim, the emcc flags and
    the emcc version."""
    digest = hashlib.sha256(f"{fmu_digest(spec)} {emcc_version()} {EMCC_FLAGS} "
                            f"{EXPORTS}".encode())
    digest.update(SHIM.read_bytes())
    return digest.hexdigest()


def emcc_objects(sources: Path) -> list[Path]:
    """Compile every C file of `sources` to an object file, each in an emcc of its own,
    side by side (as codegen.build.compile_shared does with gcc)."""
    files = sorted(sources.glob("*.c"))
    compilers = [subprocess.Popen(["emcc", *COMPILE_FLAGS, f"-I{sources}", "-c", str(path),
                                   "-o", str(path.with_suffix(".o"))],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  env=emcc_environment())
                 for path in files]
    failures = [stderr for compiler in compilers
                for _, stderr in [compiler.communicate()] if compiler.returncode != 0]
    if failures:
        raise BuildError("emcc failed:\n" + "\n".join(failures))
    return [path.with_suffix(".o") for path in files]


def compile_module(spec: FmuSpec, target: Path) -> Path:
    """Generate the FMU's C sources and compile them with the shim into `target` (.js)."""
    with tempfile.TemporaryDirectory(prefix="hemofmu-web-") as scratch:
        sources = Path(scratch)
        write_sources(spec, sources)
        shutil.copy(SHIM, sources / SHIM.name)
        partial = sources / target.name
        command = ["emcc", *LINK_FLAGS, f"-sEXPORT_NAME={spec.identifier}",
                   "-sEXPORTED_FUNCTIONS=" + ",".join(f"_{name}" for name in EXPORTS),
                   *map(str, emcc_objects(sources)), "-o", str(partial)]
        linked = subprocess.run(command, capture_output=True, text=True, check=False,
                                env=emcc_environment())
        if linked.returncode != 0:
            raise BuildError(f"emcc failed to link {spec.identifier}:\n{linked.stderr}")
        target.parent.mkdir(parents=True, exist_ok=True)
        # a whole file or none: processes building the same module each rename their own
        with tempfile.NamedTemporaryFile(dir=target.parent, prefix=f"{target.name}.",
                                         suffix=".part", delete=False) as handle:
            handle.write(partial.read_bytes())
        Path(handle.name).chmod(0o644)  # readable by a static server, as emcc writes it
        Path(handle.name).replace(target)
    return target


def cached_module(spec: FmuSpec) -> Path:
    """The WebAssembly module of `spec` from the cache (CACHE/web/IDENTIFIER-KEY.js), built
    once."""
    path = cache_folder() / "web" / f"{spec.identifier}-{module_digest(spec)[:20]}.js"
    return path if path.exists() else compile_module(spec, path)
