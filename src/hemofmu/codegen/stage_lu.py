"""The static sparse LU of the stage Jacobian: its pivot order and the structure of its factors.

The runtime factorises the Radau IIA stage Jacobian dR/dw tens of times per simulated second
(after every valve event and step change). Its sparsity is structural: CasADi's pattern holds
both branches of every switched equation, so one pattern covers every mode. Computed here
once per model, in the runtime's interleaved order (unknown i of stage k at row and column
HM_NSTAGE i + k):

- a row order with a structurally nonzero diagonal that keeps every diagonal entry it can
  (a minimum-cost assignment; the algebraic equations are not written in the order of their
  unknowns, so their rows move),
- the structure of L and U for pivots on that diagonal (symbolic elimination), which holds
  the factors of every numerical matrix on the pattern,
- where each nonzero of CasADi's column-compressed output goes.

From these, codegen/stage_lu_c.py writes the factorisation (left-looking on the fixed
structure, as KLU's refactorisation: Davis & Palamadai Natarajan 2010, ACM TOMS 37(3) 36) and
the solve as straight-line C; the runtime falls back to its partial-pivoting LU when a
diagonal pivot is too small.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.optimize import linear_sum_assignment

STRUCTURAL_ZERO_COST = 1e6  # an assignment never picks a structural zero while a matching exists


@dataclass(frozen=True)
class StageLu:
    """Pivot order and factor structure of one stage Jacobian (all in the interleaved,
    row-permuted order; lists of C indices)."""

    size: int
    swaps: list[int]  # LAPACK-style row interchanges: row k swapped with row swaps[k]
    a_start: list[int]  # column k of the permuted matrix: entries a_start[k]..a_start[k+1]
    a_source: list[int]  # ... the index of each in CasADi's nonzeros
    a_row: list[int]  # ... and its row
    l_start: list[int]
    l_row: list[int]  # rows below the diagonal of L, column by column, ascending
    u_start: list[int]
    u_row: list[int]  # rows above the diagonal of U, column by column, ascending


def interleaved_order(n_unknowns: int, n_stages: int) -> list[int]:
    """position in the stage vector of the interleaved unknown at each index"""
    order = [0] * (n_unknowns * n_stages)
    for stage in range(n_stages):
        for unknown in range(n_unknowns):
            order[n_stages * unknown + stage] = stage * n_unknowns + unknown
    return order


def diagonal_rows(pattern: np.ndarray) -> list[int]:
    """For each column, the row that becomes its diagonal: the column itself where the
    pattern has a diagonal entry, otherwise a row matched to it (minimum-cost assignment)."""
    cost = np.where(pattern, 1.0, STRUCTURAL_ZERO_COST)
    np.fill_diagonal(cost, np.where(np.diag(pattern), 0.0, STRUCTURAL_ZERO_COST))
    rows, cols = linear_sum_assignment(cost)
    if cost[rows, cols].max() >= STRUCTURAL_ZERO_COST:
        raise ValueError("the stage Jacobian is structurally singular")
    row_of = [0] * len(cols)
    for r, c in zip(rows, cols, strict=True):
        row_of[c] = int(r)
    return row_of


def permutation_swaps(row_of: list[int]) -> list[int]:
    """The row interchanges (applied in order k = 0, 1, ...) that bring row row_of[k] to k."""
    current = list(range(len(row_of)))  # current[k]: original row now at position k
    where = list(range(len(row_of)))  # where[r]: position of original row r
    swaps = []
    for k, wanted in enumerate(row_of):
        p = where[wanted]
        swaps.append(p)
        current[k], current[p] = current[p], current[k]
        where[current[k]], where[current[p]] = k, p
    return swaps


def symbolic_factors(pattern: np.ndarray) -> tuple[list[list[int]], list[list[int]]]:
    """Rows of L below and of U above the diagonal, per column, of a pattern eliminated
    with diagonal pivots."""
    filled = pattern.copy()
    n = len(filled)
    for k in range(n):
        below = np.flatnonzero(filled[k + 1:, k]) + k + 1
        right = np.flatnonzero(filled[k, k + 1:]) + k + 1
        filled[np.ix_(below, right)] = True
    lower = [list(np.flatnonzero(filled[k + 1:, k]) + k + 1) for k in range(n)]
    upper = [list(np.flatnonzero(filled[:k, k])) for k in range(n)]
    return lower, upper


def compressed(columns: list[list[int]]) -> tuple[list[int], list[int]]:
    """(start, rows) of per-column row lists."""
    start = [0]
    for rows in columns:
        start.append(start[-1] + len(rows))
    return start, [int(r) for rows in columns for r in rows]


def stage_lu(sparsity: ca.Sparsity, n_stages: int) -> StageLu:
    """The static LU of a stage Jacobian with CasADi pattern `sparsity` (unknowns ordered
    stage by stage, as hm_stage's w)."""
    size = sparsity.size1()
    order = interleaved_order(size // n_stages, n_stages)
    new_index = np.empty(size, dtype=int)
    new_index[order] = np.arange(size)
    rows, cols = np.array(sparsity.get_triplet())
    rows, cols = new_index[rows], new_index[cols]
    pattern = np.zeros((size, size), dtype=bool)
    pattern[rows, cols] = True
    row_of = diagonal_rows(pattern)
    position = np.empty(size, dtype=int)
    position[row_of] = np.arange(size)
    rows = position[rows]
    lower, upper = symbolic_factors(pattern[row_of])
    entries = sorted(zip(cols, rows, range(len(rows)), strict=True))
    a_start, _ = compressed([[r for c, r, _ in entries if c == k] for k in range(size)])
    l_start, l_row = compressed(lower)
    u_start, u_row = compressed(upper)
    return StageLu(size=size, swaps=permutation_swaps(row_of), a_start=a_start,
                   a_source=[q for _, _, q in entries], a_row=[int(r) for _, r, _ in entries],
                   l_start=l_start, l_row=l_row, u_start=u_start, u_row=u_row)

