"""FMI 3.0 FMUs (issue 24): fmpy validates them; their co-simulation runs reproduce the FMI 2.0
FMUs' bit for bit on the same grid, with and without CS event mode and early return; model
exchange agrees with FMI 2.0's; FMU states round-trip bit-exact; adjoint derivatives equal
the transposed directional ones and central differences. The fast tier takes the `normal`
circulation and the `polvad` unit; the slow tier runs one scenario of four more netlists
(every one of the 12 with HEMOFMU_FMI3_EVERY_NETLIST=1), each on its netlist's kernel given
the scenario's parameter values, and validates
the modelDescription of every scenario's and unit's own FMU."""

from __future__ import annotations

import os
import shutil
import zipfile
from ctypes import POINTER, c_double
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.build import build_platform_binary
from fmpy.fmi3 import FMU3Model, FMU3Slave
from fmpy.validation import validate_fmu

from hemofmu.codegen.build import description_xml
from hemofmu.fmu.kernel_fmu import kernel_fmu, scenario_spec
from hemofmu.fmu.run_fmu import parameter_values
from hemofmu.model import load_model
from hemofmu.model.scenarios import UNITS, load_scenario, scenario_names

FAST = (("normal", None), ("polvad", UNITS))
EVERY = tuple((name, None) for name in scenario_names()) + tuple(
    (name, UNITS) for name in scenario_names(folder=UNITS))
EVERY_NETLIST = tuple({load_scenario(name).netlist.stem: (name, None)
                       for name in reversed(scenario_names())}.values()) + tuple(
    (name, UNITS) for name in scenario_names(folder=UNITS))
# the slow tier's netlists, each unlike the fast tier's and the others: a pump, two pumps, no
# valve, a sampled fuzzy unit (the 12-netlist sweep, 12 FMI 3 kernels built cold, takes
# minutes: HEMOFMU_FMI3_EVERY_NETLIST=1 selects it)
SLOW_NETLISTS = ("lvad", "bivad", "coronary", "polvad_fuzzy")
PER_NETLIST = EVERY_NETLIST if os.environ.get("HEMOFMU_FMI3_EVERY_NETLIST") == "1" else tuple(
    entry for entry in EVERY_NETLIST if entry[0] in SLOW_NETLISTS)
CS_OPTIONS = ({}, {"use_event_mode": True},
              {"use_event_mode": True, "early_return_allowed": True})
STOP, INTERVAL = 2.0, 0.01  # s


def both_versions(name: str, folder: Path | None) -> tuple[Path, Path, dict[str, float]]:
    """The FMI 2.0 and 3.0 kernels (CS + ME) of a scenario's netlist and its parameters."""
    model = load_model(name, folder=folder) if folder else load_model(name)
    return (kernel_fmu(model, ("cs", "me"), 2), kernel_fmu(model, ("cs", "me"), 3),
            parameter_values(model))


@pytest.fixture(scope="module", params=FAST, ids=[name for name, _ in FAST])
def fast(request: pytest.FixtureRequest) -> tuple[Path, Path, dict[str, float]]:
    return both_versions(*request.param)


def on_grid(result: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """The rows of `result` at the times of `grid`, the last of each (after an event that
    fmpy recorded twice, before and after event mode)."""
    rows = [np.flatnonzero(result["time"] == t) for t in grid]
    assert all(len(r) for r in rows), "a grid point is missing"
    return result[[r[-1] for r in rows]]


def cs_differences(fmi2: Path, fmi3: Path, start: dict[str, float]) -> list[tuple[float, int]]:
    """Per CS option: the largest difference of any output from the FMI 2.0 run on its grid,
    and how many rows fmpy recorded off that grid (early returns at events)."""
    outputs = [v.name for v in read_model_description(str(fmi3)).modelVariables
               if v.causality == "output"]
    kwargs = {"stop_time": STOP, "output_interval": INTERVAL, "start_values": start,
              "output": [*outputs, "solver.events"]}
    reference = simulate_fmu(str(fmi2), **kwargs)
    found = []
    for options in CS_OPTIONS:
        run = simulate_fmu(str(fmi3), **kwargs, **options)
        rows = on_grid(run, reference["time"])
        worst = max(float(np.max(np.abs(rows[n] - reference[n]))) for n in outputs)
        found.append((worst, int(np.sum(~np.isin(run["time"], reference["time"])))))
    return found


def test_fmi3_fmus_validate(fast: tuple[Path, Path, dict[str, float]]) -> None:
    assert validate_fmu(str(fast[1])) == []
    # a source FMU too: buildDescription.xml (schema-checked by fmpy) lists every C file
    with zipfile.ZipFile(fast[1]) as archive:
        c_files = {Path(n).name for n in archive.namelist()
                   if n.startswith("sources/") and n.endswith(".c")}
    (configuration,) = read_model_description(str(fast[1])).buildConfigurations
    assert set(configuration.sourceFileSets[0].sourceFiles) == c_files


@pytest.mark.slow  # cmake builds the binary from the FMU's sources
def test_the_source_fmu_rebuilt_by_fmpy_runs_alike(tmp_path: Path) -> None:
    fmu = kernel_fmu(load_model("polvad", folder=UNITS), ("cs", "me"), 3)
    folder = Path(extract(str(fmu), unzipdir=str(tmp_path / "fmu")))
    shutil.rmtree(folder / "binaries")
    (tmp_path / "build").mkdir()
    build_platform_binary(folder, build_dir=tmp_path / "build")
    outputs = [v.name for v in read_model_description(str(fmu)).modelVariables
               if v.causality == "output"]
    kwargs = {"stop_time": STOP, "output_interval": INTERVAL, "output": outputs}
    shipped, rebuilt = simulate_fmu(str(fmu), **kwargs), simulate_fmu(str(folder), **kwargs)
    assert max(float(np.max(np.abs(rebuilt[n] - shipped[n]))) for n in outputs) <= 1e-12


def test_cosimulation_reproduces_fmi2_with_and_without_event_mode(
        fast: tuple[Path, Path, dict[str, float]]) -> None:
    fmi2, fmi3, start = fast
    (plain, _), (event_mode, _), (early, off_grid) = cs_differences(fmi2, fmi3, start)
    assert plain <= 1e-12 and event_mode <= 1e-12 and early <= 1e-12
    events = simulate_fmu(str(fmi2), stop_time=STOP, output_interval=INTERVAL,
                          start_values=start, output=["solver.events"])["solver.events"][-1]
    assert events > 0  # the valves switched: the event paths were taken
    assert off_grid > 0  # with early return the master stopped at valve events


def test_model_exchange_agrees_with_fmi2(fast: tuple[Path, Path, dict[str, float]]) -> None:
    fmi2, fmi3, start = fast
    kwargs = {"stop_time": STOP, "output_interval": INTERVAL, "start_values": start,
              "fmi_type": "ModelExchange", "relative_tolerance": 1e-6}
    reference, run = simulate_fmu(str(fmi2), **kwargs), simulate_fmu(str(fmi3), **kwargs)
    grid = np.unique(reference["time"])
    a, b = on_grid(reference, grid), on_grid(run, grid)
    names = [n for n in reference.dtype.names if n != "time"]
    for name in names:  # within CVode's tolerance (in fact identical: the same calls)
        assert np.allclose(b[name], a[name], rtol=1e-6, atol=1e-6 * np.max(np.abs(a[name])))


def slave(fmu: Path, **options: bool) -> tuple[FMU3Slave, dict[str, int]]:
    """An initialized FMI 3.0 slave of `fmu` and its value references by name."""
    description = read_model_description(str(fmu))
    instance = FMU3Slave(guid=description.guid, unzipDirectory=extract(str(fmu)),
                         modelIdentifier=description.coSimulation.modelIdentifier,
                         instanceName="i3")
    instance.instantiate(**options)
    instance.enterInitializationMode(startTime=0.0)
    instance.exitInitializationMode()
    return instance, {v.name: v.valueReference for v in description.modelVariables}


def test_saved_and_serialized_state_continue_bit_for_bit(
        fast: tuple[Path, Path, dict[str, float]]) -> None:
    instance, vr = slave(fast[1])
    outputs = [vr[n] for n in vr if not n.startswith(("solver.", "event_indicator."))]
    t = 0.0
    for _ in range(37):
        instance.doStep(t, 0.0123)
        t += 0.0123
    state = instance.getFMUState()
    restored = instance.deserializeFMUState(instance.serializeFMUState(state))

    def continuation() -> np.ndarray:
        time, values = t, []
        for _ in range(25):
            instance.doStep(time, 0.0123)
            time += 0.0123
            values.append(instance.getFloat64(outputs))
        return np.array(values)

    first = continuation()
    instance.setFMUState(state)
    again = continuation()
    instance.setFMUState(restored)
    serialized = continuation()
    assert first.tobytes() == again.tobytes() == serialized.tobytes()
    instance.terminate()
    instance.freeInstance()


def model_in_continuous_time(fmu: Path, t: float) -> FMU3Model:
    """An FMI 3.0 model-exchange instance in continuous-time mode at the point a
    co-simulation instance of the same binary reached at `t` (its FMU state carried over:
    a generic point, away from the kinks of the start, where the heart's phase is 0)."""
    cosimulation, _ = slave(fmu)
    cosimulation.doStep(0.0, t)
    saved = cosimulation.serializeFMUState(cosimulation.getFMUState())
    description = read_model_description(str(fmu))
    model = FMU3Model(guid=description.guid, unzipDirectory=extract(str(fmu)),
                      modelIdentifier=description.modelExchange.modelIdentifier,
                      instanceName="me3")
    model.instantiate()
    model.enterInitializationMode(startTime=0.0)
    model.exitInitializationMode()
    model.updateDiscreteStates()
    model.enterContinuousTimeMode()
    model.setFMUState(model.deserializeFMUState(saved))
    return model


def test_adjoint_is_the_transposed_directional_derivative_and_the_difference_quotient(
        fast: tuple[Path, Path, dict[str, float]]) -> None:
    model = model_in_continuous_time(fast[1], 0.317)
    description = read_model_description(str(fast[1]))
    derivatives = [v.valueReference for v in description.modelVariables if v.derivative]
    states = [v.derivative.valueReference for v in description.modelVariables if v.derivative]
    inputs = [v.valueReference for v in description.modelVariables if v.causality == "input"]
    outputs = [v.valueReference for v in description.modelVariables if v.causality == "output"]
    unknowns, knowns = outputs + derivatives, states + inputs
    rng = np.random.default_rng(24)
    forward = np.array([model.getDirectionalDerivative(unknowns, [k], [1.0]) for k in knowns]).T
    adjoint = np.array([model.getAdjointDerivative(unknowns, knowns, list(row), len(knowns))
                        for row in np.eye(len(unknowns))])
    assert np.allclose(adjoint, forward, rtol=1e-12, atol=1e-12 * np.max(np.abs(forward)))
    weights = rng.standard_normal(len(unknowns))
    assert np.allclose(model.getAdjointDerivative(unknowns, knowns, list(weights), len(knowns)),
                       weights @ forward, rtol=1e-10, atol=1e-10 * np.max(np.abs(forward)))
    # central differences of the outputs and state derivatives, modes held (continuous time)
    x0 = np.zeros(len(states))
    model.getContinuousStates(x0.ctypes.data_as(POINTER(c_double)), len(states))
    u0 = np.array(model.getFloat64(inputs)) if inputs else np.zeros(0)
    for column, known in enumerate(knowns):
        base = x0 if column < len(states) else u0
        k = column if column < len(states) else column - len(states)
        step = 1e-6 * max(1.0, abs(base[k]))
        values = []
        for sign in (1.0, -1.0):
            moved = base.copy()
            moved[k] += sign * step
            if column < len(states):
                model.setContinuousStates(moved.ctypes.data_as(POINTER(c_double)), len(states))
            else:
                model.setFloat64(inputs, list(moved))
            values.append(np.array(model.getFloat64(unknowns)))
        model.setContinuousStates(x0.ctypes.data_as(POINTER(c_double)), len(states))
        if inputs:
            model.setFloat64(inputs, list(u0))
        quotient = (values[0] - values[1]) / (2 * step)
        scale = np.maximum(1.0, np.abs(forward[:, column]))
        assert np.all(np.abs(quotient - forward[:, column]) <= 1e-4 * scale + 1e-6), known
    model.terminate()
    model.freeInstance()


@pytest.mark.slow  # one scenario per netlist of SLOW_NETLISTS (or all 12): two kernels each
@pytest.mark.parametrize(("name", "folder"), PER_NETLIST, ids=[name for name, _ in PER_NETLIST])
def test_every_netlist_validates_and_reproduces_fmi2(name: str, folder: Path | None) -> None:
    fmi2, fmi3, start = both_versions(name, folder)
    assert validate_fmu(str(fmi3)) == []
    assert all(worst <= 1e-12 for worst, _ in cs_differences(fmi2, fmi3, start))


@pytest.mark.slow  # loads every scenario and unit
@pytest.mark.parametrize(("name", "folder"), EVERY, ids=[name for name, _ in EVERY])
def test_every_scenarios_own_fmu_description_validates(name: str, folder: Path | None,
                                                       tmp_path: Path) -> None:
    # the scenario's own FMU (its start values, its token) has the modelDescription that
    # build_fmu writes into it (the kernel is its netlist's, run above): validated without
    # compiling the same kernel again
    model = load_model(name, folder=folder) if folder else load_model(name)
    (tmp_path / "modelDescription.xml").write_text(
        description_xml(scenario_spec(model, "both", 3)))
    assert validate_fmu(str(tmp_path)) == []
