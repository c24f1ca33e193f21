"""The linearised DAE over one beat: eigenvalues, time constants and stiffness.

At every recorded point of the last beat of a run at periodic steady state the algebraics
are eliminated from the linearisation (index 1):

    A = df/dx - df/dz (dg/dz)^-1 dg/dx          f the state derivatives, g the algebraics,

with the modes held at their values there (each sample is in one mode combination). The
eigenvalues of A give the time constants 1 / |Re lambda| of the decaying motions; the zero
eigenvalues (the heart's phase, and the total blood volume, which every mode conserves) are
left out. The stiffness ratio is the fastest over the slowest rate; the slowest motions are
the leaks through closed valves (R_closed = 1e5 mmHg s/ml), with time constants of days.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from hemofmu.model.dae import Dae
from hemofmu.run.scenario import Run
from hemofmu.solve.reference import ReferenceSolver

ZERO_RATE = 1e-7  # 1/s: eigenvalues with |Re| below this are the conserved quantities


@dataclass(frozen=True)
class BeatLinearisation:
    """Eigenvalues (1/s) of the linearised DAE at the samples of one beat, with their modes."""

    t: np.ndarray                  # s from the beat start
    eigenvalues: np.ndarray        # samples x states, complex
    modes: np.ndarray              # samples x modes
    mode_names: tuple[str, ...]


def reduced_jacobian(dae: Dae) -> ca.Function:
    """(t, x, z, u, p, m) -> A = df/dx - df/dz (dg/dz)^-1 dg/dx (dense)."""
    a = ca.jacobian(dae.ode, dae.x)
    if dae.z.numel():
        dz = -ca.solve(ca.jacobian(dae.alg, dae.z), ca.jacobian(dae.alg, dae.x))
        a = a + ca.jacobian(dae.ode, dae.z) @ dz
    return dae.function("reduced_jacobian", [ca.densify(a)], ["A"])


def consistent_points(run: Run, start: float, end: float) -> tuple[np.ndarray, ...]:
    """Times, states, algebraics and modes over [start, end]: the algebraics and modes are
    re-solved at each recorded state (the kernel records only states and outputs)."""
    dae, result = run.model.dae, run.result
    solver = ReferenceSolver(dae, 1e-9, 1e-9)
    u, p = np.array(dae.u_start, dtype=float), run.model.parameters
    mask = result.window(start, end)
    times = result.t[mask]
    states = np.array([result[name][mask] for name in dae.x_names]).T
    z, m = np.asarray(dae.z0).ravel(), np.zeros(dae.m.numel())
    zs, ms = [], []
    for t, x in zip(times, states, strict=True):
        m, z = solver.consistent_modes(float(t), x, z, u, p, m)
        zs.append(z)
        ms.append(m)
    return times, states, np.array(zs), np.array(ms)


def linearise_last_beat(run: Run) -> BeatLinearisation:
    """Eigenvalues of the reduced Jacobian at every recorded point of the run's last beat."""
    dae, result = run.model.dae, run.result
    start, end = result.last_beats(1)
    times, x, z, m = consistent_points(run, start, end)
    n = len(times)
    columns = [times[None, :], x.T, z.T,
               np.tile(np.array(dae.u_start, dtype=float)[:, None], (1, n)),
               np.tile(run.model.parameters[:, None], (1, n)), m.T]
    blocks = np.asarray(reduced_jacobian(dae).map(n)(*columns))
    nx = dae.x.numel()
    matrices = blocks.reshape(nx, n, nx).transpose(1, 0, 2)
    return BeatLinearisation(times - start, np.linalg.eigvals(matrices), m, dae.m_names)


def decay_rates(eigenvalues: np.ndarray) -> np.ndarray:
    """|Re lambda| (1/s) of the decaying, non-conserved motions at one sample."""
    rates = -eigenvalues.real
    return np.sort(rates[rates > ZERO_RATE])


def summary(lin: BeatLinearisation) -> dict:
    """Time constants and stiffness over the beat, and per mode combination met."""
    rates = [decay_rates(e) for e in lin.eigenvalues]
    fastest = np.array([r[-1] for r in rates])
    slowest = np.array([r[0] for r in rates])
    growing = int(np.sum(lin.eigenvalues.real > ZERO_RATE))
    per_mode = {}
    for combination in np.unique(lin.modes, axis=0):
        rows = np.all(lin.modes == combination, axis=1)
        label = "".join(str(int(v)) for v in combination)
        per_mode[label] = {"samples": int(rows.sum()),
                           "fastest_time_constant_ms": 1e3 / float(fastest[rows].max()),
                           "slowest_time_constant_s": 1.0 / float(slowest[rows].min()),
                           "stiffness_ratio_max": float((fastest / slowest)[rows].max())}
    return {"samples": len(lin.t), "mode_order": list(lin.mode_names),
            "mode_combinations_met": len(per_mode),
            "fastest_time_constant_ms": 1e3 / float(fastest.max()),
            "slowest_time_constant_s": 1.0 / float(slowest.min()),
            "stiffness_ratio_min": float((fastest / slowest).min()),
            "stiffness_ratio_max": float((fastest / slowest).max()),
            "eigenvalues_with_positive_real_part": growing,
            "oscillatory_max_frequency_hz": float(np.abs(lin.eigenvalues.imag).max()
                                                  / (2 * np.pi)),
            "per_mode": per_mode}
