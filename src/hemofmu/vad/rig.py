"""Rig data: the POLVAD test rig of the paper's section 4, simulated (no measured POLVAD
series is public).

The plant is the method-2 pump on a mock loop with the rig's own parameter set
(models/rigs/polvad_rig.toml: driveline, driver and valves 15-25 % off the modelling set),
run through its compiled kernel with one fmi2DoStep per sample. The sensors are added to the
sampled signals: the flow probes' first-order lag (FLOW_PROBE_LAG, exact for a signal held
over the sample) and white noise of PRESSURE_NOISE and FLOW_NOISE, from a fixed seed. Five
series at the set pressures P_MAX_LEVELS with P_MIN, SYSTOLE and RATE fixed; the
identification trains on the lowest, middle and highest, and verifies on the other two.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy.signal import lfilter

from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.fmu.run_fmu import parameter_values
from hemofmu.model import load_model
from hemofmu.vad.measurements import COLUMNS, Series, write_series

RIG = ("polvad_rig", "rigs")  # unit name, models folder
DATA = Path(__file__).parent / "data"
P_MAX_LEVELS = (150.0, 175.0, 200.0, 225.0, 250.0)  # mmHg: dP = 190 ... 290 mmHg
P_MIN = -40.0  # mmHg
SYSTOLE = 0.45  # 1
RATE = 70.0  # 1/min
SAMPLE = 2e-3  # s: 500 Hz
SETTLE = 6.0  # s run before recording (the mock loop's start transient)
DURATION = 24.0  # s recorded per series
FLOW_PROBE_LAG = 5e-3  # s: time constant of the ultrasonic flow probes
PRESSURE_NOISE = 0.5  # mmHg, standard deviation
FLOW_NOISE = 2.0  # ml/s, standard deviation
SEED = 2011
TRAINING = ("dP190", "dP240", "dP290")  # low, medium and maximum dP (paper section 4)


def series_name(p_max: float) -> str:
    """File stem of the series at P_max (mmHg): the set pressure difference."""
    return f"dP{p_max - P_MIN:.0f}"


def rig_signals(p_max: float) -> dict[str, np.ndarray]:
    """Noise-free rig signals sampled every SAMPLE s over DURATION after SETTLE (s, mmHg,
    ml/s), from the rig's compiled kernel at the driver setting P_max/P_MIN."""
    model = load_model(RIG[0], folder=RIG[1]).with_values(
        {"P_max": p_max, "P_min": P_MIN, "SYS": SYSTOLE, "BPM": RATE})
    names = ["P_pn", "P_in", "Q_in", "P_out", "Q_out"]
    runner = FmuInstance(kernel_fmu(model), start_values=parameter_values(model))
    try:
        runner.step_to(SETTLE)
        rows = [runner.get(names)]
        for k in range(1, round(DURATION / SAMPLE) + 1):
            runner.step_to(SETTLE + k * SAMPLE)
            rows.append(runner.get(names))
    finally:
        runner.close()
    data = np.array(rows)
    return {"t": SAMPLE * np.arange(len(data)), **dict(zip(names, data.T, strict=True))}


def flow_probe(q: np.ndarray) -> np.ndarray:
    """First-order lag FLOW_PROBE_LAG of a sampled flow, started at rest on its first value."""
    a = np.exp(-SAMPLE / FLOW_PROBE_LAG)
    return lfilter([1.0 - a], [1.0, -a], q, zi=[a * q[0]])[0]


def measure(signals: dict[str, np.ndarray], p_max: float, rng: np.random.Generator) -> Series:
    """The rig's sensors on the plant signals: flow-probe lag, noise; dP recorded as set."""
    measured = {}
    for name in COLUMNS[1:6]:
        if name.startswith("Q"):
            measured[name] = flow_probe(signals[name]) + FLOW_NOISE * rng.standard_normal(
                len(signals[name]))
        else:
            measured[name] = signals[name] + PRESSURE_NOISE * rng.standard_normal(
                len(signals[name]))
    measured["dP"] = np.full(len(signals["t"]), p_max - P_MIN)
    return Series(series_name(p_max), signals["t"], measured)


def generate(folder: Path = DATA) -> list[Path]:
    """Simulate and write the five rig series as CSV into `folder`; their paths."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(SEED)
    paths = []
    for p_max in P_MAX_LEVELS:
        series = measure(rig_signals(p_max), p_max, rng)
        path = folder / f"{series.name}.csv"
        write_series(path, series, [
            f"POLVAD test rig (simulated by hemofmu.vad.rig, {RIG[0]}): P_max {p_max:g} mmHg, "
            f"P_min {P_MIN:g} mmHg, systole {SYSTOLE:g}, {RATE:g} bpm",
            f"sampled at {1 / SAMPLE:g} Hz after {SETTLE:g} s; flow probes lag "
            f"{FLOW_PROBE_LAG * 1e3:g} ms; noise {PRESSURE_NOISE:g} mmHg, {FLOW_NOISE:g} ml/s"])
        paths.append(path)
    return paths
