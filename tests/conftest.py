"""Shared fixtures: the models folder, a writable copy of it, one closed-loop run per scenario."""

from __future__ import annotations

import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from hemofmu.runner import Run, run_scenario
from hemofmu.scenarios import models_root


def replace_once(path: Path, old: str, new: str) -> None:
    """Replace `old` by `new` in a text file; `old` must occur exactly once."""
    text = path.read_text()
    assert text.count(old) == 1, f"{old!r} occurs {text.count(old)} times in {path}"
    path.write_text(text.replace(old, new))


@pytest.fixture(scope="session")
def models_dir() -> Path:
    """The checked-in models/ folder (read only)."""
    return models_root()


@pytest.fixture
def models_copy(tmp_path: Path) -> Path:
    """A private copy of models/ to make bad variants in."""
    target = tmp_path / "models"
    shutil.copytree(models_root(), target)
    return target


@pytest.fixture
def edit() -> Callable[[Path, str, str], None]:
    """`edit(path, old, new)`: replace one exact occurrence of `old` in a file."""
    return replace_once


@pytest.fixture(scope="session")
def normal_run() -> Run:
    """The healthy scenario simulated to periodic steady state."""
    return run_scenario("normal", show_progress=False)


@pytest.fixture(scope="session")
def lhf_run() -> Run:
    """Left heart failure simulated to periodic steady state."""
    return run_scenario("lhf", show_progress=False)


@pytest.fixture(scope="session")
def rhf_run() -> Run:
    """Right heart failure simulated to periodic steady state."""
    return run_scenario("rhf", show_progress=False)


@pytest.fixture(scope="session")
def cso_run() -> Run:
    """Coronary sinus occlusion simulated to periodic steady state."""
    return run_scenario("cso", show_progress=False)


ASSISTED = ("lvad", "lvad_start", "rvad", "lvad_co", "lvad_counter", "lvad_apex", "bivad")


@pytest.fixture(scope="session")
def assisted() -> dict[str, Run]:
    """The pump scenarios through their compiled FMUs, to periodic steady state."""
    return {name: run_scenario(name, show_progress=False, solver="fmu") for name in ASSISTED}
