"""Modules stay small (about 350 lines) unless their docstring says why they are long.

A module over LIMIT lines passes only if its module docstring holds a line starting with
MARKER and the reason, e.g. "Long because: the runtime's state machine is one table". The C
runtime (codegen/runtime/*.c, *.h) is held to the same rule, its leading comment standing
for the docstring.
"""

from __future__ import annotations

import ast
from pathlib import Path

import hemofmu

PACKAGE = Path(hemofmu.__file__).parent
LIMIT = 350  # lines per module
MARKER = "Long because:"


def leading_text(path: Path, source: str) -> str:
    """A Python module's docstring, or a C file's leading /* ... */ comment."""
    if path.suffix == ".py":
        return ast.get_docstring(ast.parse(source)) or ""
    return source.split("*/", 1)[0] if source.lstrip().startswith("/*") else ""


def too_long() -> list[str]:
    """Modules over LIMIT lines whose docstring gives no reason, with their length."""
    offenders = []
    sources = [*PACKAGE.rglob("*.py"), *(PACKAGE / "codegen" / "runtime").glob("*.[ch]")]
    for path in sorted(sources):
        source = path.read_text()
        lines = len(source.splitlines())
        if lines > LIMIT and MARKER not in leading_text(path, source):
            offenders.append(f"{path.relative_to(PACKAGE)}: {lines} lines")
    return offenders


def test_no_module_is_long_without_a_reason() -> None:
    offenders = too_long()
    assert not offenders, f"over {LIMIT} lines with no '{MARKER}' in the docstring:\n" + \
        "\n".join(offenders)
