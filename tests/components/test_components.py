"""Each component's equations on their own: one Scope, values substituted, residuals checked."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from hemofmu import components
from hemofmu.components import REGISTRY
from hemofmu.components.base import Component, OnePort, Scope
from hemofmu.components.heart import Pacemaker, Ventricle
from hemofmu.components.valves import Valve
from hemofmu.components.vessels import (
    Atrium,
    Compliance,
    Inertance,
    Resistor,
)


def build(cls: type[Component], **options: float) -> tuple[Scope, dict[str, ca.SX]]:
    """One instance of `cls` declared in a fresh scope named `c`."""
    scope = Scope("c", ca.SX.sym("time"), {**cls.options, **options})
    params = {spec.name: scope.param(spec) for spec in cls.parameters}
    cls().equations(scope, params)
    return scope, params


def evaluate(expr: ca.SX, values: list[tuple[ca.SX, float]]) -> np.ndarray:
    """Numeric value of `expr` with symbols replaced; a symbol left free is an error."""
    f = ca.Function("f", [sym for sym, _ in values], [ca.SX(expr)])
    return np.asarray(f(*[value for _, value in values]), dtype=float).ravel()


def port_values(scope: Scope, **values: float) -> list[tuple[ca.SX, float]]:
    """Pairs for port variables given as `inlet_p=..., outlet_q=...`."""
    pairs = []
    for key, value in values.items():
        port, var = key.rsplit("_", 1)
        pairs.append((getattr(scope.ports[port], var), value))
    return pairs


def param_values(params: dict[str, ca.SX], **values: float) -> list[tuple[ca.SX, float]]:
    return [(params[name], value) for name, value in values.items()]


def test_registry_names_every_component_class() -> None:
    modules = [getattr(components, name) for name in components.__all__ if name != "REGISTRY"]
    found = {cls for module in modules for cls in vars(module).values()
             if isinstance(cls, type) and issubclass(cls, Component)
             and cls.__module__ == module.__name__}
    assert found == set(REGISTRY.values())
    assert all(REGISTRY[cls.__name__] is cls for cls in found)
    assert OnePort not in REGISTRY.values()


def test_a_second_component_of_the_same_name_is_refused() -> None:
    with pytest.raises(TypeError, match="two components are named Resistor"):
        type("Resistor", (Component,), {})


def test_parameters_are_named_by_path() -> None:
    scope, params = build(Resistor)
    assert params["R"].name() == "c.R"
    assert [spec.name for spec in scope.parameter_specs] == ["R"]


def chamber_values(cls: type[Compliance], scope: Scope, params: dict[str, ca.SX], v0: float,
                   compliance: float) -> list[tuple[ca.SX, float]]:
    """V0 and C; for the atrium also a contraction that E_act = 0 makes ineffective."""
    values = param_values(params, V0=v0, C=compliance)
    if cls is Atrium:
        values += [*param_values(params, E_act=0.0),
                   (scope.signal_inputs["activation"].symbol, 0.7)]
    return values


@pytest.mark.parametrize("cls", [Compliance, Atrium])
@pytest.mark.parametrize(("volume", "v0", "compliance"),
                         [(150.0, 100.0, 2.0), (30.0, 25.0, 19.23), (10.0, 50.0, 0.5)])
def test_compliance_pressure_and_volume_rate(cls: type[Compliance], volume: float, v0: float,
                                             compliance: float) -> None:
    scope, params = build(cls)
    assert [v.name for v in scope.states] == ["c.V"]
    assert len(scope.residuals) == 1
    (V,) = (v.symbol for v in scope.states)
    pressure = (volume - v0) / compliance
    base = [(V, volume), *chamber_values(cls, scope, params, v0, compliance)]
    at_solution = base + port_values(scope, port_p=pressure, port_q=0.0)
    assert evaluate(scope.residuals[0], at_solution) == pytest.approx(0.0, abs=1e-12)
    off = base + port_values(scope, port_p=pressure + 1.0, port_q=0.0)
    assert abs(evaluate(scope.residuals[0], off)[0]) == pytest.approx(1.0)
    flow = base + port_values(scope, port_p=pressure, port_q=7.5)
    assert evaluate(scope.derivatives[0], flow) == pytest.approx(7.5)


@pytest.mark.parametrize(("activation", "e_act"), [(0.0, 0.08), (0.5, 0.08), (1.0, 0.3)])
def test_contracting_atrium_stiffens_by_its_active_elastance(activation: float,
                                                              e_act: float) -> None:
    scope, params = build(Atrium)
    (V,) = (v.symbol for v in scope.states)
    pressure = (60.0 - 25.0) * (1.0 / 19.23 + e_act * activation)
    values = [(V, 60.0), *param_values(params, V0=25.0, C=19.23, E_act=e_act),
              (scope.signal_inputs["activation"].symbol, activation),
              *port_values(scope, port_p=pressure, port_q=0.0)]
    assert evaluate(scope.residuals[0], values) == pytest.approx(0.0, abs=1e-12)


def test_compliance_start_volume_and_blood_accounting() -> None:
    scope, params = build(Compliance, start_pressure=12.0)
    start = evaluate(scope.states[0].start, param_values(params, V0=100.0, C=3.0))
    assert start == pytest.approx(100.0 + 3.0 * 12.0)
    assert len(scope.blood_volume) == 1
    assert ca.is_equal(scope.blood_volume[0], scope.states[0].symbol)
    [(index, weight)] = scope.fill_weights
    assert index == 0
    assert ca.is_equal(weight, params["C"])


def test_compliance_parameter_signs() -> None:
    specs = {spec.name: spec for spec in Compliance.parameters}
    assert specs["C"].positive
    assert specs["C"].unit == "ml/mmHg"
    assert not specs["V0"].positive


@pytest.mark.parametrize(("p_in", "p_out", "resistance"),
                         [(100.0, 20.0, 4.0), (5.0, 8.0, 0.05), (0.0, 0.0, 1.0)])
def test_resistor_ohms_law(p_in: float, p_out: float, resistance: float) -> None:
    scope, params = build(Resistor)
    assert scope.states == []
    q = (p_in - p_out) / resistance
    values = param_values(params, R=resistance) + port_values(
        scope, inlet_p=p_in, outlet_p=p_out, inlet_q=q, outlet_q=-q)
    residuals = evaluate(ca.vertcat(*scope.residuals), values)
    assert residuals == pytest.approx(np.zeros(2), abs=1e-12)
    wrong = param_values(params, R=resistance) + port_values(
        scope, inlet_p=p_in, outlet_p=p_out, inlet_q=q + 1.0, outlet_q=-q - 1.0)
    assert np.max(np.abs(evaluate(ca.vertcat(*scope.residuals), wrong))) == pytest.approx(1.0)


def test_resistor_flow_balance() -> None:
    scope, params = build(Resistor)
    values = param_values(params, R=2.0) + port_values(
        scope, inlet_p=10.0, outlet_p=0.0, inlet_q=5.0, outlet_q=-4.0)
    assert np.max(np.abs(evaluate(ca.vertcat(*scope.residuals), values))) == pytest.approx(1.0)


@pytest.mark.parametrize(("p_in", "p_out", "flow"), [(100.0, 90.0, 80.0), (20.0, 25.0, -3.0)])
def test_inertance_momentum_balance(p_in: float, p_out: float, flow: float) -> None:
    scope, params = build(Inertance)
    assert [v.name for v in scope.states] == ["c.q"]
    q = scope.states[0].symbol
    resistance, inertance = 0.06, 0.22e-3
    ports = port_values(scope, inlet_p=p_in, outlet_p=p_out, inlet_q=flow, outlet_q=-flow)
    values = [(q, flow), *param_values(params, R=resistance, L=inertance), *ports]
    rate = evaluate(scope.derivatives[0], values)[0]
    assert inertance * rate == pytest.approx(p_in - p_out - resistance * flow, rel=1e-12)
    assert evaluate(ca.vertcat(*scope.residuals), values) == pytest.approx([0.0, 0.0], abs=1e-12)


def test_inertance_start_flow_option() -> None:
    scope, _ = build(Inertance, start_flow=12.5)
    assert float(scope.states[0].start) == 12.5


@pytest.mark.parametrize(("is_open", "resistance_key"), [(1.0, "R_open"), (0.0, "R_closed")])
@pytest.mark.parametrize("dp", [40.0, -40.0, 0.0])
def test_valve_law_in_each_mode(is_open: float, resistance_key: str, dp: float) -> None:
    scope, params = build(Valve)
    assert [v.name for v in scope.modes] == ["c.open"]
    mode = scope.modes[0].symbol
    resistances = {"R_open": 2.5e-3, "R_closed": 1.0e5}
    q = dp / resistances[resistance_key]
    ports = port_values(scope, inlet_p=80.0 + dp, outlet_p=80.0, inlet_q=q, outlet_q=-q)
    values = [(mode, is_open), *param_values(params, **resistances), *ports]
    residuals = evaluate(ca.vertcat(*scope.residuals), values)
    assert residuals == pytest.approx([0.0, 0.0], abs=1e-9 * max(1.0, abs(q)))
    assert evaluate(scope.guards[0], values) == pytest.approx(dp)


def test_valve_uses_the_other_resistance_in_the_other_mode() -> None:
    scope, params = build(Valve)
    mode = scope.modes[0].symbol
    q_open = 40.0 / 2.5e-3
    ports = port_values(scope, inlet_p=120.0, outlet_p=80.0, inlet_q=q_open, outlet_q=-q_open)
    values = [(mode, 0.0), *param_values(params, R_open=2.5e-3, R_closed=1.0e5), *ports]
    assert abs(evaluate(scope.residuals[1], values)[0]) == pytest.approx(q_open, rel=1e-6)


VENTRICLE_PARAMS = {"Emax": 2.95, "V0": 16.77, "P0": 1.5, "kE": 0.014, "kR": 3.75e-4, "C": 2.0}


def ventricle_values(scope: Scope, params: dict[str, ca.SX], volume: float, pressure: float,
                     activation: float, q_in: float, q_out: float) -> list[tuple[ca.SX, float]]:
    (V,) = (v.symbol for v in scope.states)
    (P,) = (v.symbol for v in scope.algebraics if v.name == "c.P_v")
    e = scope.signal_inputs["activation"].symbol
    return [(V, volume), (P, pressure), (e, activation),
            *param_values(params, **VENTRICLE_PARAMS),
            *port_values(scope, inlet_p=pressure, outlet_p=pressure, inlet_q=q_in,
                         outlet_q=q_out)]


def eq1(volume: float, e: float, q_in: float, q_out: float) -> float:
    """The ventricle pressure (mmHg) of Eq. 1 in the Ursino reading, written out by hand."""
    k = VENTRICLE_PARAMS
    f = 1.0 - k["kR"] * max(-(q_in + q_out), 0.0)
    return ((volume - k["V0"]) * k["Emax"] * e * f
            + k["P0"] * (1.0 - e) * (math.exp(k["kE"] * volume) - 1.0) + k["C"])


@pytest.mark.parametrize(("volume", "e", "q_in", "q_out"), [
    (120.0, 0.0, 150.0, 0.0),      # passive filling
    (60.0, 0.0, 0.0, 0.0),         # passive, isovolumic
    (110.0, 1.0, 0.0, -250.0),     # peak activation, ejecting
    (90.0, 0.6, 0.0, -400.0),      # partial activation, ejecting
    (100.0, 0.5, 80.0, 0.0),       # filling: no ejection correction
])
def test_ventricle_eq1(volume: float, e: float, q_in: float, q_out: float) -> None:
    scope, params = build(Ventricle)
    assert [v.name for v in scope.states] == ["c.V"]
    pressure = eq1(volume, e, q_in, q_out)
    values = ventricle_values(scope, params, volume, pressure, e, q_in, q_out)
    residuals = evaluate(ca.vertcat(*scope.residuals), values)
    assert residuals == pytest.approx(np.zeros(3), abs=1e-9)
    assert evaluate(scope.derivatives[0], values) == pytest.approx(q_in + q_out)
    off = ventricle_values(scope, params, volume, pressure + 0.5, e, q_in, q_out)
    assert abs(evaluate(scope.residuals[0], off)[0]) == pytest.approx(0.5)


def test_ventricle_passive_curve_without_activation() -> None:
    scope, params = build(Ventricle)
    volume = 130.0
    k = VENTRICLE_PARAMS
    passive = k["P0"] * (math.exp(k["kE"] * volume) - 1.0) + k["C"]
    values = ventricle_values(scope, params, volume, passive, 0.0, 0.0, -300.0)
    assert evaluate(scope.residuals[0], values) == pytest.approx(0.0, abs=1e-12)


def test_ventricle_ejection_lowers_the_active_pressure() -> None:
    scope, params = build(Ventricle)
    isovolumic = eq1(110.0, 1.0, 0.0, 0.0)
    ejecting = eq1(110.0, 1.0, 0.0, -300.0)
    assert ejecting < isovolumic
    values = ventricle_values(scope, params, 110.0, isovolumic, 1.0, 0.0, -300.0)
    k = VENTRICLE_PARAMS
    expected = (110.0 - k["V0"]) * k["Emax"] * k["kR"] * 300.0
    assert evaluate(scope.residuals[0], values) == pytest.approx(expected, rel=1e-9)


def test_ventricle_counts_its_volume_as_blood() -> None:
    scope, _ = build(Ventricle, start_volume=140.0)
    assert float(scope.states[0].start) == 140.0
    assert ca.is_equal(scope.blood_volume[0], scope.states[0].symbol)
    assert scope.fill_weights == []


def pacemaker_at(phase: float, heart_rate: float) -> dict[str, float]:
    scope, params = build(Pacemaker)
    values = [(scope.states[0].symbol, phase),
              *param_values(params, HR=heart_rate, Tsys0=0.5, ksys=0.075, AV_delay=0.16,
                            Tas=0.12)]
    out = {name: evaluate(expr, values)[0] for name, expr in scope.signal_outputs.items()}
    out["rate"] = evaluate(scope.derivatives[0], values)[0]
    return out


@pytest.mark.parametrize("heart_rate", [75.0, 120.0, 50.0])
@pytest.mark.parametrize("phase", [0.0, 0.1, 0.25, 0.45, 0.49, 0.6, 0.99, 3.2, 7.75])
def test_pacemaker_activation(phase: float, heart_rate: float) -> None:
    period = 60.0 / heart_rate
    t_sys = 0.5 - 0.075 / period
    beat_time = (phase - math.floor(phase)) * period
    expected = math.sin(math.pi * beat_time / t_sys) ** 2 if beat_time < t_sys else 0.0
    out = pacemaker_at(phase, heart_rate)
    assert out["beat_time"] == pytest.approx(beat_time, abs=1e-12)
    assert out["activation"] == pytest.approx(expected, abs=1e-12)
    assert out["rate"] == pytest.approx(heart_rate / 60.0)


def test_pacemaker_systole_and_diastole_at_75_bpm() -> None:
    t_sys = 0.5 - 0.075 / 0.8
    peak = pacemaker_at(t_sys / 2 / 0.8, 75.0)
    assert peak["activation"] == pytest.approx(1.0)
    diastole = pacemaker_at((t_sys + 0.01) / 0.8, 75.0)
    assert diastole["activation"] == 0.0
    late_systole = pacemaker_at((t_sys - 1e-6) / 0.8, 75.0)
    assert 0.0 < late_systole["activation"] < 1e-9


@pytest.mark.parametrize("heart_rate", [75.0, 120.0])
def test_the_atria_contract_the_av_delay_before_the_ventricles(heart_rate: float) -> None:
    period = 60.0 / heart_rate
    onset = 1.0 - 0.16 / period  # phase at which the atria start, 0.16 s before the beat ends
    peak = pacemaker_at(3.0 + onset + 0.06 / period, heart_rate)
    assert peak["atrial_activation"] == pytest.approx(1.0)
    assert peak["activation"] == 0.0
    assert pacemaker_at(3.0 + onset - 1e-6, heart_rate)["atrial_activation"] == 0.0
    over = pacemaker_at(3.0 + onset + 0.12 / period + 1e-6, heart_rate)
    assert over["atrial_activation"] == 0.0
    assert pacemaker_at(4.0 + 0.01 / period, heart_rate)["atrial_activation"] == 0.0
