"""Recordings for the beat-estimator benchmark: a pump plant run through a plan of driver
settings (a start-up manoeuvre first), its physical driver-side signals sampled at the
sensor rate, and per pump beat the pump monitor's truth. Recorded once, a plant can be
scored against any estimator and noise level (the sensors are applied afterwards).

Truth per beat: the monitor's latches, read when its onset counter has moved (the systole
onset is an event the solver may place at the end of a step or in the next one, so reading
at the first sample past the phase's wrap is sometimes a beat late), and the membrane's
closest approach to each stop anywhere in the beat (ml; 0 when a valve closed at the stop:
the blood's inertia carries a fill into the systole's start and an ejection past its end,
and the monitor counts a stop wherever in the beat its valve closes there).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hemofmu.codegen.variables import fmi_name
from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.fmu.run_fmu import parameter_values
from hemofmu.model import Model, load_model
from hemofmu.studies.device_spread import device_ranges
from hemofmu.vad.startup import STARTUP_SETTINGS

Setting = tuple[float, float, float, float]  # BPM, SYS, P_max (mmHg), P_min (mmHg)
STARTUP_BEATS = 3
INTERVAL = 1e-3  # s, the sensor set's 1 kHz
TRUTH = ("monitor.onsets", "monitor.full_fill_beat", "monitor.full_empty_beat",
         "monitor.stroke_volume_beat")


@dataclass
class Recording:
    """One plant's run: per sample (time s, systole command, P_pn mmHg, Q_pn ml/s, the blood
    volume ml for diagnostics), per beat
    (setting, truth flags, true stroke ml, closest approach to the fill / empty stop ml,
    start-up or not) and the device parameters drawn (FMI name -> value)."""

    plant: str
    time: np.ndarray
    systole: np.ndarray
    pressure: np.ndarray
    flow: np.ndarray
    volume: np.ndarray
    beats: list[dict]
    devices: dict[str, float]


def set_driver(runner: FmuInstance, model: Model, setting: Setting, pump: str = "VAD") -> None:
    """Send a driver setting (at a beat boundary) to the pump block `pump`."""
    for name, value in zip(("BPM", "SYS", "P_max", "P_min"), setting, strict=True):
        runner.set(fmi_name(model.dae, f"{pump}.driver.{name}"), value)


def spread_devices(model: Model, spread: float, seed: int, pump: str = "VAD"
                   ) -> dict[str, float]:
    """Every device parameter of the pump block drawn uniformly within ±spread (FMI names)."""
    if spread <= 0.0:
        return {}
    ranges = device_ranges(model, "bench", {"blocks": [pump],
                                            "spread": {"value": spread, "unit": "1"}})
    rng = np.random.default_rng(seed)
    return {fmi_name(model.dae, name): float(rng.uniform(low, high))
            for name, (low, high) in sorted(ranges.items())}


def startup_plan() -> list[Setting]:
    """The start-up manoeuvre's beats."""
    return [s for s in STARTUP_SETTINGS for _ in range(STARTUP_BEATS)]


def record(folder: str, name: str, settings: list[Setting], beats: int, spread: float = 0.0,
           seed: int = 1, pump: str = "VAD") -> Recording:
    """Run the start-up manoeuvre, then `beats` beats per setting, on one plant (its pump
    block `pump`)."""
    model = load_model(name, folder=folder)
    devices = spread_devices(model, spread, seed, pump)
    runner = FmuInstance(kernel_fmu(model), start_values={**parameter_values(model), **devices})
    plan = startup_plan() + [s for s in settings for _ in range(beats)]
    startup = len(startup_plan())
    signals = ["P_pn", "Q_pn", *(f"{pump}.{n}" for n in ("driver.phase", "chamber.V",
                                                          "chamber.V_max", "chamber.V_min"))]
    truth = [f"{pump}.{n}" for n in TRUTH]
    samples: list[tuple[float, bool, float, float, float]] = []
    rows: list[dict] = []
    index, closest = 0, [math.inf, math.inf]
    onsets = runner.get(truth[:1])[0]
    set_driver(runner, model, plan[0], pump)
    try:
        while index < len(plan):
            t = runner.time + INTERVAL
            runner.step_to(t)
            p, q, phase, volume, v_max, v_min = runner.get(signals)
            count, full_fill, full_empty, stroke = runner.get(truth)
            if count > onsets:  # the monitor has latched the beat that just ended
                onsets = count
                rows.append({"setting": plan[index], "fill": bool(full_fill > 0.5),
                             "empty": bool(full_empty > 0.5), "stroke": float(stroke),
                             "fill_room": closest[0], "empty_room": closest[1],
                             "startup": index < startup, "end": t})
                closest = [math.inf, math.inf]
                index += 1
                if index == len(plan):
                    break
                set_driver(runner, model, plan[index], pump)
            systole = (phase % 1.0) < plan[index][1]
            samples.append((t, systole, p, q, volume))
            closest = [min(closest[0], v_max - volume), min(closest[1], volume - v_min)]
    finally:
        runner.close()
    time, systole, pressure, flow, volume = (np.array(c) for c in zip(*samples, strict=True))
    return Recording(name, time, systole.astype(bool), pressure, flow, volume, rows, devices)
