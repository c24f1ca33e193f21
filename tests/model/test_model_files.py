"""Every model file under models/ loads: each netlist parses and flattens to a DAE, each
scenario, unit and rig loads with checked parameter values, and each parameter file parses.

The files are found by globbing, so a new file is covered with no edit here. Loading is
parse plus flattening (no simulation, no kernel), a few seconds for the whole folder.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from hemofmu.model import load_model
from hemofmu.model.loading import dae_of_netlist
from hemofmu.model.parameters import load_parameter_file
from hemofmu.model.scenarios import load_scenario, models_root

MODELS = models_root()
# scenario-like files: load_model(name, folder)
RUNNABLE_FOLDERS = ("scenarios", "units", "rigs", "benches")
NETLISTS = sorted(MODELS.glob("*.toml"))  # parts/ and blocks/ are reached through these
RUNNABLE = sorted((folder, path.stem) for folder in RUNNABLE_FOLDERS
                  for path in (MODELS / folder).glob("*.toml"))


def netlist_of(run: tuple[str, str]) -> str:
    """The netlist file a scenario, unit or rig names."""
    return str(load_scenario(run[1], folder=run[0]).netlist)


def netlists_of_runnables() -> set[Path]:
    """The netlists the scenarios, units and rigs name (flattened when those load)."""
    return {Path(netlist_of(run)).resolve() for run in RUNNABLE}


BY_NETLIST = sorted(RUNNABLE, key=netlist_of)  # those sharing a netlist flatten it once
# a netlist no runnable file names is flattened on its own; the others when their runs load
UNUSED_NETLISTS = [path for path in NETLISTS if path.resolve() not in netlists_of_runnables()]
PARAMETER_FILES = sorted((MODELS / "parameters").glob("*.toml"))


def test_the_globs_find_the_model_files() -> None:
    assert len(NETLISTS) >= 10
    assert {folder for folder, _ in RUNNABLE} == set(RUNNABLE_FOLDERS)
    assert ("rigs", "polvad_rig") in RUNNABLE
    assert len(PARAMETER_FILES) >= 5


def test_every_netlist_no_run_names_flattens() -> None:
    for path in UNUSED_NETLISTS:
        dae = dae_of_netlist(path)
        assert dae.x_names and dae.p_names, path


@pytest.mark.parametrize(("folder", "name"), BY_NETLIST, ids=lambda value: str(value))
def test_every_scenario_unit_and_rig_loads(folder: str, name: str) -> None:
    model = load_model(name, folder=folder)
    assert len(model.parameters) == len(model.dae.p_names)
    assert model.dae.violated(model.parameters) is None


@pytest.mark.parametrize("path", PARAMETER_FILES, ids=lambda path: path.stem)
def test_every_parameter_file_parses(path: Path) -> None:
    assert load_parameter_file(path)


def referenced(pattern: str) -> set[str]:
    """Names captured by `pattern` in the netlists and blocks."""
    texts = [path.read_text() for path in [*NETLISTS, *(MODELS / "blocks").glob("*.toml")]]
    return {name for text in texts for name in re.findall(pattern, text)}


def test_every_block_and_part_is_used_by_a_netlist() -> None:
    blocks = {path.stem for path in (MODELS / "blocks").glob("*.toml")}
    parts = {f"parts/{path.stem}" for path in (MODELS / "parts").glob("*.toml")}
    assert blocks <= referenced(r'template\s*=\s*"([^"]+)"')
    assert parts <= referenced(r'"(parts/[^"]+)"')
