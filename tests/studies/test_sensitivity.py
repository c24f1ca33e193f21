"""Exact sensitivities of the beat indices at periodic steady state."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hemofmu.cli import main
from hemofmu.model import load_model
from hemofmu.run.scenario import Run
from hemofmu.studies.sensitivity import central_differences, sensitivity_study

CHECKED_PARAMETERS = ["Emax_lv", "LH.ventricle.V0", "blood_volume", "pacemaker.HR",
                      "SAC.extrasplanchnic_resistance.R", "RH.ventricle.kE", "CC.R_ex"]
CHECKED_INDICES = ["cardiac_output_l_min", "aortic_mean_mmhg", "la_mean_mmhg", "ra_mean_mmhg",
                   "pa_mean_mmhg", "stroke_volume_ml", "coronary_flow_ml_min",
                   "coronary_venous_mean_mmhg", "lv_edv_ml", "lv_esv_ml", "lv_ejection_fraction",
                   "rv_ejection_fraction"]
TOLERANCE = 0.02  # relative, where the sensitivity is not negligible
NEGLIGIBLE = 1e-3  # |p/y dy/dp| below this: a 1 % change in p moves y by < 0.001 %


@pytest.mark.parametrize(("option", "name"), [("--parameters", "no_such_parameter"),
                                              ("--indices", "no_such_index"),
                                              ("--indices", "aortic_systolic_mmhg")])
def test_unknown_names_exit_2_naming_them(option: str, name: str, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    """An unknown parameter, an unknown or a non-smooth index: one message, exit 2, no output."""
    assert main(["sensitivity", "normal", option, name, "--out", str(tmp_path / "s")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and option in err and name in err
    assert not (tmp_path / "s").exists()


def test_sensitivity_command_writes_its_files(tmp_path: Path, normal_run: Run) -> None:
    """The command writes json, csv and both figures; the indices are those of the steady
    state (kernel run beat by beat) and d(heart rate)/d(HR) is exactly 1."""
    out = tmp_path / "sens"
    assert main(["sensitivity", "normal", "--parameters", "pacemaker.HR", "blood_volume",
                 "--indices", "heart_rate_bpm", "cardiac_output_l_min", "aortic_mean_mmhg",
                 "--out", str(out)]) == 0
    assert {p.name for p in out.iterdir()} == {"sensitivity.json", "sensitivity.csv",
                                               "heat_map.png", "tornado.png"}
    data = json.loads((out / "sensitivity.json").read_text())
    assert data["absolute"]["heart_rate_bpm"]["pacemaker.HR"] == pytest.approx(1.0, rel=1e-9)
    assert data["absolute"]["heart_rate_bpm"]["blood_volume"] == pytest.approx(0.0, abs=1e-9)
    for key in ("cardiac_output_l_min", "aortic_mean_mmhg"):
        assert data["indices"][key] == pytest.approx(normal_run.summary[key], rel=2e-3), key
    assert len((out / "sensitivity.csv").read_text().splitlines()) == 1 + 3 * 2


@pytest.mark.slow
@pytest.mark.parametrize("name", ["normal", "cso"])
def test_sensitivities_match_central_differences_of_the_pipeline(name: str) -> None:
    """Exact d(index)/dp = central differences (perturb, shoot again, recompute) within 2 %
    where not negligible; elsewhere the normalised difference is below the threshold.
    normal (the closed loop) and cso (a timed event before the steady state); lhf, the
    closed loop with other values, took the path of normal (48 s, slow tier budget)."""
    model = load_model(name)
    study = sensitivity_study(model, CHECKED_PARAMETERS, CHECKED_INDICES)
    for j, parameter in enumerate(CHECKED_PARAMETERS):
        approx = central_differences(model, parameter, CHECKED_INDICES,
                                     start=study.shooting.state)
        exact = study.absolute[:, j]
        scale = study.parameter_values[j] / study.values
        for i, key in enumerate(CHECKED_INDICES):
            if abs(approx[i] * scale[i]) > NEGLIGIBLE:
                assert exact[i] == pytest.approx(approx[i], rel=TOLERANCE), (parameter, key)
            else:
                assert abs((exact[i] - approx[i]) * scale[i]) < NEGLIGIBLE, (parameter, key)
    assert np.all(np.isfinite(study.normalised))
