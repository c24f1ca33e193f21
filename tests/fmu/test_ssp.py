"""SSP packages (`hemofmu build-ssp`): what SystemStructure.ssd and the .ssv files say, read
back with pyssp-standard against the SSP 1.0 schemas; and the packages in other tools:
libcosim and Ecos run the LVAD package as the master of cosim/couple_lvad.py
(fmu/coupling.run_coupled) does at the same step, both apply the .ssv bindings, fmpy.ssp
runs it without the LinearTransformation; the coronary package's states agree between
libcosim and Ecos and follow the closed loop's own coronary block."""

from __future__ import annotations

import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from pyssp_standard import SSP, SSV

from hemofmu.cli import main
from hemofmu.errors import InputError
from hemofmu.fmu.ssp_masters import (
    Probe,
    ecos_unavailable,
    run_couple_lvad,
    run_ecos,
    run_fmpy_ssp,
    run_libcosim,
)
from hemofmu.fmu.ssp_package import build_ssp, component_fmu, read_connections, si_unit
from hemofmu.fmu.ssp_systems import (
    CORONARY_NORMAL,
    LVAD_TWO_FMU,
    SspComponent,
    SspConnection,
    SspSystem,
    ssp_system,
)

STEP = 1e-3  # s, the communication step of every run here
FAST_STEPS = 1000  # 1 s
SLOW_STEPS = 10_000  # 10 s, about 12 beats
PRESSURE_AGREEMENT = 1e-6  # mmHg, issue 24
PRESSURES = [("circulation", n) for n in ("P_lv", "P_la", "P_as", "P_rv", "P_ra", "P_ap")]
PRESSURES += [("pump", "P_pn")]
FLOWS = [("pump", "Q_in"), ("pump", "Q_out")]


@pytest.fixture(scope="module")
def lvad_ssp(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The LVAD system's package, built once by the command."""
    out = tmp_path_factory.mktemp("ssp") / "lvad_two_fmu.ssp"
    assert main(["build-ssp", "lvad_two_fmu", "--out", str(out), "--quiet"]) == 0
    return out


def test_package_holds_the_fmus_and_parameter_sets(lvad_ssp: Path) -> None:
    names = set(zipfile.ZipFile(lvad_ssp).namelist())
    assert {"SystemStructure.ssd", "resources/circulation.fmu", "resources/pump.fmu",
            "resources/circulation.ssv", "resources/pump.ssv"} <= names


def test_system_structure_is_valid_ssp_and_complete(lvad_ssp: Path) -> None:
    with SSP(lvad_ssp, mode="r") as package, package.system_structure as ssd:
        ssd.__check_compliance__()  # SystemStructureDescription.xsd (raises if invalid)
        components = {c.name: c for c in ssd.system.elements}
        assert ssd.default_experiment.stop_time == LVAD_TWO_FMU.stop_time
        units = {u.name for u in ssd.units}
    assert set(components) == {"circulation", "pump"}
    pump = components["pump"]
    assert pump.source == "resources/pump.fmu"
    assert [b.source for b in pump.parameter_bindings] == ["resources/pump.ssv"]
    kinds = {c.name: (c.kind, c.type_.unit) for c in pump.connectors}
    assert kinds["P_in"] == ("input", "mmHg") and kinds["Q_in"] == ("output", "ml/s")
    assert {"mmHg", "ml/s"} <= units


def test_the_inflow_sign_is_a_linear_transformation(lvad_ssp: Path) -> None:
    assert read_connections(lvad_ssp) == LVAD_TWO_FMU.connections
    negated = [c for c in LVAD_TWO_FMU.connections if c.factor != 1.0]
    assert [(c.start, c.end, c.factor) for c in negated] == [
        (("pump", "Q_in"), ("circulation", "Q_vad_inlet"), -1.0)]


def test_parameter_sets_hold_every_parameter_of_the_units(lvad_ssp: Path,
                                                          tmp_path: Path) -> None:
    zipfile.ZipFile(lvad_ssp).extractall(tmp_path)
    for component in LVAD_TWO_FMU.components:
        _fmu, table = component_fmu(component)
        with SSV(tmp_path / "resources" / f"{component.name}.ssv") as ssv:
            ssv.__check_compliance__()
            assert ssv.ssv_elem.name == LVAD_TWO_FMU.name
            values = {p["name"]: float(p["type_value"].parameter["value"])
                      for p in ssv.parameters}
        expected = {v.name: v.start for v in table if v.kind in ("parameter", "solver")}
        assert values == expected


def test_unknown_system_and_bad_links_are_named() -> None:
    with pytest.raises(InputError, match="nope: no such system; choose lvad_two_fmu"):
        ssp_system("nope")
    wrong = SspSystem("wrong", "a flow into a pressure input",
                      (SspComponent("pump", "polvad"),),
                      (SspConnection(("pump", "Q_in"), ("pump", "P_in")),))
    with pytest.raises(InputError, match=r"pump.P_in: unit mmHg does not match ml/s"):
        build_ssp(wrong, Path("unused.ssp"))
    missing = SspSystem("missing", "no such output", (SspComponent("pump", "polvad"),),
                        (SspConnection(("pump", "P_la"), ("pump", "P_in")),))
    with pytest.raises(InputError, match=r"pump.P_la: not an output of polvad"):
        build_ssp(missing, Path("unused.ssp"))


def test_a_unit_without_si_definition_is_named() -> None:
    with pytest.raises(InputError, match="furlongs/fortnight-ish: unit has no SI definition"):
        si_unit("furlongs/fortnight-ish")
    assert si_unit("mmHg").base_unit.factor == pytest.approx(133.322387415)


def test_fmi3_components_wait_for_the_fmi3_export() -> None:
    with pytest.raises(InputError, match="FMI 3 components are not built yet"):
        component_fmu(SspComponent("pump", "polvad", fmi_version=3))


def test_build_ssp_command_names_a_bad_system(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["build-ssp", "nope", "--quiet"]) == 2
    assert "build-ssp: nope: no such system" in capsys.readouterr().err


def test_a_missing_ecos_is_said_in_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ecospy", None)  # import ecospy now fails
    reason = ecos_unavailable()
    assert reason.startswith("Ecos cannot load") and "\n" not in reason


def require_ecos() -> None:
    """Skip, saying why in one line, where Ecos cannot load."""
    reason = ecos_unavailable()
    if reason:
        pytest.skip(reason)


@pytest.fixture(scope="module")
def reference() -> np.ndarray:
    """couple_lvad's pressures and flows over FAST_STEPS."""
    return run_couple_lvad(STEP, FAST_STEPS, PRESSURES + FLOWS)


def test_libcosim_runs_the_lvad_package_as_couple_lvad(lvad_ssp: Path,
                                                       reference: np.ndarray) -> None:
    theirs = run_libcosim(lvad_ssp, STEP, FAST_STEPS, PRESSURES + FLOWS)
    assert np.abs(theirs - reference)[:, :len(PRESSURES)].max() < PRESSURE_AGREEMENT
    assert np.abs(theirs - reference)[:, len(PRESSURES):].max() < 1e-5  # ml/s


def test_ecos_runs_the_lvad_package_as_couple_lvad(lvad_ssp: Path,
                                                   reference: np.ndarray) -> None:
    require_ecos()
    theirs = run_ecos(lvad_ssp, STEP, FAST_STEPS, PRESSURES + FLOWS, LVAD_TWO_FMU.name)
    assert np.abs(theirs - reference)[:, :len(PRESSURES)].max() < PRESSURE_AGREEMENT
    assert np.abs(theirs - reference)[:, len(PRESSURES):].max() < 1e-5  # ml/s


def with_values(package: Path, out: Path, values: dict[Probe, float]) -> Path:
    """A copy of the package whose .ssv files set `values` (pyssp-standard edits them)."""
    out.write_bytes(package.read_bytes())
    with SSP(out, mode="a") as copy:
        copy.mark_changed()
        for (component, name), value in values.items():
            with SSV(copy.ssp_resource_path / f"{component}.ssv", mode="a") as ssv:
                (parameter,) = [p for p in ssv.parameters if p["name"] == name]
                parameter["type_value"].parameter["value"] = repr(value)
    return out


def test_both_tools_apply_the_parameter_bindings(lvad_ssp: Path, tmp_path: Path) -> None:
    # a tunable parameter and a fixed one (set before initialization only)
    values = {("pump", "BPM"): 60.0, ("circulation", "blood_volume"): 5500.0}
    edited = with_values(lvad_ssp, tmp_path / "edited.ssp", values)
    probes = [*values, ("circulation", "V_total")]
    runs = {"libcosim": run_libcosim(edited, STEP, 1, probes)}
    if ecos_unavailable() is None:
        runs["ecos"] = run_ecos(edited, STEP, 1, probes, LVAD_TWO_FMU.name)
    for tool, row in runs.items():
        assert list(row[0, :2]) == list(values.values()), tool
        assert row[0, 2] == pytest.approx(5500.0, abs=0.1), tool  # the circulation's blood
    require_ecos()


def test_fmpy_ssp_runs_the_package_without_the_transformation(lvad_ssp: Path,
                                                              reference: np.ndarray) -> None:
    probes = [("pump", "Q_in"), ("circulation", "Q_vad_inlet"), ("circulation", "P_la")]
    theirs = run_fmpy_ssp(lvad_ssp, STEP, FAST_STEPS, probes)
    # the inlet port gets +Q_in: fmpy.ssp copies each connection as it is, so the pump's
    # draw is fed to the atrium and the run leaves the coupled system (4.3 mmHg in 1 s)
    assert np.array_equal(theirs[:, 0], theirs[:, 1])
    p_la = reference[:, PRESSURES.index(("circulation", "P_la"))]
    assert np.abs(theirs[:, 2] - p_la).max() > 1.0


@pytest.mark.slow  # 10 s in each tool and in couple_lvad's master (about 25 s here)
def test_ten_seconds_of_the_lvad_package_agree(lvad_ssp: Path) -> None:
    require_ecos()
    ours = run_couple_lvad(STEP, SLOW_STEPS, PRESSURES)
    for theirs in (run_libcosim(lvad_ssp, STEP, SLOW_STEPS, PRESSURES),
                   run_ecos(lvad_ssp, STEP, SLOW_STEPS, PRESSURES, LVAD_TWO_FMU.name)):
        assert np.abs(theirs - ours).max() < PRESSURE_AGREEMENT


def coronary_runs(system: SspSystem, package: Path) -> dict[str, np.ndarray]:
    """The coronary volumes (states) of the unit and of the closed loop's own block."""
    probes = [(c, v) for v in ("V_lcx", "V_lad", "V_ven") for c in ("coronary", "circulation")]
    return {"libcosim": run_libcosim(package, STEP, 2 * FAST_STEPS, probes),
            "ecos": run_ecos(package, STEP, 2 * FAST_STEPS, probes, system.name)}


@pytest.mark.slow  # builds the normal circulation's package (about 10 s) and runs 2 s twice
def test_coronary_package_in_both_tools(tmp_path: Path) -> None:
    require_ecos()
    package = build_ssp(CORONARY_NORMAL, tmp_path / "coronary_normal.ssp")
    assert "resources/coronary.ssv" in zipfile.ZipFile(package).namelist()
    runs = coronary_runs(CORONARY_NORMAL, package)
    assert np.abs(runs["libcosim"] - runs["ecos"]).max() < 1e-9  # ml
    # the unit, fed the loop's pressures held over 1 ms, tracks the loop's own block
    unit, loop = runs["ecos"][:, 0::2], runs["ecos"][:, 1::2]
    assert np.abs(unit - loop).max() < 0.01  # ml
