"""The coronary circulation block (paper Eqs. 2-19): equations in both flow directions,
the closed-loop targets, sinus occlusion, and the open-loop unit FMU."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from fmpy.validation import validate_fmu

from hemofmu.codegen.build import build_fmu
from hemofmu.components.base import Scope
from hemofmu.components.coronary import V_FLOOR, CoronaryCirculation
from hemofmu.demo.fig5 import PERFUSION_LEVELS, fig5
from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.kernel_fmu import scenario_spec
from hemofmu.model import load_model
from hemofmu.model.scenarios import UNITS
from hemofmu.run.scenario import Run

VALUES = {"R_lca": 1.8, "R_lcx1": 33.0, "R_lad1": 30.0, "R_lcx2": 12.0, "R_lad2": 11.0,
          "C_lcx": 0.025, "C_lad": 0.03, "k_sqz": 0.75,
          "beta": 60.0, "chi_ven": 2.25, "sigma": 0.6, "V_ven0": 12.0, "R_ven": 1.0, "R_ex": 6.0,
          "P_venoff": 1.5}


@pytest.fixture(scope="module")
def block() -> tuple[Scope, ca.Function, list[str]]:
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


SWITCHED = ("Q_lcx1", "Q_lad1", "Q_lcx2", "Q_lad2", "Q_ven")
# Hand-built states (V_lcx, V_lad, V_ven in ml; P_lca, P_ra, P_lv in mmHg) in which every
# switched flow runs "to the coronary capillaries" (paper Eqs. 6-10) or "from" them (11-15).
TO_CAPILLARIES = ((0.9, 0.8, 16.0), 85.0, 90.0, 0.0)
FROM_CAPILLARIES = ((1.0, 0.5, 12.5), 40.0, 4.0, 120.0)


def evaluate(block, volumes, p_lca, p_il, p_ra, p_lv) -> dict[str, float]:
    """Outputs, dV/dt and guards at a state, each mode set from the sign of its guard."""
    scope, function, names = block
    z = np.zeros(len(scope.algebraics))
    index = {v.name: k for k, v in enumerate(scope.algebraics)}
    z[index["CC.P_lca"]] = p_lca
    z[index["CC.inlet.p"]] = p_il
    z[index["CC.sinus.p"]] = p_ra
    z[index["CC.thebesian.p"]] = p_ra
    n = len(scope.modes)
    guards = np.asarray(function(volumes, z, p_lv, np.zeros(n))).ravel()[-n:]
    values = np.asarray(function(volumes, z, p_lv, (guards >= 0).astype(float))).ravel()
    out = dict(zip(names, values[:len(names)], strict=False))
    out["dV"] = values[len(names):len(names) + 3]
    out["guards"] = values[-n:]
    return out


def test_pressures_follow_eqs_3_to_5(block) -> None:
    v_lcx, v_lad, v_ven, p_lv = 2.0, 1.0, 13.0, 100.0
    out = evaluate(block, [v_lcx, v_lad, v_ven], 90.0, 95.0, 4.0, p_lv)
    squeeze = VALUES["k_sqz"] * p_lv
    assert out["P_sqz"] == pytest.approx(squeeze)
    assert out["P_lcx"] == pytest.approx(v_lcx / 0.025 + squeeze)
    assert out["P_lad"] == pytest.approx(v_lad / 0.03 + squeeze)
    assert out["P_ven"] == pytest.approx(v_ven / 2.25 * np.exp(0.6 * (v_ven - 12.0)))


def test_five_switched_flows_and_q_ex_unswitched(block) -> None:
    scope = block[0]
    assert [v.name for v in scope.modes] == [f"CC.{flow}.forward" for flow in SWITCHED]


@pytest.mark.parametrize("state", [TO_CAPILLARIES, FROM_CAPILLARIES], ids=["to", "from"])
def test_direction_rule_as_printed_eqs_6_to_16(block, state) -> None:
    """Plain R to the capillaries; R + beta V^-2 (V of the compartment left) from them."""
    volumes, p_lca, p_ra, p_lv = state
    out = evaluate(block, volumes, p_lca, p_lca + 5.0, p_ra, p_lv)
    p_lcx, p_lad, p_ven = out["P_lcx"], out["P_lad"], out["P_ven"]
    conditions = [p_lca >= p_lcx, p_lca >= p_lad, p_ven >= p_lcx, p_ven >= p_lad, p_ra >= p_ven]
    to_capillaries = state is TO_CAPILLARIES
    assert conditions == [to_capillaries] * 5
    beta = VALUES["beta"]
    v_lcx, v_lad, v_ven = volumes
    extra = 0.0 if to_capillaries else beta
    assert out["Q_lcx1"] == pytest.approx((p_lca - p_lcx) / (33.0 + extra / v_lcx**2))
    assert out["Q_lad1"] == pytest.approx((p_lca - p_lad) / (30.0 + extra / v_lad**2))
    assert out["Q_lcx2"] == pytest.approx((p_lcx - p_ven) / (12.0 + extra / v_lcx**2))
    assert out["Q_lad2"] == pytest.approx((p_lad - p_ven) / (11.0 + extra / v_lad**2))
    assert out["Q_ven"] == pytest.approx((p_ven - p_ra) / (1.0 + extra / v_ven**2))
    assert out["Q_ex"] == pytest.approx((p_ven - p_ra + 1.5) / (6.0 + beta / v_ven**2))
    assert np.sign(out["Q_ex"]) == (-1.0 if to_capillaries else 1.0)  # both directions
    assert out["Q_art"] == pytest.approx(out["Q_lcx1"] + out["Q_lad1"])


def test_volume_balances_eqs_17_to_19(block) -> None:
    out = evaluate(block, [1.5, 1.2, 12.5], 85.0, 90.0, 4.0, 10.0)
    assert out["dV"][0] == pytest.approx(out["Q_lcx1"] - out["Q_lcx2"])
    assert out["dV"][1] == pytest.approx(out["Q_lad1"] - out["Q_lad2"])
    assert out["dV"][2] == pytest.approx(out["Q_lcx2"] + out["Q_lad2"] - out["Q_ven"] - out["Q_ex"])


def test_collapsed_bed_resistance_is_finite(block) -> None:
    """A bed emptied to V = 0 that blood leaves both ways: beta V^-2 is floored at V_FLOOR."""
    out = evaluate(block, [0.0, 1.2, 12.5], 40.0, 45.0, 4.0, 120.0)
    assert out["P_lcx"] > 40.0 and out["P_lcx"] > out["P_ven"]
    collapsed = 60.0 / V_FLOOR**2
    assert out["Q_lcx1"] == pytest.approx((40.0 - out["P_lcx"]) / (33.0 + collapsed))
    assert out["Q_lcx2"] == pytest.approx((out["P_lcx"] - out["P_ven"]) / (12.0 + collapsed))


@pytest.fixture(scope="module")
def cso(cso_run: Run) -> Run:
    return cso_run


def test_normal_coronary_targets(normal_run: Run) -> None:
    """200-250 ml/min, 70-85 % of it in diastole, the systolic inflow rate below 2/3 of the
    diastolic one (a diastolic-to-systolic ratio above 1.5); the beds never empty."""
    s = normal_run.summary
    assert 200.0 <= s["coronary_flow_ml_min"] <= 250.0
    assert 0.7 <= s["coronary_diastolic_fraction"] <= 0.85
    result = normal_run.result
    a, b = result.last_beats(1)
    mask = result.window(a, b)
    inflow, pressure = result["Q_art"][mask], result["P_lv"][mask]
    assert np.mean(inflow[pressure > 80.0]) < 2.0 / 3.0 * np.mean(inflow[pressure < 20.0])
    assert min(np.min(result["V_lcx"][mask]), np.min(result["V_lad"][mask])) > 0.0


def test_sinus_occlusion(normal_run: Run, cso: Run) -> None:
    normal, occluded = normal_run.summary, cso.summary
    assert cso.result.parameter_events and cso.result.parameter_events[0][1] == "R_ven"
    assert occluded["coronary_venous_mean_mmhg"] >= 2.0 * normal["coronary_venous_mean_mmhg"]
    assert occluded["coronary_flow_ml_min"] < normal["coronary_flow_ml_min"]
    assert occluded["capillary_to_vein_min_ml_s"] < 0.0
    assert occluded["capillary_to_vein_min_ml_s"] < normal["capillary_to_vein_min_ml_s"]
    assert abs(occluded["blood_volume_drift_ml"]) < 1e-6 * occluded["blood_volume_ml"]
    assert cso.result["Q_ven"][-1] == pytest.approx(0.0, abs=1e-6)


def test_open_loop_unit_fmu(tmp_path: Path) -> None:
    fmu = build_fmu(scenario_spec(load_model("coronary", folder=UNITS)), tmp_path / "cc.fmu")
    assert validate_fmu(str(fmu)) == []
    runner = FmuInstance(fmu)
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


def test_fig5_table_inflow_equals_outflow(normal_run: Run, tmp_path: Path) -> None:
    """Fig. 5's per-level means, over whole settled beats: inflow = capillary-to-vein outflow."""
    table = fig5(normal_run.result, tmp_path)
    assert (tmp_path / "fig5_coronary.png").is_file()
    for rows in table.values():
        assert [row["perfusion_mmhg"] for row in rows] == list(PERFUSION_LEVELS)
        for row in rows:
            assert row["capillary_to_vein_mean_ml_s"] == pytest.approx(
                row["coronary_inflow_mean_ml_s"], rel=5e-3)
    for normal, occluded in zip(table["normal"], table["occlusion"], strict=True):
        assert occluded["coronary_venous_mean_mmhg"] > normal["coronary_venous_mean_mmhg"]
