"""Virtual cohorts (issue 12 point 5): distributions files checked before any run, draws in
the declared distributions, and a small cohort run on the engine."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hemofmu.cli import main
from hemofmu.errors import InputError
from hemofmu.model import load_model
from hemofmu.studies.cohort import load_distributions, parse_criteria

GOOD = """[patients]
Emax_lv = { distribution = "log-normal", median = 2.0, sigma = 0.2, unit = "mmHg/ml" }
blood_volume = { distribution = "normal", mean = 5100.0, sd = 200.0, unit = "ml" }
"SAC.arteries.C" = { distribution = "uniform", lower = 0.2, upper = 0.35, unit = "ml/mmHg" }
[pump]
HR = { value = 70.0, unit = "1/min" }
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "cohort.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(("line", "key", "words"), [
    ('Emx = { distribution = "normal", mean = 1, sd = 0.1, unit = "mmHg/ml" }', "Emx",
     "unknown parameter"),
    ('Emax_lv = { distribution = "normal", mean = 1, sd = 0.1, unit = "mmHg/l" }', "Emax_lv",
     "unit"),
    ('Emax_lv = { distribution = "uniform", lower = 2, upper = 1, unit = "mmHg/ml" }',
     "Emax_lv", "below"),
    ('Emax_lv = { distribution = "normal", mean = 90, sd = 1, unit = "mmHg/ml" }', "Emax_lv",
     "declared limits"),
    ('Emax_lv = { distribution = "gamma", mean = 1, sd = 1, unit = "mmHg/ml" }', "Emax_lv",
     "distribution must be"),
])
def test_bad_distributions_name_file_and_key(tmp_path: Path, line: str, key: str,
                                             words: str) -> None:
    path = write(tmp_path, f"[patients]\n{line}\n")
    with pytest.raises(InputError) as error:
        load_distributions(load_model("normal"), path)
    assert error.value.source == str(path) and error.value.key == key
    assert words in error.value.message


def test_draws_follow_the_declared_distributions(tmp_path: Path) -> None:
    drawn = {d.name: d for d in load_distributions(load_model("normal"), write(tmp_path, GOOD))}
    rng = np.random.default_rng(3)
    emax = drawn["LH.ventricle.Emax"].draw(rng, 4000)
    assert np.median(emax) == pytest.approx(2.0, rel=0.03)
    assert np.std(np.log(emax)) == pytest.approx(0.2, rel=0.05)
    volume = drawn["blood_volume"].draw(rng, 4000)
    assert np.mean(volume) == pytest.approx(5100.0, abs=15.0)
    c = drawn["SAC.arteries.C"].draw(rng, 4000)
    assert c.min() >= 0.2 and c.max() <= 0.35
    assert np.all(drawn["pacemaker.HR"].draw(rng, 3) == 70.0)
    assert parse_criteria(("la_mean_mmhg<=15",)) == [("la_mean_mmhg", "<=", 15.0)]
    with pytest.raises(InputError):
        parse_criteria(("la_mean_mmhg=15",))


@pytest.mark.slow
def test_a_small_cohort_runs_and_plots(tmp_path: Path) -> None:
    out = tmp_path / "cohort"
    assert main(["cohort", "normal", "--n", "6", "--distributions", str(write(tmp_path, GOOD)),
                 "--out", str(out), "--criterion", "cardiac_output_l_min>=1", "--chunk", "3",
                 "--indices", "cardiac_output_l_min", "la_mean_mmhg"]) == 0
    report = json.loads((out / "cohort.json").read_text())
    assert report["ok"] + report["refused"] + report["failed"] + report["no_cycle"] == 6
    assert report["meeting_criteria"] <= report["ok"]
    assert (out / "histograms.png").exists() and (out / "scatter.png").exists()
