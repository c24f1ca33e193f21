"""Shared fixtures: the models folder, a writable copy of it, one closed-loop run per scenario.

The tests keep their compiled kernels in the checkout's own cache, `.cache/kernels` beside
pyproject.toml (ignored by git): kernels compile once across runs, and the user's cache
($HEMOFMU_CACHE or ~/.cache/hemofmu) is never read or written. It is set here, before any
test builds a kernel; a test that needs a private cache sets HEMOFMU_CACHE to a tmp_path.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from hemofmu.model.scenarios import models_root
from hemofmu.run.scenario import Run, run_scenario


def checkout_root() -> Path:
    """The folder holding pyproject.toml above this file."""
    here = Path(__file__).resolve()
    return next(folder for folder in here.parents if (folder / "pyproject.toml").exists())


TEST_CACHE = checkout_root() / ".cache" / "kernels"
os.environ["HEMOFMU_CACHE"] = str(TEST_CACHE)  # read when a kernel is looked up, not on import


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


def scenario_fixture(name: str, solver: str) -> Callable[[], Run]:
    """A session fixture: scenario `name` run to periodic steady state with `solver`."""
    def run() -> Run:
        return run_scenario(name, show_progress=False, solver=solver)
    run.__doc__ = f"{name} to periodic steady state ({solver})"
    return pytest.fixture(scope="session")(run)


# the fast tier runs the compiled kernel; `*_reference` (IDAS) serve the slow tier
normal_run = scenario_fixture("normal", "kernel")
lhf_run = scenario_fixture("lhf", "kernel")
rhf_run = scenario_fixture("rhf", "kernel")
cso_run = scenario_fixture("cso", "kernel")
normal_atrial_run = scenario_fixture("normal_atrial", "kernel")
normal_reference = scenario_fixture("normal", "reference")
lhf_reference = scenario_fixture("lhf", "reference")
rhf_reference = scenario_fixture("rhf", "reference")
cso_reference = scenario_fixture("cso", "reference")
ASSISTED = ("lvad", "lvad_start", "rvad", "lvad_co", "lvad_counter", "lvad_apex", "bivad")


@pytest.fixture(scope="session")
def assisted() -> dict[str, Run]:
    """The pump scenarios through their compiled kernels, to periodic steady state."""
    return {name: run_scenario(name, show_progress=False) for name in ASSISTED}


@pytest.fixture(scope="session")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """What `hemofmu web normal lvad --out DIR` writes (two netlists' WebAssembly modules,
    from the test cache): the page of the browser tests (tests/web)."""
    from hemofmu.web.site import write_site

    folder = tmp_path_factory.mktemp("site")
    write_site(["normal", "lvad"], folder)
    return folder
