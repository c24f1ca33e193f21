"""The detector file: loads with its safe setting; bad input is one clear error naming the
file and key."""

from __future__ import annotations

from pathlib import Path

import pytest

from hemofmu.errors import InputError
from hemofmu.model.scenarios import models_root
from hemofmu.vad.fault_limits import fault_limits, load_fault_limits
from hemofmu.vad.sensor_set import sensor_set

SENSORS = sensor_set("polpdu_driver")
FILE = models_root() / "sensors" / "detectors" / "polpdu_driver.toml"


def test_the_driver_file_loads() -> None:
    limits = fault_limits("polpdu_driver", SENSORS)
    assert limits.response_time == pytest.approx(0.05)
    assert limits.channels["P_drv"].offset == pytest.approx(3.0)
    assert limits.channels["P_amb"].response is None
    assert (limits.safe.bpm, limits.safe.sys, limits.safe.p_min) == (60.0, 0.45, -40.0)


@pytest.mark.parametrize(("old", "new", "key"), [
    ('offset = { value = 3.0, unit = "mmHg"', 'offset = { value = 3.0, unit = "ml/s"',
     "channels.P_drv.offset"),
    ("[channels.P_amb]", "[channels.P_baro]", "channels.P_baro"),
    ('zero_run = { value = 10.0, unit = "ms"', 'zero_run = { value = 10.0, unit = "mmHg"',
     "detector.zero_run"),
    ('BPM = { value = 60.0, unit = "1/min"', 'BPM = { value = 60.0, unit = "Hz"',
     "safe_setting.BPM"),
    ('spike = { value = 10.0, unit = "mmHg"', 'spike = { value = -10.0, unit = "mmHg"',
     "channels.P_drv.spike"),
    ('recognise = { value = 40.0, unit = "ml/s"', 'recognise_flow = { value = 40.0, unit = "ml/s"',
     "channels.Q_drv.recognise_flow"),
])
def test_bad_input_names_the_file_and_key(tmp_path: Path, old: str, new: str,
                                          key: str) -> None:
    text = FILE.read_text()
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new, 1))
    with pytest.raises(InputError) as error:
        load_fault_limits(path, SENSORS)
    assert error.value.source == str(path) and error.value.key == key


def test_an_unknown_detector_file_lists_the_available_ones() -> None:
    with pytest.raises(InputError, match="polpdu_driver"):
        fault_limits("no_such_driver", SENSORS)
