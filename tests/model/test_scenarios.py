"""Scenario files: base + overrides + events, `extends`, and bad input naming file and key."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from hemofmu.errors import InputError
from hemofmu.model import load_model
from hemofmu.model.scenarios import load_scenario, scenario_names

EMAX_LV = 'Emax_lv = { value = 0.8, unit = "mmHg/ml", source = "PARAMETERS.md s.3 (L)" }'
BASE_SETS = 'parameters = ["Ursino1998", "Coronary"]'


def scenario_file(root: Path, name: str) -> Path:
    return root / "scenarios" / f"{name}.toml"


def write_scenario(root: Path, name: str, text: str) -> Path:
    path = scenario_file(root, name)
    path.write_text(text)
    return path


def load_error(root: Path, name: str) -> InputError:
    with pytest.raises(InputError) as info:
        load_model(name, root)
    return info.value


def test_scenario_names() -> None:
    assert {"normal", "lhf", "rhf", "cso"} <= set(scenario_names())
    assert scenario_names() == sorted(scenario_names())


def test_normal_scenario(models_dir: Path) -> None:
    scenario = load_scenario("normal")
    assert scenario.name == "normal"
    assert scenario.duration == 120.0
    assert scenario.netlist == models_dir / "circulation.toml"
    assert scenario.parameter_files == (models_dir / "parameters" / "Ursino1998.toml",
                                        models_dir / "parameters" / "Coronary.toml")
    assert scenario.overrides == {}
    assert scenario.events == ()
    assert "Healthy" in scenario.description


def test_lhf_overrides_through_aliases_and_full_names() -> None:
    normal, lhf = load_model("normal"), load_model("lhf")
    assert lhf.value("Emax_lv") == 0.8
    assert lhf.value("LH.ventricle.Emax") == 0.8
    assert lhf.value("LH.ventricle.V0") == 40.0
    assert lhf.value("blood_volume") == 5700.0
    changed = {name for name, a, b in zip(normal.dae.p_names, normal.parameters,
                                           lhf.parameters, strict=True) if a != b}
    assert changed == {"LH.ventricle.Emax", "LH.ventricle.V0", "blood_volume"}


def test_rhf_overrides() -> None:
    rhf = load_model("rhf")
    assert rhf.value("Emax_rv") == pytest.approx(0.30)
    assert rhf.value("Emax_lv") == 2.95
    assert rhf.value("blood_volume") == 6000.0
    assert rhf.scenario.duration == 150.0


def test_unknown_scenario(models_copy: Path) -> None:
    error = load_error(models_copy, "nosuch")
    path = scenario_file(models_copy, "nosuch")
    assert error.source == str(path)
    assert error.key == "nosuch"
    assert str(path) in str(error)
    assert "unknown scenario" in error.message
    assert "normal" in error.message


def test_unknown_key_in_scenario(models_copy: Path) -> None:
    path = scenario_file(models_copy, "normal")
    path.write_text(path.read_text() + "durration = 5.0\n")
    error = load_error(models_copy, "normal")
    assert (error.source, error.key) == (str(path), "durration")


@pytest.mark.parametrize(("new", "word"), [
    (EMAX_LV.replace('"mmHg/ml"', '"mmHg"'), "unit"),
    (EMAX_LV.replace('unit = "mmHg/ml", ', ""), "unit"),
    (EMAX_LV.replace("0.8", "nan"), "finite"),
    (EMAX_LV.replace("0.8", "-inf"), "finite"),
    (EMAX_LV.replace("0.8", "0.0"), "> 0"),
    (EMAX_LV.replace("0.8", "-0.8"), "> 0"),
    (EMAX_LV.replace("0.8", '"weak"'), "number"),
])
def test_bad_override(models_copy: Path, edit: Callable, new: str, word: str) -> None:
    path = scenario_file(models_copy, "lhf")
    edit(path, EMAX_LV, new)
    error = load_error(models_copy, "lhf")
    assert (error.source, error.key) == (str(path), "Emax_lv")
    assert word in error.message
    assert str(path) in str(error)


def test_override_of_unknown_parameter(models_copy: Path, edit: Callable) -> None:
    path = scenario_file(models_copy, "lhf")
    edit(path, EMAX_LV, EMAX_LV.replace("Emax_lv", '"LH.ventricle.Emaxx"'))
    error = load_error(models_copy, "lhf")
    assert (error.source, error.key) == (str(path), "LH.ventricle.Emaxx")
    assert "unknown parameter" in error.message


@pytest.mark.parametrize("duration", ["-1.0", "0", '"long"', "true"])
def test_bad_duration(models_copy: Path, edit: Callable, duration: str) -> None:
    path = scenario_file(models_copy, "normal")
    edit(path, "duration = 120.0", f"duration = {duration}")
    error = load_error(models_copy, "normal")
    assert (error.source, error.key) == (str(path), "duration")


@pytest.mark.parametrize("replacement", [
    "", "parameters = []\n", 'parameters = ["Ursino1998", 3]\n',
    "parameters = 3\n",
])
def test_missing_base_parameter_set(models_copy: Path, edit: Callable, replacement: str) -> None:
    path = scenario_file(models_copy, "normal")
    edit(path, BASE_SETS + "\n", replacement)
    error = load_error(models_copy, "normal")
    assert (error.source, error.key) == (str(path), "parameters")


@pytest.mark.parametrize(("sets", "unknown"), [
    ('["Ursino1999", "Coronary"]', "Ursino1999"),
    ('["Ursino1998", "Coronari"]', "Coronari"),
    ('"Ursino1999"', "Ursino1999"),
])
def test_unknown_base_parameter_set(models_copy: Path, edit: Callable, sets: str,
                                    unknown: str) -> None:
    edit(scenario_file(models_copy, "normal"), BASE_SETS, f"parameters = {sets}")
    error = load_error(models_copy, "normal")
    assert error.source == str(models_copy / "parameters" / f"{unknown}.toml")
    assert "not found" in error.message


def test_single_base_parameter_set_as_a_string(models_copy: Path, edit: Callable) -> None:
    """`parameters = "NAME"` is a one-file list: here the coronary values then are missing."""
    edit(scenario_file(models_copy, "normal"), BASE_SETS, 'parameters = "Ursino1998"')
    assert load_scenario("normal", models_copy).parameter_files == (
        models_copy / "parameters" / "Ursino1998.toml",)
    error = load_error(models_copy, "normal")
    assert error.source == str(models_copy / "parameters" / "Ursino1998.toml")
    assert error.key.startswith("CC.")
    assert "missing" in error.message


def test_parameter_set_in_two_base_files(models_copy: Path) -> None:
    folder = models_copy / "parameters"
    coronary = folder / "Coronary.toml"
    coronary.write_text(coronary.read_text() + '\n[values.pacemaker]\n'
                        'HR = { value = 80.0, unit = "1/min" }\n')
    error = load_error(models_copy, "normal")
    assert (error.source, error.key) == (str(coronary), "pacemaker.HR")
    assert str(folder / "Ursino1998.toml") in error.message


def test_unknown_netlist(models_copy: Path) -> None:
    path = scenario_file(models_copy, "normal")
    path.write_text('netlist = "nowhere"\n' + path.read_text())
    error = load_error(models_copy, "normal")
    assert error.source == str(models_copy / "nowhere.toml")


def test_malformed_scenario(models_copy: Path) -> None:
    path = write_scenario(models_copy, "broken", 'parameters = "Ursino1998\n')
    error = load_error(models_copy, "broken")
    assert error.source == str(path)
    assert "malformed TOML" in error.message


def test_extends_inherits_and_overrides(models_copy: Path) -> None:
    write_scenario(models_copy, "lhf_fast", 'extends = "lhf"\ndescription = "faster"\n'
                   '[overrides]\nHR = { value = 90.0, unit = "1/min" }\n')
    model = load_model("lhf_fast", models_copy)
    assert model.value("HR") == 90.0
    assert model.value("Emax_lv") == 0.8
    assert model.value("blood_volume") == 5700.0
    assert model.scenario.duration == 150.0
    assert model.scenario.parameter_files[0].name == "Ursino1998.toml"
    assert "lhf_fast" in scenario_names(models_copy)


def test_circular_extends(models_copy: Path) -> None:
    write_scenario(models_copy, "ping", 'extends = "pong"\n')
    write_scenario(models_copy, "pong", 'extends = "ping"\n')
    error = load_error(models_copy, "ping")
    assert error.key == "extends"
    assert "circular" in error.message


def test_extends_unknown_scenario(models_copy: Path) -> None:
    write_scenario(models_copy, "orphan", 'extends = "nobody"\n')
    error = load_error(models_copy, "orphan")
    assert error.key == "nobody"
    assert error.source == str(scenario_file(models_copy, "nobody"))


EVENTS = '''extends = "normal"
[[events]]
time = 20.0
parameter = "HR"
value = 100.0
unit = "1/min"
[[events]]
time = 10.0
parameter = "SAC.splanchnic_resistance.R"
value = 4.0
unit = "mmHg*s/ml"
'''


def test_events_are_parsed_and_sorted(models_copy: Path) -> None:
    write_scenario(models_copy, "stress", EVENTS)
    model = load_model("stress", models_copy)
    assert [(e.time, e.name, e.entry.value) for e in model.events] == [
        (10.0, "SAC.splanchnic_resistance.R", 4.0), (20.0, "HR", 100.0)]
    assert model.value("HR") == 75.0


@pytest.mark.parametrize(("old", "new", "key", "word"), [
    ('unit = "1/min"', 'unit = "Hz"', "HR", "unit"),
    ("value = 100.0", "value = nan", "HR", "finite"),
    ("value = 4.0", "value = -4.0", "SAC.splanchnic_resistance.R", "> 0"),
    ('parameter = "HR"', 'parameter = "HRR"', "HRR", "unknown parameter"),
    ("time = 20.0", "time = -1.0", "events[0].time", ">= 0"),
    ('unit = "1/min"\n', "", "events[0]", "needs"),
])
def test_bad_event(models_copy: Path, old: str, new: str, key: str, word: str) -> None:
    path = write_scenario(models_copy, "stress", EVENTS.replace(old, new))
    error = load_error(models_copy, "stress")
    assert error.source == str(path)
    assert key in error.key
    assert word in error.message
