"""Reference simulator: CasADi IDAS on the flat DAE, with every mode switch located as an event.

Between events the modes m are held fixed, so IDAS sees a smooth DAE. After each stretch
the guards are checked at the output points; the first sign change is located by
Illinois regula falsi on the switching time (integrating from the last output point),
the mode toggles there, the algebraics are re-solved, and integration restarts. The
result cannot chatter and does not depend on the output grid beyond the event tolerance.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from hemofmu.model import Model
from hemofmu.model.dae import Dae
from hemofmu.solve.experiment import Experiment
from hemofmu.solve.result import Result
from hemofmu.solve.run_loop import LoopOutcome, run_loop


@contextmanager
def c_stderr_silenced() -> Iterator[None]:
    """Mute the C-level stderr (IDAS prints its own message before CasADi raises; a failed
    stretch is retried in shorter pieces and a real failure raises SimulationError)."""
    sys.stderr.flush()
    saved = os.dup(2)
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)


class SimulationError(RuntimeError):
    """The reference solver could not continue (IDAS or the algebraic solve failed)."""


class ReferenceSolver:
    """IDAS integrators and algebraic solvers built once for one DAE."""

    def __init__(self, dae: Dae, rtol: float, atol: float) -> None:
        self.dae = dae
        self.rtol = rtol
        self.atol = atol
        tau, t0, h = ca.SX.sym("tau"), ca.SX.sym("t0"), ca.SX.sym("h")
        time = t0 + tau * h
        ode = ca.substitute(dae.ode, dae.t, time) * h
        alg = ca.substitute(dae.alg, dae.t, time)
        self._scaled = {"t": tau, "x": dae.x, "z": dae.z,
                        "p": ca.vertcat(dae.p, dae.u, dae.m, t0, h), "ode": ode, "alg": alg}
        residual = ca.Function("alg", [dae.z, ca.vertcat(dae.t, dae.x, dae.u, dae.p, dae.m)],
                               [dae.alg])
        self.solve_z = ca.rootfinder("solve_z", "newton", residual,
                                     {"abstol": 1e-12, "max_iter": 50, "error_on_fail": True})
        self.guard_map = dae.f_guard
        self.latch_map = dae.f_latch
        self._integrators: dict[int, ca.Function] = {}

    def integrator(self, points: int) -> ca.Function:
        """IDAS over tau in [0, 1] with `points` equally spaced outputs (cached per count)."""
        if points not in self._integrators:
            grid = list(np.linspace(0.0, 1.0, points + 1)[1:])
            self._integrators[points] = ca.integrator(
                f"idas{points}", "idas", self._scaled, 0.0, grid,
                {"abstol": self.atol, "reltol": self.rtol, "max_num_steps": 100000,
                 "calc_ic": False, "step0": 1e-6, "disable_internal_warnings": True})
        return self._integrators[points]

    def consistent_z(self, t: float, x: np.ndarray, z: np.ndarray, u: np.ndarray,
                     p: np.ndarray, m: np.ndarray) -> np.ndarray:
        """Solve the algebraic equations for z at fixed t, x, u, p, m."""
        if self.dae.z.numel() == 0:
            return z
        try:
            return np.asarray(self.solve_z(z, np.concatenate([[t], x, u, p, m]))).ravel()
        except RuntimeError as exc:
            raise SimulationError(f"algebraic equations not solvable at t = {t:.6f} s") from exc

    def signed_guards(self, t: float, x: np.ndarray, z: np.ndarray, u: np.ndarray,
                      p: np.ndarray, m: np.ndarray) -> np.ndarray:
        """(2 m - 1) * guard: all >= 0 while the modes are consistent."""
        g = np.asarray(self.guard_map(t, x, z, u, p, m)).ravel()
        return (2.0 * m - 1.0) * g

    def consistent_modes(self, t: float, x: np.ndarray, z: np.ndarray, u: np.ndarray,
                         p: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Toggle inconsistent modes until all signed guards are >= 0; returns (m, z).

        The C runtime's rule (hm_modes.c hm_consistent_modes): the most negative signed
        guard toggles first, and a guard that is NaN is a SimulationError naming its mode."""
        m = m.copy()
        for _ in range(4 * len(m) + 2):
            z = self.consistent_z(t, x, z, u, p, m)
            signed = self.signed_guards(t, x, z, u, p, m)
            if np.isnan(signed).any():
                mode = self.dae.m_names[int(np.argmax(np.isnan(signed)))]
                raise SimulationError(f"the guard of mode {mode} is NaN at t = {t:.6f} s "
                                      "(the model evaluated to NaN there)")
            if not (signed < 0.0).any():
                return m, z
            worst = int(np.argmin(signed))  # the most negative first, as the C runtime does
            m[worst] = 1.0 - m[worst]
        raise SimulationError(f"no consistent valve/flow-direction modes at t = {t:.6f} s")

    def latched(self, t: float, x: np.ndarray, z: np.ndarray, u: np.ndarray, p: np.ndarray,
                m: np.ndarray, d: np.ndarray, m_before: np.ndarray) -> np.ndarray:
        """Latch values after an event that took the modes from `m_before` to `m`."""
        if not self.dae.d_names:
            return d
        return np.asarray(self.latch_map(t, x, z, u, p, m, d, m_before)).ravel()

    def advance(self, t0: float, h: float, x: np.ndarray, z: np.ndarray, u: np.ndarray,
                p: np.ndarray, m: np.ndarray, points: int) -> tuple[np.ndarray, np.ndarray]:
        """Integrate [t0, t0 + h] with fixed modes: states and algebraics at the points."""
        try:
            with c_stderr_silenced():
                out = self.integrator(points)(x0=x, z0=z, p=np.concatenate([p, u, m, [t0, h]]))
        except RuntimeError as exc:
            raise SimulationError(f"IDAS failed on [{t0:.6f}, {t0 + h:.6f}] s") from exc
        return np.asarray(out["xf"]).reshape(len(x), points), \
            np.asarray(out["zf"]).reshape(len(z), points)


@dataclass
class Trace:
    """Points recorded during a run (columns of t, x, z, p, m, d)."""

    t: list[float] = field(default_factory=list)
    x: list[np.ndarray] = field(default_factory=list)
    z: list[np.ndarray] = field(default_factory=list)
    p: list[np.ndarray] = field(default_factory=list)
    m: list[np.ndarray] = field(default_factory=list)
    d: list[np.ndarray] = field(default_factory=list)

    def add(self, s: State) -> None:
        """Record the hybrid state s."""
        self.t.append(s.t)
        self.x.append(s.x)
        self.z.append(s.z)
        self.p.append(s.p.copy())
        self.m.append(s.m.copy())
        self.d.append(s.d.copy())


@dataclass
class State:
    """The hybrid state of a run at time t."""

    t: float
    x: np.ndarray
    z: np.ndarray
    u: np.ndarray
    p: np.ndarray
    m: np.ndarray
    d: np.ndarray

    def moved(self, t: float, x: np.ndarray, z: np.ndarray) -> State:
        """The same modes, parameters and latches at another time and point."""
        return State(t, x, z, self.u, self.p, self.m, self.d)


def locate_event(solver: ReferenceSolver, s: State, h: float, tol: float) -> State:
    """Illinois regula falsi for the first guard zero in (s.t, s.t + h]: the state just past it.

    The trial integrations restart IDAS from the output point s, whose algebraics are only as
    consistent as the integrator left them; they are re-solved first, as after an event."""
    s = s.moved(s.t, s.x, solver.consistent_z(s.t, s.x, s.z, s.u, s.p, s.m))

    def phi(dt: float) -> tuple[float, np.ndarray, np.ndarray]:
        x, z = solver.advance(s.t, dt, s.x, s.z, s.u, s.p, s.m, 1)
        return float(np.min(solver.signed_guards(s.t + dt, x[:, 0], z[:, 0], s.u, s.p, s.m))), \
            x[:, 0], z[:, 0]

    a, fa = 0.0, float(np.min(solver.signed_guards(s.t, s.x, s.z, s.u, s.p, s.m)))
    b = h
    fb, xb, zb = phi(b)
    side = 0
    while b - a > tol:
        c = b - fb * (b - a) / (fb - fa) if fb != fa else 0.5 * (a + b)
        c = min(max(c, a + 0.1 * tol), b - 0.1 * tol)
        fc, xc, zc = phi(c)
        if fc < 0.0:
            b, fb, xb, zb = c, fc, xc, zc
            fa = fa * 0.5 if side == -1 else fa
            side = -1
        else:
            a, fa = c, fc
            fb = fb * 0.5 if side == 1 else fb
            side = 1
    return s.moved(s.t + b, xb, zb)


def advance_robustly(solver: ReferenceSolver, s: State, span: float,
                      dt: float) -> tuple[np.ndarray, np.ndarray, float]:
    """advance() over `span`, retried over a quarter of it (down to one output point) when
    IDAS gives up on the long stretch; returns the points and the span actually covered."""
    while True:
        n = max(1, round(span / dt))
        try:
            xs, zs = solver.advance(s.t, span, s.x, s.z, s.u, s.p, s.m, n)
            return xs, zs, span
        except SimulationError:
            if n == 1 and span < 1e-6:
                raise
            span = span / 4 if n > 1 else span / 2


def next_event(solver: ReferenceSolver, s: State, t_end: float, dt: float, tol: float,
               trace: Trace | None = None) -> tuple[State, bool]:
    """Integrate with fixed modes to the first guard zero, located to `tol` (True), or to
    t_end (False); the output points on the way go to `trace` if given."""
    while t_end - s.t > 1e-12:
        xs, zs, span = advance_robustly(solver, s, t_end - s.t, dt)
        n = xs.shape[1]
        times = s.t + span * np.arange(1, n + 1) / n
        if span == t_end - s.t:
            times[-1] = t_end
        for k in range(n):
            if np.min(solver.signed_guards(times[k], xs[:, k], zs[:, k], s.u, s.p, s.m)) < 0:
                if k > 0:
                    s = s.moved(times[k - 1], xs[:, k - 1], zs[:, k - 1])
                return locate_event(solver, s, times[k] - s.t, tol), True
            if trace is not None:
                trace.add(s.moved(times[k], xs[:, k], zs[:, k]))
        s = s.moved(times[-1], xs[:, -1], zs[:, -1])  # the span (maybe shortened) is clean
    return s, False


def _run_stretch(solver: ReferenceSolver, s: State, t_end: float, dt: float, tol: float,
                 trace: Trace) -> tuple[State, int]:
    """Integrate to t_end, locating and applying every mode switch; returns (state, #events)."""
    located = 0
    while True:
        s, event = next_event(solver, s, t_end, dt, tol, trace)
        if not event:
            return s, located
        before = s.m
        s = settled(solver, s, s.p)
        located += int(np.any(s.m != before))
        trace.add(s)


def settled(solver: ReferenceSolver, s: State, p: np.ndarray) -> State:
    """The state with parameters p, its modes made consistent and its latches updated."""
    m, z = solver.consistent_modes(s.t, s.x, s.z, s.u, p, s.m)
    d = solver.latched(s.t, s.x, z, s.u, p, m, s.d, s.m)
    return State(s.t, s.x, z, s.u, p, m, d)


def to_result(dae: Dae, trace: Trace, outcome: LoopOutcome, located: int) -> Result:
    """The trace as a Result: outputs y (evaluated on it), states x, algebraics z, modes m."""
    n = len(trace.t)
    columns = [np.array(trace.t)[None, :], np.array(trace.x).T, np.array(trace.z).T,
               np.tile(np.array(dae.u_start, dtype=float)[:, None], (1, n)),
               np.array(trace.p).T, np.array(trace.m).T, np.array(trace.d).T.reshape(-1, n)]
    y = np.asarray(dae.f_output.map(n)(*columns))
    rows = np.vstack([y, columns[1], columns[2], columns[5]]).T
    return Result.from_rows(trace.t, rows, [*dae.y_names, *dae.x_names, *dae.z_names,
                                            *dae.m_names], dae.units, outcome, located)


class ReferenceStepper:
    """The reference solver as a runloop Stepper: hybrid state, trace, events located."""

    def __init__(self, solver: ReferenceSolver, state: State, experiment: Experiment) -> None:
        self.solver, self.s, self.experiment = solver, state, experiment
        self.trace = Trace()
        self.trace.add(state)
        self.located = 0

    @property
    def t(self) -> float:
        """Current time (s)."""
        return self.s.t

    def states(self) -> np.ndarray:
        """Current state vector."""
        return self.s.x

    def advance(self, t_stop: float) -> None:
        """Integrate to t_stop with every mode switch located."""
        self.s, count = _run_stretch(self.solver, self.s, t_stop, self.experiment.output_interval,
                                     self.experiment.event_time_tolerance, self.trace)
        self.located += count

    def set_parameter(self, name: str, value: float) -> None:
        """Change a parameter; the modes and algebraics are made consistent again."""
        p = self.s.p.copy()
        p[self.solver.dae.index("p", name)] = value
        self.s = settled(self.solver, self.s, p)
        self.trace.add(self.s)


def run_reference(model: Model, experiment: Experiment,
                  progress: Callable[[float], None] | None = None) -> Result:
    """Run the reference solver from the model's start state; `progress(t)` after each beat."""
    dae = model.dae
    solver = ReferenceSolver(dae, experiment.rtol, experiment.atol)
    p = model.parameters.copy()
    x0, z0 = (np.asarray(v).ravel() for v in dae.f_start(p))
    u = np.array(dae.u_start, dtype=float)
    m, z = solver.consistent_modes(0.0, x0, z0, u, p, np.zeros(dae.m.numel()))
    d = np.array(dae.d_start, dtype=float)
    stepper = ReferenceStepper(solver, State(0.0, x0, z, u, p, m, d), experiment)
    outcome = run_loop(dae, p, stepper,
                       replace(experiment, events=model.events + experiment.events), progress)
    return to_result(dae, stepper.trace, outcome, stepper.located)
