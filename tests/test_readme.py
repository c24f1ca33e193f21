"""Every Python code block of the README runs as written (in a folder holding the
`normal.fmu` that its FMI example opens), so a README example cannot break unseen."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from hemofmu.cli import main

README = Path(__file__).parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_the_readme_has_python_examples() -> None:
    assert len(BLOCKS) >= 2


@pytest.mark.slow
@pytest.mark.parametrize("number", range(len(BLOCKS)))
def test_readme_block_runs(number: int, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    if "normal.fmu" in BLOCKS[number]:
        assert main(["build-fmu", "normal", "--out", "normal.fmu"]) == 0
    exec(compile(BLOCKS[number], f"README.md python block {number + 1}", "exec"), {})
