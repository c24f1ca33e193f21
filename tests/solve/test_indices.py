"""Per-beat hemodynamic indices on synthetic signals with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from hemofmu.errors import InputError
from hemofmu.model import load_model
from hemofmu.solve.beat_statistics import (
    beat_max,
    beat_mean,
    beat_min,
    ejection_fraction,
    flow_l_min,
    stroke_volume,
)
from hemofmu.solve.catalogue import statistic_indices
from hemofmu.solve.indices import check_index_groups, summarize
from hemofmu.solve.result import Result

PERIOD = 0.8


def synthetic(beats: int = 6, points_per_beat: int = 400) -> Result:
    """Sinusoidal waveforms with exactly known beat statistics."""
    t = np.linspace(0.0, beats * PERIOD, beats * points_per_beat + 1)
    wave = np.sin(2 * np.pi * t / PERIOD)
    flow = np.where(wave > 0, 300.0 * wave, 0.0)
    signals = {
        "Q_ao": flow, "Q_pu": flow, "Q_mi": flow,
        "V_lv": 90.0 + 30.0 * wave, "V_rv": 100.0 + 40.0 * wave,
        "P_lv": 60.0 + 60.0 * wave, "P_as": 95.0 + 20.0 * wave,
        "P_la": np.full_like(t, 7.0), "P_ra": np.full_like(t, 4.0),
        "P_ap": 16.0 + 8.0 * wave, "V_total": np.full_like(t, 5100.0),
    }
    starts = [k * PERIOD for k in range(beats + 1)]
    return Result(t, signals, {}, starts, True, 1e-4, 7)


def test_beat_statistics() -> None:
    t = np.linspace(0.0, 1.0, 1001)
    v = 2.0 + np.sin(2 * np.pi * t)
    assert beat_mean(t, v) == pytest.approx(2.0, abs=1e-6)
    assert beat_max(t, v) == pytest.approx(3.0, abs=1e-5)
    assert beat_min(t, v) == pytest.approx(1.0, abs=1e-5)
    assert ejection_fraction(t, v) == pytest.approx(2.0 / 3.0, abs=1e-5)
    assert stroke_volume(t, np.full_like(t, 70.0)) == pytest.approx(70.0)
    assert flow_l_min(t, np.full_like(t, 100.0)) == pytest.approx(6.0)


def test_beat_mean_on_an_uneven_grid() -> None:
    t = np.array([0.0, 0.1, 0.5, 1.0])
    assert beat_mean(t, 3.0 * t) == pytest.approx(1.5)


def test_summary_of_synthetic_beats() -> None:
    s = summarize(synthetic(), ("heart",))
    assert s["heart_rate_bpm"] == pytest.approx(75.0)
    assert s["beats_simulated"] == 6
    assert s["beats_averaged"] == 5
    assert s["stroke_volume_ml"] == pytest.approx(300.0 * PERIOD / np.pi, rel=1e-4)
    assert s["cardiac_output_l_min"] == pytest.approx(
        s["stroke_volume_ml"] * 75.0 / 1000.0, rel=1e-6)
    assert s["lv_ejection_fraction"] == pytest.approx(0.5, abs=1e-4)
    assert s["lv_edv_ml"] == pytest.approx(120.0, abs=1e-3)
    assert s["lv_esv_ml"] == pytest.approx(60.0, abs=1e-3)
    assert s["aortic_systolic_mmhg"] == pytest.approx(115.0, abs=1e-3)
    assert s["aortic_diastolic_mmhg"] == pytest.approx(75.0, abs=1e-3)
    assert s["aortic_mean_mmhg"] == pytest.approx(95.0, abs=1e-6)
    assert s["la_mean_mmhg"] == pytest.approx(7.0)
    assert s["pa_mean_mmhg"] == pytest.approx(16.0, abs=1e-6)
    assert s["blood_volume_drift_ml"] == 0.0
    assert s["periodic_steady_state"] is True
    assert s["mode_events_located"] == 7


def test_summary_averages_only_the_last_beats() -> None:
    result = synthetic()
    first_beat = result.t < PERIOD
    result.signals["P_as"] = np.where(first_beat, 500.0, result["P_as"])
    assert summarize(result, ("heart",))["aortic_systolic_mmhg"] == pytest.approx(115.0, abs=1e-3)


def test_summary_averages_whole_pump_periods() -> None:
    result = synthetic(beats=9)
    result.common_period_beats = 3  # e.g. a 50 bpm pump against a 75 bpm heart
    phase = result.t / (1.5 * PERIOD)  # the pump's phase (beats)
    pulse = np.sin(2 * np.pi * phase)
    flags = np.zeros_like(phase)
    result.signals.update(phi_vad=phase, Q_out=np.where(pulse > 0, 100.0 * pulse, 0.0),
                          fill_vad=flags, full_fill_vad=flags, full_empty_vad=flags)
    summary = summarize(result, ("heart", "pump"))
    assert summary["beats_averaged"] == 6
    assert summary["vad_stroke_volume_ml"] == pytest.approx(100.0 * 1.5 * PERIOD / np.pi,
                                                            rel=1e-4)


def test_summary_has_exactly_the_indices_of_its_groups() -> None:
    summary = summarize(synthetic(), ("heart",))
    heart = {record.key for record in statistic_indices(("heart",))}
    assert heart <= set(summary)
    assert "coronary_flow_ml_min" not in summary


def test_a_signal_missing_for_a_declared_group_is_an_error() -> None:
    result = synthetic()
    del result.signals["V_rv"]
    with pytest.raises(ValueError, match="heart: needs the signal 'V_rv'"):
        summarize(result, ("heart",))


def test_a_netlist_whose_group_lacks_a_symbol_is_refused(models_copy, edit) -> None:
    edit(models_copy / "circulation.toml", 'Q_cv = "CC.Q_capillary_to_vein"\n', "")
    with pytest.raises(InputError, match="coronary: needs the signal 'Q_cv'"):
        check_index_groups(load_model("normal", models_copy))


def test_an_unknown_index_group_is_refused(models_copy, edit) -> None:
    edit(models_copy / "circulation.toml", 'indices = ["heart", "coronary"]',
         'indices = ["heart", "coronary", "kidney"]')
    with pytest.raises(InputError, match="kidney: unknown index group"):
        check_index_groups(load_model("normal", models_copy))
