"""Periodic steady state by Newton shooting on the beat map of the reference solver.

F(x0) = Phi_T(x0) - x0 = 0 for the state x0 at a beat start, T the heart period. Phi_T is
the reference solver (CasADi IDAS, modes fixed between located events). Its Jacobian, the
monodromy matrix M = dPhi_T/dx0, is exact: each event-free segment is differentiated by
CasADi's forward sensitivities of the integrator (z made consistent by a differentiable
rootfinder), and at each event the sensitivities jump by (f- - f+) dtau/dx0, with
dtau/dx0 = -(dg/dx S) / (dg/dt) from the guard g that crossed (z eliminated).

Total blood volume is conserved, so I - M is singular: the Newton step solves the bordered
least-squares system [M - I; dV/dx] dx = -[F; V - blood_volume]. Phase states and
accumulating states (`dae.x_periodic` False) are no unknowns: they are held at their
beat-start values. v1 handles scenarios whose common heart-pump period is one beat.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from hemofmu.model import Model
from hemofmu.model.dae import Dae
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.master_loop import next_beat_end, run_loop
from hemofmu.solve.periodic import common_period_beats, moving_states, phase_rates
from hemofmu.solve.reference import (
    ReferenceSolver,
    ReferenceStepper,
    SimulationError,
    State,
    c_stderr_silenced,
    next_event,
    settled,
    to_result,
)
from hemofmu.solve.result import Result

RESIDUAL_TOLERANCE = 1e-8  # max |Phi(x) - x| / max(|x|, 1) at convergence
MAX_ITERATIONS = 8
WARMUP_BEATS = 5
SENSITIVITY_STEP0 = 1e-9  # first IDAS step (scaled time): 1e-6 fails the sensitivities'
#                          error test right after a valve opens


@dataclass(frozen=True)
class Shooting:
    """A converged periodic steady state: beat-start state, monodromy matrix, history."""

    state: State
    monodromy: np.ndarray  # dPhi_T/dx0 over the unknowns (moving states)
    residuals: list[float]  # scaled residual before each Newton step, last one converged
    multipliers: np.ndarray  # Floquet multipliers without the trivial one, by modulus desc.

    @property
    def iterations(self) -> int:
        """Newton steps taken."""
        return len(self.residuals) - 1

    def summary(self) -> dict[str, float | int | list[float]]:
        """The shooting facts for summary.json."""
        largest = float(np.abs(self.multipliers[0])) if self.multipliers.size else 0.0
        return {
            "steady_state_method": "shooting",
            "shooting_iterations": self.iterations,
            "shooting_residual": self.residuals[-1],
            "floquet_max_modulus": largest,
            "floquet_moduli": [float(v) for v in np.abs(self.multipliers)],
            "perturbation_decay_beats": (math.log(1e-3) / math.log(largest)
                                         if 0.0 < largest < 1.0 else math.inf),
        }


class Sensitivities:
    """CasADi functions for the exact derivatives of a beat: segments and event jumps."""

    def __init__(self, solver: ReferenceSolver) -> None:
        dae = solver.dae
        self.solver = solver
        nx, nz = dae.x.numel(), dae.z.numel()
        npar = dae.p.numel() + dae.u.numel() + dae.m.numel()
        x0, zg, pp = ca.MX.sym("x0", nx), ca.MX.sym("z", nz), ca.MX.sym("pp", npar + 2)
        p, u = pp[:dae.p.numel()], pp[dae.p.numel():dae.p.numel() + dae.u.numel()]
        m, t0 = pp[dae.p.numel() + dae.u.numel():npar], pp[npar]
        z0 = solver.solve_z(zg, ca.vertcat(t0, x0, u, p, m))
        xf = ca.integrator("idas_sens", "idas", solver._scaled, 0.0, [1.0], {
            "abstol": solver.atol, "reltol": solver.rtol, "max_num_steps": 100000,
            "calc_ic": False, "step0": SENSITIVITY_STEP0,
            "disable_internal_warnings": True})(x0=x0, z0=z0, p=pp)["xf"]
        self.segment_map = ca.Function("segment", [x0, zg, pp], [ca.jacobian(xf, x0)])
        self.jump_map = _jump_terms(dae)

    def segment(self, s: State, h: float) -> np.ndarray:
        """d x(s.t + h) / d x(s.t) with the modes of s (identity for an empty segment); a
        segment IDAS gives up on is differentiated as two halves."""
        if h <= 1e-12:
            return np.eye(len(s.x))
        try:
            with c_stderr_silenced():
                return np.asarray(self.segment_map(s.x, s.z,
                                                   np.concatenate([s.p, s.u, s.m, [s.t, h]])))
        except RuntimeError as exc:
            if h < 1e-6:
                raise SimulationError(f"IDAS sensitivities failed on [{s.t:.6f}, "
                                      f"{s.t + h:.6f}] s") from exc
        xs, zs = self.solver.advance(s.t, h / 2, s.x, s.z, s.u, s.p, s.m, 1)
        middle = s.moved(s.t + h / 2, xs[:, 0], zs[:, 0])
        return self.segment(middle, h / 2) @ self.segment(s, h / 2)

    def jump(self, before: State, after: State, sens: np.ndarray) -> np.ndarray:
        """S+ from S- at an event: the guard that crossed fixes dtau/dx0, the rates jump."""
        z = self.solver.consistent_z(before.t, before.x, before.z, before.u, before.p, before.m)
        signed = self.solver.signed_guards(before.t, before.x, z, before.u, before.p, before.m)
        i = int(np.argmin(signed))
        f_minus, g_x, g_t = (np.asarray(v) for v in self.jump_map(
            before.t, before.x, z, before.u, before.p, before.m))
        f_plus = np.asarray(self.jump_map(after.t, after.x, after.z, after.u, after.p,
                                          after.m)[0])
        rate = float(g_t[i, 0] + g_x[i] @ f_minus[:, 0])
        dtau = -(g_x[i] @ sens) / rate
        return sens + (f_minus - f_plus) @ dtau[None, :]


def _jump_terms(dae: Dae) -> ca.Function:
    """(t, x, z, u, p, m) -> (ode, dg/dx, dg/dt) with z eliminated through the algebraics."""
    a_z = ca.jacobian(dae.alg, dae.z)
    dz_dx = -ca.solve(a_z, ca.jacobian(dae.alg, dae.x))
    dz_dt = -ca.solve(a_z, ca.jacobian(dae.alg, dae.t))
    g_z = ca.jacobian(dae.guard, dae.z)
    g_x = ca.jacobian(dae.guard, dae.x) + g_z @ dz_dx
    g_t = ca.jacobian(dae.guard, dae.t) + g_z @ dz_dt
    return dae.function("jump_terms", [dae.ode, g_x, g_t], ["ode", "g_x", "g_t"])


def beat_map(solver: ReferenceSolver, sens: Sensitivities, s: State, t_end: float,
             experiment: Experiment) -> tuple[State, np.ndarray]:
    """Phi: the hybrid state at t_end (s) from s, and the exact dx(t_end)/dx(s.t)."""
    total = np.eye(len(s.x))
    while True:
        end, event = next_event(solver, s, t_end, experiment.output_interval,
                                experiment.event_time_tolerance)
        total = sens.segment(s, end.t - s.t) @ total
        if not event:
            return end, total
        after = settled(solver, end, end.p)
        if np.any(after.m != end.m):
            total = sens.jump(end, after, total)
        s = after


def final_parameters(model: Model) -> np.ndarray:
    """The parameters once every scenario event has been applied (s: the steady state's)."""
    p = model.parameters.copy()
    for event in sorted(model.events, key=lambda e: e.time):
        p[model.dae.index("p", model.dae.aliases.get(event.name, event.name))] = event.entry.value
    return p


def start_state(model: Model, solver: ReferenceSolver, p: np.ndarray) -> State:
    """The model's start state with parameters p, modes and algebraics consistent."""
    dae = model.dae
    x0, z0 = (np.asarray(v).ravel() for v in dae.f_start(p))
    u = np.array(dae.u_start, dtype=float)
    m, z = solver.consistent_modes(0.0, x0, z0, u, p, np.zeros(dae.m.numel()))
    return State(0.0, x0, z, u, p, m, np.array(dae.d_start, dtype=float))


def simulate_beats(model: Model, solver: ReferenceSolver, s: State, beats: int,
                   experiment: Experiment) -> tuple[ReferenceStepper, Result]:
    """`beats` whole beats from s with the reference solver, no scenario events."""
    stepper = ReferenceStepper(solver, s, experiment)
    t_end = s.t + beats / phase_rates(model.dae, s.p)[model.dae.heart_phase]
    outcome = run_loop(model.dae, s.p, stepper, t_end, False,
                       (experiment.periodic_tolerance, experiment.min_beats), (), None)
    return stepper, to_result(model.dae, stepper.trace, outcome, stepper.located)


def scaled_residual(x: np.ndarray, x_next: np.ndarray) -> float:
    """max |x_next - x| / max(|x|, 1) (each state scaled)."""
    return float(np.max(np.abs(x_next - x) / np.maximum(np.abs(x), 1.0)))


class VolumeConstraint:
    """The total blood volume V(x) (ml) and its gradient, from the Dae's output V_total."""

    def __init__(self, dae: Dae, p: np.ndarray) -> None:
        volume = dae.y[dae.index("y", "V_total")]
        if ca.depends_on(volume, ca.vertcat(dae.z, dae.d, dae.t, dae.m)):
            raise ValueError("V_total depends on more than the states and parameters")
        f = ca.Function("volume", [dae.x, dae.p], [volume, ca.jacobian(volume, dae.x)])
        self.function, self.p = f, p
        self.target = float(p[dae.index("p", "blood_volume")])

    def __call__(self, x: np.ndarray) -> tuple[float, np.ndarray]:
        """V(x) - blood_volume (ml) and dV/dx."""
        value, grad = self.function(x, self.p)
        return float(value) - self.target, np.asarray(grad).ravel()


def newton_step(monodromy: np.ndarray, residual: np.ndarray, volume_gap: float,
                volume_grad: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """dx from the bordered system [M - I; dV/dx] dx = -[F; V - V_blood], scaled by `scale`."""
    jac = (monodromy - np.eye(len(residual))) * scale[None, :] / scale[:, None]
    row = volume_grad * scale / np.linalg.norm(volume_grad * scale)
    a = np.vstack([jac, row[None, :]])
    b = -np.concatenate([residual / scale, [volume_gap / np.linalg.norm(volume_grad * scale)]])
    return np.linalg.lstsq(a, b, rcond=None)[0] * scale


def floquet_multipliers(monodromy: np.ndarray) -> np.ndarray:
    """Eigenvalues of M without the one closest to 1 (volume conservation), by modulus desc."""
    values = np.linalg.eigvals(monodromy)
    values = np.delete(values, int(np.argmin(np.abs(values - 1.0))))
    return values[np.argsort(-np.abs(values))]


def shoot(model: Model, experiment: Experiment | None = None,
          warmup_beats: int = WARMUP_BEATS) -> tuple[Shooting, ReferenceSolver]:
    """Newton shooting to periodic steady state from the state after `warmup_beats` beats.

    The scenario's events are applied from the start (the steady state is that of the final
    parameters). Raises SimulationError when Newton does not converge in MAX_ITERATIONS.
    """
    experiment = experiment or Experiment(duration=math.inf)
    dae, p = model.dae, final_parameters(model)
    if common_period_beats(dae, p) != 1:
        raise SimulationError(f"{model.scenario.name}: shooting handles only a common "
                              "heart-pump period of 1 beat")
    solver = ReferenceSolver(dae, experiment.rtol, experiment.atol)
    sens = Sensitivities(solver)
    stepper, _ = simulate_beats(model, solver, start_state(model, solver, p), warmup_beats,
                                experiment)
    s, moving, volume = stepper.s, moving_states(dae), VolumeConstraint(dae, p)
    residuals: list[float] = []
    for iteration in range(MAX_ITERATIONS + 1):
        end, total = beat_map(solver, sens, s, next_beat_end(dae, s.t, s.x, s.p), experiment)
        residuals.append(scaled_residual(s.x[moving], end.x[moving]))
        monodromy = total[np.ix_(moving, moving)]
        if residuals[-1] <= RESIDUAL_TOLERANCE:
            return Shooting(s, monodromy, residuals, floquet_multipliers(monodromy)), solver
        if iteration == MAX_ITERATIONS:
            break
        x = s.x.copy()
        gap, grad = volume(x)
        x[moving] += newton_step(monodromy, (end.x - s.x)[moving], gap, grad[moving],
                                 np.maximum(np.abs(x[moving]), 1.0))
        m, z = solver.consistent_modes(s.t, x, s.z, s.u, s.p, s.m)
        s = State(s.t, x, z, s.u, s.p, m, s.d)
    raise SimulationError(f"{model.scenario.name}: shooting did not converge: iteration "
                          f"{MAX_ITERATIONS}, residual {residuals[-1]:.3e}")


def shooting_run(model: Model, beats: int = WARMUP_BEATS) -> tuple[Result, dict]:
    """Shoot to periodic steady state, then simulate `beats` beats from it (reference
    solver): the Result and the shooting facts for the summary."""
    experiment = Experiment(duration=math.inf)
    found, solver = shoot(model, experiment)
    _, result = simulate_beats(model, solver, found.state, beats, experiment)
    return result, found.summary()
