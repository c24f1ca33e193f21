"""The per-beat estimator and the start-up manoeuvre on constructed signals: an isothermal
air space of known size in front of a blood chamber whose volume moves at set rates between
its stops, the driver's pressure a first-order lag to its set points."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest

from hemofmu.errors import InputError
from hemofmu.vad.beat_estimator import (
    LINE_RESISTANCE,
    BeatEstimate,
    BeatEstimator,
    DeviceConstants,
    estimate_beats,
)
from hemofmu.vad.sensor_faults import SensorFault
from hemofmu.vad.sensor_set import sensor_set
from hemofmu.vad.sensor_stream import SensorStream
from hemofmu.vad.startup import STARTUP_SETTINGS, calibrate

SENSORS = sensor_set("polpdu_driver")
DT = 1e-3
FILL_VOLUME, V_MAX, V_MIN = 120.0, 80.0, 2.0  # ml
EJECT_RATE, FILL_RATE = 300.0, 200.0  # ml/s


def pump(settings: list[tuple[float, float, float, float]], leak: float = 0.0,
         carry: float = 0.0, eject_rate: float = EJECT_RATE,
         pause: tuple[float, float] = (0.0, 0.0)) -> dict[str, np.ndarray]:
    """Samples of beats at (BPM, SYS, P_max, P_min): time, systole command, driver pressure,
    air flow through the line's LINE_RESISTANCE (with `leak` ml/s at 760 mmHg more than stays
    in the air space), blood volume (truth) and the beats' onsets; the ejection carries on
    `carry` s past the switch (the blood's inertia); the fill pauses for `pause` = (start,
    length) s into the diastole."""
    time, systole, pressure, volume, onsets = [], [], [], [], []
    p, v, t = settings[0][3], V_MAX, 0.0
    for bpm, sys, p_max, p_min in settings:
        period = 60.0 / bpm
        onsets.append(t)
        for k in range(round(period / DT)):
            t += DT
            on = k * DT < sys * period
            ejecting = k * DT < sys * period + carry
            p += ((p_max if on else p_min) - p) * (1.0 - np.exp(-DT / 0.03))
            paused = 0.0 <= k * DT - sys * period - pause[0] < pause[1]
            fill_rate = 0.0 if paused else FILL_RATE
            v = max(v - eject_rate * DT, V_MIN) if ejecting else min(v + fill_rate * DT, V_MAX)
            time.append(t)
            systole.append(on)
            pressure.append(p)
            volume.append(v)
    pressure, volume = np.array(pressure), np.array(volume)
    absolute, air = 760.0 + pressure, FILL_VOLUME + V_MAX - volume
    flow, amount = np.empty(len(absolute)), absolute[0] * FILL_VOLUME
    for k, (p_k, v_k) in enumerate(zip(absolute, air, strict=True)):
        # the amount P_air V_air, P_air = P_drv - R Q: what the driver delivered, P_drv Q dt
        flow[k] = (p_k * v_k - amount) / (p_k * DT + LINE_RESISTANCE * v_k)
        amount += p_k * flow[k] * DT
    flow += leak * 760.0 / absolute
    return {"t": np.array(time), "systole": np.array(systole), "P_pn": pressure, "Q_pn": flow,
            "V": volume, "onsets": np.array(onsets)}


def estimate(signals: dict[str, np.ndarray], estimator: BeatEstimator,
             stream: SensorStream | None = None) -> list[BeatEstimate]:
    """Run the estimator over the signals (sensed through `stream`, or ideal)."""
    if stream is None:
        sensed = {"P_drv": signals["P_pn"], "Q_drv": signals["Q_pn"],
                  "P_amb": np.full(len(signals["t"]), 760.0)}
    else:
        sensed = stream.sense(signals["t"], {k: signals[k] for k in ("P_pn", "Q_pn")})
    beats = []
    for k, t in enumerate(signals["t"]):
        done = estimator.update(t, bool(signals["systole"][k]),
                                {name: values[k] for name, values in sensed.items()})
        if done is not None:
            beats.append(done)
    return beats


def startup_beats() -> list[tuple[float, float, float, float]]:
    return [s for s in STARTUP_SETTINGS for _ in range(3)]


def test_the_startup_manoeuvre_finds_the_device_constants() -> None:
    beats = estimate(pump(startup_beats()), BeatEstimator(SENSORS))
    assert all(b.reading.full_fill and b.reading.full_empty for b in beats[1:])
    constants = calibrate(beats)
    assert constants.fill_volume == pytest.approx(FILL_VOLUME, rel=0.01)
    assert constants.stroke == pytest.approx(V_MAX - V_MIN, rel=0.01)
    with pytest.raises(InputError, match="one pressure ratio"):
        calibrate(estimate(pump([STARTUP_SETTINGS[0]] * 6), BeatEstimator(SENSORS)))


def truth(signals: dict[str, np.ndarray]) -> list[dict[str, float]]:
    """Per beat (onset to onset): stroke (max - min volume), times to the stops (s)."""
    beats, t = [], signals["t"]
    edges = [*signals["onsets"], t[-1] + DT]
    for start, end in itertools.pairwise(edges):
        inside = (t > start + DT / 2) & (t < end + DT / 2)
        v, on = signals["V"][inside], signals["systole"][inside]
        emptied = np.flatnonzero(v <= V_MIN)
        filled = np.flatnonzero(~on & (v >= V_MAX))
        beats.append({"stroke": v.max() - v.min(),
                      "eject": (emptied[0] + 1) * DT if len(emptied) else np.nan,
                      "fill": (filled[0] - on.sum() + 1) * DT if len(filled) else np.nan})
    return beats


def test_full_and_partial_beats_ideal_sensors() -> None:
    constants = DeviceConstants(FILL_VOLUME, V_MAX - V_MIN)
    plan = [(70.0, 0.45, 200.0, -40.0)] * 4 + [(110.0, 0.3, 200.0, -40.0)] * 4
    signals = pump(plan)
    beats = estimate(signals, BeatEstimator(SENSORS, constants))
    expected = truth(signals)
    assert len(beats) == len(plan) - 1  # the last beat is still open
    for beat, true, setting in zip(beats[1:], expected[1:], plan[1:], strict=False):
        reading = beat.reading
        assert reading.full_fill
        assert reading.full_empty == (setting[0] == 70.0)
        assert reading.stroke_volume == pytest.approx(true["stroke"], rel=0.01)
        assert beat.pump_output == pytest.approx(true["stroke"] * setting[0] / 1000.0, rel=0.01)
        if reading.full_empty:
            assert reading.eject_time == pytest.approx(true["eject"], abs=3 * DT)
        assert reading.fill_time == pytest.approx(true["fill"], abs=3 * DT)
        assert all(beat.plausible.values())


def test_an_empty_stop_just_past_the_switch_is_timed_by_the_volume_rule() -> None:
    """The ejection ends 40 ms after the driver's switch, its stop hidden in the compression
    flow: the time to full empty is the volume rule's, past the systole, not the systole."""
    constants = DeviceConstants(FILL_VOLUME, V_MAX - V_MIN)
    plan = [(60.0, 0.22, 200.0, -40.0)] * 4
    signals = pump(plan, carry=0.06)
    beats = estimate(signals, BeatEstimator(SENSORS, constants))
    systole = 0.22  # s at 60 bpm
    for beat, true in zip(beats[1:], truth(signals)[1:], strict=False):
        assert beat.empty_stop is None  # the flow collapse did not show it
        assert beat.reading.full_empty
        assert true["eject"] > systole + 0.02
        assert beat.reading.eject_time == pytest.approx(true["eject"], abs=0.01)


def test_sensed_signals_and_a_stuck_pressure_sensor() -> None:
    beats_plan = startup_beats() + [(70.0, 0.45, 200.0, -40.0)] * 7
    signals = pump(beats_plan)
    start = len(startup_beats())
    onset = signals["onsets"][start + 3] + 0.1
    stream = SensorStream(SENSORS, seed=4, faults=(SensorFault("P_drv", "stuck", onset),))
    warmup = estimate(pump(startup_beats()), BeatEstimator(SENSORS),
                      SensorStream(SENSORS, seed=3))
    constants = calibrate(warmup)
    assert constants.fill_volume == pytest.approx(FILL_VOLUME, rel=0.05)
    beats = estimate(signals, BeatEstimator(SENSORS, constants), stream)
    expected = truth(signals)
    healthy = beats[start:start + 3]
    for beat, true in zip(healthy, expected[start:start + 3], strict=True):
        assert beat.reading.full_fill and beat.reading.full_empty
        assert beat.reading.stroke_volume == pytest.approx(true["stroke"], rel=0.03)
        assert all(beat.plausible.values())
    after = beats[start + 4:]
    assert after and not any(b.plausible["P_drv"] for b in after)
    assert all(np.isnan(b.reading.stroke_volume) for b in after)


def test_the_estimator_needs_its_three_sensors() -> None:
    with pytest.raises(InputError, match="P_amb"):
        BeatEstimator(replace(SENSORS, channels=SENSORS.channels[:2]))


def test_a_leak_between_anchors_is_followed() -> None:
    """Full empty but never full fill: one anchor per beat; 5 ml/s of air that does not stay
    would move V_gas by 2 ml per beat without the drift estimate."""
    constants = DeviceConstants(FILL_VOLUME, V_MAX - V_MIN)
    plan = [(100.0, 0.5, 200.0, -40.0)] * 16
    signals = pump(plan, leak=5.0)
    beats = estimate(signals, BeatEstimator(SENSORS, constants))
    expected = truth(signals)
    for beat, true in zip(beats[8:], expected[8:], strict=False):
        assert beat.reading.full_empty and not beat.reading.full_fill
        assert beat.reading.stroke_volume == pytest.approx(true["stroke"], rel=0.01)


def test_a_drifting_flow_sensor_is_flagged_at_the_stops() -> None:
    """10 ml/s per second of drift: flagged from the first beat whose stops see more than the
    12 ml/s limit (the offset at a stop is the flow that should be 0), and latched: past the
    25 ml/s stop threshold the collapses that show it are gone."""
    plan = [(70.0, 0.45, 200.0, -40.0)] * 8
    signals = pump(plan)
    stream = SensorStream(SENSORS, seed=2,
                          faults=(SensorFault("Q_drv", "drift", 2.0, rate=600.0),))
    estimator = BeatEstimator(SENSORS, DeviceConstants(FILL_VOLUME, V_MAX - V_MIN))
    beats = estimate(signals, estimator, stream)
    assert all(b.plausible["Q_drv"] for b in beats if b.start + b.period < 2.0)
    over = [b for b in beats if b.start > 2.0 + 1.4]  # offset past 14 ml/s + the sensor's 1
    assert over and not any(b.plausible["Q_drv"] for b in over)
    assert not any(b.empty_stop or b.fill_stop for b in beats[-2:])  # the stops are hidden
    estimator.rezero()
    assert estimator.flow_offset is False


def test_a_pause_in_the_fill_is_not_its_stop() -> None:
    """The fill stops for 40 ms on the vacuum's plateau, then goes on to the stop: the
    collapse of the pause is refused (the flow comes back), the stop is the real one."""
    constants = DeviceConstants(FILL_VOLUME, V_MAX - V_MIN)
    plan = [(60.0, 0.35, 200.0, -40.0)] * 4
    signals = pump(plan, pause=(0.15, 0.04))
    beats = estimate(signals, BeatEstimator(SENSORS, constants))
    for beat, true in zip(beats[1:], truth(signals)[1:], strict=False):
        assert beat.reading.full_fill and beat.fill_stop is not None
        assert beat.reading.fill_time == pytest.approx(true["fill"], abs=3 * DT)
        assert beat.fill_stop.time - beat.start - 0.35 > 0.15 + 0.04


def test_a_stop_reached_while_the_pressure_still_rises_is_no_flow_offset() -> None:
    """The chamber empties in 80 ms, while the driver's pressure still rises: the air that
    compresses the stop's V_gas keeps the flow at 15-25 ml/s for a while, which is not an
    offset of the flow sensor (it was read as one, and latched)."""
    constants = DeviceConstants(FILL_VOLUME, V_MAX - V_MIN)
    plan = [(60.0, 0.4, 250.0, -40.0)] * 8
    beats = estimate(pump(plan, eject_rate=1000.0), BeatEstimator(SENSORS, constants))
    assert all(b.reading.full_empty and b.plausible["Q_drv"] for b in beats[1:])
    assert all(b.empty_stop is not None and abs(b.empty_stop.flow) > 12.0 for b in beats[2:])


def test_estimate_beats_is_the_stream_in_a_batch() -> None:
    constants = DeviceConstants(FILL_VOLUME, V_MAX - V_MIN)
    signals = pump([(70.0, 0.45, 200.0, -40.0)] * 5)
    sensed = SensorStream(SENSORS, seed=5).sense(signals["t"], {k: signals[k]
                                                                for k in ("P_pn", "Q_pn")})
    batch = estimate_beats(SENSORS, signals["t"], signals["systole"], sensed, constants)
    streamed = estimate(signals, BeatEstimator(SENSORS, constants), SensorStream(SENSORS, 5))
    assert [b.reading for b in batch] == [b.reading for b in streamed]
