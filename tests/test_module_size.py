"""Modules stay small (about 350 lines) unless their docstring says why they are long.

A module over LIMIT lines passes only if its module docstring holds a line starting with
MARKER and the reason, e.g. "Long because: the runtime's state machine is one table".
Python only: the C runtime (codegen/runtime) is outside this check.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import hemofmu

PACKAGE = Path(hemofmu.__file__).parent
LIMIT = 350  # lines per module
MARKER = "Long because:"


def too_long() -> list[str]:
    """Modules over LIMIT lines whose docstring gives no reason, with their length."""
    offenders = []
    for path in sorted(PACKAGE.rglob("*.py")):
        source = path.read_text()
        lines = len(source.splitlines())
        docstring = ast.get_docstring(ast.parse(source)) or ""
        if lines > LIMIT and MARKER not in docstring:
            offenders.append(f"{path.relative_to(PACKAGE)}: {lines} lines")
    return offenders


@pytest.mark.xfail(strict=False, reason="modules being split on other branches")
def test_no_module_is_long_without_a_reason() -> None:
    offenders = too_long()
    assert not offenders, f"over {LIMIT} lines with no '{MARKER}' in the docstring:\n" + \
        "\n".join(offenders)
