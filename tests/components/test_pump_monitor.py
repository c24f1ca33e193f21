"""Latches (discrete values set at events) and the per-pump-beat monitor built on them: the
latched stroke volume equals the outflow integrated between systole onsets, the flags
follow the chamber's end stops, the FMU latches what the reference solver latches, and a
latch that would feed the dynamics is refused."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

from hemofmu.codegen.build import FmuSpec, build_fmu
from hemofmu.components.base import Scope
from hemofmu.components.pump_monitor import FULL_MARGIN, PumpBeatMonitor
from hemofmu.errors import InputError
from hemofmu.fmu.run_fmu import run_fmu
from hemofmu.model import load_model
from hemofmu.model.netlist import load_netlist
from hemofmu.model.network import flatten
from hemofmu.model.scenarios import UNITS, models_root
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.reference import run_reference
from hemofmu.solve.result import Result

MONITOR = "VAD.monitor"
RUN = Experiment(duration=6.3, until_periodic=False)  # not on an onset (every 6/7 s)


@pytest.fixture(scope="module")
def pump() -> tuple:
    model = load_model("polvad", folder=UNITS)
    return model, run_reference(model, RUN)


def onset_indices(result: Result) -> np.ndarray:
    """Samples just after each systole onset, read from the latch counter."""
    return np.flatnonzero(np.diff(result[f"{MONITOR}.onsets"]) > 0) + 1


def test_latched_stroke_volume_is_the_outflow_between_onsets(pump: tuple) -> None:
    _, result = pump
    onsets = onset_indices(result)
    assert len(onsets) >= 5
    stroke = result["stroke_volume_beat_vad"]
    counter = result[f"{MONITOR}.ejected"]
    for start, end in itertools.pairwise(onsets):
        assert stroke[end] == pytest.approx(counter[end] - counter[start], abs=1e-9)
        sampled = np.trapezoid(result["Q_out"][start:end + 1], result.t[start:end + 1])
        assert stroke[end] == pytest.approx(sampled, rel=5e-3)  # 2 ms samples of Q_out
        assert np.all(stroke[start:end] == stroke[start])  # held between onsets


def test_flags_follow_the_end_stops_of_the_beat(pump: tuple) -> None:
    model, result = pump
    onsets = onset_indices(result)
    v_max = model.value("VAD.chamber.V_max")
    v_min = model.value("VAD.chamber.V_min")
    for start, end in itertools.pairwise(onsets):
        volume = result["V_vad"][start:end]
        assert result["full_fill_beat_vad"][end] == float(volume.max() >= v_max - FULL_MARGIN)
        assert result["full_empty_beat_vad"][end] == float(volume.min() <= v_min + FULL_MARGIN)


def test_fmu_latches_what_the_reference_latches(pump: tuple, tmp_path: Path) -> None:
    model, reference = pump
    fmu = build_fmu(FmuSpec(model.dae, model.parameters, "polvad_monitor", "pump"),
                    tmp_path / "pump.fmu")
    kernel = run_fmu(model, fmu, RUN)
    for name in ("stroke_volume_beat_vad", f"{MONITOR}.onsets"):
        assert kernel[name][-1] == pytest.approx(reference[name][-1], rel=1e-4)
    assert kernel["full_empty_beat_vad"][-1] == reference["full_empty_beat_vad"][-1]


def test_the_volume_counter_is_left_out_of_the_periodic_comparison(pump: tuple) -> None:
    model, _ = pump
    dae = model.dae
    assert not dae.x_periodic[dae.x_names.index(f"{MONITOR}.ejected")]
    assert dae.x_periodic[dae.x_names.index("VAD.chamber.V")]


def test_a_latch_may_not_feed_the_dynamics(monkeypatch: pytest.MonkeyPatch) -> None:
    original = PumpBeatMonitor.equations

    def feedback(self: PumpBeatMonitor, c: Scope, p: dict) -> None:
        original(self, c, p)
        c.der(c.states[0].symbol, c.latches[0].variable.symbol)

    monkeypatch.setattr(PumpBeatMonitor, "equations", feedback)
    with pytest.raises(InputError, match="latches may feed outputs only"):
        flatten(load_netlist(models_root() / "polvad_open_loop.toml"))


def test_a_latch_trigger_must_be_a_mode_expression(monkeypatch: pytest.MonkeyPatch) -> None:
    original = PumpBeatMonitor.equations

    def state_trigger(self: PumpBeatMonitor, c: Scope, p: dict) -> None:
        original(self, c, p)
        c.on(c.states[0].symbol, c.latches[0].variable.symbol, 1.0)

    monkeypatch.setattr(PumpBeatMonitor, "equations", state_trigger)
    with pytest.raises(InputError, match="trigger may depend on the modes only"):
        flatten(load_netlist(models_root() / "polvad_open_loop.toml"))
