"""Practical identifiability from the scaled sensitivity matrix (Brun, Reichert and Kuensch,
Water Research 35 (2001) 1016-1030).

S_ij = dy_i/dp_j * |p_j| / sc_i, with sc_i the measurement uncertainty of index i (or |y_i|
without one): the change of y_i, in uncertainties, for a 100 % change of p_j. The columns'
RMS norm is the importance of a parameter; the collinearity index of a parameter subset K,
gamma_K = 1 / sqrt(smallest eigenvalue of S~_K^T S~_K) with S~ the column-normalised S,
says how far changes of one parameter in K can be compensated by the others (gamma_K = 10
compensates 90 % of a change).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from hemofmu.studies.sensitivity import SensitivityStudy

COLLINEARITY_LIMIT = 10.0  # Brun et al.: subsets above 10-15 are poorly identifiable
MIN_IMPORTANCE = 0.1  # an estimable parameter moves the indices by >= 0.1 uncertainty (RMS)
#                       for a 100 % change


def scaled_matrix(study: SensitivityStudy, uncertainties: np.ndarray | None = None) -> np.ndarray:
    """S_ij = dy_i/dp_j |p_j| / sc_i (sc: the uncertainties, else |y|), indices x parameters."""
    scale = np.abs(study.values) if uncertainties is None else np.asarray(uncertainties)
    return study.absolute * np.abs(study.parameter_values)[None, :] / scale[:, None]


def importance(scaled: np.ndarray) -> np.ndarray:
    """delta_msqr_j = ||S_j|| / sqrt(n) of each parameter (column)."""
    return np.linalg.norm(scaled, axis=0) / np.sqrt(scaled.shape[0])


def collinearity_index(scaled: np.ndarray, columns: list[int]) -> float:
    """gamma_K of the parameter subset `columns` (inf if one of them has no effect)."""
    block = scaled[:, columns]
    norms = np.linalg.norm(block, axis=0)
    if np.any(norms == 0.0):
        return float("inf")
    smallest = float(np.linalg.eigvalsh((block / norms).T @ (block / norms))[0])
    return 1.0 / np.sqrt(smallest) if smallest > 0.0 else float("inf")


@dataclass(frozen=True)
class Identifiability:
    """What a set of measured indices can tell about the parameters."""

    parameters: list[str]
    indices: list[str]
    scaled: np.ndarray
    singular_values: np.ndarray  # of the scaled matrix, descending
    importance: np.ndarray  # per parameter
    estimable: list[str]  # ranked: most important first, collinearity of the set bounded
    collinearity: float  # gamma of the estimable set

    def to_json(self) -> dict:
        """The figures for a report."""
        order = np.argsort(-self.importance)
        return {
            "indices": self.indices,
            "singular_values": [float(v) for v in self.singular_values],
            "importance": {self.parameters[j]: float(self.importance[j]) for j in order},
            "estimable": self.estimable,
            "collinearity_index": self.collinearity,
            "collinearity_limit": COLLINEARITY_LIMIT,
        }

    def subsets(self, size: int, count: int = 10) -> list[tuple[list[str], float]]:
        """The `count` least collinear subsets of `size` among the estimable and the next
        most important parameters, with their collinearity index."""
        pool = list(np.argsort(-self.importance)[:max(size, len(self.estimable) + 2)])
        found = [([self.parameters[j] for j in combo], collinearity_index(self.scaled,
                                                                          list(combo)))
                 for combo in itertools.combinations(pool, size)]
        return sorted(found, key=lambda f: f[1])[:count]


def analyse(study: SensitivityStudy, uncertainties: np.ndarray | None = None,
            limit: float = COLLINEARITY_LIMIT) -> Identifiability:
    """Singular values, importance and the ranked estimable parameters: greedily, by
    importance, each parameter that keeps the set's collinearity index <= `limit`, at most
    as many as there are indices."""
    scaled = scaled_matrix(study, uncertainties)
    weight = importance(scaled)
    chosen: list[int] = []
    for j in np.argsort(-weight):
        if weight[j] < MIN_IMPORTANCE or len(chosen) == len(study.indices):
            break
        if collinearity_index(scaled, [*chosen, int(j)]) <= limit:
            chosen.append(int(j))
    gamma = collinearity_index(scaled, chosen) if chosen else float("inf")
    return Identifiability(study.parameters, study.indices, scaled,
                           np.linalg.svd(scaled, compute_uv=False), weight,
                           [study.parameters[j] for j in chosen], gamma)
