"""Flattening models/circulation.toml: structure, index 1, conservation, start state, edits."""

from __future__ import annotations

import itertools
import shutil
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from hemofmu.errors import InputError
from hemofmu.model import Model, load_model
from hemofmu.model.dae import Dae
from hemofmu.model.netlist import load_netlist
from hemofmu.model.network import flatten
from hemofmu.solve.reference import ReferenceSolver

PAPER_SYMBOLS = ("P_lv", "V_lv", "P_rv", "V_rv", "P_la", "P_ra", "P_as", "P_vs", "P_ap", "P_vp",
                 "Q_ao", "Q_mi", "Q_tr", "Q_pu", "V_total")
VALVE_MODES = {"LH.mitral_valve.open", "LH.aortic_valve.open", "RH.tricuspid_valve.open",
               "RH.pulmonary_valve.open"}
CORONARY_MODES = {f"CC.{flow}.forward" for flow in ("Q_lcx1", "Q_lad1", "Q_lcx2", "Q_lad2",
                                                     "Q_ven")}
VOLUME_STATES = {"LH.atrium.V", "LH.ventricle.V", "SAC.arteries.V", "SAC.periphery.V",
                 "SVC.splanchnic_veins.V", "SVC.extrasplanchnic_veins.V", "RH.atrium.V",
                 "RH.ventricle.V", "PAC.arteries.V", "PAC.periphery.V", "PVC.veins.V",
                 "CC.V_lcx", "CC.V_lad", "CC.V_ven"}
CORONARY_VOLUMES = {"CC.V_lcx", "CC.V_lad", "CC.V_ven"}
OTHER_STATES = {"pacemaker.phase", "SAC.arterial_line.q", "PAC.arterial_line.q"}


@pytest.fixture(scope="module")
def dae(models_dir: Path) -> Dae:
    return flatten(load_netlist(models_dir / "circulation.toml"))


@pytest.fixture(scope="module")
def normal() -> Model:
    return load_model("normal")


@pytest.fixture
def netlist_copy(tmp_path: Path, models_dir: Path) -> Path:
    path = tmp_path / "circulation.toml"
    shutil.copy(models_dir / "circulation.toml", path)
    return path


def start(model: Model) -> tuple[np.ndarray, np.ndarray]:
    x0, z0 = (np.asarray(v, dtype=float).ravel() for v in model.dae.f_start(model.parameters))
    return x0, z0


def consistent_start(model: Model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start state, consistent algebraics and valve modes at t = 0."""
    x0, z0 = start(model)
    solver = ReferenceSolver(model.dae, 1e-9, 1e-9)
    m, z = solver.consistent_modes(0.0, x0, z0, np.zeros(0), model.parameters,
                                   np.zeros(model.dae.m.numel()))
    return x0, z, m


def volume_rate_sum(dae: Dae, p: np.ndarray, rng: np.random.Generator, samples: int,
                    blood_states: set[str] = VOLUME_STATES) -> tuple[float, float]:
    """Largest |sum of blood-volume rates| and largest |single rate| over random points.

    The coronary volumes are drawn from 0.5-20 ml: the venous pressure grows like
    exp(sigma V_ven), and at hundreds of ml its flows would swamp every other rate.
    """
    blood = [i for i, name in enumerate(dae.x_names) if name in blood_states]
    assert len(blood) == len(blood_states)
    coronary = [i for i, name in enumerate(dae.x_names) if name in CORONARY_VOLUMES]
    worst_sum, scale = 0.0, 0.0
    for _ in range(samples):
        x = rng.uniform(10.0, 500.0, dae.x.numel())
        x[coronary] = rng.uniform(0.5, 20.0, len(coronary))
        z = rng.uniform(0.0, 150.0, dae.z.numel())
        m = rng.integers(0, 2, dae.m.numel()).astype(float)
        ode = np.asarray(dae.f_dae(rng.uniform(0, 5), x, z, np.zeros(0), p, m)[0]).ravel()
        worst_sum = max(worst_sum, abs(ode[blood].sum()))
        scale = max(scale, np.max(np.abs(ode[blood])))
    return worst_sum, scale


def test_states(dae: Dae) -> None:
    assert set(dae.x_names) == VOLUME_STATES | OTHER_STATES
    assert len(dae.x_names) == len(VOLUME_STATES) + len(OTHER_STATES) == 17


def test_algebraics_are_the_ventricle_pressures_and_the_coronary_bifurcation(dae: Dae) -> None:
    assert set(dae.z_names) == {"LH.ventricle.P_v", "RH.ventricle.P_v", "CC.P_lca"}
    assert dae.z.numel() == dae.alg.numel() == 3


def test_valve_and_coronary_direction_modes_and_guards(dae: Dae) -> None:
    assert set(dae.m_names) == VALVE_MODES | CORONARY_MODES
    assert dae.m.numel() == dae.guard.numel() == 9


def test_no_open_inputs(dae: Dae) -> None:
    assert dae.u_names == ()


def test_paper_symbols_are_outputs_with_units(dae: Dae) -> None:
    assert set(PAPER_SYMBOLS) <= set(dae.y_names)
    for symbol in PAPER_SYMBOLS:
        expected = {"P": "mmHg", "Q": "ml/s", "V": "ml"}[symbol[0]]
        assert dae.units[symbol] == expected, symbol


def test_outputs_are_the_named_variables(normal: Model) -> None:
    dae = normal.dae
    x0, z, m = consistent_start(normal)
    y = np.asarray(dae.f_output(0.0, x0, z, np.zeros(0), normal.parameters, m,
                                   np.array(dae.d_start))).ravel()
    out = dict(zip(dae.y_names, y, strict=True))
    x = dict(zip(dae.x_names, x0, strict=True))
    assert out["P_lv"] == pytest.approx(z[dae.index("z", "LH.ventricle.P_v")])
    assert out["V_rv"] == pytest.approx(x["RH.ventricle.V"])
    c, v0 = normal.value("LH.atrium.C"), normal.value("LH.atrium.V0")
    assert out["P_la"] == pytest.approx((x["LH.atrium.V"] - v0) / c)
    c, v0 = normal.value("SAC.arteries.C"), normal.value("SAC.arteries.V0")
    assert out["P_as"] == pytest.approx((x["SAC.arteries.V"] - v0) / c)
    r_closed = normal.value("LH.aortic_valve.R_closed")
    assert m[dae.index("m", "LH.aortic_valve.open")] == 0.0
    assert out["Q_ao"] == pytest.approx((out["P_lv"] - out["P_as"]) / r_closed)


def test_parameters_and_aliases(dae: Dae) -> None:
    assert dae.p_names[-1] == "blood_volume"
    assert dae.index("p", "HR") == dae.p_names.index("pacemaker.HR")
    assert dae.index("p", "Emax_lv") == dae.p_names.index("LH.ventricle.Emax")
    assert dae.units["SAC.arteries.C"] == "ml/mmHg"
    assert dae.units["LH.aortic_valve.R_open"] == "mmHg*s/ml"
    with pytest.raises(KeyError):
        dae.index("p", "no.such.parameter")


def test_index_one_at_start(normal: Model) -> None:
    dae = normal.dae
    x0, z, m = consistent_start(normal)
    jac = ca.Function("J", dae.inputs, [ca.jacobian(dae.alg, dae.z)])
    matrix = np.asarray(jac(0.0, x0, z, np.zeros(0), normal.parameters, m))
    assert abs(np.linalg.det(matrix)) > 1e-3
    assert np.linalg.cond(matrix) < 1e6


def test_index_one_for_every_valve_configuration(normal: Model) -> None:
    """All 16 valve configurations, each with a few coronary direction combinations."""
    dae = normal.dae
    x0, z, _ = consistent_start(normal)
    jac = ca.Function("J", dae.inputs, [ca.jacobian(dae.alg, dae.z)])
    valves = [dae.index("m", name) for name in sorted(VALVE_MODES)]
    coronary = [dae.index("m", name) for name in sorted(CORONARY_MODES)]
    rng = np.random.default_rng(2024)
    coronary_combos = [np.ones(5), np.zeros(5), *rng.integers(0, 2, (3, 5)).astype(float)]
    for valve_modes in itertools.product((0.0, 1.0), repeat=4):
        for coronary_modes in coronary_combos:
            m = np.zeros(dae.m.numel())
            m[valves], m[coronary] = valve_modes, coronary_modes
            for activation_time in (0.0, 0.1, 0.2):
                matrix = np.asarray(jac(activation_time, x0, z, np.zeros(0),
                                        normal.parameters, m))
                assert abs(np.linalg.det(matrix)) > 1e-3, m


def test_ventricle_equation_stays_implicit(dae: Dae) -> None:
    assert ca.depends_on(ca.jacobian(dae.alg, dae.z), dae.z)


def test_total_blood_volume_rate_is_zero(dae: Dae, normal: Model) -> None:
    rng = np.random.default_rng(12345)
    worst, scale = volume_rate_sum(dae, normal.parameters, rng, 50)
    assert scale > 1.0
    assert worst < 1e-9 * scale


def test_v_total_is_the_sum_of_volume_states(dae: Dae) -> None:
    v_total = dae.y[dae.y_names.index("V_total")]
    gradient = np.asarray(ca.evalf(ca.jacobian(v_total, dae.x))).ravel()
    expected = [1.0 if name in VOLUME_STATES else 0.0 for name in dae.x_names]
    assert gradient == pytest.approx(expected)


@pytest.mark.parametrize(("scenario", "volume"), [("normal", 5100.0), ("lhf", 5700.0),
                                                  ("rhf", 6000.0)])
def test_start_state_holds_the_blood_volume(scenario: str, volume: float) -> None:
    model = load_model(scenario)
    assert model.value("blood_volume") == volume
    x0, _ = start(model)
    blood = [i for i, name in enumerate(model.dae.x_names) if name in VOLUME_STATES]
    assert len(blood) == len(VOLUME_STATES)
    assert x0[blood].sum() == pytest.approx(volume, rel=1e-12)
    assert np.all(x0[blood] > 0.0)


def test_start_deficit_shared_in_proportion_to_compliance(normal: Model) -> None:
    """Every compliance gets the same pressure offset from its netlist start pressure."""
    model = normal.with_values({"blood_volume": 4300.0})
    x0, _ = start(model)
    netlist = load_netlist(model.scenario.netlist)
    offsets = []
    for inst in netlist.instances:
        if inst.cls.__name__ in {"Compliance", "Atrium"}:
            volume = x0[model.dae.index("x", f"{inst.path}.V")]
            pressure = (volume - model.value(f"{inst.path}.V0")) / model.value(f"{inst.path}.C")
            offsets.append(pressure - inst.options["start_pressure"])
    assert len(offsets) == 9
    assert offsets == pytest.approx([offsets[0]] * len(offsets), abs=1e-9)
    assert offsets[0] < 0.0
    # The coronary volumes have no fill weight: the deficit leaves them where they start.
    coronary = [model.dae.index("x", name) for name in sorted(CORONARY_VOLUMES)]
    x_full, _ = start(normal)
    assert x0[coronary] == pytest.approx(x_full[coronary], rel=1e-12)
    assert np.all(x0[coronary] > 0.0)
    assert x0[model.dae.index("x", "CC.V_ven")] == pytest.approx(normal.value("CC.V_ven0"))


def test_removing_a_connection_names_the_unconnected_port(netlist_copy: Path,
                                                          edit: Callable) -> None:
    edit(netlist_copy, '  ["PVC.outlet", "LH.inlet"],\n', "")
    with pytest.raises(InputError) as info:
        flatten(load_netlist(netlist_copy))
    assert info.value.source == str(netlist_copy)
    assert info.value.key == "PVC.venous_resistance.outlet"
    assert "not connected" in str(info.value)


def test_unknown_port_reference(netlist_copy: Path, edit: Callable) -> None:
    edit(netlist_copy, '["LH.outlet", "SAC.inlet", "CC.inlet"]',
         '["LH.outlet", "SAC.inlett", "CC.inlet"]')
    with pytest.raises(InputError) as info:
        flatten(load_netlist(netlist_copy))
    assert info.value.key == "SAC.inlett"
    assert str(netlist_copy) in str(info.value)


def test_unknown_component_type(netlist_copy: Path, edit: Callable) -> None:
    edit(netlist_copy, 'type = "Pacemaker"', 'type = "Pacemakr"')
    with pytest.raises(InputError) as info:
        load_netlist(netlist_copy)
    assert info.value.source == str(netlist_copy)
    assert info.value.key == "pacemaker.type"
    assert "Pacemakr" in str(info.value)


def test_unknown_component_option(netlist_copy: Path, edit: Callable) -> None:
    edit(netlist_copy, 'atrium = { type = "Atrium", start_pressure = 8.0 }',
         'atrium = { type = "Atrium", start_presure = 8.0 }')
    with pytest.raises(InputError) as info:
        load_netlist(netlist_copy)
    assert info.value.key == "LH.atrium.start_presure"


def test_non_numeric_component_option(netlist_copy: Path, edit: Callable) -> None:
    edit(netlist_copy, 'start_volume = 120.0', 'start_volume = "full"')
    with pytest.raises(InputError) as info:
        load_netlist(netlist_copy)
    assert info.value.key == "LH.ventricle.start_volume"


def test_unknown_top_level_key(netlist_copy: Path) -> None:
    netlist_copy.write_text("colour = 'red'\n" + netlist_copy.read_text())
    with pytest.raises(InputError) as info:
        load_netlist(netlist_copy)
    assert info.value.key == "colour"


def test_malformed_netlist(netlist_copy: Path, edit: Callable) -> None:
    edit(netlist_copy, "[blocks.SAC]\n", "[blocks.SAC\n")
    with pytest.raises(InputError) as info:
        load_netlist(netlist_copy)
    assert info.value.source == str(netlist_copy)
    assert "malformed TOML" in str(info.value)


def test_unknown_signal_output(netlist_copy: Path, edit: Callable) -> None:
    edit(netlist_copy, '["pacemaker.activation", "RH.ventricle.activation"]',
         '["pacemaker.activaton", "RH.ventricle.activation"]')
    with pytest.raises(InputError) as info:
        flatten(load_netlist(netlist_copy))
    assert info.value.key == "pacemaker.activaton"


def test_unconnected_signal_input_becomes_a_model_input(netlist_copy: Path,
                                                        edit: Callable) -> None:
    edit(netlist_copy, '  ["pacemaker.activation", "RH.ventricle.activation"],\n', "")
    dae = flatten(load_netlist(netlist_copy))
    assert dae.u_names == ("RH.ventricle.activation",)
    assert ca.depends_on(dae.alg, dae.u)


def test_output_naming_a_missing_variable(netlist_copy: Path, edit: Callable) -> None:
    edit(netlist_copy, 'P_lv = "LH.ventricle.P_v"', 'P_lv = "LH.ventricle.Pv"')
    with pytest.raises(InputError) as info:
        flatten(load_netlist(netlist_copy))
    assert info.value.key == "outputs.P_lv"


def test_alias_to_a_missing_parameter(netlist_copy: Path, edit: Callable) -> None:
    edit(netlist_copy, 'HR = "pacemaker.HR"', 'HR = "pacemaker.rate"')
    with pytest.raises(InputError) as info:
        flatten(load_netlist(netlist_copy))
    assert info.value.key == "aliases.HR"


def test_extra_resistor_and_compliance_add_one_state(netlist_copy: Path, edit: Callable,
                                                     dae: Dae, normal: Model) -> None:
    edit(netlist_copy, 'connections = [["veins.port", "venous_resistance.inlet"]]',
         'connections = [["veins.port", "extra_resistance.inlet"],\n'
         '  ["extra_resistance.outlet", "extra_veins.port", "venous_resistance.inlet"]]')
    edit(netlist_copy, 'venous_resistance = { type = "Resistor" }\n',
         'venous_resistance = { type = "Resistor" }\n'
         'extra_resistance = { type = "Resistor" }\n'
         'extra_veins = { type = "Compliance", start_pressure = 7.0 }\n')
    grown = flatten(load_netlist(netlist_copy))
    assert grown.x.numel() == dae.x.numel() + 1
    assert set(grown.x_names) - set(dae.x_names) == {"PVC.extra_veins.V"}
    assert grown.z_names == dae.z_names
    assert set(grown.p_names) - set(dae.p_names) == {
        "PVC.extra_resistance.R", "PVC.extra_veins.C", "PVC.extra_veins.V0"}
    extra = {"PVC.extra_resistance.R": 0.01, "PVC.extra_veins.C": 5.0, "PVC.extra_veins.V0": 50.0}
    values = dict(zip(normal.dae.p_names, normal.parameters, strict=True)) | extra
    p = np.array([values[name] for name in grown.p_names])
    worst, scale = volume_rate_sum(grown, p, np.random.default_rng(7), 20,
                                   VOLUME_STATES | {"PVC.extra_veins.V"})
    assert scale > 1.0
    assert worst < 1e-9 * scale
