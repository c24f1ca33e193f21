"""Global sensitivity analysis: SALib Sobol or Morris designs run on the study engine.

Sobol (Saltelli/Sobol' sequence, first and total order, no second order): N (D + 2) runs
in blocks of D + 2; a block with any sample that did not reach a steady state is left out
whole. Morris (elementary effects): N trajectories of D + 1 runs; a trajectory with any
such sample is left out whole. Outputs in OUT: samples.csv (design, status, FMU message,
indices), indices.json (indices, counts of refused / failed / no-cycle samples and of the
blocks used), one bar figure per index (S1 and ST with 95 % intervals, or mu* and sigma).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from SALib.analyze import morris as morris_analyze
from SALib.analyze import sobol as sobol_analyze
from SALib.sample import morris as morris_sample
from SALib.sample import sobol as sobol_sample

from hemofmu.errors import InputError
from hemofmu.model import load_model
from hemofmu.studies.engine import Job, run_design
from hemofmu.studies.gsa_output import plot_indices
from hemofmu.studies.ranges import Range, load_ranges
from hemofmu.studies.sample_run import STATUSES
from hemofmu.studies.study_options import DEFAULT_INDICES, METHODS, checked_indices

MORRIS_LEVELS = 4


@dataclass(frozen=True)
class Study:
    """A global analysis: scenario, method, base samples N, seed, ranges, indices."""

    scenario: str
    method: str
    n: int
    ranges: tuple[Range, ...]
    indices: tuple[str, ...] = DEFAULT_INDICES
    seed: int = 1

    @property
    def problem(self) -> dict:
        """The SALib problem (bounds of the sampled variables: value or its log)."""
        return {"num_vars": len(self.ranges), "names": [r.name for r in self.ranges],
                "bounds": [r.transformed_bounds() for r in self.ranges]}

    @property
    def block(self) -> int:
        """Rows per Sobol block or Morris trajectory."""
        return len(self.ranges) + (2 if self.method == "sobol" else 1)


def sampled(study: Study) -> np.ndarray:
    """The SALib design in the sampled variables (one row per run)."""
    if study.method == "sobol":
        return sobol_sample.sample(study.problem, study.n, calc_second_order=False,
                                   seed=study.seed)
    return morris_sample.sample(study.problem, study.n, num_levels=MORRIS_LEVELS,
                                seed=study.seed)


def to_values(study: Study, design: np.ndarray) -> np.ndarray:
    """Sampled variables -> parameter values (exp of the log-scale ones)."""
    values = design.copy()
    for k, r in enumerate(study.ranges):
        if r.scale == "log":
            values[:, k] = np.exp(design[:, k])
    return values


def usable_blocks(study: Study, table: pd.DataFrame) -> np.ndarray:
    """Per block (Sobol) or trajectory (Morris): True when every sample in it is ok."""
    ok = (table["status"].to_numpy() == "ok").reshape(-1, study.block)
    return ok.all(axis=1)


def analyse(study: Study, design: np.ndarray, table: pd.DataFrame) -> dict:
    """SALib indices of every index over the usable blocks, as plain lists."""
    keep = np.repeat(usable_blocks(study, table), study.block)
    if not keep.any():
        raise InputError(study.scenario, study.method, "no block of samples reached a steady "
                                                       "state: nothing to analyse")
    results = {}
    for index in study.indices:
        y = table[index].to_numpy(dtype=float)[keep]
        if study.method == "sobol":
            s = sobol_analyze.analyze(study.problem, y, calc_second_order=False, seed=study.seed)
            keys = ("S1", "S1_conf", "ST", "ST_conf")
        else:
            s = morris_analyze.analyze(study.problem, design[keep], y, num_levels=MORRIS_LEVELS,
                                       seed=study.seed)
            keys = ("mu", "mu_star", "sigma", "mu_star_conf")
        results[index] = {key: [float(v) for v in np.asarray(s[key])] for key in keys}
    return results


def counts(study: Study, table: pd.DataFrame) -> dict:
    """How many samples ended in each status, and how many blocks were used of how many."""
    usable = usable_blocks(study, table)
    return {"samples": len(table),
            **{status: int((table["status"] == status).sum()) for status in STATUSES},
            "blocks_used": int(usable.sum()), "blocks": len(usable)}


def run_gsa(study: Study, out: Path, scheduler: str | None = None, workers: int | None = None,
            chunk_size: int = 10, show_progress: bool = True) -> dict:
    """Sample, run on the engine (resuming from OUT/chunks), analyse, write the outputs."""
    design = sampled(study)
    job = Job(study.scenario, tuple(r.name for r in study.ranges), study.indices)
    table = run_design(job, to_values(study, design), out, scheduler, workers, chunk_size,
                       show_progress)
    table.to_csv(out / "samples.csv", index=False, float_format="%.10g")
    report = {"scenario": study.scenario, "method": study.method, "n": study.n,
              "seed": study.seed,
              "ranges": [{"name": r.name, "unit": r.unit, "lower": r.lower, "upper": r.upper,
                          "scale": r.scale} for r in study.ranges],
              "counts": counts(study, table), "indices": analyse(study, design, table)}
    (out / "indices.json").write_text(json.dumps(report, indent=2))
    plot_indices(study.scenario, study.method, [r.name for r in study.ranges],
                 report["indices"], out)
    return report


def study_from_args(scenario: str, method: str, n: int, ranges: Path | None,
                    indices: tuple[str, ...], seed: int) -> Study:
    """A checked Study (method, N, ranges file) before anything runs."""
    if method not in METHODS:
        raise InputError("--method", method, f"unknown method; choose {', '.join(METHODS)}")
    if n < 2:
        raise InputError("--n", str(n), "needs at least 2 base samples")
    return Study(scenario, method, n, tuple(load_ranges(load_model(scenario), ranges)),
                 checked_indices(indices), seed)
