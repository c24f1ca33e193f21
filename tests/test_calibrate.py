"""Calibration to measured indices: targets checked, lhf's failing heart from its indices."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hemofmu.cli import main
from hemofmu.errors import InputError
from hemofmu.model import load_model
from hemofmu.studies.calibrate import calibrate, index_unit, load_targets
from hemofmu.studies.sensitivity import steady_indices

TARGET_KEYS = ["cardiac_output_l_min", "aortic_mean_mmhg", "la_mean_mmhg", "pa_mean_mmhg",
               "ra_mean_mmhg", "lv_edv_ml", "lv_ejection_fraction"]
LHF_PARAMETERS = ["LH.ventricle.Emax", "LH.ventricle.V0", "blood_volume"]


def write_targets(path: Path, values: dict[str, float], relative_sigma: float = 0.02,
                  estimate: list[str] | None = None) -> Path:
    """A targets file: each index with its unit and sigma = relative_sigma * |value|."""
    lines = ["[targets]"] + [f'{k} = {{ value = {v!r}, unit = "{index_unit(k)}", '
                             f"sigma = {relative_sigma * abs(v)!r} }}" for k, v in values.items()]
    if estimate:
        lines += ["[estimate]", "parameters = [" + ", ".join(f'"{n}"' for n in estimate) + "]"]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize(("text", "key"), [
    ('[targets]\nno_such_index = { value = 1.0, unit = "1", sigma = 0.1 }', "no_such_index"),
    ('[targets]\ncardiac_output_l_min = { value = 5.0, unit = "ml/s", sigma = 0.1 }',
     "cardiac_output_l_min"),
    ('[targets]\ncardiac_output_l_min = { value = 5.0, unit = "L/min" }',
     "cardiac_output_l_min"),
    ('[targets]\ncardiac_output_l_min = { value = 5.0, unit = "L/min", sigma = 0.1 }\n'
     '[estimate]\nparameters = ["no_such_parameter"]', "estimate.parameters"),
])
def test_bad_targets_name_file_and_key(text: str, key: str, tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    """Unknown index, wrong unit, missing sigma, unknown parameter: exit 2, file and key named."""
    path = tmp_path / "targets.toml"
    path.write_text(text + "\n")
    assert main(["calibrate", "normal", "--targets", str(path), "--out",
                 str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and key in err
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_no_identifiable_parameter_is_refused(tmp_path: Path) -> None:
    """Blood volume does not move the heart rate: nothing to estimate from it."""
    model = load_model("normal")
    path = write_targets(tmp_path / "t.toml", {"heart_rate_bpm": 70.0}, estimate=["blood_volume"])
    with pytest.raises(InputError, match=r"not identifiable.*blood_volume"):
        calibrate(model, load_targets(path, model.dae), path)


@pytest.mark.slow
def test_lhf_from_its_indices_starting_from_normal(tmp_path: Path) -> None:
    """Noise-free lhf targets, start normal: the fit reproduces the targets and recovers
    blood_volume within 5 %; Emax_lv and the LV V0 compensate each other along a valley
    (their collinearity index is far above 10), so they are not recovered: this records the
    measured behaviour. Noisy targets give finite 95 % intervals that contain the truth
    (that fit starts from the noise-free one, to keep the slow tier within its budget)."""
    truth = load_model("lhf")
    values = dict(zip(TARGET_KEYS, map(float, steady_indices(truth, TARGET_KEYS)), strict=True))
    path = write_targets(tmp_path / "lhf.toml", values, estimate=LHF_PARAMETERS)
    out = tmp_path / "out"
    assert main(["calibrate", "normal", "--targets", str(path), "--out", str(out)]) == 0
    report = json.loads((out / "calibration.json").read_text())
    assert report["chi2"] < 1e-3
    estimate = report["parameters"]
    assert estimate["blood_volume"]["estimate"] == pytest.approx(5700.0, rel=0.05)
    assert report["identifiability"]["collinearity_index_of_estimated"] > 10.0
    calibrated = (out / "calibrated.toml").read_text()
    assert '"LH.ventricle.Emax"' in calibrated and "[overrides]" in calibrated

    rng = np.random.default_rng(10)
    noisy = {k: v * (1 + 0.02 * rng.standard_normal()) for k, v in values.items()}
    path = write_targets(tmp_path / "noisy.toml", noisy, estimate=LHF_PARAMETERS)
    model = load_model("normal").with_values({n: estimate[n]["estimate"]
                                              for n in LHF_PARAMETERS})
    fit = calibrate(model, load_targets(path, model.dae), path)
    assert np.all(np.isfinite(fit.sd)) and np.all(fit.sd > 0)
    true_values = np.array([truth.value(n) for n in LHF_PARAMETERS])
    assert np.all(np.abs(fit.estimate - true_values) < 1.959964 * fit.sd + 1e-9 * true_values)
