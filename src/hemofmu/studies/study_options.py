"""What a study can be asked for: methods and summary indices (light: no SALib, no Dask)."""

from __future__ import annotations

from hemofmu.errors import InputError
from hemofmu.solve.catalogue import statistic_indices

METHODS = ("sobol", "morris")
DEFAULT_INDICES = ("cardiac_output_l_min", "aortic_mean_mmhg", "la_mean_mmhg")
COHORT_INDICES = ("total_systemic_flow_l_min", "la_mean_mmhg", "aortic_mean_mmhg",
                  "cardiac_output_l_min")
KNOWN_INDICES = tuple(record.key for record in statistic_indices())


def checked_indices(indices: tuple[str, ...]) -> tuple[str, ...]:
    """The requested summary indices, each one hemofmu.solve.indices computes."""
    for name in indices:
        if name not in KNOWN_INDICES:
            raise InputError("--indices", name, f"unknown index; known: {', '.join(KNOWN_INDICES)}")
    return indices or DEFAULT_INDICES
