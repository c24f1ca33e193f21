"""Symbolic elimination of the explicitly solvable algebraic equations.

Flattening produces many trivial equations (port aliases, node balances, Ohm's law,
p = (V - V0)/C). Each equation that is linear in some algebraic variable with a constant
coefficient is solved for it and substituted everywhere. What is left is the truly
implicit part: the ventricle's Eq. 1 and the valve laws that close loops through it.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca


@dataclass
class TornSystem:
    """Kept algebraics and their residuals, plus every eliminated variable as an expression."""

    kept: list[int]
    residuals: list[ca.SX]
    eliminated: dict[int, ca.SX]


def _solvable_for(eq: ca.SX, z: ca.SX, candidates: list[int]) -> tuple[int, float] | None:
    """First candidate index in which `eq` is linear with a nonzero constant coefficient."""
    for j in candidates:
        zj = z[j]
        if not ca.depends_on(eq, zj):
            continue
        coeff = ca.jacobian(eq, zj)
        if coeff.is_constant() and float(coeff) != 0.0:
            return j, float(coeff)
    return None


def tear(residuals: list[ca.SX], z: ca.SX, prefer: list[bool]) -> TornSystem:
    """Eliminate algebraics; `prefer[j]` marks those to eliminate first (port variables)."""
    eqs = list(residuals)
    alive = list(range(z.numel()))
    eliminated: dict[int, ca.SX] = {}
    for preferred_only in (True, False):
        changed = True
        while changed:
            changed = False
            for i in range(len(eqs)):
                eq = eqs[i]
                if eq is None:
                    continue
                candidates = [j for j in alive if prefer[j] or not preferred_only]
                found = _solvable_for(eq, z, candidates)
                if found is None:
                    continue
                j, coeff = found
                solution = -ca.substitute(eq, z[j], 0) / coeff
                eqs[i] = None
                alive.remove(j)
                eqs = [None if e is None else ca.substitute(e, z[j], solution) for e in eqs]
                eliminated = {k: ca.substitute(v, z[j], solution) for k, v in eliminated.items()}
                eliminated[j] = solution
                changed = True
    left = [e for e in eqs if e is not None]
    return TornSystem(kept=alive, residuals=left, eliminated=eliminated)
