"""The sensor-fault detector on constructed signals: a driver's pressure (first-order lag of
its set pressure), an air flow that surges at each switch and dies out at the end stop, and a
barometer, all with noise; faults written into the arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hemofmu.errors import InputError
from hemofmu.vad.fault_detector import FaultDetector
from hemofmu.vad.fault_limits import fault_limits
from hemofmu.vad.sensor_set import sensor_set

SENSORS = sensor_set("polpdu_driver")
LIMITS = fault_limits("polpdu_driver", SENSORS)
RATE, SYS, P_MAX, P_MIN = 60.0, 0.45, 200.0, -40.0  # 1/min, 1, mmHg
DURATION, FAULT_AT = 20.0, 10.0  # s


def constructed(seed: int = 3) -> dict[str, np.ndarray]:
    """Time, systole flag, set pressure and sensed channels of a fault-free driver."""
    times = np.arange(round(DURATION * SENSORS.sample_rate)) / SENSORS.sample_rate
    phase = times * RATE / 60.0 % 1.0
    systole = phase < SYS
    set_pressure = np.where(systole, P_MAX, P_MIN)
    since = np.where(systole, phase, phase - SYS) * 60.0 / RATE  # s into the phase
    start = np.where(systole, P_MIN, P_MAX)
    pressure = set_pressure + (start - set_pressure) * np.exp(-since / 0.03)
    flow = np.where(systole, 800.0, -800.0) * np.exp(-since / 0.05)
    rng = np.random.default_rng(seed)
    return {"t": times, "systole": systole, "set": set_pressure,
            "P_drv": pressure + 1.9 + 0.5 * rng.standard_normal(len(times)),
            "Q_drv": flow + 1.0 + 2.0 * rng.standard_normal(len(times)),
            "P_amb": 760.75 + 0.02 * rng.standard_normal(len(times))}


def detect(signals: dict[str, np.ndarray]) -> FaultDetector:
    """The detector run over the signals."""
    detector = FaultDetector(SENSORS, LIMITS)
    for k, time in enumerate(signals["t"]):
        detector.update(float(time), bool(signals["systole"][k]),
                        {name: float(signals[name][k]) for name in SENSORS.names},
                        float(signals["set"][k]))
    return detector


def after(signals: dict[str, np.ndarray]) -> np.ndarray:
    return signals["t"] >= FAULT_AT


def test_a_fault_free_driver_raises_nothing() -> None:
    assert detect(constructed()).alarms == []


@pytest.mark.parametrize("channel", ["P_drv", "Q_drv"])
def test_stuck_is_raised_at_the_next_switch(channel: str) -> None:
    signals = constructed()
    window = after(signals)
    signals[channel][window] = signals[channel][np.argmax(window) - 1]
    [alarm] = detect(signals).alarms
    assert (alarm.channel, alarm.kind) == (channel, "stuck")
    assert FAULT_AT < alarm.time <= FAULT_AT + 0.45 + LIMITS.response_time + 1e-9


@pytest.mark.parametrize(("channel", "value"), [("P_drv", math.nan), ("Q_drv", 0.0),
                                                ("P_amb", math.nan), ("P_amb", 0.0)])
def test_dropout_is_raised_within_the_zero_run(channel: str, value: float) -> None:
    signals = constructed()
    signals[channel][after(signals)] = value
    [alarm] = detect(signals).alarms
    assert (alarm.channel, alarm.kind) == (channel, "dropout")
    assert alarm.time <= FAULT_AT + LIMITS.zero_run


@pytest.mark.parametrize(("channel", "rate"), [("P_drv", 60.0), ("P_drv", -60.0),
                                               ("Q_drv", 120.0), ("Q_drv", -120.0)])
def test_a_drift_is_raised_before_it_exceeds_its_stated_size(channel: str,
                                                             rate: float) -> None:
    signals = constructed()
    window = after(signals)
    offset = rate * (signals["t"] - FAULT_AT) / 60.0
    signals[channel][window] += offset[window]
    [alarm] = detect(signals).alarms
    assert (alarm.channel, alarm.kind) == (channel, "drift")
    stated = {"P_drv": 5.0, "Q_drv": 10.0}[channel]
    crossing = FAULT_AT + stated / abs(rate) * 60.0
    assert FAULT_AT < alarm.time <= crossing + 1.0  # one beat at 60 /min


def test_phase_ends_that_move_apart_are_not_a_drift() -> None:
    """An ejection and a fill still under way at the phase ends (flow + and - at the ends)
    move the two kinds of end in opposite directions: no drift."""
    signals = constructed()
    window = after(signals)
    signals["Q_drv"][window] += np.where(signals["systole"][window], 20.0, -20.0)
    assert detect(signals).alarms == []


@pytest.mark.parametrize(("channel", "size"), [("P_drv", 20.0), ("Q_drv", -300.0),
                                               ("P_amb", 10.0)])
def test_repeated_spikes_are_raised_a_lone_one_is_not(channel: str, size: float) -> None:
    signals = constructed()
    lone = signals[channel].copy()
    lone[round(FAULT_AT * 1000) + 200] += size
    assert detect({**signals, channel: lone}).alarms == []
    for k in (200, 500, 800):
        signals[channel][round(FAULT_AT * 1000) + k] += size
    [alarm] = detect(signals).alarms
    assert (alarm.channel, alarm.kind) == (channel, "spikes")
    assert alarm.time == pytest.approx(FAULT_AT + 0.501)


def test_each_channel_alarms_once_through_the_callback() -> None:
    signals = constructed()
    signals["P_drv"][after(signals)] = math.nan
    heard = []
    detector = FaultDetector(SENSORS, LIMITS, heard.append)
    for k in range(len(signals["t"])):
        detector.update(float(signals["t"][k]), bool(signals["systole"][k]),
                        {n: float(signals[n][k]) for n in SENSORS.names},
                        float(signals["set"][k]))
    assert heard == detector.alarms and len(heard) == 1
    assert "P_drv" in str(heard[0]) and "dropout" in str(heard[0])


def test_a_gap_or_a_missing_channel_is_one_clear_error() -> None:
    detector = FaultDetector(SENSORS, LIMITS)
    sample = {"P_drv": 0.0, "Q_drv": 1.0, "P_amb": 760.0}
    detector.update(0.0, True, sample, P_MAX)
    with pytest.raises(InputError, match=r"time.*gap"):
        detector.update(0.005, True, sample, P_MAX)
    with pytest.raises(InputError, match="Q_drv"):
        detector.update(0.001, True, {"P_drv": 0.0, "P_amb": 760.0}, P_MAX)
