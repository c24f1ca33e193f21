"""The controller's safe fallback: the law until a reading carries a fault, then the safe
setting, latched until acknowledged; no command outside the declared ranges, whatever the
readings."""

from __future__ import annotations

import numpy as np

from hemofmu.fmu.pump_controller import BeatReading, ControllerSettings, DriverSetting
from hemofmu.fmu.safe_fallback import FallbackController

DECLARED = {"BPM": (40.0, 120.0), "SYS": (0.3, 0.6), "P_min": (-60.0, -10.0)}
SAFE = DriverSetting(60.0, 0.45, -40.0)
FULL = BeatReading(True, True, 0.25, 0.3, 70.0)


def inside(setting: DriverSetting) -> bool:
    return all(low <= value <= high for value, (low, high) in
               zip((setting.bpm, setting.sys, setting.p_min), DECLARED.values(), strict=True))


def test_a_fault_engages_the_safe_setting_until_acknowledged() -> None:
    controller = FallbackController(ControllerSettings(), safe=SAFE).within(DECLARED)
    current = DriverSetting(80.0, 0.4, -40.0)
    assert controller.update(1.0, current, FULL) != SAFE
    fault = BeatReading(True, True, 0.25, 0.3, 70.0, fault="t = 1.5 s: sensor fault on P_drv")
    assert controller.update(2.0, current, fault) == SAFE
    assert controller.update(3.0, SAFE, FULL) == SAFE  # latched: a clean reading does not end it
    assert controller.engaged.startswith("t = 1.5 s") and controller.engaged_at == 2.0
    assert any("safe setting" in line for line in controller.log)
    controller.acknowledge(4.0)
    assert controller.update(5.0, SAFE, FULL) != SAFE
    assert any("acknowledged" in line for line in controller.log)


def test_a_safe_setting_outside_the_declared_ranges_is_clamped_and_logged() -> None:
    controller = FallbackController(ControllerSettings(), safe=DriverSetting(30.0, 0.7, -80.0))
    controller.within(DECLARED)
    sent = controller.update(1.0, SAFE, BeatReading(False, False, 0.4, 0.5, 10.0, fault="x"))
    assert sent == DriverSetting(40.0, 0.6, -60.0)
    assert sum("asked, outside" in line for line in controller.log) == 3


def test_no_command_leaves_the_declared_ranges_whatever_the_readings() -> None:
    rng = np.random.default_rng(5)
    for run in range(20):
        controller = FallbackController(ControllerSettings(), safe=SAFE).within(DECLARED)
        current = DriverSetting(rng.uniform(40, 120), rng.uniform(0.3, 0.6), -40.0)
        fault_beat = int(rng.integers(5, 60))
        for beat in range(80):
            reading = BeatReading(bool(rng.random() < 0.7), bool(rng.random() < 0.7),
                                  rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0),
                                  rng.uniform(0.0, 90.0),
                                  fault="fault" if beat >= fault_beat else "")
            current = controller.update(beat * 0.8, current, reading)
            assert inside(current), (run, beat, current)
        assert current == SAFE
