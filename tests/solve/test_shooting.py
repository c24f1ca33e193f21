"""Newton shooting to periodic steady state: exact monodromy, convergence, agreement."""

from __future__ import annotations

import numpy as np
import pytest

from hemofmu.cli import main
from hemofmu.model import load_model
from hemofmu.run.scenario import Run, run_scenario
from hemofmu.solve import shooting
from hemofmu.solve.event_sensitivity import Sensitivities, beat_map
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.periodic import moving_states
from hemofmu.solve.reference import ReferenceSolver, ReferenceStepper, SimulationError
from hemofmu.solve.shooting import run_beats, shoot

MAIN_INDICES = ("cardiac_output_l_min", "aortic_mean_mmhg", "la_mean_mmhg",
                "lv_ejection_fraction")


@pytest.mark.slow
def test_monodromy_matches_central_differences() -> None:
    """M from IDAS sensitivities and event jumps (rtol 1e-9) equals central differences of
    the beat map; the differences run at rtol 1e-11, lest IDAS's noise swamp them."""
    model, experiment = load_model("normal"), Experiment(duration=np.inf)
    solver = ReferenceSolver(model.dae, experiment.rtol, experiment.atol)
    start = shooting.start_state(model, solver, model.parameters)
    stepper, _ = run_beats(model, solver, start, 5, experiment)
    s, t_end = stepper.s, stepper.s.t + 0.8
    moving = moving_states(model.dae)
    _, total = beat_map(solver, Sensitivities(solver), s, t_end, experiment)
    exact = total[np.ix_(moving, moving)]

    fine = ReferenceSolver(model.dae, 1e-11, 1e-11)
    tight = Experiment(duration=np.inf, rtol=1e-11, atol=1e-11, event_time_tolerance=1e-12)

    def beat(x: np.ndarray) -> np.ndarray:
        m, z = solver.consistent_modes(s.t, x, s.z, s.u, s.p, s.m)
        run = ReferenceStepper(fine, shooting.State(s.t, x, z, s.u, s.p, m, s.d), tight)
        run.advance(t_end)
        return run.states()[moving]

    approx = np.zeros_like(exact)
    for col, k in enumerate(moving):
        step = 1e-4 * max(abs(s.x[k]), 1.0)
        plus, minus = s.x.copy(), s.x.copy()
        plus[k] += step
        minus[k] -= step
        approx[:, col] = (beat(plus) - beat(minus)) / (2 * step)
    dominant = np.abs(exact) > 1e-2 * np.abs(exact).max()
    relative = np.abs(exact - approx)[dominant] / np.abs(exact)[dominant]
    # 1e-4 held until the sensitivity pass also carried parameter directions and beat
    # quadratures (issue 10): IDAS's error control then picks other steps, and the largest
    # dominant entry moved to 1.05e-4 (the typical one stays near 1e-5)
    assert relative.max() < 2e-4, relative.max()


@pytest.mark.parametrize(("name", "period_beats"), [
    ("normal", 1), ("lhf", 1), pytest.param("lvad", 15, marks=pytest.mark.slow)])
def test_shooting_converges_with_stable_multipliers(name: str, period_beats: int) -> None:
    """At most 8 Newton steps to a scaled residual of 1e-8; all multipliers inside |mu| < 1.
    lvad: a 70 bpm pump against a 75 bpm heart, back in phase after 15 heart beats (about
    60 s on this machine, slow tier)."""
    found, _ = shoot(load_model(name))
    assert found.period_beats == period_beats
    assert found.iterations <= 8
    assert found.residuals[-1] <= 1e-8
    assert np.abs(found.multipliers).max() < 1.0
    assert found.summary()["perturbation_decay_beats"] > 0


def test_newton_failure_names_scenario_iteration_and_residual(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """Without Newton steps the warm-up state is not periodic: one-line SimulationError."""
    monkeypatch.setattr(shooting, "MAX_ITERATIONS", 0)
    with pytest.raises(SimulationError, match=r"^normal: .*iteration 0, residual \d"):
        shoot(load_model("normal"))


def test_shooting_refuses_the_kernel(capsys: pytest.CaptureFixture[str]) -> None:
    """--steady shooting runs on the reference solver; asking for the kernel is bad input."""
    assert main(["simulate", "normal", "--steady", "shooting", "--solver", "kernel"]) == 2
    assert "--steady" in capsys.readouterr().err


@pytest.mark.slow
@pytest.mark.parametrize("name", ["normal", "rhf"])  # lhf takes normal's path, other values
def test_shooting_indices_match_beat_by_beat(name: str, request: pytest.FixtureRequest) -> None:
    """The shooting run converges (at most 8 steps, residual 1e-8) and its main indices
    agree with the reference beat-by-beat run. rhf: its weak RV crosses the kink of
    max(-dV/dt, 0) with both valves open, where dz/dx0 jumps (no mode switch)."""
    beats: Run = request.getfixturevalue(f"{name}_reference")
    shot = run_scenario(name, show_progress=False, steady="shooting")
    assert shot.summary["steady_state_method"] == "shooting"
    assert shot.summary["shooting_iterations"] <= 8
    assert shot.summary["shooting_residual"] <= 1e-8
    for key in MAIN_INDICES:
        assert shot.summary[key] == pytest.approx(beats.summary[key], rel=5e-4), key
