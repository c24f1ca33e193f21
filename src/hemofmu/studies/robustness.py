"""Robustness sweep: every tunable parameter scaled at random, how often runs fail, and why.

Each of N samples scales every tunable non-zero parameter of a scenario by its own
log-uniform factor in [0.5, 1.5] (hemofmu.studies.ranges.robustness_ranges), runs it on
the study engine and sorts the outcomes: refused at the parameter, failed in the FMU (by
message, numbers stripped), no steady cycle, ok.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from hemofmu.model import load_model
from hemofmu.studies.engine import Job, run_design
from hemofmu.studies.ranges import robustness_ranges
from hemofmu.studies.sample_run import STATUSES


def robustness_design(scenario: str, n: int, seed: int, spread: float = 0.5
                      ) -> tuple[tuple[str, ...], np.ndarray]:
    """(parameter names, N x D values): log-uniform factors (linear for negative values)."""
    ranges = robustness_ranges(load_model(scenario), spread)
    unit = np.random.default_rng(seed).random((n, len(ranges)))
    lows = np.array([r.transformed_bounds()[0] for r in ranges])
    highs = np.array([r.transformed_bounds()[1] for r in ranges])
    sampled = lows + unit * (highs - lows)
    values = np.where([r.scale == "log" for r in ranges], np.exp(sampled), sampled)
    return tuple(r.name for r in ranges), values


def message_class(message: str) -> str:
    """A failure message with its numbers and times replaced by '#', to group causes."""
    return re.sub(r"[-+]?\d[\d.eE+-]*", "#", message).strip()


def causes(table: pd.DataFrame) -> dict:
    """Counts by status, and by message class for every status but ok."""
    summary: dict = {status: int((table["status"] == status).sum()) for status in STATUSES}
    summary["samples"] = len(table)
    for status in STATUSES[1:]:
        rows = table[table["status"] == status]
        classes = rows["message"].map(message_class).value_counts()
        summary[f"{status}_causes"] = {k: int(v) for k, v in classes.items()}
    return summary


def run_robustness(scenario: str, n: int, out: Path, seed: int = 1, **engine: object
                   ) -> tuple[pd.DataFrame, dict]:
    """Run the sweep into `out` (resumable); the samples table and `causes` of it."""
    names, values = robustness_design(scenario, n, seed)
    job = Job(scenario, names, ("cardiac_output_l_min", "aortic_mean_mmhg", "la_mean_mmhg"))
    table = run_design(job, values, out, **engine)
    return table, causes(table)
