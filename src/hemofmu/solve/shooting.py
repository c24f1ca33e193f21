"""Periodic steady state by Newton shooting on the beat map of the reference solver.

F(x0) = Phi_T(x0) - x0 = 0 for the state x0 at a heart-beat start, T the common period of
heart and asynchronous pumps (K heart beats, periodic.common_period_beats). Phi_T is
the reference solver (CasADi IDAS, modes fixed between located events). Its Jacobian, the
monodromy matrix M = dPhi_T/dx0, is exact: each event-free segment is differentiated by
CasADi's forward sensitivities of the integrator (z made consistent by a differentiable
rootfinder), and at each event the sensitivities jump by (f- - f+) dtau/dx0, with
dtau/dx0 = -(dg/dx S) / (dg/dt) from the guard g that crossed (z eliminated). The
algebraics and their sensitivities are left out of IDAS's error test: at a kink of the
algebraic equations that is no mode (the ventricle's max(-dV/dt, 0), crossed without a
valve event when a weak ventricle has both valves open) dz/dx0 jumps while dx/dx0 stays
continuous, and with dz/dx0 error-tested IDAS cannot step across the jump.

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
    c_stderr_silenced,
    next_event,
    settled,
    to_result,
)
from hemofmu.solve.result import Result
from hemofmu.solve.run_loop import next_beat_end, run_loop

RESIDUAL_TOLERANCE = 1e-8  # max |Phi(x) - x| / max(|x|, 1) (and volume gap / blood volume)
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


class Sensitivities:
    """CasADi functions for the exact derivatives of a beat: segments and event jumps.

    The derivative matrix `total` of a beat has the rows [x; q] (the state and the
    quadratures of `integrands` over the beat so far) and the columns [x0; dp] (the
    beat-start state and k parameter directions: p = p0 + directions @ dp). Without
    directions and integrands it is the plain dx/dx0.
    """

    def __init__(self, solver: ReferenceSolver, directions: np.ndarray | None = None,
                 integrands: ca.SX | None = None) -> None:
        dae = solver.dae
        self.solver = solver
        nx, nz, n_p, nu = dae.x.numel(), dae.z.numel(), dae.p.numel(), dae.u.numel()
        npar = n_p + nu + dae.m.numel()
        self.directions = np.zeros((n_p, 0)) if directions is None else np.asarray(directions)
        integrands = ca.SX(0, 1) if integrands is None else integrands
        self.nx, self.nq, self.k = nx, integrands.numel(), self.directions.shape[1]
        seeds = ca.MX.sym("x0_dp", nx + self.k)  # one symbol: one forward pass over both
        x0, dp = seeds[:nx], seeds[nx:]
        zg, pp = ca.MX.sym("z", nz), ca.MX.sym("pp", npar + 2)
        full = ca.vertcat(pp[:n_p] + ca.mtimes(ca.DM(self.directions), dp), pp[n_p:])
        p, u, m, t0 = full[:n_p], full[n_p:n_p + nu], full[n_p + nu:npar], full[npar]
        z0 = solver.solve_z(zg, ca.vertcat(t0, x0, u, p, m))
        problem = dict(solver._scaled)
        if self.nq:
            tau, scaled_p = problem["t"], problem["p"]
            start, length = scaled_p[npar], scaled_p[npar + 1]
            problem["quad"] = ca.substitute(integrands, dae.t, start + tau * length) * length
        out = ca.integrator("idas_sens", "idas", problem, 0.0, [1.0], {
            "abstol": solver.atol, "reltol": solver.rtol, "max_num_steps": 100000,
            "calc_ic": False, "step0": SENSITIVITY_STEP0, "suppress_algebraic": True,
            "disable_internal_warnings": True})(x0=x0, z0=z0, p=full)
        w = ca.vertcat(out["xf"], out["qf"]) if self.nq else out["xf"]
        # forward mode forced: with many parameters CasADi would pick IDAS's adjoint, which
        # fails on these segments
        jac = ca.jtimes(w, seeds, ca.MX.eye(nx + self.k))
        self.segment_map = ca.Function("segment", [seeds, zg, pp],
                                       [jac[:, :nx], jac[:, nx:], out["qf"]])
        self.jump_map = _jump_terms(dae, integrands)

    def start(self) -> np.ndarray:
        """The derivative matrix at the beat start: dx/dx0 = I, everything else 0."""
        total = np.zeros((self.nx + self.nq, self.nx + self.k))
        total[:self.nx, :self.nx] = np.eye(self.nx)
        return total

    def segment(self, s: State, h: float, total: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The derivative matrix and the quadratures' increment over [s.t, s.t + h] with the
        modes of s; a segment IDAS gives up on is differentiated as two halves."""
        if h <= 1e-12:
            return total, np.zeros(self.nq)
        try:
            with c_stderr_silenced():
                jx, jp, q = (np.asarray(v) for v in self.segment_map(
                    np.concatenate([s.x, np.zeros(self.k)]), s.z,
                    np.concatenate([s.p, s.u, s.m, [s.t, h]])))
        except RuntimeError as exc:
            if h < 1e-6:
                raise SimulationError(f"IDAS sensitivities failed on [{s.t:.6f}, "
                                      f"{s.t + h:.6f}] s") from exc
            xs, zs = self.solver.advance(s.t, h / 2, s.x, s.z, s.u, s.p, s.m, 1)
            middle = s.moved(s.t + h / 2, xs[:, 0], zs[:, 0])
            first, q_first = self.segment(s, h / 2, total)
            second, q_second = self.segment(middle, h / 2, first)
            return second, q_first + q_second
        new = jx @ total[:self.nx]
        new[:, self.nx:] += jp
        new[self.nx:] += total[self.nx:]
        return new, q.ravel()

    def rates(self, s: State) -> np.ndarray:
        """d[x; q]/dt at s (its algebraics made consistent first)."""
        z = self.solver.consistent_z(s.t, s.x, s.z, s.u, s.p, s.m)
        f, q = self.jump_map(s.t, s.x, z, s.u, s.p, s.m)[:2]
        return np.concatenate([np.asarray(f).ravel(), np.asarray(q).ravel()])

    def jump(self, before: State, after: State,
             total: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The derivative matrix just after an event from the one just before, and the total
        derivative of the state at the (moving) event time: the guard that crossed fixes
        d(tau)/d[x0; dp], the rates jump."""
        z = self.solver.consistent_z(before.t, before.x, before.z, before.u, before.p, before.m)
        signed = self.solver.signed_guards(before.t, before.x, z, before.u, before.p, before.m)
        i = int(np.argmin(signed))
        f_minus, q_minus, g_x, g_t, g_p = (np.asarray(v) for v in self.jump_map(
            before.t, before.x, z, before.u, before.p, before.m))
        f_plus, q_plus = (np.asarray(v) for v in self.jump_map(
            after.t, after.x, after.z, after.u, after.p, after.m)[:2])
        rate = float(g_t[i, 0] + g_x[i] @ f_minus[:, 0])
        explicit = np.concatenate([np.zeros(self.nx), g_p[i] @ self.directions])
        dtau = -(g_x[i] @ total[:self.nx] + explicit) / rate
        change = np.concatenate([f_minus[:, 0] - f_plus[:, 0], q_minus[:, 0] - q_plus[:, 0]])
        return total + change[:, None] @ dtau[None, :], \
            total[:self.nx] + f_minus[:, 0][:, None] @ dtau[None, :]


@dataclass(frozen=True)
class EventDerivative:
    """A located mode switch in a beat: the state just before, the modes after and the
    total derivative of the state at the event time d x(tau)/d[x0; dp]."""

    before: State
    modes_after: np.ndarray
    total: np.ndarray


def _jump_terms(dae: Dae, integrands: ca.SX) -> ca.Function:
    """(t, x, z, u, p, m) -> (ode, integrands, dg/dx, dg/dt, dg/dp), z eliminated through
    the algebraics."""
    a_z = ca.jacobian(dae.alg, dae.z)
    g_z = ca.jacobian(dae.guard, dae.z)
    g_x, g_t, g_p = (ca.jacobian(dae.guard, v) - g_z @ ca.solve(a_z, ca.jacobian(dae.alg, v))
                     for v in (dae.x, dae.t, dae.p))
    return dae.function("jump_terms", [dae.ode, integrands, g_x, g_t, g_p],
                        ["ode", "q", "g_x", "g_t", "g_p"])


def beat_derivatives(solver: ReferenceSolver, sens: Sensitivities, s: State, t_end: float,
                     experiment: Experiment, total: np.ndarray | None = None,
                     events: list[EventDerivative] | None = None
                     ) -> tuple[State, np.ndarray, np.ndarray]:
    """From s to t_end: the hybrid state there, the derivative matrix (continuing `total`,
    default the identity at s) and the quadratures of the integrands over [s.t, t_end];
    each mode switch on the way is appended to `events` if given. The search for the next
    event stops at each heart-beat end, as in a beat-by-beat run: over a period of K beats
    it would otherwise integrate to t_end from every event."""
    total = sens.start() if total is None else total
    quadratures = np.zeros(sens.nq)
    while True:
        stop = min(t_end, next_beat_end(solver.dae, s.t, s.x, s.p))
        end, event = next_event(solver, s, stop, experiment.output_interval,
                                experiment.event_time_tolerance)
        total, increment = sens.segment(s, end.t - s.t, total)
        quadratures += increment
        if not event:
            if t_end - end.t <= 1e-12:
                return end, total, quadratures
            s = end  # a heart-beat end on the way: search on from it
            continue
        after = settled(solver, end, end.p)
        if np.any(after.m != end.m):
            total, at_event = sens.jump(end, after, total)
            if events is not None:
                events.append(EventDerivative(end, after.m, at_event))
        s = after


def beat_map(solver: ReferenceSolver, sens: Sensitivities, s: State, t_end: float,
             experiment: Experiment) -> tuple[State, np.ndarray]:
    """Phi: the hybrid state at t_end (s) from s, and the exact dx(t_end)/dx(s.t)."""
    end, total, _ = beat_derivatives(solver, sens, s, t_end, experiment)
    return end, total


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


def shooting_run(model: Model, beats: int = WARMUP_BEATS) -> tuple[Result, dict]:
    """Shoot to periodic steady state, then simulate `beats` beats from it (rounded up to
    whole common periods; reference solver): the Result and the shooting facts."""
    experiment = Experiment(duration=math.inf)
    found, solver = shoot(model, experiment)
    beats = -(-beats // found.period_beats) * found.period_beats
    _, result = run_beats(model, solver, found.state, beats, experiment)
    return result, found.summary()
