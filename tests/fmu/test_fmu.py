"""The FMU: fmpy validation, CS and ME against the reference, FMI features, bad input."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model, FMU2Slave
from fmpy.validation import validate_fmu

from hemofmu.codegen.build import build_fmu
from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.kernel_fmu import scenario_spec
from hemofmu.fmu.run_fmu import HEART_PHASE, result_from_fmpy, run_fmu
from hemofmu.model import load_model
from hemofmu.model.parameters import Entry
from hemofmu.model.scenarios import Event
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.indices import summarize
from hemofmu.solve.reference import run_reference

SCENARIOS = ("normal", "lhf", "rhf")
ERROR_CONTROL = {"solver.step_min": 1e-5, "solver.step_max": 1e-2}
DURATION = 8.0
GROUPS = ("heart", "coronary")  # the index groups of the three scenarios' netlist


@pytest.fixture(scope="module")
def fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("fmus")
    return {name: build_fmu(scenario_spec(load_model(name)), folder / f"{name}.fmu")
            for name in SCENARIOS}


@pytest.fixture(scope="module")
def references() -> dict[str, dict]:
    return {name: summarize(run_reference(load_model(name),
                                     Experiment(duration=DURATION, until_periodic=False)),
                            GROUPS)
            for name in SCENARIOS}


def compared(summary: dict, reference: dict) -> dict[str, float]:
    """Relative difference of every numeric index present in both."""
    skip = {"periodic_change", "blood_volume_drift_ml", "mode_events_located"}
    return {key: abs(summary[key] - value) / abs(value) for key, value in reference.items()
            if isinstance(value, float) and key in summary and key not in skip}


def test_validate_fmu_finds_no_problems(fmus: dict[str, Path]) -> None:
    for path in fmus.values():
        assert validate_fmu(str(path)) == []


@pytest.mark.slow  # builds and runs two FMUs; the fast tier's budget
def test_cs_only_and_me_only_builds_validate(tmp_path: Path) -> None:
    model = load_model("normal")
    for kind in ("cs", "me"):
        path = build_fmu(scenario_spec(model, kind), tmp_path / f"{kind}.fmu")
        assert validate_fmu(str(path)) == []
        description = read_model_description(str(path))
        assert (description.coSimulation is not None) == (kind == "cs")
        assert (description.modelExchange is not None) == (kind == "me")
    cs_only = tmp_path / "cs_unzipped"
    subprocess.run(["unzip", "-q", str(tmp_path / "cs.fmu"), "-d", str(cs_only)], check=True)
    as_model_exchange = FMU2Model(guid=read_model_description(str(tmp_path / "cs.fmu")).guid,
                                  unzipDirectory=str(cs_only),
                                  modelIdentifier="hemofmu_normal", instanceName="me")
    with pytest.raises(Exception, match="instantiate"):
        as_model_exchange.instantiate()


def test_only_fmi2_symbols_are_exported(fmus: dict[str, Path], tmp_path: Path) -> None:
    subprocess.run(["unzip", "-q", str(fmus["normal"]), "-d", str(tmp_path)], check=True)
    so = tmp_path / "binaries" / "linux64" / "hemofmu_normal.so"
    out = subprocess.run(["nm", "-gD", "--defined-only", str(so)], capture_output=True,
                         text=True, check=True).stdout
    symbols = [line.split()[-1] for line in out.splitlines() if line.strip()]
    assert len(symbols) == 44
    assert all(s.startswith("fmi2") for s in symbols)
    sources = tmp_path / "sources"
    assert all((sources / name).is_file()
               for name in ("hm_kernel.c", "hm_kernel_sens.c", "hm_stage_lu.c", "hm_solver.c"))
    assert not list(sources.glob("*.o"))


@pytest.mark.parametrize("name", SCENARIOS)
def test_cosimulation_matches_reference_within_one_percent(
        name: str, fmus: dict[str, Path], references: dict[str, dict]) -> None:
    result = run_fmu(load_model(name), fmus[name],
                     Experiment(duration=DURATION, until_periodic=False))
    differences = compared(summarize(result, GROUPS), references[name])
    assert max(differences.values()) < 0.01, differences


@pytest.mark.parametrize("name", SCENARIOS)
def test_model_exchange_with_fmpy_cvode_matches_reference(
        name: str, fmus: dict[str, Path], references: dict[str, dict]) -> None:
    dae = load_model(name).dae
    outputs = ["P_lv", "V_lv", "P_rv", "V_rv", "P_la", "P_ra", "P_as", "P_ap", "Q_ao", "Q_pu",
               "V_total", HEART_PHASE]
    samples = simulate_fmu(str(fmus[name]), fmi_type="ModelExchange", stop_time=DURATION,
                           output_interval=2e-3, output=outputs, relative_tolerance=1e-8)
    differences = compared(summarize(result_from_fmpy(samples, dae.units), ("heart",)),
                           references[name])
    assert max(differences.values()) < 0.01, differences


def test_fmpy_simulate_fmu_cosimulation_runs(fmus: dict[str, Path]) -> None:
    samples = simulate_fmu(str(fmus["normal"]), fmi_type="CoSimulation", stop_time=2.0,
                           output_interval=0.01, output=["P_as", "V_total"])
    assert samples["time"][-1] == pytest.approx(2.0)
    assert 60.0 < samples["P_as"].min() < samples["P_as"].max() < 140.0
    assert np.ptp(samples["V_total"]) < 1e-6 * 5100.0


def run_states(runner: FmuInstance, times: list[float], names: list[str]) -> np.ndarray:
    rows = []
    for t in times:
        runner.step_to(t)
        rows.append(runner.get(names))
    return np.array(rows)


def test_two_interleaved_instances_equal_each_alone(fmus: dict[str, Path]) -> None:
    names = ["P_as", "P_lv", "V_lv", "Q_ao"]
    times = list(np.arange(1, 301) * 0.01)
    alone = run_states(FmuInstance(fmus["normal"], "alone"), times, names)
    first, second = FmuInstance(fmus["normal"], "a"), FmuInstance(fmus["normal"], "b")
    second.set("HR", 90.0)
    rows_a, rows_b = [], []
    for t in times:
        first.step_to(t)
        second.step_to(t)
        rows_a.append(first.get(names))
        rows_b.append(second.get(names))
    assert np.array_equal(np.array(rows_a), alone)
    assert not np.allclose(np.array(rows_b), alone)


def test_saved_and_serialized_state_reproduce_continuation_bit_for_bit(
        fmus: dict[str, Path]) -> None:
    """Saved inside a 2 ms step (at 1.2345 s), so the state holds the step taken past it."""
    runner = FmuInstance(fmus["normal"])
    names = ["P_as", "P_lv", "V_lv", "LH.ventricle.V", "solver.steps"]
    runner.step_to(1.2345)
    state = runner.slave.getFMUstate()
    serialized = runner.slave.serializeFMUstate(state)
    times = [1.2349, 1.5, 2.0, 2.7001]
    first = run_states(runner, times, names)
    runner.slave.setFMUstate(state)
    runner.time = 1.2345
    again = run_states(runner, times, names)
    restored = runner.slave.deSerializeFMUstate(serialized)
    runner.slave.setFMUstate(restored)
    runner.time = 1.2345
    from_bytes = run_states(runner, times, names)
    assert np.array_equal(first, again)
    assert np.array_equal(first, from_bytes)


@pytest.mark.parametrize("settings", [{}, ERROR_CONTROL], ids=["fixed", "error_control"])
def test_communication_step_does_not_change_the_result(fmus: dict[str, Path],
                                                       settings: dict[str, float]) -> None:
    """Steps end on their own grid and events, not on communication points (those inside a
    step are read off its polynomial): every grid, on the steps' or not, takes the same
    steps and ends in the same state as one doStep."""
    names = ["LH.ventricle.V", "SAC.arteries.V", "PVC.veins.V", "P_as", "solver.steps",
             "solver.factorizations"]
    finals = []
    for dt in (3.0, 7e-4, 1e-3, 3e-3, 1e-2, 1e-1):
        runner = FmuInstance(fmus["normal"], start_values=settings)
        count = round(3.0 / dt)
        finals.append(run_states(runner, [3.0 * k / count for k in range(1, count + 1)],
                                 names)[-1])
    finals = np.array(finals)
    assert np.max(np.abs(finals - finals[0]) / (1.0 + np.abs(finals[0]))) < 1e-12


def test_values_set_inside_a_step_hold_from_that_point(fmus: dict[str, Path]) -> None:
    """Emax_lv lowered at 1.503 s, inside a 2 ms step that was taken past it: the states
    read there do not move, the run goes on from them, and matches IDAS with the same
    parameter event; setting a value unchanged keeps the step taken past the point."""
    model = load_model("normal")
    event = Event(1.503, "Emax_lv", Entry(0.8, "mmHg/ml", "test", "test"))
    reference = run_reference(model, Experiment(duration=3.0, until_periodic=False,
                                           events=(event,)))
    runner = FmuInstance(fmus["normal"])
    runner.step_to(1.503)
    before = runner.get(model.dae.x_names)
    runner.set("HR", runner.get(["HR"])[0])
    runner.step_to(1.5035)
    unchanged = FmuInstance(fmus["normal"])
    unchanged.step_to(1.5035)
    assert np.array_equal(runner.get(model.dae.x_names), unchanged.get(model.dae.x_names))
    runner = FmuInstance(fmus["normal"])
    runner.step_to(1.503)
    runner.set("Emax_lv", 0.8)
    assert np.array_equal(runner.get(model.dae.x_names), before)
    runner.step_to(3.0)
    states = runner.get(model.dae.x_names)
    expected = np.array([reference.signals[name][-1] for name in model.dae.x_names])
    assert np.max(np.abs(states - expected) / (1.0 + np.abs(expected))) < 1e-5


def test_heart_failure_switched_on_mid_run_lowers_pressure(fmus: dict[str, Path]) -> None:
    runner = FmuInstance(fmus["normal"])
    before = run_states(runner, list(np.arange(1, 401) * 0.01), ["P_as"]).max()
    runner.set("Emax_lv", 0.8)
    after = run_states(runner, list(4.0 + np.arange(1, 1201) * 0.01), ["P_as"])[-200:].max()
    assert after < before - 20.0


@pytest.mark.parametrize(("name", "value"), [
    ("HR", float("nan")), ("HR", 0.0), ("HR", 301.0), ("SAC.arterial_line.R", -1.0),
    ("SAC.arteries.C", 0.0), ("Emax_lv", float("inf")),
    ("pacemaker.ksys", 3.0),  # systole would be negative: a parameter constraint
])
def test_bad_values_are_rejected_and_the_instance_keeps_working(
        fmus: dict[str, Path], name: str, value: float) -> None:
    runner = FmuInstance(fmus["normal"])
    runner.step_to(0.5)
    old = runner.get([name])[0]
    with pytest.raises(FMICallException):
        runner.set(name, value)
    assert runner.get([name])[0] == old
    runner.step_to(1.0)
    runner.set(name, old * 1.01)
    runner.step_to(1.5)
    assert np.isfinite(runner.get(["P_as"])[0])


def test_wrong_guid_and_call_order_are_errors(fmus: dict[str, Path], tmp_path: Path) -> None:
    description = read_model_description(str(fmus["normal"]))
    folder = tmp_path / "unzipped"
    subprocess.run(["unzip", "-q", str(fmus["normal"]), "-d", str(folder)], check=True)
    wrong = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}", unzipDirectory=str(folder),
                      modelIdentifier=description.coSimulation.modelIdentifier, instanceName="x")
    with pytest.raises(Exception, match="instantiate"):
        wrong.instantiate()
    slave = FMU2Slave(guid=description.guid, unzipDirectory=str(folder),
                      modelIdentifier=description.coSimulation.modelIdentifier, instanceName="y")
    slave.instantiate()
    with pytest.raises(FMICallException):
        slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    with pytest.raises(FMICallException):
        slave.doStep(currentCommunicationPoint=0.5, communicationStepSize=0.01)
    slave.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.01)
    slave.terminate()
    slave.freeInstance()


def test_directional_derivative_is_exact(fmus: dict[str, Path]) -> None:
    runner = FmuInstance(fmus["normal"])
    runner.step_to(0.9)
    vr = runner.vr
    # P_as = (V_sa - V0) / C, so d P_as / d V_sa = 1 / C exactly
    derivative = runner.slave.getDirectionalDerivative([vr["P_as"]], [vr["SAC.arteries.V"]], [1.0])
    assert derivative[0] == pytest.approx(1.0 / 0.28, rel=1e-12)
    # the volume balance: sum of all volume derivatives does not change with any state
    dae = load_model("normal").dae
    volumes = [f"der({n})" for n in dae.x_names if dae.units[n] == "ml"]
    for known in ("SAC.arteries.V", "LH.ventricle.V", "PVC.veins.V"):
        column = runner.slave.getDirectionalDerivative([vr[n] for n in volumes], [vr[known]],
                                                       [1.0])
        assert abs(sum(column)) < 1e-9 * max(1.0, max(abs(c) for c in column))


def test_reset_returns_to_the_start(fmus: dict[str, Path]) -> None:
    runner = FmuInstance(fmus["normal"])
    first = run_states(runner, [0.3], ["P_as"])
    runner.slave.reset()
    runner.slave.setupExperiment(startTime=0.0)
    runner.slave.enterInitializationMode()
    runner.slave.exitInitializationMode()
    runner.time = 0.0
    assert np.array_equal(run_states(runner, [0.3], ["P_as"]), first)


def test_step_min_above_step_max_is_refused(fmus: dict[str, Path]) -> None:
    runner = FmuInstance(fmus["normal"])
    runner.slave.reset()
    vr = runner.vr
    bounds = [vr["solver.step_min"], vr["solver.step_max"]]
    with pytest.raises(FMICallException):
        runner.slave.setReal(bounds, [0.02, 0.01])
    with pytest.raises(FMICallException):
        runner.slave.setReal([vr["solver.step_min"]], [0.1])
    runner.slave.setReal(bounds, [0.005, 0.005])
    runner.slave.setupExperiment(startTime=0.0)
    runner.slave.enterInitializationMode()
    runner.slave.exitInitializationMode()
    assert runner.slave.getReal(bounds) == [0.005, 0.005]


def test_equal_step_bounds_give_fixed_steps(fmus: dict[str, Path]) -> None:
    """step_min = step_max: 500 steps/s of 2 ms, plus one per located event (the cut step)
    and the odd Newton-failure halving."""
    runner = FmuInstance(fmus["normal"], start_values={"solver.step_min": 2e-3,
                                                     "solver.step_max": 2e-3})
    runner.step_to(2.0)
    steps, events, rejected = runner.get(["solver.steps", "solver.events",
                                          "solver.rejected_steps"])
    assert 1000 <= steps - events <= 1002
    assert rejected == 0


def test_error_controlled_steps_match_the_reference_at_a_beat_start(
        fmus: dict[str, Path]) -> None:
    """Error control on (steps 1e-5 to 10 ms), one doStep to the 5th beat start (75 bpm):
    states within 1e-5 of IDAS."""
    model = load_model("normal")
    reference = run_reference(model, Experiment(duration=4.0, until_periodic=False))
    runner = FmuInstance(fmus["normal"], start_values={"solver.step_min": 1e-5,
                                                     "solver.step_max": 1e-2})
    runner.step_to(4.0)
    states = runner.get(model.dae.x_names)
    steps = runner.get(["solver.steps"])[0]
    expected = np.array([reference.signals[name][-1] for name in model.dae.x_names])
    assert reference.t[-1] == pytest.approx(4.0)
    assert np.max(np.abs(states - expected) / (1.0 + np.abs(expected))) < 1e-5
    assert steps < 0.75 * 4.0 * 500
