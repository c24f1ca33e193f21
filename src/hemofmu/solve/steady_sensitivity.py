"""Derivatives of the periodic steady state with respect to parameters.

One period from the converged shooting state (hemofmu.solve.shooting) with parameter
sensitivities (hemofmu.solve.event_sensitivity); the shift of the steady state itself from
the bordered system [M - I; dV/dx] dx0 = -[dPhi/dp; dV/dp], and the period's own
derivative from the heart's phase rate.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from hemofmu.model import Model
from hemofmu.model.dae import Dae
from hemofmu.solve.event_sensitivity import EventDerivative, Sensitivities, beat_derivatives
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.periodic import moving_states, phase_rates
from hemofmu.solve.reference import ReferenceSolver
from hemofmu.solve.shooting import Shooting, VolumeConstraint, bordered_solve, period_end


@dataclass(frozen=True)
class SteadyStateSensitivity:
    """Derivatives of the periodic steady state w.r.t. k parameter directions."""

    period: float  # s, the common period of heart and pumps (K beats)
    d_period: np.ndarray  # dT/dp (k)
    quadratures: np.ndarray  # integrals of the integrands over the beat (nq)
    d_quadratures: np.ndarray  # their total derivatives (nq x k), steady-state shift included
    d_state: np.ndarray  # d x0*/dp (nx x k); rows of the held states are 0
    events: list[tuple[EventDerivative, np.ndarray]]  # each switch, its total dx(tau)/dp


def period_gradient(dae: Dae, p: np.ndarray, period: float) -> np.ndarray:
    """dT/dp of the period T = K/rate of K heart beats (s per parameter unit), from the
    heart's phase rate."""
    rates = dae.f_phase_rates(dae.p)[dae.phase_names.index(dae.heart_phase)]
    gradient = ca.Function("rate_gradient", [dae.p], [ca.jacobian(rates, dae.p)])(p)
    rate = phase_rates(dae, p)[dae.heart_phase]
    return -period / rate * np.asarray(gradient).ravel()


def steady_state_sensitivity(model: Model, found: Shooting, solver: ReferenceSolver,
                             sens: Sensitivities, experiment: Experiment
                             ) -> SteadyStateSensitivity:
    """One period from the converged state with parameter sensitivities; the shift of the
    steady state from the bordered system [M - I; dV/dx] dx0 = -[dPhi/dp; dV/dp]."""
    dae, s, nx = model.dae, found.state, sens.nx
    t_end = period_end(dae, s, found.period_beats)
    period = t_end - s.t
    d_period = period_gradient(dae, s.p, period) @ sens.directions
    events: list[EventDerivative] = []
    end, total, quadratures = beat_derivatives(solver, sens, s, t_end, experiment,
                                               events=events)
    total[:, nx:] += sens.rates(end)[:, None] * d_period[None, :]
    moving = moving_states(dae)
    volume = VolumeConstraint(dae, s.p)
    _, grad = volume(s.x)
    d_state = np.zeros((nx, sens.k))
    d_state[moving] = bordered_solve(
        total[np.ix_(moving, moving)], -total[moving, nx:],
        -volume.parameter_gradient(s.x) @ sens.directions, grad[moving],
        np.maximum(np.abs(s.x[moving]), 1.0))
    d_quadratures = total[nx:, :nx] @ d_state + total[nx:, nx:]
    shifted = [(e, e.total[:, :nx] @ d_state + e.total[:, nx:]) for e in events]
    return SteadyStateSensitivity(period, d_period, quadratures, d_quadratures, d_state,
                                  shifted)
