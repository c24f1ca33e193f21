"""Periodic steady state by Newton shooting on the beat map of the reference solver.

F(x0) = Phi_T(x0) - x0 = 0 for the state x0 at a heart-beat start, T the common period of
heart and asynchronous pumps (K heart beats, periodic.common_period_beats). Phi_T is
the reference solver (CasADi IDAS, modes fixed between located events). Its Jacobian, the
monodromy matrix M = dPhi_T/dx0, is exact (hemofmu.solve.event_sensitivity: forward
sensitivities of each event-free segment, jumps at each event).

Total blood volume is conserved, so I - M is singular: the Newton step solves the bordered
least-squares system [M - I; dV/dx] dx = -[F; V - blood_volume]. Phase states and
accumulating states (`dae.x_periodic` False) are no unknowns: they are held at their
beat-start values (over K beats an asynchronous pump's phase advances by a whole number).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from hemofmu.model import Model
from hemofmu.model.dae import Dae
from hemofmu.solve.event_sensitivity import Sensitivities, beat_map
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.periodic import (
    MAX_COMMON_BEATS,
    common_period_beats,
    moving_states,
    phase_rates,
)
from hemofmu.solve.reference import (
    ReferenceSolver,
    ReferenceStepper,
    SimulationError,
    State,
    to_result,
)
from hemofmu.solve.result import Result
from hemofmu.solve.run_loop import next_beat_end, run_loop

RESIDUAL_TOLERANCE = 1e-8  # max |Phi(x) - x| / max(|x|, 1) (and volume gap / blood volume)
MAX_ITERATIONS = 8
WARMUP_BEATS = 5


@dataclass(frozen=True)
class Shooting:
    """A converged periodic steady state: beat-start state, monodromy matrix, history."""

    state: State
    monodromy: np.ndarray  # dPhi_T/dx0 over the unknowns (moving states)
    residuals: list[float]  # scaled residual before each Newton step, last one converged
    multipliers: np.ndarray  # Floquet multipliers without the trivial one, by modulus desc.
    period_beats: int = 1  # heart beats in the period T (heart and pumps back in phase)

    @property
    def iterations(self) -> int:
        """Newton steps taken."""
        return len(self.residuals) - 1

    def summary(self) -> dict[str, float | int | list[float]]:
        """The shooting facts for summary.json."""
        largest = float(np.abs(self.multipliers[0])) if self.multipliers.size else 0.0
        # periodic by the shooting residual; the few beats simulated after it are too few
        # for the beat monitor to confirm a period of several beats
        return {
            "steady_state_method": "shooting",
            "periodic_steady_state": self.residuals[-1] <= RESIDUAL_TOLERANCE,
            "shooting_iterations": self.iterations,
            "shooting_residual": self.residuals[-1],
            "shooting_period_beats": self.period_beats,
            "floquet_max_modulus": largest,
            "floquet_moduli": [float(v) for v in np.abs(self.multipliers)],
            "perturbation_decay_beats": (self.period_beats * math.log(1e-3) / math.log(largest)
                                         if 0.0 < largest < 1.0 else math.inf),
        }


def start_state(model: Model, solver: ReferenceSolver, p: np.ndarray) -> State:
    """The model's start state with parameters p, modes and algebraics consistent."""
    dae = model.dae
    x0, z0 = (np.asarray(v).ravel() for v in dae.f_start(p))
    u = np.array(dae.u_start, dtype=float)
    m, z = solver.consistent_modes(0.0, x0, z0, u, p, np.zeros(dae.m.numel()))
    return State(0.0, x0, z, u, p, m, np.array(dae.d_start, dtype=float))


def run_beats(model: Model, solver: ReferenceSolver, s: State, beats: int,
              experiment: Experiment) -> tuple[ReferenceStepper, Result]:
    """`beats` whole beats from s with the reference solver, no scenario events."""
    stepper = ReferenceStepper(solver, s, experiment)
    t_end = s.t + beats / phase_rates(model.dae, s.p)[model.dae.heart_phase]
    outcome = run_loop(model.dae, s.p, stepper,
                       replace(experiment, duration=t_end, until_periodic=False, events=()))
    return stepper, to_result(model.dae, stepper.trace, outcome, stepper.located)


def period_beats(model: Model, p: np.ndarray) -> int:
    """K: the heart beats after which heart and asynchronous pumps are back in phase;
    SimulationError when that takes more than MAX_COMMON_BEATS (quasi-periodic run)."""
    beats = common_period_beats(model.dae, p)
    if beats is None:
        raise SimulationError(f"{model.scenario.name}: heart and pump come back in phase only "
                              f"after more than {MAX_COMMON_BEATS} beats (quasi-periodic); "
                              "no periodic steady state to shoot for")
    return beats


def period_end(dae: Dae, s: State, beats: int) -> float:
    """Time (s) of the heart-beat start `beats` beats after the beat that s is in."""
    rate = phase_rates(dae, s.p)[dae.heart_phase]
    return next_beat_end(dae, s.t, s.x, s.p) + (beats - 1) / rate


def scaled_residual(x: np.ndarray, x_next: np.ndarray) -> float:
    """max |x_next - x| / max(|x|, 1) (each state scaled)."""
    return float(np.max(np.abs(x_next - x) / np.maximum(np.abs(x), 1.0)))


class VolumeConstraint:
    """The total blood volume V(x) (ml) and its gradient, from the Dae's output V_total."""

    def __init__(self, dae: Dae, p: np.ndarray) -> None:
        volume = dae.y[dae.index("y", "V_total")]
        if ca.depends_on(volume, ca.vertcat(dae.z, dae.d, dae.t, dae.m)):
            raise ValueError("V_total depends on more than the states and parameters")
        gap = volume - dae.p[dae.index("p", "blood_volume")]
        f = ca.Function("volume", [dae.x, dae.p], [gap, ca.jacobian(gap, dae.x),
                                                   ca.jacobian(gap, dae.p)])
        self.function, self.p = f, p
        self.target = float(p[dae.index("p", "blood_volume")])  # ml

    def __call__(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """V(x) - blood_volume (ml) and dV/dx."""
        value, grad, _ = self.function(x, self.p)
        return float(value), np.asarray(grad).ravel()

    def parameter_gradient(self, x: np.ndarray) -> np.ndarray:
        """d(V(x) - blood_volume)/dp (ml per parameter unit)."""
        return np.asarray(self.function(x, self.p)[2]).ravel()


def bordered_solve(monodromy: np.ndarray, rhs: np.ndarray, volume_rhs: np.ndarray,
                   volume_grad: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """X from the bordered system [M - I; dV/dx] X = [rhs; volume_rhs] (columns of rhs),
    solved by least squares in the states scaled by `scale`."""
    jac = (monodromy - np.eye(len(scale))) * scale[None, :] / scale[:, None]
    norm = np.linalg.norm(volume_grad * scale)
    a = np.vstack([jac, (volume_grad * scale / norm)[None, :]])
    b = np.vstack([rhs / scale[:, None], volume_rhs[None, :] / norm])
    return np.linalg.lstsq(a, b, rcond=None)[0] * scale[:, None]


def newton_step(monodromy: np.ndarray, residual: np.ndarray, volume_gap: float,
                volume_grad: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """dx from the bordered system [M - I; dV/dx] dx = -[F; V - V_blood], scaled by `scale`."""
    return bordered_solve(monodromy, -residual[:, None], np.array([-volume_gap]), volume_grad,
                          scale)[:, 0]


def floquet_multipliers(monodromy: np.ndarray) -> np.ndarray:
    """Eigenvalues of M without the one closest to 1 (volume conservation), by modulus desc."""
    values = np.linalg.eigvals(monodromy)
    values = np.delete(values, int(np.argmin(np.abs(values - 1.0))))
    return values[np.argsort(-np.abs(values))]


def shoot(model: Model, experiment: Experiment | None = None,
          warmup_beats: int = WARMUP_BEATS,
          start: State | None = None) -> tuple[Shooting, ReferenceSolver]:
    """Newton shooting to periodic steady state from the state after `warmup_beats` beats
    (or from the beat-start state `start`, e.g. the steady state of nearby parameters),
    over the common period of heart and pumps (K heart beats from a heart-beat start).

    The scenario's events are applied from the start (the steady state is that of the final
    parameters). Raises SimulationError when Newton does not converge in MAX_ITERATIONS.
    """
    experiment = experiment or Experiment(duration=math.inf)
    dae, p = model.dae, model.parameters_after_events()
    beats = period_beats(model, p)
    solver = ReferenceSolver(dae, experiment.rtol, experiment.atol)
    sens = Sensitivities(solver)
    if start is None:
        s = run_beats(model, solver, start_state(model, solver, p), warmup_beats,
                           experiment)[0].s
    else:
        m, z = solver.consistent_modes(start.t, start.x, start.z, start.u, p, start.m)
        s = State(start.t, start.x, z, start.u, p, m, start.d)
    moving, volume = moving_states(dae), VolumeConstraint(dae, p)
    residuals: list[float] = []
    for iteration in range(MAX_ITERATIONS + 1):
        end, total = beat_map(solver, sens, s, period_end(dae, s, beats), experiment)
        x = s.x.copy()
        gap, grad = volume(x)
        # the volume gap counts too: a periodic start (steady state of other parameters)
        # may hold the wrong blood volume
        residuals.append(max(scaled_residual(s.x[moving], end.x[moving]),
                             abs(gap) / max(volume.target, 1.0)))
        monodromy = total[np.ix_(moving, moving)]
        if residuals[-1] <= RESIDUAL_TOLERANCE:
            return Shooting(s, monodromy, residuals, floquet_multipliers(monodromy),
                            beats), solver
        if iteration == MAX_ITERATIONS:
            break
        x[moving] += newton_step(monodromy, (end.x - s.x)[moving], gap, grad[moving],
                                 np.maximum(np.abs(x[moving]), 1.0))
        m, z = solver.consistent_modes(s.t, x, s.z, s.u, s.p, s.m)
        s = State(s.t, x, z, s.u, s.p, m, s.d)
    raise SimulationError(f"{model.scenario.name}: shooting did not converge: iteration "
                          f"{MAX_ITERATIONS}, residual {residuals[-1]:.3e}")


def shooting_run(model: Model, beats: int = WARMUP_BEATS) -> tuple[Result, dict]:
    """Shoot to periodic steady state, then simulate `beats` beats from it (rounded up to
    whole common periods; reference solver): the Result and the shooting facts."""
    experiment = Experiment(duration=math.inf)
    found, solver = shoot(model, experiment)
    beats = -(-beats // found.period_beats) * found.period_beats
    _, result = run_beats(model, solver, found.state, beats, experiment)
    return result, found.summary()
