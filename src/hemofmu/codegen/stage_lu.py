"""The static sparse LU of the stage Jacobian: its pivot order and the structure of its factors.

The runtime factorises the Radau IIA stage Jacobian dR/dw tens of times per simulated second
(after every valve event and step change). Its sparsity is structural: CasADi's pattern holds
both branches of every switched equation, so one pattern covers every mode. Computed here
once per model:

- a row order with a structurally nonzero diagonal that keeps every diagonal entry it can
  (a minimum-cost assignment on the interleaved order, unknown i of stage k at HM_NSTAGE i + k;
  the algebraic equations are not written in the order of their unknowns, so their rows move),
- a minimum-degree order of rows and columns together (the diagonal stays): 399 nonzeros in
  `normal`'s factors, 453 in the interleaved order, 719 stage by stage; `lvad` 495, 641, 1136;
  `bivad` 582, 841, 1641,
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
    """Pivot order and factor structure of one stage Jacobian (lists of C indices; rows
    and columns in the factorised order)."""

    size: int
    gather: list[int]  # row k of the factorised matrix is equation gather[k] of hm_stage's
    scatter: list[int]  # column k is unknown scatter[k] of w
    a_start: list[int]  # column k of the factorised matrix: entries a_start[k]..a_start[k+1]
    a_source: list[int]  # ... the index of each in CasADi's nonzeros
    a_row: list[int]  # ... and its row
    l_start: list[int]
    l_row: list[int]  # rows below the diagonal of L, column by column, ascending
    u_start: list[int]
    u_row: list[int]  # rows above the diagonal of U, column by column, ascending


def interleaved_order(n_unknowns: int, n_stages: int) -> list[int]:
    """For each index of the interleaved order (unknown i of stage k at n_stages i + k), the
    position of that unknown in the stage vector (stage k at k n_unknowns + i)."""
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


def minimum_degree(pattern: np.ndarray) -> list[int]:
    """A fill-reducing symmetric order: the unknown with the fewest neighbours in the
    elimination graph of pattern + pattern^T goes next (ties: the lowest index), and its
    neighbours become a clique (the minimum-degree ordering, Tinney scheme 2)."""
    graph = pattern | pattern.T
    np.fill_diagonal(graph, False)
    alive = np.ones(len(graph), dtype=bool)
    order = []
    for _ in range(len(graph)):
        degree = np.where(alive, (graph & alive).sum(axis=1), len(graph) + 1)
        v = int(np.argmin(degree))
        neighbours = np.flatnonzero(graph[v] & alive)
        graph[np.ix_(neighbours, neighbours)] = True
        graph[neighbours, neighbours] = False
        alive[v] = False
        order.append(v)
    return order


def stage_lu(sparsity: ca.Sparsity, n_stages: int) -> StageLu:
    """The static LU of a stage Jacobian with CasADi pattern `sparsity` (unknowns ordered
    stage by stage, as hm_stage's w): rows matched to a nonzero diagonal in the interleaved
    order, then rows and columns in a minimum-degree order."""
    size = sparsity.size1()
    order = np.array(interleaved_order(size // n_stages, n_stages))
    new_index = np.empty(size, dtype=int)
    new_index[order] = np.arange(size)
    stage_rows, stage_cols = np.array(sparsity.get_triplet())
    pattern = np.zeros((size, size), dtype=bool)
    pattern[new_index[stage_rows], new_index[stage_cols]] = True
    row_of = np.array(diagonal_rows(pattern))
    elimination = minimum_degree(pattern[row_of])
    gather, scatter = order[row_of[elimination]], order[elimination]
    row_position, col_position = np.empty(size, dtype=int), np.empty(size, dtype=int)
    row_position[gather], col_position[scatter] = np.arange(size), np.arange(size)
    rows, cols = row_position[stage_rows], col_position[stage_cols]
    factorised = np.zeros((size, size), dtype=bool)
    factorised[rows, cols] = True
    lower, upper = symbolic_factors(factorised)
    entries = sorted(zip(cols, rows, range(len(rows)), strict=True))
    a_start, _ = compressed([[r for c, r, _ in entries if c == k] for k in range(size)])
    l_start, l_row = compressed(lower)
    u_start, u_row = compressed(upper)
    return StageLu(size=size, gather=[int(r) for r in gather], scatter=[int(c) for c in scatter],
                   a_start=a_start, a_source=[q for _, _, q in entries],
                   a_row=[int(r) for _, r, _ in entries],
                   l_start=l_start, l_row=l_row, u_start=u_start, u_row=u_row)
