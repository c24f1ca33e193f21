"""Calibration to measured indices: targets checked, lhf's failing heart from its indices."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hemofmu.cli import main
from hemofmu.errors import InputError
from hemofmu.model import load_model
from hemofmu.solve.catalogue import index_record
from hemofmu.studies.calibrate import Fit, calibrate
from hemofmu.studies.calibration_targets import BASELINE, Condition, Targets, load_targets
from hemofmu.studies.identifiability import COLLINEARITY_LIMIT, collinearity_index, scaled_matrix

CO = 'cardiac_output_l_min = { value = 5.0, unit = "L/min", sigma = 0.1 }'
TARGET_KEYS = ["cardiac_output_l_min", "aortic_mean_mmhg", "la_mean_mmhg", "pa_mean_mmhg",
               "ra_mean_mmhg", "lv_edv_ml", "lv_ejection_fraction"]
LHF_PARAMETERS = ["LH.ventricle.Emax", "LH.ventricle.V0", "blood_volume"]


SHIPPED_TARGETS = Path(__file__).parents[2] / "models" / "targets" / "lhf_two_loads.toml"
PRELOAD_REDUCED = -1000.0  # ml: lhf's second measured condition, 1 l less circulating blood


def target_table(values: dict[str, float], relative_sigma: float) -> list[str]:
    """TOML lines: each index with its unit and sigma = relative_sigma * |value|."""
    return [f'{k} = {{ value = {v!r}, unit = "{index_record(k).unit}", '
            f"sigma = {relative_sigma * abs(v)!r} }}" for k, v in values.items()]


def write_targets(path: Path, values: dict[str, float], relative_sigma: float = 0.02,
                  estimate: list[str] | None = None,
                  preload_reduced: dict[str, float] | None = None) -> Path:
    """A targets file; with `preload_reduced`, those indices as a second condition with
    PRELOAD_REDUCED ml of blood volume."""
    lines = ["[targets]", *target_table(values, relative_sigma)]
    if preload_reduced:
        lines += ["[[conditions]]", 'name = "preload_reduced"',
                  f'change = {{ blood_volume = {{ by = {PRELOAD_REDUCED!r}, unit = "ml" }} }}',
                  "[conditions.targets]", *target_table(preload_reduced, relative_sigma)]
    if estimate:
        lines += ["[estimate]", "parameters = [" + ", ".join(f'"{n}"' for n in estimate) + "]"]
    path.write_text("\n".join(lines) + "\n")
    return path


CHANGE_BV = 'change = { blood_volume = { by = -500.0, unit = "ml" } }'
PACED = 'change = { HR = { value = 90.0, unit = "1/min" } }\n[conditions.targets]\n' + CO
# a second condition that is wrong, and the key its error must name
BAD_CONDITIONS = [
    (f'[targets]\n{CO}\n[[conditions]]\nname = "{name}"\n{body}', key) for name, body, key in [
        ("low", f"{CHANGE_BV.replace('blood_volume', 'no_such')}\n[conditions.targets]\n{CO}",
         "conditions[0].change.no_such"),
        ("low", f"{CHANGE_BV.replace('ml', 'l')}\n[conditions.targets]\n{CO}",
         "conditions[0].change.blood_volume"),
        ("low", CHANGE_BV, "conditions[0].targets"),
        ("measured", PACED, "conditions[0].name"),
        ("paced", PACED + '\n[estimate]\nparameters = ["HR"]', "estimate.parameters"),
    ]]


@pytest.mark.parametrize(("text", "key"), [
    ('[targets]\nno_such_index = { value = 1.0, unit = "1", sigma = 0.1 }', "no_such_index"),
    ('[targets]\ncardiac_output_l_min = { value = 5.0, unit = "ml/s", sigma = 0.1 }',
     "cardiac_output_l_min"),
    ('[targets]\ncardiac_output_l_min = { value = 5.0, unit = "L/min" }',
     "cardiac_output_l_min"),
    ('[targets]\ncardiac_output_l_min = { value = 5.0, unit = "L/min", sigma = 0.1 }\n'
     '[estimate]\nparameters = ["no_such_parameter"]', "estimate.parameters"),
    *BAD_CONDITIONS,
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
def test_lhf_from_its_indices_at_two_loads_starting_from_normal(tmp_path: Path) -> None:
    """Noise-free lhf targets in two conditions (as measured, and with 1 l less blood;
    models/targets/lhf_two_loads.toml holds them), start normal: Emax_lv, the LV V0 and
    blood_volume recovered within 5 %. One load alone leaves Emax_lv and V0 collinear (they
    compensate each other along a valley); the second load separates them. Noisy targets
    give finite 95 % intervals that contain the truth (that fit starts from the noise-free
    one, to keep the slow tier within its budget)."""
    truth = load_model("lhf")
    unmeasured = np.zeros(len(TARGET_KEYS))
    conditions = [Condition(name, shifts, {}, TARGET_KEYS, unmeasured, unmeasured + 1.0)
                  for name, shifts in ((BASELINE, {}),
                                       ("preload_reduced", {"blood_volume": PRELOAD_REDUCED}))]
    skeleton = Targets(conditions, LHF_PARAMETERS, None)
    at_truth = Fit.at(truth, skeleton, LHF_PARAMETERS)
    measured, reduced = (dict(zip(TARGET_KEYS, map(float, s.values), strict=True))
                         for s in at_truth.studies)
    scaled = scaled_matrix(at_truth.stacked(skeleton))
    one_load = len(TARGET_KEYS)
    assert collinearity_index(scaled[:one_load], [0, 1]) > COLLINEARITY_LIMIT
    assert collinearity_index(scaled, [0, 1, 2]) < COLLINEARITY_LIMIT
    normal = load_model("normal")
    shipped = load_targets(SHIPPED_TARGETS, normal.dae)
    assert shipped.keys == skeleton.keys
    assert shipped.values == pytest.approx([*measured.values(), *reduced.values()], rel=1e-6)
    path = SHIPPED_TARGETS

    out = tmp_path / "out"
    assert main(["calibrate", "normal", "--targets", str(path), "--out", str(out)]) == 0
    report = json.loads((out / "calibration.json").read_text())
    assert report["chi2"] < 1e-6
    assert set(report["fit"]) == {*TARGET_KEYS, *(f"preload_reduced.{k}" for k in TARGET_KEYS)}
    estimate = report["parameters"]
    for name in LHF_PARAMETERS:
        assert estimate[name]["estimate"] == pytest.approx(truth.value(name), rel=0.05), name
    calibrated = (out / "calibrated.toml").read_text()
    assert '"LH.ventricle.Emax"' in calibrated and "[overrides]" in calibrated

    rng = np.random.default_rng(10)
    noisy = [{k: v * (1 + 0.02 * rng.standard_normal()) for k, v in values.items()}
             for values in (measured, reduced)]
    path = write_targets(tmp_path / "noisy.toml", noisy[0], estimate=LHF_PARAMETERS,
                         preload_reduced=noisy[1])
    model = normal.with_values({n: estimate[n]["estimate"] for n in LHF_PARAMETERS})
    fit = calibrate(model, load_targets(path, model.dae), path)
    assert np.all(np.isfinite(fit.sd)) and np.all(fit.sd > 0)
    true_values = np.array([truth.value(n) for n in LHF_PARAMETERS])
    assert np.all(np.abs(fit.estimate - true_values) < 1.959964 * fit.sd)
