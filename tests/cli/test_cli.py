"""The `hemofmu` command: listing, simulating into a folder, and bad input (exit code 2)."""

from __future__ import annotations

import csv
import itertools
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from conftest import checkout_root

import hemofmu.model.scenarios
from hemofmu.cli import main
from hemofmu.output.locked import load_locked

SUMMARY_KEYS = {
    "heart_rate_bpm", "cardiac_output_l_min", "stroke_volume_ml", "lv_ejection_fraction",
    "lv_edv_ml", "lv_esv_ml", "rv_ejection_fraction", "aortic_systolic_mmhg",
    "aortic_diastolic_mmhg", "aortic_mean_mmhg", "la_mean_mmhg", "ra_mean_mmhg",
    "pa_systolic_mmhg", "pa_diastolic_mmhg", "pa_mean_mmhg", "blood_volume_ml",
    "blood_volume_drift_ml", "periodic_steady_state", "beats_simulated",
    "coronary_flow_ml_min", "coronary_diastolic_fraction", "coronary_venous_mean_mmhg",
    "coronary_venous_max_mmhg", "capillary_to_vein_min_ml_s",
}
CSV_HEADER = ["t", "P_lv", "V_lv", "P_rv", "V_rv", "P_la", "P_ra", "P_as", "P_vs", "P_ap",
              "P_vp", "Q_ao", "Q_mi", "Q_tr", "Q_pu",
              "P_lca", "P_lcx", "P_lad", "P_ven", "Q_art", "Q_lcx1", "Q_lad1", "Q_lcx2",
              "Q_lad2", "Q_ven", "Q_ex", "V_lcx", "V_lad", "V_ven", "Q_cv", "Q_sa",
              "phi_heart", "e_atrial", "open_mi", "open_ao", "open_tr", "open_pu", "V_total"]
REFERENCE = checkout_root() / "tests" / "reference"
START_TRANSIENT = 0.05  # two beats from the start: CO 2 % off the periodic steady state
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
LA_C = 'C = { value = 19.23, unit = "ml/mmHg", source = "Ursino 1998 (C_la)" }'


@pytest.fixture(scope="module")
def simulated(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("cli") / "normal"
    assert main(["simulate", "normal", "--duration", "2", "--out", str(out)]) == 0
    return out


def error_line(capsys: pytest.CaptureFixture[str]) -> str:
    """The single message printed on stderr; nothing on stdout."""
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    return lines[0]


def test_scenarios_lists_every_scenario(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["scenarios"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = [line.split()[0] for line in lines]
    assert {"normal", "lhf", "rhf"} <= set(names)
    assert any(line.startswith("lhf") and "Left heart failure" in line for line in lines)


def test_scenarios_reads_the_models_root(models_copy: Path, monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    (models_copy / "scenarios" / "extra.toml").write_text(
        'extends = "normal"\ndescription = "an extra one"\n')
    monkeypatch.setattr(hemofmu.model.scenarios, "models_root", lambda: models_copy)
    assert main(["scenarios"]) == 0
    assert "an extra one" in capsys.readouterr().out


def test_simulate_prints_the_table(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert main(["simulate", "rhf", "--duration", "1.7", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "cardiac output" in text
    assert "periodic steady state" in text
    assert str(out) in text
    assert json.loads((out / "summary.json").read_text())["scenario"] == "rhf"


def test_summary_json(simulated: Path) -> None:
    summary = json.loads((simulated / "summary.json").read_text())
    assert set(summary) >= SUMMARY_KEYS
    assert summary["scenario"] == "normal"
    assert summary["heart_rate_bpm"] == pytest.approx(75.0)
    assert summary["beats_simulated"] == 2
    assert summary["periodic_steady_state"] is False
    assert summary["blood_volume_ml"] == pytest.approx(5100.0)
    heart_rate, stroke_volume = summary["heart_rate_bpm"], summary["stroke_volume_ml"]
    assert summary["cardiac_output_l_min"] == pytest.approx(heart_rate * stroke_volume / 1000)
    locked = load_locked(REFERENCE)["normal"]["cardiac_output_l_min"]["value"]
    assert summary["cardiac_output_l_min"] == pytest.approx(locked, rel=START_TRANSIENT)


def test_summary_is_the_mean_of_the_timeseries_over_the_beats(simulated: Path) -> None:
    summary = json.loads((simulated / "summary.json").read_text())
    data = np.genfromtxt(simulated / "timeseries.csv", delimiter=",", names=True)
    beats_end = summary["beats_averaged"] * 60.0 / summary["heart_rate_bpm"]  # s
    inside = data["t"] <= beats_end + 1e-9
    t = data["t"][inside]

    def mean(column: str) -> float:
        return float(np.trapezoid(data[column][inside], t) / beats_end)

    assert summary["cardiac_output_l_min"] == pytest.approx(mean("Q_ao") * 0.06, rel=1e-6)
    assert summary["aortic_mean_mmhg"] == pytest.approx(mean("P_as"), rel=1e-6)
    assert summary["la_mean_mmhg"] == pytest.approx(mean("P_la"), rel=1e-6)


def test_timeseries_csv(simulated: Path) -> None:
    with (simulated / "timeseries.csv").open(newline="") as handle:
        rows = list(csv.reader(handle))
    assert rows[0] == CSV_HEADER
    data = [[float(v) for v in row] for row in rows[1:]]
    assert all(len(row) == len(CSV_HEADER) for row in data)
    times = [row[0] for row in data]
    assert times[0] == 0.0
    assert times[-1] == pytest.approx(2.0)
    assert all(b >= a for a, b in itertools.pairwise(times))
    assert len(data) > 900
    v_total = CSV_HEADER.index("V_total")
    assert all(abs(row[v_total] - 5100.0) < 1e-3 for row in data)


@pytest.mark.parametrize("name", ["waveforms.png", "pv_loops.png"])
def test_figures(simulated: Path, name: str) -> None:
    data = (simulated / name).read_bytes()
    assert data.startswith(PNG_SIGNATURE)
    assert len(data) > 10_000


def test_only_the_outputs_are_written(simulated: Path) -> None:
    assert sorted(p.name for p in simulated.iterdir()) == [
        "pv_loops.png", "summary.json", "timeseries.csv", "waveforms.png"]
    assert sorted(p.name for p in simulated.parent.iterdir()) == ["normal"]


def test_unknown_scenario(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "run"
    assert main(["simulate", "nosuch", "--duration", "2", "--out", str(out)]) == 2
    line = error_line(capsys)
    assert "nosuch.toml" in line
    assert "unknown scenario" in line
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("duration", ["-1", "0"])
def test_bad_duration(tmp_path: Path, capsys: pytest.CaptureFixture[str], duration: str) -> None:
    out = tmp_path / "run"
    assert main(["simulate", "normal", "--duration", duration, "--out", str(out)]) == 2
    assert "--duration" in error_line(capsys)
    assert not out.exists()


def test_bad_parameter_file(tmp_path: Path, models_copy: Path, edit: Callable,
                            monkeypatch: pytest.MonkeyPatch,
                            capsys: pytest.CaptureFixture[str]) -> None:
    path = models_copy / "parameters" / "Ursino1998.toml"
    edit(path, LA_C, LA_C.replace('"ml/mmHg"', '"l/mmHg"'))
    monkeypatch.setattr(hemofmu.model.scenarios, "models_root", lambda: models_copy)
    out = tmp_path / "runs" / "normal"
    assert main(["simulate", "normal", "--duration", "2", "--out", str(out)]) == 2
    line = error_line(capsys)
    assert str(path) in line
    assert "LH.atrium.C" in line
    assert not out.parent.exists()


def test_bad_scenario_file(models_copy: Path, monkeypatch: pytest.MonkeyPatch,
                           capsys: pytest.CaptureFixture[str]) -> None:
    path = models_copy / "scenarios" / "lhf.toml"
    path.write_text(path.read_text().replace("duration = 150.0", "duration = -150.0"))
    monkeypatch.setattr(hemofmu.model.scenarios, "models_root", lambda: models_copy)
    out = models_copy.parent / "out"
    assert main(["simulate", "lhf", "--out", str(out)]) == 2
    line = error_line(capsys)
    assert "lhf.toml" in line
    assert "duration" in line
    assert not out.exists()


def test_usage_error_exits_with_code_2(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as info:
        main(["fly"])
    assert info.value.code == 2
    assert "invalid choice" in capsys.readouterr().err
