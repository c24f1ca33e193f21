"""The Jacobian study: the reduced Jacobian (algebraics eliminated) against central
differences of the state derivatives with the algebraics re-solved, and the beat's
eigenvalues of `normal` (a stable cycle, its time constants and mode combinations)."""

from __future__ import annotations

import numpy as np

from hemofmu.run.scenario import Run
from hemofmu.solve.reference import ReferenceSolver
from hemofmu.studies.jacobian import (
    consistent_points,
    linearise_last_beat,
    reduced_jacobian,
    summary,
)


def test_reduced_jacobian_matches_central_differences(normal_run: Run) -> None:
    dae, model = normal_run.model.dae, normal_run.model
    start = normal_run.result.last_beats(1)[0]
    times, states, algebraics, modes = consistent_points(normal_run, start, start + 0.3)
    k = len(times) // 2  # in ejection: both ventricles' algebraics active
    t, x, z, m = float(times[k]), states[k], algebraics[k], modes[k]
    u, p = np.array(dae.u_start, dtype=float), model.parameters
    solver = ReferenceSolver(dae, 1e-9, 1e-9)

    def rhs(point: np.ndarray) -> np.ndarray:
        zp = solver.consistent_z(t, point, z, u, p, m)
        return np.asarray(dae.f_dae(t, point, zp, u, p, m)[0]).ravel()

    exact = np.asarray(reduced_jacobian(dae)(t, x, z, u, p, m))
    numeric = np.zeros_like(exact)
    for j in range(len(x)):
        step = 1e-6 * max(1.0, abs(x[j]))
        plus, minus = x.copy(), x.copy()
        plus[j] += step
        minus[j] -= step
        numeric[:, j] = (rhs(plus) - rhs(minus)) / (2 * step)
    scale = np.abs(exact).max()
    assert np.abs(exact - numeric).max() < 1e-5 * scale


def test_normal_beat_is_stable_with_millisecond_time_constants(normal_run: Run) -> None:
    figures = summary(linearise_last_beat(normal_run))
    assert figures["eigenvalues_with_positive_real_part"] == 0
    assert 1.0 < figures["fastest_time_constant_ms"] < 20.0
    assert figures["mode_combinations_met"] >= 4  # filling, isovolumic, ejection phases
    assert figures["slowest_time_constant_s"] > 1e4  # the closed-valve leaks
