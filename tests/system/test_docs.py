"""Every Python block and every console example of README.md and docs/**/*.md runs as written,
so an example in the documentation cannot break unseen.

A fenced ```python block runs with exec in a fresh folder (holding `normal.fmu` when the block
opens it); a fenced ```console block runs each `$ hemofmu ...` line through the CLI in that
folder, expects exit code 0, and expects every other line of the block (whitespace
normalised) in what the commands print. A comment line just before the fence marks a block:
`<!-- slow -->` puts it in the slow tier, `<!-- no-test: REASON -->` leaves it out (a Python
block is then still compiled). Plain ``` blocks are listings, not examples.
"""

from __future__ import annotations

import re
import shlex
import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest

from hemofmu.cli import main

ROOT = Path(__file__).parents[2]
PAGES = (ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md")))
FENCE = re.compile(r"((?:^<!--[^\n]*-->\n)*)^```(python|console)\n(.*?)^```", re.S | re.M)
NO_TEST = re.compile(r"<!-- no-test: (.+?) -->")


@dataclass(frozen=True)
class Block:
    """One fenced example: its page and line, language, text and marks."""

    page: Path
    line: int
    language: str
    text: str
    slow: bool
    skip_reason: str | None

    @property
    def name(self) -> str:
        """page:line, for test ids and tracebacks."""
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def blocks_of(page: Path) -> list[Block]:
    """The fenced python and console blocks of a Markdown page, with their marks."""
    text = page.read_text()
    found = []
    for match in FENCE.finditer(text):
        marks, language, body = match.groups()
        reason = NO_TEST.search(marks)
        found.append(Block(page, text.count("\n", 0, match.start(2)) + 1, language, body,
                           "<!-- slow -->" in marks, reason.group(1) if reason else None))
    return found


BLOCKS = [block for page in PAGES for block in blocks_of(page)]


def params(language: str) -> list:
    """The blocks of one language as pytest params: slow ones marked, left-out ones skipped."""
    chosen = []
    for block in BLOCKS:
        if block.language != language:
            continue
        marks = [pytest.mark.slow] if block.slow else []
        if block.skip_reason:
            marks.append(pytest.mark.skip(reason=block.skip_reason))
        chosen.append(pytest.param(block, id=block.name, marks=marks))
    return chosen


def normalised(text: str) -> str:
    """`text` with every run of whitespace one space."""
    return " ".join(text.split())


def test_the_readme_and_the_docs_have_examples() -> None:
    readme = [b for b in BLOCKS if b.page.name == "README.md"]
    assert {b.language for b in readme} == {"python", "console"}
    assert len([b for b in BLOCKS if b.page.parent != ROOT]) >= 10


def test_a_left_out_python_block_still_compiles() -> None:
    left_out = [b for b in BLOCKS if b.skip_reason and b.language == "python"]
    for block in left_out:
        compile(block.text, block.name, "exec")


def test_the_markers_are_read() -> None:
    page = ROOT / "docs" / "architecture" / "add-component.md"
    marked = [b for b in blocks_of(page) if b.skip_reason]
    assert marked and "registers a component" in marked[0].skip_reason


@pytest.fixture(scope="session")
def normal_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`normal.fmu`, built once for the blocks that open it."""
    path = tmp_path_factory.mktemp("fmu") / "normal.fmu"
    assert main(["build-fmu", "normal", "--out", str(path)]) == 0
    return path


@pytest.mark.parametrize("block", params("python"))
def test_python_block_runs(block: Block, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                           request: pytest.FixtureRequest) -> None:
    monkeypatch.chdir(tmp_path)
    if "normal.fmu" in block.text:
        shutil.copy(request.getfixturevalue("normal_fmu"), "normal.fmu")
    exec(compile(block.text, block.name, "exec"), {"__name__": "__docs__"})


@pytest.mark.parametrize("block", params("console"))
def test_console_example_runs(block: Block, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                              capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.chdir(tmp_path)
    lines = block.text.splitlines()
    commands = [line[2:] for line in lines if line.startswith("$ ")]
    expected = [normalised(line) for line in lines if line.strip() and not line.startswith("$ ")]
    assert commands, f"{block.name}: a console block holds at least one `$ ` command"
    for command in commands:
        program, *args = shlex.split(command)
        assert program == "hemofmu", f"{block.name}: only hemofmu commands run as examples"
        assert main(args) == 0, f"{block.name}: {command}"
    printed = normalised(capsys.readouterr().out)
    missing = [line for line in expected if line not in printed]
    assert missing == [], f"{block.name}: not printed"
