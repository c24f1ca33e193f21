"""The vad-bench (issue 22 points 4 and 8): the design's settings and patients, the truth and
borderline rules and the scores on constructed beats, one patient run in-process on a tiny
design, and the command on Dask (slow)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hemofmu.cli import main
from hemofmu.errors import InputError
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.model import load_model
from hemofmu.studies.vad_bench import bench_patient, prepared
from hemofmu.studies.vad_bench_control import control_scores
from hemofmu.studies.vad_bench_design import (
    PLANT,
    PLANT_FOLDER,
    SETTING_RANGES,
    bench_design,
    driver_settings,
    plant_centres,
    rig_values,
)
from hemofmu.studies.vad_bench_output import plot_control
from hemofmu.studies.vad_bench_run import Recording, beat_plan
from hemofmu.studies.vad_bench_score import borderline, confusion, rooms, stroke_errors


def beats(**columns: list) -> pd.DataFrame:
    """Constructed beat rows: every column the scores read, defaults for those not given."""
    n = len(next(iter(columns.values())))
    base = {"estimated": [True] * n, "fill_border": [False] * n, "empty_border": [False] * n,
            "est_fill": [True] * n, "true_fill": [True] * n}
    return pd.DataFrame({**base, **columns})


def test_settings_cover_the_issues_ranges_as_a_latin_hypercube() -> None:
    settings = np.array(driver_settings(60, seed=3))
    assert settings.shape == (60, 4)
    for column, (low, high) in zip(settings.T, SETTING_RANGES, strict=True):
        assert low <= column.min() and column.max() <= high
        counts, _ = np.histogram(column, bins=60, range=(low, high))
        assert np.all(counts == 1)  # one setting in each of the 60 strata
    assert np.array_equal(settings, np.array(driver_settings(60, seed=3)))


def test_patients_alternate_plants_and_the_rig_centres_its_specimens() -> None:
    design = bench_design(settings=2, patients=4, seed=2)
    assert [p.plant for p in design.patients] == ["bench", "rig", "bench", "rig"]
    plant = plant_centres()["bench"]
    rig = rig_values(plant)
    base = plant.parameters[plant.dae.p_names.index("LVAD.chamber.R_dl")]
    assert rig["LVAD.chamber.R_dl"] == pytest.approx(base * 0.0033 / 0.0027)
    for patient in design.patients:
        centre = rig["LVAD.chamber.R_dl"] if patient.plant == "rig" else base
        assert abs(patient.values["LVAD.chamber.R_dl"] / centre - 1.0) <= 0.2 + 1e-12
        assert "Emax_lv" not in patient.values and "LH.ventricle.Emax" in patient.values
    assert design.digest() != bench_design(settings=2, patients=4, seed=3).digest()


@pytest.mark.parametrize(("kwargs", "key"), [({"settings": 0}, "--settings"),
                                             ({"patients": 0}, "--patients"),
                                             ({"noise_levels": (1.0, -1.0)}, "--noise"),
                                             ({"scored": 0}, "--beats")])
def test_bad_design_input_names_the_option(kwargs: dict, key: str) -> None:
    with pytest.raises(InputError) as error:
        bench_design(**{"settings": 2, "patients": 1, **kwargs})
    assert error.value.source == key


def test_rooms_and_borderline_follow_the_monitors_margin() -> None:
    volume = np.array([80.0, 60.0, 3.2, 10.0, 40.0, 79.0, 78.6, 80.0])
    systole = np.array([True, True, True, False, False, False, False, True])
    recording = Recording(np.arange(8) * 1e-3, volume, volume, systole, volume, [0, 7], [],
                          v_max=80.0, v_min=2.0)
    fill, empty = rooms(recording, 0)
    assert fill == pytest.approx(1.0) and empty == pytest.approx(1.2)
    assert borderline(fill) and borderline(1.5) and not borderline(1.51)
    assert not borderline(0.0) and not borderline(-0.5)  # touched: the valve closed at the stop


def test_confusion_leaves_out_borderline_and_unestimated_beats() -> None:
    frame = beats(true_fill=[True, True, False, False, True, False],
                  est_fill=[True, False, False, True, False, True],
                  fill_border=[False, False, False, False, True, False],
                  estimated=[True, True, True, True, True, False])
    c = confusion(frame, "fill")
    assert (c["tp"], c["fn"], c["tn"], c["fp"]) == (1, 1, 1, 1)
    assert c["borderline"] == 1 and c["no_estimate"] == 1
    assert c["sensitivity"] == 0.5 and c["specificity"] == 0.5


def test_stroke_error_is_relative_above_20_ml_and_in_ml_below() -> None:
    frame = beats(true_stroke=[80.0, 40.0, 10.0, 5.0, 60.0],
                  est_stroke=[84.0, 39.0, 11.5, 4.0, math.nan])
    errors = stroke_errors(frame)
    assert errors["relative"]["n"] == 2
    assert errors["relative"]["median"] == pytest.approx((0.05 + 0.025) / 2)
    assert errors["ml_under_20ml"]["median"] == pytest.approx(1.25)
    assert errors["no_stroke_estimate"] == 1
    ba = errors["bland_altman_ml"]
    assert ba["bias"] == pytest.approx(np.mean([4.0, -1.0, 1.5, -1.0]))
    assert ba["lower"] < ba["bias"] < ba["upper"]


def test_plan_runs_the_startup_then_every_setting_in_the_patients_order() -> None:
    design = bench_design(settings=3, patients=2, settle=1, scored=2)
    plans = [beat_plan(design, p) for p in design.patients]
    for plan in plans:
        assert [b.role for b in plan[:12]] == ["startup"] * 12
        assert sorted({b.index for b in plan[12:]}) == [0, 1, 2]
        assert [b.role for b in plan[12:15]] == ["settle", "scored", "scored"]


def test_one_patient_is_scored_against_the_monitor() -> None:
    design = bench_design(settings=1, patients=1, noise_levels=(1.0,), settle=1, scored=2)
    fmu = kernel_fmu(load_model(PLANT, folder=PLANT_FOLDER)).read_bytes()
    result = bench_patient(design.patients[0], fmu, design)
    assert result["status"] == "ok", result["message"]
    assert result["beats_run"] == result["planned_beats"] == 15
    rows = pd.DataFrame(result["rows"])
    assert len(rows) == 2 and rows["estimated"].all()
    assert (rows["true_stroke"] > 20.0).all()  # a pump beat ejected through the outflow
    finite = rows[np.isfinite(rows["est_stroke"])]  # NaN: the estimator gave no stroke
    assert len(finite) and np.all(np.abs(finite["est_stroke"] / finite["true_stroke"] - 1) < 0.2)


def test_a_folder_holds_one_design(tmp_path: Path) -> None:
    prepared(tmp_path, bench_design(settings=1, patients=1))
    prepared(tmp_path, bench_design(settings=1, patients=1))  # the same: resumes
    with pytest.raises(InputError, match="another design"):
        prepared(tmp_path, bench_design(settings=2, patients=1))


@pytest.mark.slow
def test_the_command_writes_the_scores_and_figures(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    code = main(["vad-bench", "--settings", "2", "--patients", "2", "--noise", "1", "2",
                 "--settle", "1", "--scored", "1", "--control", "0", "--workers", "1",
                 "--out", str(out)])
    assert code == 0
    report = json.loads((out / "vad_bench.json").read_text())
    assert report["counts"]["ok"] == 2 and set(report["scores"]) == {"1", "2"}
    assert report["counts"]["scored_beats_per_noise"] == 4
    for name in ("beats.csv", "confusion.png", "bland_altman.png", "noise.png"):
        assert (out / name).stat().st_size > 0


def control_result(patient: int, best: float | None, truth: float, estimate: float) -> dict:
    """A constructed control-part result (the fields the scores and the figure read)."""
    def run(output: float) -> dict:
        return {"output_l_min": output, "trace_t": [1.0, 2.0], "trace_l_min": [output] * 2,
                "beat_t": [0.6, 1.2], "bpm": [95.0, 90.0], "sys": [0.55, 0.5],
                "p_min": [-40.0, -45.0], "clamped_commands": 0}
    return {"patient": patient, "best_fixed_l_min": best,
            "runs": {"truth": run(truth), "estimate": run(estimate)}}


def test_control_scores_gap_to_each_patients_best_fixed_setting(tmp_path: Path) -> None:
    results = [control_result(0, 7.0, 7.0, 6.3), control_result(1, 5.0, 4.5, 4.5),
               control_result(2, None, 3.0, 3.0)]
    report = control_scores(results)
    assert report["with_a_full_fixed_setting"] == 2
    assert report["truth"]["gap_to_best_fixed_median"] == pytest.approx(-0.05)
    assert report["estimate"]["gap_to_best_fixed_median"] == pytest.approx(-0.1)
    assert report["estimate_vs_truth_median"] == pytest.approx(0.0)
    plot_control(results, tmp_path / "traces.png")
    assert (tmp_path / "traces.png").stat().st_size > 0


def test_the_command_refuses_bad_input_with_one_message(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    code = main(["vad-bench", "--settings", "0", "--out", str(tmp_path / "bench")])
    assert code == 2
    assert "--settings" in capsys.readouterr().err
    assert not (tmp_path / "bench").exists()
