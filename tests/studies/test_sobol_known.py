"""The Sobol study recovers indices known in closed form: the Ishigami function
(Ishigami and Homma 1990; a = 7, b = 0.1) of three parameters put through the project's
own path (SALib design in the sampled variables, values through the log scale, samples run
in chunks on the Dask engine and put back in order, Sobol analysis over the blocks), with
the simulation of each sample replaced by the function of its parameter values.

    f = sin x1 + a sin^2 x2 + b x3^4 sin x1,   x_i uniform on [-pi, pi]
    S1 = (0.3139, 0.4424, 0),   ST = (0.5576, 0.4424, 0.2437)

Each parameter's sampled variable (its value, or its log on a log scale) is mapped
linearly onto [-pi, pi], so x_i is uniform as the closed form needs.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import pandas as pd
import pytest
from distributed import Client

from hemofmu.studies import engine
from hemofmu.studies.gsa import Study, analyse, sampled, to_values
from hemofmu.studies.ranges import Range
from hemofmu.studies.sample_run import Outcome

A, B = 7.0, 0.1
VARIANCE = A**2 / 8 + B * math.pi**4 / 5 + B**2 * math.pi**8 / 18 + 0.5
PARTIAL = (0.5 * (1 + B * math.pi**4 / 5) ** 2, A**2 / 8, 0.0)  # V_1, V_2, V_3
TOTAL = (PARTIAL[0] + 8 * B**2 * math.pi**8 / 225, PARTIAL[1],
         8 * B**2 * math.pi**8 / 225)  # V_1 + V_13, V_2, V_13
RANGES = (Range("pacemaker.HR", "1/min", 60.0, 90.0),
          Range("LH.ventricle.Emax", "mmHg/ml", 1.5, 3.5, "log"),
          Range("blood_volume", "ml", 4500.0, 5700.0))
INDEX = "ishigami"
N = 1024  # base samples: N (D + 2) = 5120 evaluations
CHUNK = 512


def ishigami(values: dict[str, float]) -> float:
    """The Ishigami function of the parameters, each mapped from its range onto [-pi, pi]."""
    x = []
    for r in RANGES:
        low, high = r.transformed_bounds()
        sampled_value = math.log(values[r.name]) if r.scale == "log" else values[r.name]
        x.append(-math.pi + 2 * math.pi * (sampled_value - low) / (high - low))
    return math.sin(x[0]) + A * math.sin(x[1]) ** 2 + B * x[2] ** 4 * math.sin(x[0])


def analytic_sample(runner: object, messages: list[str], base: object,
                    changes: dict[str, float], indices: tuple[str, ...]) -> Outcome:
    """Stands in for `run_sample`: the Ishigami value of the sample, no simulation."""
    return Outcome("ok", "", {INDEX: ishigami(changes)})


@contextmanager
def threaded_client(scheduler: str | None, workers: int | None) -> Iterator[Client]:
    """Two worker threads in this process, so the stand-in above is what they run."""
    with Client(processes=False, n_workers=2, threads_per_worker=1, dashboard_address=":0",
                silence_logs=logging.ERROR) as client:
        yield client


@dataclass(frozen=True)
class Estimated:
    """The run design (parameter values), the engine's table and the Sobol indices."""

    values: np.ndarray
    table: pd.DataFrame
    indices: dict


@pytest.fixture(scope="module")
def estimated(tmp_path_factory: pytest.TempPathFactory) -> Estimated:
    study = Study("normal", "sobol", N, RANGES, (INDEX,))
    design = sampled(study)
    values = to_values(study, design)
    job = engine.Job(study.scenario, tuple(r.name for r in RANGES), study.indices)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(engine, "run_sample", analytic_sample)
        patch.setattr(engine, "dask_client", threaded_client)
        table = engine.run_design(job, values, tmp_path_factory.mktemp("ishigami"),
                                  chunk_size=CHUNK, show_progress=False)
    return Estimated(values, table, analyse(study, design, table)[INDEX])


def test_the_engine_gives_every_sample_back_in_order(estimated: Estimated) -> None:
    table = estimated.table
    assert (table["status"] == "ok").all()
    assert table["sample"].tolist() == list(range(N * (len(RANGES) + 2)))
    assert np.allclose(table[[r.name for r in RANGES]].to_numpy(), estimated.values,
                       rtol=1e-15, atol=0.0)


@pytest.mark.parametrize("order", ["S1", "ST"])
def test_sobol_indices_of_ishigami_lie_in_their_intervals(estimated: Estimated,
                                                           order: str) -> None:
    exact = np.array(PARTIAL if order == "S1" else TOTAL) / VARIANCE
    estimate = np.array(estimated.indices[order])
    interval = np.array(estimated.indices[f"{order}_conf"])
    assert np.all(interval < 0.1), interval  # intervals narrow enough to tell the indices apart
    assert np.all(np.abs(estimate - exact) <= interval), (estimate, exact, interval)
