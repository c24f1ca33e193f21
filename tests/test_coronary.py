"""The coronary circulation block (paper Eqs. 2-19): equations in both flow directions,
the closed-loop targets, sinus occlusion, and the open-loop unit FMU."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from hemofmu.codegen.build import build_fmu, scenario_spec
from hemofmu.components.base import Scope
from hemofmu.components.coronary import V_FLOOR, CoronaryCirculation
from hemofmu.fmu_simulate import FmuRunner
from hemofmu.model import load_model
from hemofmu.runner import Run, run_scenario
from hemofmu.scenarios import UNITS

VALUES = {"R_lca": 1.8, "R_lcx1": 33.0, "R_lad1": 30.0, "R_lcx2": 12.0, "R_lad2": 11.0,
          "C_lcx": 0.025, "C_lad": 0.03, "V0_lcx": 4.0, "V0_lad": 3.0, "k_sqz": 0.75,
          "beta": 60.0, "chi_ven": 2.25, "sigma": 0.6, "V_ven0": 12.0, "R_ven": 1.0, "R_ex": 6.0,
          "P_venoff": 1.5}


@pytest.fixture(scope="module")
def block() -> tuple[Scope, ca.Function]:
    """The CC component alone; a function of (states, P_lca, port pressures, P_lv, modes)."""
    scope = Scope("CC", ca.SX.sym("t"), {})
    symbols = {spec.name: scope.param(spec) for spec in CoronaryCirculation.parameters}
    CoronaryCirculation().equations(scope, symbols)
    x = ca.vertcat(*[v.symbol for v in scope.states])
    z = ca.vertcat(*[v.symbol for v in scope.algebraics])
    m = ca.vertcat(*[v.symbol for v in scope.modes])
    lv = scope.signal_inputs["P_lv"].symbol
    outputs = {name.split(".", 1)[1]: expr for name, expr, _ in scope.outputs}
    fixed = ca.substitute(ca.vertcat(*outputs.values(), ca.vertcat(*scope.derivatives),
                                     ca.vertcat(*scope.residuals), ca.vertcat(*scope.guards)),
                          ca.vertcat(*symbols.values()), ca.DM(list(VALUES.values())))
    return scope, ca.Function("cc", [x, z, lv, m], [fixed]), list(outputs)


def evaluate(block, volumes, p_lca, p_il, p_ra, p_lv, modes) -> dict[str, float]:
    scope, function, names = block
    z = np.zeros(len(scope.algebraics))
    index = {v.name: k for k, v in enumerate(scope.algebraics)}
    z[index["CC.P_lca"]] = p_lca
    z[index["CC.inlet.p"]] = p_il
    z[index["CC.sinus.p"]] = p_ra
    z[index["CC.thebesian.p"]] = p_ra
    values = np.asarray(function(volumes, z, p_lv, modes)).ravel()
    out = dict(zip(names, values[:len(names)], strict=False))
    out["dV"] = values[len(names):len(names) + 3]
    out["guards"] = values[-6:]
    return out


def test_pressures_follow_eqs_3_to_5(block) -> None:
    v_lcx, v_lad, v_ven, p_lv = 6.0, 5.0, 13.0, 100.0
    out = evaluate(block, [v_lcx, v_lad, v_ven], 90.0, 95.0, 4.0, p_lv, np.ones(6))
    squeeze = VALUES["k_sqz"] * p_lv
    assert out["P_sqz"] == pytest.approx(squeeze)
    assert out["P_lcx"] == pytest.approx((v_lcx - 4.0) / 0.025 + squeeze)
    assert out["P_lad"] == pytest.approx((v_lad - 3.0) / 0.03 + squeeze)
    assert out["P_ven"] == pytest.approx(v_ven / 2.25 * np.exp(0.6 * (v_ven - 12.0)))


def test_forward_flows_use_plain_resistances(block) -> None:
    volumes, p_lca, p_ra = [5.0, 4.5, 12.5], 85.0, 4.0
    out = evaluate(block, volumes, p_lca, 90.0, p_ra, 0.0, np.ones(6))
    assert out["Q_lcx1"] == pytest.approx((p_lca - out["P_lcx"]) / 33.0)
    assert out["Q_lad1"] == pytest.approx((p_lca - out["P_lad"]) / 30.0)
    assert out["Q_lcx2"] == pytest.approx((out["P_lcx"] - out["P_ven"]) / 12.0)
    assert out["Q_lad2"] == pytest.approx((out["P_lad"] - out["P_ven"]) / 11.0)
    assert out["Q_ven"] == pytest.approx((out["P_ven"] - p_ra) / 1.0)
    assert out["Q_ex"] == pytest.approx((out["P_ven"] - p_ra + 1.5) / 6.0)
    assert out["Q_art"] == pytest.approx(out["Q_lcx1"] + out["Q_lad1"])
    assert np.all(out["guards"] > 0)


def test_backward_flows_add_volume_dependent_resistance(block) -> None:
    volumes, p_lca, p_ra, p_lv = [5.0, 4.5, 12.5], 40.0, 30.0, 120.0
    out = evaluate(block, volumes, p_lca, 45.0, p_ra, p_lv, np.zeros(6))
    beta = VALUES["beta"]
    assert out["Q_lcx1"] < 0 and out["Q_ven"] < 0
    assert out["Q_lcx1"] == pytest.approx((p_lca - out["P_lcx"]) / (33.0 + beta / 5.0**2))
    assert out["Q_lad1"] == pytest.approx((p_lca - out["P_lad"]) / (30.0 + beta / 4.5**2))
    assert out["Q_lcx2"] == pytest.approx((out["P_lcx"] - out["P_ven"]) / (12.0 + beta / 25.0))
    assert out["Q_ven"] == pytest.approx((out["P_ven"] - p_ra) / (1.0 + beta / 12.5**2))
    assert out["Q_ex"] == pytest.approx((out["P_ven"] - p_ra + 1.5) / (6.0 + beta / 12.5**2))


def test_volume_balances_eqs_17_to_19(block) -> None:
    out = evaluate(block, [5.0, 4.5, 12.5], 85.0, 90.0, 4.0, 10.0, np.ones(6))
    assert out["dV"][0] == pytest.approx(out["Q_lcx1"] - out["Q_lcx2"])
    assert out["dV"][1] == pytest.approx(out["Q_lad1"] - out["Q_lad2"])
    assert out["dV"][2] == pytest.approx(out["Q_lcx2"] + out["Q_lad2"] - out["Q_ven"] - out["Q_ex"])


def test_collapsed_bed_resistance_is_finite(block) -> None:
    out = evaluate(block, [0.0, 4.5, 12.5], 40.0, 45.0, 4.0, 150.0, np.zeros(6))
    assert np.isfinite(out["Q_lcx1"])
    expected = (40.0 - out["P_lcx"]) / (33.0 + 60.0 / V_FLOOR**2)
    assert out["Q_lcx1"] == pytest.approx(expected)


@pytest.fixture(scope="module")
def cso() -> Run:
    return run_scenario("cso", show_progress=False)


def test_normal_coronary_targets(normal_run: Run) -> None:
    s = normal_run.summary
    assert 200.0 <= s["coronary_flow_ml_min"] <= 250.0
    assert s["coronary_diastolic_fraction"] >= 0.6
    result = normal_run.result
    a, b = result.last_beats(1)
    mask = result.window(a, b)
    inflow, pressure = result["Q_art"][mask], result["P_lv"][mask]
    assert np.mean(inflow[pressure > 80.0]) < 0.5 * np.mean(inflow[pressure < 20.0])


def test_sinus_occlusion(normal_run: Run, cso: Run) -> None:
    normal, occluded = normal_run.summary, cso.summary
    assert cso.result.parameter_events and cso.result.parameter_events[0][1] == "R_ven"
    assert occluded["coronary_venous_mean_mmhg"] >= 2.5 * normal["coronary_venous_mean_mmhg"]
    assert occluded["coronary_flow_ml_min"] < normal["coronary_flow_ml_min"]
    assert occluded["capillary_to_vein_min_ml_s"] < 0.0
    assert occluded["capillary_to_vein_min_ml_s"] < normal["capillary_to_vein_min_ml_s"]
    assert abs(occluded["blood_volume_drift_ml"]) < 1e-6 * occluded["blood_volume_ml"]
    assert cso.result["Q_ven"][-1] == pytest.approx(0.0, abs=1e-6)


def test_open_loop_unit_fmu(tmp_path: Path) -> None:
    fmu = build_fmu(scenario_spec(load_model("coronary", folder=UNITS)), tmp_path / "cc.fmu")
    assert validate_fmu(str(fmu)) == []
    runner = FmuRunner(fmu)
    assert {"P_il", "P_lv", "P_ra"} <= set(runner.vr)
    flows = []
    for level in (60.0, 120.0):
        runner.set("P_il", level)
        runner.step_to(runner.time + 10.0)
        flows.append(runner.get(["Q_art", "Q_ven", "Q_ex"]))
    low, high = flows
    assert high[0] > low[0] > 0.0
    assert high[0] == pytest.approx(high[1] + high[2], rel=1e-3)  # steady: inflow = outflow
    runner.close()
