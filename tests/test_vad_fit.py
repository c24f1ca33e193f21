"""Method 1 (elastance POLVAD) fitted to method 2 with IPOPT: the fit converges, improves on
the initial guess, and the stored parameter file is the fit's output format."""

from __future__ import annotations

import tomllib

import pytest

from hemofmu.model import load_model
from hemofmu.scenarios import UNITS
from hemofmu.vad_fit import FITTED, fit_and_validate, parameter_file_text


@pytest.fixture(scope="module")
def report() -> dict:
    return fit_and_validate()


def test_ipopt_fit_converges_and_improves(report: dict) -> None:
    assert report["ipopt_status"] == "Solve_Succeeded"
    assert report["validation_rms_ml_s"] < 0.5 * report["initial_guess_rms_ml_s"]
    assert report["fit_rms_ml_s"] < 0.15 * report["target_peak_q_out_ml_s"]
    assert report["target_stroke_volume_ml"] > 40.0


def test_written_parameter_file_loads(report: dict, tmp_path) -> None:
    data = tomllib.loads(parameter_file_text(report))
    names = {f"VAD.chamber.{key}" for key in data["values"]["chamber"]}
    assert names == set(FITTED)
    model = load_model("polvad_elastance", folder=UNITS)
    assert set(FITTED) <= set(model.dae.p_names)
