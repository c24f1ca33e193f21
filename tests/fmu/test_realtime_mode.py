"""The kernel's real-time mode (solver.realtime = 1, runtime/hm_realtime.c): fixed steps that
end on every communication point, capped work, and a step that cannot finish within its
bounds reported, never stretched; off by default."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.model import load_model
from hemofmu.model.scenarios import UNITS

STATS = ["solver.steps", "solver.events", "solver.factorizations",
         "solver.realtime_bound_hits"]


@pytest.fixture(scope="module")
def patient() -> Path:
    """The lhf_vad_ports unit FMU (inputs Q_vad_inlet, Q_vad_outlet)."""
    return kernel_fmu(load_model("lhf_vad_ports", folder=UNITS))


def pump_flow(t: float) -> float:
    """A pulsatile pump flow, ml/s: 0.3 s ejections every 0.8 s."""
    phase = t % 0.8
    return 300.0 * np.sin(np.pi * phase / 0.3) if phase < 0.3 else 0.0


def paced(fmu: Path, realtime: float, seconds: float = 1.0, rate: int = 1000,
          settings: dict[str, float] | None = None) -> tuple[np.ndarray, dict[str, float]]:
    """P_la at every period with new inputs at every period; the solver statistics."""
    instance = FmuInstance(fmu, "patient", {"solver.realtime": realtime, **(settings or {})})
    pressures = []
    for k in range(1, round(seconds * rate) + 1):
        flow = pump_flow(k / rate) + 1e-3 * k  # never twice the same: a refresh every period
        instance.slave.setReal([instance.vr["Q_vad_inlet"], instance.vr["Q_vad_outlet"]],
                               [-flow, flow])
        instance.step_to(k / rate)
        pressures.append(instance.get(["P_la"])[0])
    stats = dict(zip(STATS, instance.get(STATS), strict=True))
    instance.close()
    return np.array(pressures), stats


def test_the_mode_is_off_by_default(patient) -> None:
    instance = FmuInstance(patient, "patient")
    assert instance.get(["solver.realtime"])[0] == 0.0
    instance.close()


def test_realtime_steps_end_on_communication_points_and_keep_the_factorisation(patient) -> None:
    default, default_stats = paced(patient, 0.0)
    bounded, stats = paced(patient, 1.0)
    # one 1 ms step per period (the default 2 ms steps cross every other point) plus one
    # per located event; the new inputs keep the factorisation
    assert stats["solver.steps"] <= 1000 + stats["solver.events"]
    assert stats["solver.factorizations"] < 0.1 * default_stats["solver.factorizations"]
    assert default_stats["solver.realtime_bound_hits"] == 0.0
    # the same circulation: mean left-atrial pressure within 0.5 %, every sample within 2 %
    assert abs(bounded.mean() / default.mean() - 1.0) < 5e-3
    assert np.max(np.abs(bounded - default)) < 0.02 * np.max(np.abs(default))


def test_a_step_that_cannot_converge_in_bounds_is_reported(patient) -> None:
    messages: list[str] = []
    instance = FmuInstance(patient, "patient", {"solver.realtime": 1.0,
                                                "solver.step_max": 0.2}, messages)
    with pytest.raises(FMICallException):
        for k in range(1, 6):  # 0.2 s steps across the heart's valve events
            instance.step_to(0.2 * k)
    assert any("real-time step: Newton did not converge within 8 iterations" in m
               for m in messages)
    instance.close()
    # the default mode halves the same steps until they converge
    pressures, stats = paced(patient, 0.0, seconds=1.0, rate=5,
                             settings={"solver.step_max": 0.2})
    assert np.all(np.isfinite(pressures)) and stats["solver.steps"] > 5


def test_the_switch_takes_only_0_or_1(patient) -> None:
    messages: list[str] = []
    with pytest.raises(FMICallException):
        FmuInstance(patient, "patient", {"solver.realtime": 0.5}, messages)
    assert any("solver.realtime must be 0 or 1" in m for m in messages)
