"""The page's JavaScript API (static/model.js) on a real module, in node: names, units,
bounds and state from the variable table; the scenario's events at their times."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import pytest

from hemofmu.web.site import STATIC

pytestmark = pytest.mark.skipif(shutil.which("node") is None, reason="needs node")

SCRIPT = """
const path = require("path");
const fs = require("fs");
const { HemoModel, ScenarioRun } = require(path.join(process.argv[2], "model.js"));
const folder = process.argv[2];
const site = JSON.parse(fs.readFileSync(path.join(folder, "site.json")));
const scenario = site.scenarios.find((s) => s.name === "normal");
const modules = path.join(folder, "modules");
const table = JSON.parse(fs.readFileSync(path.join(modules, scenario.module + ".json")));
const attempt = (work) => { try { work(); return "accepted"; } catch (e) { return e.message; } };
HemoModel.create(require(path.join(modules, scenario.module + ".js")), table).then((model) => {
  const run = new ScenarioRun(model, scenario);
  run.start({}, true);
  const out = {};
  out.unknown = attempt(() => model.get("P_nowhere"));
  out.wrongUnit = attempt(() => model.set("HR", 70, "mmHg"));
  out.rightUnit = attempt(() => model.set("HR", 70, "1/min"));
  out.aboveMax = attempt(() => model.set("HR", 1000));
  out.notFinite = attempt(() => model.set("Emax_lv", NaN));
  out.fixed = attempt(() => model.set("blood_volume", 5000));
  out.hrAfter = model.get("HR");
  run.advanceTo(1.0);
  const saved = model.save();
  run.advanceTo(2.0);
  out.first = Array.from(model.getMany(["P_as", "V_lv", "solver.steps"]));
  model.restore(saved);
  out.restoredTime = model.time;
  run.advanceTo(2.0);
  out.again = Array.from(model.getMany(["P_as", "V_lv", "solver.steps"]));
  model.release(saved);
  console.log(JSON.stringify(out));
});
"""


def test_the_api_checks_names_units_and_bounds_and_restores_state(site: Path,
                                                                  tmp_path: Path) -> None:
    script = tmp_path / "api.js"
    script.write_text(SCRIPT)
    found = subprocess.run(["node", str(script), str(site)], capture_output=True, text=True,
                           check=True)
    out = json.loads(found.stdout)
    assert "P_nowhere: no such variable in hemofmu_circulation" in out["unknown"]
    assert out["wrongUnit"] == "HR: unit mmHg given, the model's is 1/min"
    assert out["rightUnit"] == "accepted" and out["hrAfter"] == 70.0
    assert "HR = 1000 exceeds its maximum 300" in out["aboveMax"]
    assert "Emax_lv = nan is not finite" in out["notFinite"]
    assert "blood_volume is fixed after initialization" in out["fixed"]
    assert out["restoredTime"] == 1.0
    assert out["again"] == out["first"]  # bit for bit after restoring the state


def test_the_static_files_name_no_model_variable() -> None:
    """The page's code reads every model name from site.json and the tables."""
    code = {path.name: path.read_text() for path in STATIC.glob("*.js")}
    for symbol in ("P_lv", "P_as", "Q_ao", "V_lv", "Q_out", "Emax_lv", "P_max", "R_ven",
                   "phi_heart", "blood_volume"):
        assert not [name for name, text in code.items() if symbol in text], symbol
