"""The fuzzy POLVAD unit (method 3) as an FMU: fmpy validates it, and its Q_out on a
verification series equals the Python free run of the same CasADi step function."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.fmu.run_fmu import parameter_values
from hemofmu.vad.fuzzy_unit import fmu_free_run, stored_model
from hemofmu.vad.identify import decimated, free_run
from hemofmu.vad.measurements import Series, load_series
from hemofmu.vad.rig import DATA

SECONDS = 4.0  # of the verification series


def test_fuzzy_fmu_validates_and_equals_the_python_free_run() -> None:
    unit, model = stored_model()
    fmu = kernel_fmu(unit, ("cs", "me"))
    assert not validate_fmu(str(fmu))
    full = decimated(load_series(DATA / "dP215.csv.gz"), model.factor)
    rows = full.t < SECONDS
    series = Series(full.name, full.t[rows], {k: v[rows] for k, v in full.signals.items()})
    assert series.step == pytest.approx(unit.value("fuzzy.sample_time"))
    q_fmu = fmu_free_run(fmu, series, parameter_values(unit))
    q_python = free_run(model, series, np.zeros(len(model.structure.history)))
    assert np.max(np.abs(q_fmu - q_python)) <= 1e-9
    assert np.ptp(q_python) > 300.0  # pump beats, not a flat line
    q_me = model_exchange_run(fmu, series, parameter_values(unit))
    assert np.max(np.abs(q_me - q_python)[:-1]) <= 1e-9


def model_exchange_run(fmu: Path, series: Series, start_values: dict[str, float]
                       ) -> np.ndarray:
    """Q_out at the samples from fmpy's model exchange (CVode; the sample clock's toggles
    are state events), the inputs held over each sample (a step at each sample instant)."""
    names = ("P_in", "Q_in", "P_out", "P_pn", "dP")
    signal = np.zeros(2 * len(series.t) - 1, dtype=[("time", float)] + [(n, float)
                                                                       for n in names])
    signal["time"] = np.repeat(series.t, 2)[1:]
    for name in names:
        signal[name] = np.repeat(series[name], 2)[:-1]
    result = simulate_fmu(str(fmu), fmi_type="ModelExchange", stop_time=series.t[-1],
                          output_interval=series.step, input=signal, output=["Q_out"],
                          start_values=start_values)
    return np.interp(series.t, result["time"], result["Q_out"])
