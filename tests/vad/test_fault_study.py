"""The guarded controller in the loop of the lvad FMU: a fault-free run raises nothing; a
stuck flow sensor raises the alarm through the master's callback, the controller falls back
to the safe setting, and no command leaves the driver's declared ranges."""

from __future__ import annotations

from dataclasses import replace

import pytest

from hemofmu.fmu.beat_source import MONITOR_QUANTITIES
from hemofmu.model import load_model
from hemofmu.vad import fault_study
from hemofmu.vad.fault_injections import Injection
from hemofmu.vad.fault_study import FaultStudyDesign, cohort_patients, guarded_run
from hemofmu.vad.guarded_beats import GuardedBeats
from hemofmu.vad.sensor_faults import SensorFault


def test_the_small_design_has_one_injection_per_class() -> None:
    cases = fault_study.SMALL.cases()
    assert [c.fault.kind for c in cases] == list(fault_study.CLASSES)
    assert len(FaultStudyDesign().cases()) == 2 * 16


@pytest.mark.slow
def test_a_stuck_flow_sensor_is_caught_and_the_pump_falls_back() -> None:
    [(index, model)] = cohort_patients(load_model("lvad"), 1, seed=1)
    patient = fault_study._patient(index, model, FaultStudyDesign(patients=1))
    source = patient.pump.source()(patient.port)
    assert isinstance(source, GuardedBeats)
    assert not any(q in name for name in source.inputs for q in MONITOR_QUANTITIES)
    clean, alarms = guarded_run(patient, None, 14.0)
    assert alarms == [] and fault_study.out_of_range(clean, patient.declared) == 0
    injection = Injection(SensorFault("Q_drv", "stuck", 8.0))
    run, alarms = guarded_run(patient, injection, 14.0)
    assert [(a.channel, a.kind) for a in alarms] == [("Q_drv", "stuck")]
    assert 8.0 < alarms[0].time < 9.0
    assert fault_study.fell_back(run, alarms[0], patient.pump.limits.safe)
    assert any("safe setting" in line for line in run.log["LVAD"])
    assert fault_study.out_of_range(run, patient.declared) == 0
    record = fault_study.score(patient, injection, run, alarms, clean, 14.0)
    assert record["detected"] and record["beats_to_detection"] < 1.5
    assert record["fallback"] and record["out_of_range_beats"] == 0
    assert replace(injection).label == "Q_drv stuck"
