"""Imports go one way through the stages: no module imports from a later stage.

    components -> model -> solve, codegen -> output -> fmu -> run, realtime, web -> studies, vad
    -> demo -> cli

Stages on one level (solve and codegen; run and realtime; studies and vad) may import each
other; `errors` and the package root (`hemofmu.__version__`) are importable by all. Every
module's imports are read with `ast`, those inside functions and `if TYPE_CHECKING:`
included, so a late import cannot hide a dependency back up the stages.
"""

from __future__ import annotations

import ast
from pathlib import Path

import hemofmu

PACKAGE = Path(hemofmu.__file__).parent
STAGES = {
    "components": 0, "model": 1, "solve": 2, "codegen": 2, "output": 3, "fmu": 4, "run": 5,
    "realtime": 5, "web": 5, "studies": 6, "vad": 6, "demo": 7, "cli": 8,
}
# the package root and errors.py: importable by every stage; they import nothing of hemofmu
FOR_ALL = {"", "errors"}


def stage_of(module: str) -> str:
    """The stage (first component under hemofmu) of a dotted module name."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def module_name(path: Path) -> str:
    """The dotted name of a module file under the package."""
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported(source: str, module: str, is_package: bool = False) -> list[tuple[int, str]]:
    """(line, module) of every hemofmu import in the source of `module`, relative ones
    resolved (`is_package`: the source is the package's __init__.py)."""
    package = module.split(".") if is_package else module.split(".")[:-1]
    found = []
    for node in ast.walk(ast.parse(source, module)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package[:len(package) - node.level + 1]
                base = ".".join([*anchor, *([base] if base else [])])
            found.append((node.lineno, base))
    return [(line, name) for line, name in found if name.split(".")[0] == "hemofmu"]


def imports_of(path: Path) -> list[tuple[int, str]]:
    """`imported` of a module file under the package."""
    return imported(path.read_text(), module_name(path), path.name == "__init__.py")


def modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_every_stage_is_known() -> None:
    unknown = sorted({stage_of(module_name(path)) for path in modules()}
                     - set(STAGES) - FOR_ALL)
    assert not unknown, f"packages with no place in STAGES (add them): {unknown}"


def test_no_module_imports_from_a_later_stage() -> None:
    backwards = []
    for path in modules():
        here = stage_of(module_name(path))
        if here in FOR_ALL:
            continue
        for line, name in imports_of(path):
            there = stage_of(name)
            if there not in FOR_ALL and STAGES.get(there, -1) > STAGES.get(here, -1):
                backwards.append(f"{module_name(path)}:{line} imports {name} "
                                 f"({here} may not import {there})")
    assert not backwards, "imports back up the stages:\n" + "\n".join(backwards)


def test_the_reader_sees_late_and_relative_imports() -> None:
    source = ("from . import loading\n"
              "def late() -> None:\n"
              "    from hemofmu.fmu import kernel\n"
              "    import hemofmu.cli\n")
    names = [name for _, name in imported(source, "hemofmu.model.example")]
    assert names == ["hemofmu.model", "hemofmu.fmu", "hemofmu.cli"]
