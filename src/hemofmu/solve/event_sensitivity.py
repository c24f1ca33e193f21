"""Exact derivatives of a beat of the reference solver through its events.

Each event-free segment is differentiated by CasADi's forward sensitivities of the
integrator (z made consistent by a differentiable rootfinder), and at each event the
sensitivities jump by (f- - f+) dtau/dx0, with dtau/dx0 = -(dg/dx S) / (dg/dt) from the
guard g that crossed (z eliminated). The algebraics and their sensitivities are left out of
IDAS's error test: at a kink of the algebraic equations that is no mode (the ventricle's
max(-dV/dt, 0), crossed without a valve event when a weak ventricle has both valves open)
dz/dx0 jumps while dx/dx0 stays continuous, and with dz/dx0 error-tested IDAS cannot step
across the jump. Used by Newton shooting (hemofmu.solve.shooting: the monodromy matrix) and
the steady-state sensitivity (hemofmu.solve.steady_sensitivity).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from hemofmu.model.dae import Dae
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.reference import (
    ReferenceSolver,
    SimulationError,
    State,
    c_stderr_silenced,
    next_event,
    settled,
)
from hemofmu.solve.run_loop import next_beat_end

SENSITIVITY_STEP0 = 1e-9  # first IDAS step (scaled time): 1e-6 fails the sensitivities'
#                          error test right after a valve opens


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
