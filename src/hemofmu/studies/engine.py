"""The study engine: many samples of one scenario through its compiled kernel, on Dask.

By default a LocalCluster with one single-threaded worker process per core; with a
scheduler address (`tcp://host:8786`) the same job runs on an existing cluster whose workers
have hemofmu installed. The FMU is built once on the client and its bytes scattered to the
workers; each worker thread keeps one FMU instance (fmi2Reset between samples). A task is a
chunk of samples; each finished chunk is written to OUT/chunks/ at once, so memory stays flat
with the number of samples and an interrupted run resumes from the chunks already there
(OUT/design.csv holds the sample values, OUT/kernel.txt the kernel's name; a different
design or kernel in the same folder is refused).
"""

from __future__ import annotations

import hashlib
import logging
import os
import signal
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from distributed import Client, LocalCluster, as_completed

from hemofmu.errors import InputError
from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.fmu.run_fmu import parameter_values
from hemofmu.model import Model, load_model
from hemofmu.model.scenarios import SCENARIOS
from hemofmu.output.progress import Interrupted, bar, stage
from hemofmu.studies.sample_run import run_sample

CHUNKS = "chunks"
DESIGN = "design.csv"
KERNEL = "kernel.txt"  # the compiled kernel the chunks were run with
CONNECT_TIMEOUT = "10s"  # how long to try reaching a --scheduler address


@dataclass(frozen=True)
class Job:
    """What every sample shares: scenario (its model root and folder), varied parameters,
    indices kept."""

    scenario: str
    names: tuple[str, ...]
    indices: tuple[str, ...]
    root: str | None = None
    folder: str = SCENARIOS


_INSTANCES: dict[tuple[str, int], tuple[Model, FmuInstance, list[str]]] = {}


def worker_instance(job: Job, fmu: bytes) -> tuple[Model, FmuInstance, list[str]]:
    """This worker thread's model and FMU instance for `fmu` (created on first use)."""
    key = (hashlib.sha256(fmu).hexdigest(), threading.get_ident())
    if key not in _INSTANCES:
        path = Path(tempfile.mkdtemp(prefix="hemofmu-study-")) / "kernel.fmu"
        path.write_bytes(fmu)
        model = load_model(job.scenario, Path(job.root) if job.root else None, job.folder)
        messages: list[str] = []
        runner = FmuInstance(path, start_values=parameter_values(model), messages=messages)
        _INSTANCES[key] = (model, runner, messages)
    return _INSTANCES[key]


def evaluate_chunk(job: Job, fmu: bytes, first: int, rows: list[list[float]]) -> list[dict]:
    """Run a chunk of samples (rows of values in `job.names` order) on this worker."""
    model, runner, messages = worker_instance(job, fmu)
    records = []
    for k, row in enumerate(rows):
        outcome = run_sample(runner, messages, model, dict(zip(job.names, row, strict=True)),
                             job.indices)
        records.append({"sample": first + k, **dict(zip(job.names, row, strict=True)),
                        "status": outcome.status, "message": outcome.message,
                        **{name: outcome.indices.get(name, np.nan) for name in job.indices}})
    return records


@contextmanager
def dask_client(scheduler: str | None, workers: int | None) -> Iterator[Client]:
    """A client of the scheduler at `scheduler`, or of a new LocalCluster with `workers`
    single-threaded worker processes (default: one per core)."""
    if scheduler:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as exc:
            raise InputError("--scheduler", scheduler,
                             f"no Dask scheduler reachable ({type(exc).__name__})") from None
        with client:
            yield client
        return
    with sigint_ignored():
        cluster = LocalCluster(n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                               processes=True, dashboard_address=":0",
                               silence_logs=logging.ERROR)
    with cluster, Client(cluster) as client:
        yield client


@contextmanager
def sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while the LocalCluster's worker processes start, so they inherit that:
    Ctrl-C then reaches only this process, which stops the cluster (no worker tracebacks)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def prepared_folder(out: Path, names: tuple[str, ...], design: np.ndarray, kernel: str) -> Path:
    """OUT with its design.csv and kernel name written, or checked against an earlier run's
    (to resume: same samples, same compiled model)."""
    (out / CHUNKS).mkdir(parents=True, exist_ok=True)
    path, kernel_file = out / DESIGN, out / KERNEL
    frame = pd.DataFrame(design, columns=list(names))
    if path.exists():
        earlier = pd.read_csv(path)
        if list(earlier.columns) != list(names) or earlier.shape != frame.shape or \
                not np.allclose(earlier.to_numpy(), design, rtol=1e-12, atol=0.0):
            raise InputError(str(path), "-", "this folder holds a different study: use another "
                                             "--out or remove it")
        if not kernel_file.exists() or kernel_file.read_text().strip() != kernel:
            raise InputError(str(kernel_file), "-", f"the finished chunks come from another "
                                                    f"kernel than {kernel}: remove the folder")
    else:
        frame.to_csv(path, index=False, float_format="%.17g")
        kernel_file.write_text(kernel + "\n")
    return out / CHUNKS


def chunk_path(folder: Path, index: int) -> Path:
    """The CSV file of chunk `index`."""
    return folder / f"chunk_{index:05d}.csv"


def write_chunk(folder: Path, index: int, records: list[dict]) -> None:
    """Chunk `index` written whole (through a .part file, so a kept chunk is never partial)."""
    path = chunk_path(folder, index)
    pd.DataFrame(records).to_csv(path.with_suffix(".part"), index=False, float_format="%.17g")
    path.with_suffix(".part").rename(path)


def run_design(job: Job, design: np.ndarray, out: Path, scheduler: str | None = None,
               workers: int | None = None, chunk_size: int = 10,
               show_progress: bool = True) -> pd.DataFrame:
    """Every row of `design` (values of `job.names`, their units) run to periodic steady state;
    the table of samples, statuses, messages and indices, sorted by sample number.
    Ctrl-C raises Interrupted, saying how many chunks are kept for a rerun to resume from."""
    fmu = kernel_fmu(load_model(job.scenario, Path(job.root) if job.root else None, job.folder))
    folder = prepared_folder(out, job.names, design, fmu.name)
    starts = range(0, len(design), chunk_size)
    pending = [k for k, _ in enumerate(starts) if not chunk_path(folder, k).exists()]
    if len(pending) < len(starts):
        stage(f"{job.scenario}: reused {len(starts) - len(pending)} of {len(starts)} chunks "
              f"from {folder}; {len(pending)} to run")
    try:
        if pending:
            with dask_client(scheduler, workers) as client:
                stage(f"{job.scenario}: {len(pending)} chunks of up to {chunk_size} samples on "
                      f"{scheduler or 'a LocalCluster'}")
                shared = client.scatter(fmu.read_bytes(), broadcast=True)
                futures = {client.submit(evaluate_chunk, job, shared, starts[k],
                                         design[starts[k]:starts[k] + chunk_size].tolist(),
                                         pure=False): k for k in pending}
                with bar(total=sum(min(chunk_size, len(design) - starts[k]) for k in pending),
                         desc=job.scenario, unit="sample", enabled=show_progress) as progress:
                    for future in as_completed(futures):
                        records = future.result()
                        write_chunk(folder, futures[future], records)
                        progress.update(len(records))
    except KeyboardInterrupt:
        kept = sum(chunk_path(folder, k).exists() for k, _ in enumerate(starts))
        raise Interrupted(f"{kept} of {len(starts)} chunks kept in {folder}") from None
    frames = [pd.read_csv(chunk_path(folder, k), dtype={"message": str, "status": str})
              for k, _ in enumerate(starts)]
    table = pd.concat(frames, ignore_index=True).sort_values("sample").reset_index(drop=True)
    table["message"] = table["message"].fillna("")
    return table

