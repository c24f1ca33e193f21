"""The reference solver: fixed-duration runs, output-grid independence, located events."""

from __future__ import annotations

import numpy as np
import pytest

from hemofmu.model import Model, load_model
from hemofmu.model.parameters import Entry
from hemofmu.model.scenarios import Event
from hemofmu.run.scenario import Run
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.indices import summarize
from hemofmu.solve.reference import run_reference

VALVE_MODES = ("LH.mitral_valve.open", "LH.aortic_valve.open", "RH.tricuspid_valve.open",
               "RH.pulmonary_valve.open")


@pytest.fixture(scope="module")
def normal() -> Model:
    return load_model("normal")


def final_state(model: Model, output_interval: float, duration: float = 1.6) -> np.ndarray:
    result = run_reference(model, Experiment(duration=duration, until_periodic=False,
                                        output_interval=output_interval))
    assert result.t[-1] == pytest.approx(duration)
    return np.array([result[name][-1] for name in model.dae.x_names])


def test_fixed_duration_run_stops_at_the_duration(normal: Model) -> None:
    result = run_reference(normal, Experiment(duration=1.7, until_periodic=False))
    assert result.t[0] == 0.0
    assert result.t[-1] == pytest.approx(1.7)
    assert np.all(np.diff(result.t) >= 0.0)
    assert result.beat_starts == pytest.approx([0.0, 0.8, 1.6])
    assert result.periodic_steady_state is False


def test_result_does_not_depend_on_the_output_grid(normal: Model) -> None:
    fine = final_state(normal, 1e-3)
    coarse = final_state(normal, 5e-3)
    assert coarse == pytest.approx(fine, rel=1e-6, abs=1e-5)


def test_result_does_not_depend_on_a_coarse_output_grid(normal: Model) -> None:
    fine = final_state(normal, 1e-3)
    coarse = final_state(normal, 0.02)
    assert coarse == pytest.approx(fine, rel=1e-6, abs=1e-5)


@pytest.mark.slow
def test_located_switches_sit_on_the_guard_zero(normal_reference: Run) -> None:
    dae, result = normal_reference.model.dae, normal_reference.result
    p = normal_reference.model.parameters
    checked = 0
    for k, mode in enumerate(dae.m_names):
        for i in np.nonzero(np.diff(result[mode]))[0][:20]:
            j = i + 1
            x = np.array([result[name][j] for name in dae.x_names])
            z = np.array([result[name][j] for name in dae.z_names])
            m = np.array([result[name][j] for name in dae.m_names])
            guard = np.asarray(dae.f_guard(result.t[j], x, z, np.zeros(0), p, m)).ravel()[k]
            assert abs(guard) < 1e-6, (mode, result.t[j])
            checked += 1
    assert checked >= 40


def test_parameter_event_changes_the_heart_rate(normal: Model) -> None:
    event = Event(1.0, "HR", Entry(100.0, "1/min", "test", "test"))
    result = run_reference(normal, Experiment(duration=3.0, until_periodic=False, events=(event,)))
    assert len(result.parameter_events) == 1
    time, name, value = result.parameter_events[0]
    assert (time, name, value) == (pytest.approx(1.0), "HR", 100.0)
    # the beat in progress at 1.0 s (phase 1.25) ends after 0.75 beat at 100/min
    assert result.beat_starts[:4] == pytest.approx([0.0, 0.8, 1.45, 2.05], abs=1e-9)
    assert result["pacemaker.phase"][-1] == pytest.approx(1.25 + 2.0 * 100.0 / 60.0)


def test_summary_needs_a_complete_beat(normal: Model) -> None:
    result = run_reference(normal, Experiment(duration=0.5, until_periodic=False))
    with pytest.raises(ValueError, match="no complete beat"):
        summarize(result, normal.dae.index_groups)
