"""The per-beat pump controller: its law on constructed beat readings (fill and empty
failures, the systole search, clamping to the declared ranges) and in the loop of the
running lvad FMU, from a setting that fails to fill."""

from __future__ import annotations

from pathlib import Path

import pytest
from fmpy.fmi1 import FMICallException

from hemofmu.codegen.build import build_fmu
from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.kernel_fmu import scenario_spec
from hemofmu.fmu.pump_control_loop import driver_ranges, run_pump_control
from hemofmu.fmu.pump_controller import (
    BeatReading,
    ControllerSettings,
    DriverSetting,
    PumpController,
)
from hemofmu.model import load_model

AT_70 = DriverSetting(bpm=70.0, sys=0.45, p_min=-40.0)  # 0.857 s beat, 0.386 s systole


def controller() -> PumpController:
    return PumpController(ControllerSettings())


def test_a_beat_that_did_not_fill_gets_a_longer_beat() -> None:
    beat = BeatReading(full_fill=False, full_empty=True, eject_time=0.3, fill_time=0.471,
                       stroke_volume=60.0)
    nxt = controller().update(1.0, AT_70, beat)
    assert nxt.period > AT_70.period
    assert nxt.sys * nxt.period == pytest.approx(0.96 * AT_70.sys * AT_70.period)


def test_a_beat_that_did_not_empty_gets_a_longer_systole_never_shortened_to_it_again() -> None:
    law = controller()
    failed = BeatReading(full_fill=True, full_empty=False, eject_time=0.386, fill_time=0.3,
                         stroke_volume=60.0)
    nxt = law.update(1.0, AT_70, failed)
    systole = AT_70.sys * AT_70.period
    assert nxt.sys * nxt.period == pytest.approx(1.2 * systole)
    assert law.failed_systole == pytest.approx(systole)
    full = BeatReading(True, True, 0.3, 0.3, 78.0)
    for _ in range(20):
        nxt = law.update(2.0, nxt, full)
    assert nxt.sys * nxt.period == pytest.approx(1.03 * systole)


def test_a_full_beat_with_spare_time_speeds_up_within_the_step_limit() -> None:
    full = BeatReading(True, True, eject_time=0.25, fill_time=0.2, stroke_volume=78.0)
    nxt = controller().update(1.0, AT_70, full)
    assert nxt.bpm == pytest.approx(AT_70.bpm + 10.0)


def test_commands_outside_the_ranges_are_clamped_and_logged() -> None:
    law = controller().within({"BPM": (30.0, 72.0), "SYS": (0.2, 0.8), "P_min": (-100.0, 0.0)})
    full = BeatReading(True, True, eject_time=0.25, fill_time=0.2, stroke_volume=78.0)
    nxt = law.update(3.0, AT_70, full)
    assert nxt.bpm == 72.0
    assert len(law.log) == 1 and "BPM" in law.log[0] and "72 sent" in law.log[0]
    slow = DriverSetting(bpm=30.0, sys=0.3, p_min=-72.0)
    starved = BeatReading(False, True, eject_time=0.3, fill_time=1.4, stroke_volume=40.0)
    assert law.update(4.0, slow, starved).p_min == -75.0  # the safe limit, not -77


@pytest.fixture(scope="module")
def lvad_fmu(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_fmu(scenario_spec(load_model("lvad"), "cs"),
                     tmp_path_factory.mktemp("fmu") / "lvad.fmu")


def test_the_driver_declares_its_ranges_and_the_fmu_refuses_values_outside(
        lvad_fmu: Path) -> None:
    runner = FmuInstance(lvad_fmu)
    try:
        ranges = driver_ranges(runner)
        assert ranges["SYS"] == (0.2, 0.8) and ranges["BPM"] == (30.0, 150.0)
        with pytest.raises(FMICallException):
            runner.set("SYS", 0.1)
        assert runner.get(["SYS"])[0] == pytest.approx(0.45)
    finally:
        runner.close()


def test_the_controller_in_the_loop_fixes_a_failing_setting(lvad_fmu: Path) -> None:
    failing = DriverSetting(bpm=95.0, sys=0.55, p_min=-40.0)
    run = run_pump_control(lvad_fmu, failing, controller(), 60.0, control_from=10.0)
    before = [b for b in run.beats if b.time <= 10.0][-5:]
    assert not any(b.reading.full_fill for b in before)
    controlled = [b for b in run.beats if b.time > 10.0]
    assert all(b.full for b in controlled[30:])
    assert len(controlled) >= 40
    assert all(b.pump_output > max(x.pump_output for x in before) for b in controlled[30:])
