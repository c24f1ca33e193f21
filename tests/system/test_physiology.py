"""Closed-loop physiology per scenario at periodic steady state, conservation, valve events.

Tolerances: the reference solver runs IDAS at rtol = atol = 1e-9, so volume is conserved to
round-off, the recorded ventricular pressures solve Eq. 1 to well under 1e-6 mmHg, and a
closed valve leaks at most |dp| / R_closed (about 2e-3 ml/s at R_closed = 1e5 mmHg*s/ml).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from hemofmu.run.scenario import Run

SCENARIOS = ("normal", "lhf", "rhf")
VALVES = {"Q_mi": "LH.mitral_valve.open", "Q_ao": "LH.aortic_valve.open",
          "Q_tr": "RH.tricuspid_valve.open", "Q_pu": "RH.pulmonary_valve.open"}


@pytest.fixture(params=SCENARIOS)
def run(request: pytest.FixtureRequest) -> Run:
    """Each scenario through the compiled kernel (fast tier)."""
    return request.getfixturevalue(f"{request.param}_run")


@pytest.fixture(params=SCENARIOS)
def reference(request: pytest.FixtureRequest) -> Run:
    """Each scenario through the reference solver: its algebraics and modes are recorded."""
    return request.getfixturevalue(f"{request.param}_reference")


def recorded_columns(run: Run) -> list[np.ndarray]:
    """(t, x, z, u, p, m) as columns over every recorded point of the run."""
    dae, result = run.model.dae, run.result
    n = len(result.t)
    return [result.t[None, :],
            np.array([result[name] for name in dae.x_names]),
            np.array([result[name] for name in dae.z_names]),
            np.zeros((dae.u.numel(), n)),
            np.tile(run.model.parameters[:, None], (1, n)),
            np.array([result[name] for name in dae.m_names])]


def test_normal_hemodynamics(normal_run: Run) -> None:
    s = normal_run.summary
    assert s["periodic_steady_state"] is True
    assert s["heart_rate_bpm"] == pytest.approx(75.0, rel=1e-6)
    assert 4.5 <= s["cardiac_output_l_min"] <= 6.0
    assert 105.0 <= s["aortic_systolic_mmhg"] <= 135.0
    assert 65.0 <= s["aortic_diastolic_mmhg"] <= 90.0
    assert s["aortic_diastolic_mmhg"] < s["aortic_mean_mmhg"] < s["aortic_systolic_mmhg"]
    assert 4.0 <= s["la_mean_mmhg"] <= 12.0
    assert 1.0 <= s["ra_mean_mmhg"] <= 8.0
    assert 15.0 <= s["pa_systolic_mmhg"] <= 32.0
    assert 4.0 <= s["pa_diastolic_mmhg"] <= 16.0
    assert 0.50 <= s["lv_ejection_fraction"] <= 0.70


def last_beat_filling(run: Run, during_atrial_systole: bool) -> float:
    """Mitral inflow over the last whole beat (ml), or only while the atria contract."""
    result = run.result
    start, end = result.beat_starts[-2:]
    beat = (result.t >= start) & (result.t <= end)
    flow = result["Q_mi"][beat]
    if during_atrial_systole:
        flow = np.where(result["e_atrial"][beat] > 0.0, flow, 0.0)
    return float(np.trapezoid(flow, result.t[beat]))


def test_the_atrial_kick_adds_a_fifth_of_lv_filling(normal_run: Run,
                                                    normal_atrial_run: Run) -> None:
    atrial = normal_atrial_run
    assert atrial.summary["periodic_steady_state"] is True
    passive, active = (last_beat_filling(r, False) for r in (normal_run, atrial))
    assert 0.15 <= (active - passive) / active <= 0.25
    assert 0.25 <= last_beat_filling(atrial, True) / active <= 0.40  # the A wave
    assert last_beat_filling(normal_run, True) / passive < 0.25
    assert atrial.summary["la_mean_mmhg"] == pytest.approx(normal_run.summary["la_mean_mmhg"],
                                                           abs=0.5)


def test_left_heart_failure(lhf_run: Run, normal_run: Run) -> None:
    lhf, normal = lhf_run.summary, normal_run.summary
    assert lhf["periodic_steady_state"] is True
    assert lhf["cardiac_output_l_min"] <= 0.8 * normal["cardiac_output_l_min"]
    assert lhf["la_mean_mmhg"] >= 15.0
    assert lhf["lv_ejection_fraction"] <= 0.35
    assert lhf["aortic_mean_mmhg"] < normal["aortic_mean_mmhg"] - 10.0
    assert lhf["pa_mean_mmhg"] > normal["pa_mean_mmhg"]
    assert lhf["lv_edv_ml"] > normal["lv_edv_ml"]


def test_right_heart_failure(rhf_run: Run, normal_run: Run) -> None:
    rhf, normal = rhf_run.summary, normal_run.summary
    assert rhf["periodic_steady_state"] is True
    assert rhf["ra_mean_mmhg"] >= 10.0
    assert rhf["cardiac_output_l_min"] < normal["cardiac_output_l_min"]
    assert rhf["la_mean_mmhg"] <= normal["la_mean_mmhg"]
    assert rhf["rv_ejection_fraction"] < normal["rv_ejection_fraction"]


def test_left_and_right_output_match_at_steady_state(run: Run) -> None:
    s = run.summary
    assert s["rv_output_l_min"] == pytest.approx(s["cardiac_output_l_min"], rel=5e-3)


def test_stroke_volume_is_the_ejected_volume(run: Run) -> None:
    s = run.summary
    assert s["stroke_volume_ml"] == pytest.approx(s["lv_edv_ml"] - s["lv_esv_ml"], rel=5e-3)
    assert s["cardiac_output_l_min"] == pytest.approx(
        s["stroke_volume_ml"] * s["heart_rate_bpm"] / 1000.0, rel=1e-6)


def test_filling_equals_ejection_over_the_last_beat(run: Run) -> None:
    result = run.result
    mask = result.window(*result.last_beats(1))
    t = result.t[mask]
    filled = np.trapezoid(result["Q_mi"][mask], t)
    ejected = np.trapezoid(result["Q_ao"][mask], t)
    assert filled == pytest.approx(ejected, rel=2e-3)


def test_blood_volume_conserved(run: Run) -> None:
    s = run.summary
    volume = run.model.value("blood_volume")
    assert s["blood_volume_ml"] == pytest.approx(volume, rel=1e-9)
    assert abs(s["blood_volume_drift_ml"]) < 1e-6 * s["blood_volume_ml"]
    assert np.max(np.abs(run.result["V_total"] - volume)) < 1e-6 * volume


@pytest.mark.slow
def test_ventricle_equation_holds_along_the_solution(reference: Run) -> None:
    """Eq. 1 (the algebraic residual) holds at every recorded point.

    The residual itself is amplified by dalg/dP_v (about 1 + kR (V - V0) Emax e / R_open, up
    to ~60 during ejection), so the bound on the pressure error is the Newton correction
    J^-1 alg, and the raw residual gets the correspondingly looser bound. The algebraics are
    the two ventricle pressures and the coronary bifurcation pressure CC.P_lca (Eq. 2); the
    ventricle rows are picked by name, as the residuals that depend on that ventricle's
    pressure but not on P_lca (the P_lca row sees P_lv through the squeeze).
    """
    dae = reference.model.dae
    assert set(dae.z_names) == {"LH.ventricle.P_v", "RH.ventricle.P_v", "CC.P_lca"}
    nz = dae.z.numel()
    columns = recorded_columns(reference)
    n = columns[0].shape[1]
    alg = np.asarray(dae.f_dae.map(n)(*columns)[1])
    jacobian = ca.jacobian(dae.alg, dae.z)
    jac = ca.Function("J", dae.inputs, [jacobian]).map(n)
    blocks = np.asarray(jac(*columns)).reshape(nz, n, nz).transpose(1, 0, 2)
    correction = np.linalg.solve(blocks, alg.T[:, :, None])[:, :, 0]
    assert np.min(np.abs(np.linalg.det(blocks))) > 0.5
    pattern = np.array(ca.DM(jacobian.sparsity(), 1))
    lca = dae.index("z", "CC.P_lca")
    for side in ("LH", "RH"):
        column = dae.index("z", f"{side}.ventricle.P_v")
        rows = [i for i in range(nz) if pattern[i, column] and not pattern[i, lca]]
        assert len(rows) == 1, side
        assert np.max(np.abs(alg[rows[0]])) < 1e-4, side
        assert np.max(np.abs(correction[:, column])) < 1e-6, side
    assert np.max(np.abs(correction[:, lca])) < 1e-6


@pytest.mark.slow
def test_modes_consistent_with_guards_everywhere(reference: Run) -> None:
    dae = reference.model.dae
    columns = recorded_columns(reference)
    n = columns[0].shape[1]
    guards = np.asarray(dae.f_guard.map(n)(*columns))
    signed = (2.0 * columns[5] - 1.0) * guards
    assert np.min(signed) > -1e-8


@pytest.mark.slow
def test_valve_events(reference: Run) -> None:
    result = reference.result
    assert result.events_located > 0
    assert reference.summary["mode_events_located"] == result.events_located
    for flow, mode in VALVES.items():
        closed = result[mode] < 0.5
        assert closed.any() and (~closed).any(), mode
        r_closed = reference.model.value(mode.replace(".open", ".R_closed"))
        assert np.min(result[flow][closed]) >= -250.0 / r_closed, flow
        assert np.max(result[flow][closed]) <= 1e-9, flow
        assert np.min(result[flow][~closed]) >= -1e-6, flow


@pytest.mark.slow
def test_each_valve_opens_and_closes_once_per_beat(reference: Run) -> None:
    """No chattering: over the last five beats every valve switches exactly ten times."""
    result = reference.result
    mask = result.window(*result.last_beats(5))
    for mode in VALVES.values():
        switches = np.count_nonzero(np.diff(result[mode][mask]))
        assert switches == 10, mode


@pytest.mark.slow
def test_events_located_cover_every_switch(reference: Run) -> None:
    """Every located event is a real switch, over all modes (valves and coronary directions).

    An event is one instant: the lcx and lad beds have the same parameters, so their
    direction modes toggle together, and such an instant is one event with two switches.
    """
    modes = reference.model.dae.m_names
    assert set(VALVES.values()) < set(modes)
    coronary = [mode for mode in modes if mode.startswith("CC.")]
    assert len(coronary) == 5
    toggled = np.diff(np.array([reference.result[mode] for mode in modes]), axis=1) != 0
    assert reference.result.events_located == np.count_nonzero(toggled.any(axis=0))
    switches = np.count_nonzero(toggled)
    valve_switches = sum(np.count_nonzero(np.diff(reference.result[mode]))
                         for mode in VALVES.values())
    assert valve_switches < reference.result.events_located <= switches
