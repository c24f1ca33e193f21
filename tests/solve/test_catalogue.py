"""The index catalogue: one record per summary key, read by the summary, the locked
references, the studies and the tables; a new index is one entry, a new output symbol one
line of a netlist."""

from __future__ import annotations

import csv
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from hemofmu.model import load_model
from hemofmu.model.scenarios import scenario_names
from hemofmu.output import plots
from hemofmu.output.locked import load_locked
from hemofmu.run.scenario import run_scenario
from hemofmu.run.writing import write_run
from hemofmu.solve.beat_statistics import MAXIMUM, MEAN, MINIMUM
from hemofmu.solve.catalogue import (
    CATALOGUE,
    HEART_PHASE,
    INDEX_GROUPS,
    INDICES,
    RUN,
    UNITS,
    index_record,
)
from hemofmu.solve.indices import check_index_groups

ROOT = Path(__file__).parents[2]


def test_every_record_has_a_unique_key_a_known_unit_and_group() -> None:
    assert len(CATALOGUE) == len(INDICES)
    for record in INDICES:
        assert record.unit in UNITS or record.unit == "", record.key
        assert record.group in (RUN, *INDEX_GROUPS), record.key
        assert record.label and record.label != record.key, record.key
    with pytest.raises(KeyError, match="not in the index catalogue"):
        index_record("no_such_index")


def test_the_locked_files_hold_the_catalogue_tolerances() -> None:
    """Every locked index of every scenario: its catalogue record, tolerance as stored."""
    for name, entries in load_locked(ROOT / "tests" / "reference").items():
        for key, entry in entries.items():
            record = index_record(key)
            assert record.locked, (name, key)
            if "atol" in entry:
                assert entry["atol"] == record.lock_atol, (name, key)


def test_an_index_of_one_signal_has_that_signals_unit() -> None:
    """A mean, maximum or minimum of one signal is in the signal's unit (from the netlist)."""
    units = load_model("bivad").dae.units
    for record in INDICES:
        if record.statistic in (MEAN, MAXIMUM, MINIMUM) and len(record.signals) == 1:
            assert units[record.signals[0]] == record.unit, record.key


@pytest.mark.parametrize("name", scenario_names())
def test_every_scenario_offers_the_heart_phase_and_its_index_signals(name: str) -> None:
    model = load_model(name)
    check_index_groups(model)
    assert model.dae.symbols[HEART_PHASE] == model.dae.heart_phase


NEW_INDEX = """
import numpy as np
import hemofmu.solve.catalogue as catalogue
from hemofmu.solve.beat_statistics import MEAN

record = catalogue.IndexRecord("lv_mean_pressure_mmhg", "LV mean pressure", "mmHg", "heart",
                               ("P_lv",), MEAN)
catalogue.INDICES += (record,)                      # the one edit: a new entry
catalogue.CATALOGUE[record.key] = record

from pathlib import Path
from hemofmu.errors import InputError
from hemofmu.model import load_model
from hemofmu.output.locked import locked_entries
from hemofmu.solve.indices import summarize
from hemofmu.solve.result import Result
from hemofmu.studies.calibration_targets import load_targets
from hemofmu.studies.study_options import checked_indices
from hemofmu.studies.index_derivatives import available_indices

t = np.linspace(0.0, 4.0, 4001)
signals = {name: np.ones_like(t) for name in ("Q_ao", "V_lv", "P_lv", "V_rv", "Q_pu", "P_as",
                                              "P_la", "P_ra", "P_ap", "V_total")}
signals["P_lv"] = 40.0 + 30.0 * np.sin(2 * np.pi * t)
summary = summarize(Result(t, signals, {}, [0.0, 1.0, 2.0, 3.0, 4.0], True, 0.0), ("heart",))
assert abs(summary["lv_mean_pressure_mmhg"] - 40.0) < 1e-9, summary
assert locked_entries(summary)["lv_mean_pressure_mmhg"]["atol"] == 0.05
dae = load_model("normal").dae
assert "lv_mean_pressure_mmhg" in available_indices(dae)     # differentiable: a mean
assert checked_indices(("lv_mean_pressure_mmhg",)) == ("lv_mean_pressure_mmhg",)
path = Path("targets.toml")
target = '[targets]\\nlv_mean_pressure_mmhg = {{ value = 40.0, unit = "{}", sigma = 1.0 }}\\n'
path.write_text(target.format("mmHg"))
assert load_targets(path, dae).keys == ["lv_mean_pressure_mmhg"]
path.write_text(target.format("ml"))
try:
    load_targets(path, dae)
    raise SystemExit("a wrong unit was accepted")
except InputError as exc:
    assert "expected 'mmHg'" in str(exc), exc
print("ok")
"""


def test_a_new_index_is_one_catalogue_entry(tmp_path: Path) -> None:
    """Added to INDICES alone, an index is in the summary, locked with its unit's tolerance,
    differentiated, a study index and a calibration target with its unit checked."""
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(NEW_INDEX)], cwd=tmp_path,
                          capture_output=True, text=True, check=False)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr


def test_a_new_output_symbol_reaches_the_csv_and_the_plots(models_copy: Path, edit,
                                                           monkeypatch, tmp_path: Path) -> None:
    """One line in [outputs] puts a signal into timeseries.csv, one name in a [plots] panel
    into the figure; no code changes."""
    netlist = models_copy / "circulation.toml"
    edit(netlist, 'P_vp = "PVC.veins.p"\n', 'P_vp = "PVC.veins.p"\nP_pp = "PAC.periphery.p"\n')
    edit(netlist, '"right heart" = ["P_rv", "P_ap", "P_ra"]',
         '"right heart" = ["P_rv", "P_ap", "P_ra", "P_pp"]')
    drawn: dict[str, list[str]] = {}
    finish = plots.finish

    def recording_finish(fig, axes, path, legend_loc="upper right") -> None:
        drawn[path.name] = [line.get_label() for ax in axes for line in ax.get_lines()]
        finish(fig, axes, path, legend_loc)

    monkeypatch.setattr(plots, "finish", recording_finish)
    run = run_scenario("normal", duration=1.7, show_progress=False, root=models_copy,
                       solver="reference")
    write_run(tmp_path / "run", run)
    with (tmp_path / "run" / "timeseries.csv").open(newline="") as handle:
        header = next(csv.reader(handle))
    assert header[header.index("P_vp") + 1] == "P_pp"
    assert "P_pp" in drawn["waveforms.png"]
    assert (tmp_path / "run" / "waveforms.png").stat().st_size > 10_000


def test_a_panel_naming_no_output_is_refused(models_copy: Path, edit) -> None:
    from hemofmu.errors import InputError

    edit(models_copy / "circulation.toml", '"valve flow" = ["Q_ao",', '"valve flow" = ["Q_xx",')
    with pytest.raises(InputError, match=r"plots\.waveforms\.valve flow.*'Q_xx'"):
        load_model("normal", models_copy)


def test_the_report_and_the_cli_show_labels_units_and_the_units_decimals() -> None:
    from types import SimpleNamespace

    from hemofmu.cli import format_table
    from hemofmu.demo.report import index_table

    summary = {"cardiac_output_l_min": 5.1712, "lv_ejection_fraction": 0.56512,
               "aortic_mean_mmhg": 91.708, "periodic_steady_state": True, "beats_simulated": 12}
    table = index_table({"normal": SimpleNamespace(summary=summary),
                         "empty": SimpleNamespace(summary={})}).splitlines()
    assert "| cardiac output, L/min | 5.17 |  |" in table
    assert "| LV ejection fraction | 0.565 |  |" in table
    assert "| periodic steady state | yes |  |" in table
    assert "| beats simulated | 12 |  |" in table
    assert not any("_mmhg" in line or "_l_min" in line for line in table)
    text = format_table(summary)
    assert "aortic mean" in text and "91.7 mmHg" in text
