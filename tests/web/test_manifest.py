"""What the page is told about the models (hemofmu.web.manifest), from the one source of each."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from hemofmu.cli import main
from hemofmu.codegen.build import fmu_table
from hemofmu.fmu.kernel_fmu import kernel_spec
from hemofmu.model import load_model
from hemofmu.web.build import module_digest
from hemofmu.web.manifest import control_names, module_table, scenario_record
from hemofmu.web.site import site_modules


def test_the_module_table_is_the_fmu_variable_table() -> None:
    spec = kernel_spec(load_model("lvad"))
    table = module_table(spec)
    fmu = fmu_table(spec)
    assert [(v["name"], v["vr"], v["unit"]) for v in table["variables"]] == \
        [(v.name, v.vr, v.unit) for v in fmu]
    heart_rate = next(v for v in table["variables"] if v["name"] == "HR")
    assert (heart_rate["min"], heart_rate["max"], heart_rate["unit"]) == (20.0, 300.0, "1/min")
    unbounded = next(v for v in table["variables"] if v["name"] == "P_as")
    assert unbounded["min"] is None and unbounded["max"] is None  # JSON has no infinity


@pytest.mark.parametrize(("scenario", "controls"), [
    ("normal", ["HR", "Emax_lv", "Emax_rv", "blood_volume"]),
    ("lvad", ["HR", "Emax_lv", "Emax_rv", "blood_volume", "P_max", "P_min", "SYS", "BPM"]),
    ("lvad_co", ["HR", "Emax_lv", "Emax_rv", "blood_volume", "P_max", "P_min", "SYS"]),
    ("bivad", ["HR", "Emax_lv", "Emax_rv", "blood_volume", "P_max", "P_min", "SYS", "BPM",
               "P_max_rvad", "P_min_rvad", "SYS_rvad", "BPM_rvad"]),
])
def test_the_controls_are_the_heart_and_every_pump_driver(scenario: str,
                                                          controls: list[str]) -> None:
    assert control_names(load_model(scenario).dae) == controls


def test_a_scenario_carries_its_values_and_timed_events() -> None:
    model = load_model("lvad_start")
    record = scenario_record(model, "hemofmu_circulation_lvad")
    assert len(record["values"]) == len(model.dae.p_names)
    assert record["values"]["P_max"] == 0.0  # the override; the event switches the pump on
    assert record["events"] == [{"time": 30.0, "name": "P_max", "value": 200.0},
                                {"time": 30.0, "name": "P_min", "value": -40.0}]
    assert "LVAD.monitor.stroke_volume_beat" in record["beat_outputs"]
    assert math.isfinite(record["duration"])


def test_scenarios_of_one_netlist_share_one_module() -> None:
    models = [load_model(name) for name in ("lhf", "normal", "lvad", "cso")]
    modules = site_modules(models)
    assert [(m.spec.identifier, m.scenarios) for m in modules] == [
        ("hemofmu_circulation", ("lhf", "normal", "cso")),
        ("hemofmu_circulation_lvad", ("lvad",))]
    # the module's cache key: the FMU's sources but the parameter values
    assert module_digest(kernel_spec(models[0])) == module_digest(kernel_spec(models[1]))
    assert module_digest(kernel_spec(models[0])) != module_digest(kernel_spec(models[2]))


def test_an_unknown_scenario_is_refused_before_anything_is_written(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "site"
    assert main(["web", "normal", "no_such_scenario", "--out", str(out)]) == 2
    assert "no_such_scenario" in capsys.readouterr().err
    assert not out.exists()
