"""The fuzzy POLVAD unit (method 3) as an FMU: fmpy validates it, and its Q_out on a
verification series equals the Python free run of the same CasADi step function."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from fmpy.validation import validate_fmu

from hemofmu.codegen.build import build_fmu, scenario_spec
from hemofmu.fmu_simulate import parameter_values
from hemofmu.vad.fuzzy_unit import fmu_free_run, stored_model
from hemofmu.vad.identify import free_run
from hemofmu.vad.measurements import Series, load_series
from hemofmu.vad.rig import DATA

SECONDS = 4.0  # of the verification series


def test_fuzzy_fmu_validates_and_equals_the_python_free_run(tmp_path: Path) -> None:
    unit, model = stored_model()
    fmu = build_fmu(scenario_spec(unit, "both"), tmp_path / "polvad_fuzzy.fmu")
    assert not validate_fmu(str(fmu))
    full = load_series(DATA / "dP215.csv")
    rows = full.t < SECONDS
    series = Series(full.name, full.t[rows], {k: v[rows] for k, v in full.signals.items()})
    q_fmu = fmu_free_run(fmu, series, parameter_values(unit))
    q_python = free_run(model, series, np.zeros(len(model.structure.history)))
    assert np.max(np.abs(q_fmu - q_python)) <= 1e-9
    assert np.ptp(q_python) > 300.0  # pump beats, not a flat line
