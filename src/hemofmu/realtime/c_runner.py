"""The paced patient loop in C (realtime/c/hm_rt_runner.c), started from Python.

Python does what is not paced: it reads the FMU's variables, builds the declaration and does
the start handshake (realtime/handshake.py: the protocol's text side stays written once),
then hands the C program the bound socket (inherited, fd number kept), the peer's address,
the value references and the policies' settings as key=value arguments. The C loop paces,
exchanges DATA with the policies of realtime/link.py, steps the FMU's shared library through
its fmi2 functions and records every period into a preallocated table that it writes when
the loop ends; Python reads it back into the same PeriodRecord and Counters as the Python
runner leaves. SIGINT and SIGTERM reach the C loop (forwarded if sent to this process only),
which stops at the next period.

The program is built with gcc like the kernels (codegen/build.py: -O2, C99), against fmpy's
FMI 2.0 headers, and cached in the kernel cache folder under a digest of its sources, flags
and compiler (`hm_rt_runner-DIGEST`).
"""

from __future__ import annotations

import hashlib
import os
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import fmpy
import numpy as np

from hemofmu.codegen.build import BuildError, compiler_version
from hemofmu.codegen.cache import cache_folder
from hemofmu.errors import InputError
from hemofmu.fmu.instance import FmuInstance
from hemofmu.realtime.handshake import accept_peer
from hemofmu.realtime.link import LOG, Counters
from hemofmu.realtime.pacing import stop_signals_to
from hemofmu.realtime.patient_runner import PatientRun, RunnerConfig, patient_declaration
from hemofmu.realtime.record import PeriodRecord

SOURCES = Path(__file__).parent / "c"
CFLAGS = ("-O2", "-Wall", "-Wextra", "-std=c99", "-D_GNU_SOURCE")
BOUND_HITS = "solver.realtime_bound_hits"
MAX_VALUES = 64  # values per datagram each way (hm_rt_link.h RT_MAX_VALUES)


@dataclass(frozen=True)
class COptions:
    """The C loop's own settings: the kernel's real-time mode, the spin before each period
    (us), a SCHED_FIFO priority (0: the normal scheduler)."""

    realtime_kernel: bool = True
    spin_us: float = 100.0
    priority: int = 0


def runner_binary() -> Path:
    """The compiled C runner from the cache, built (once) if it is not there."""
    headers = Path(fmpy.__file__).parent / "c-code"
    digest = hashlib.sha256(f"{compiler_version()} {CFLAGS}".encode())
    for source in sorted(SOURCES.iterdir()):
        digest.update(source.name.encode() + source.read_bytes())
    path = cache_folder() / f"hm_rt_runner-{digest.hexdigest()[:16]}"
    if path.exists():
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(dir=path.parent, prefix=f"{path.name}.", suffix=".part")
    os.close(handle)  # gcc writes it; an executable open for writing cannot be run
    partial = Path(name)
    built = subprocess.run(["gcc", *CFLAGS, f"-I{headers}",
                            *map(str, sorted(SOURCES.glob("*.c"))), "-o", str(partial),
                            "-ldl", "-lm"], capture_output=True, text=True, check=False)
    if built.returncode != 0:
        partial.unlink(missing_ok=True)
        raise BuildError(f"the C runner did not compile:\n{built.stderr}")
    partial.replace(path)
    return path


def _shared_object(instance: FmuInstance) -> tuple[str, str]:
    """The extracted FMU's shared object and resources URI."""
    identifier = instance.description.coSimulation.modelIdentifier
    folder = Path(instance.folder)
    return str(folder / "binaries" / "linux64" / f"{identifier}.so"), (folder / "resources"
                                                                         ).as_uri()


def _arguments(instance: FmuInstance, send: list[str], inputs: list[str], periods: int,
               options: COptions) -> list[str]:
    """The C runner's key=value arguments but the socket's and the mode's."""
    for what, names in (("--send", send), ("inputs", inputs)):
        if len(names) > MAX_VALUES:
            raise InputError(str(instance.description.modelName), what, f"{len(names)} "
                             f"values: the C runner takes at most {MAX_VALUES} each way")
    so, resources = _shared_object(instance)
    vr = instance.vr
    start = f"{vr['solver.realtime']}:1" if options.realtime_kernel else ""
    return [str(runner_binary()), f"so={so}", f"guid={instance.description.guid}",
            f"resources={resources}", f"periods={periods}",
            f"send={','.join(str(vr[n]) for n in send)}",
            f"inputs={','.join(str(vr[n]) for n in inputs)}", f"stat={vr[BOUND_HITS]}",
            f"start={start}", f"spin_ns={round(options.spin_us * 1e3)}",
            f"priority={options.priority}"]


class _Signals:
    """SIGINT and SIGTERM while installed (main thread only): noted, and sent on to the C
    loop once it runs (at once if it already does)."""

    def __init__(self) -> None:
        self.pending = 0
        self.child: subprocess.Popen | None = None

    def _handle(self, number: int, frame: object) -> None:
        self.pending = number
        if self.child is not None:
            self.child.send_signal(number)

    def started(self, child: subprocess.Popen) -> None:
        """The C loop runs: a signal noted before goes on to it now."""
        self.child = child
        if self.pending:
            child.send_signal(self.pending)

    @contextmanager
    def installed(self) -> Iterator[_Signals]:
        """The handlers in place inside the block, the previous ones back after it."""
        with stop_signals_to(self._handle):
            yield self


def _run_program(arguments: list[str], folder: Path, columns: int, signals: _Signals,
                 pass_fds: tuple[int, ...] = ()) -> tuple[np.ndarray, dict[str, str]]:
    """Run the C runner; its record (rows x columns) and its summary."""
    record, summary = folder / "record.f64", folder / "summary.txt"
    child = subprocess.Popen([*arguments, f"record={record}", f"summary={summary}"],
                             pass_fds=pass_fds)
    signals.started(child)
    code = child.wait()
    if code != 0 or not summary.exists():
        raise RuntimeError(f"the C runner failed (exit status {code}); its message is above")
    fields = dict(line.split("=", 1) for line in summary.read_text().splitlines() if line)
    table = np.fromfile(record, dtype="<f8").reshape(-1, columns)
    return table, fields


def _counters(fields: dict[str, str], handshake: Counters) -> Counters:
    """The C loop's counters (their first events logged), plus the handshake's."""
    counters = Counters()
    for name in counters.as_dict():
        count = int(fields.get(f"counter.{name}", 0)) + getattr(handshake, name)
        setattr(counters, name, count)
        first = int(fields.get(f"first.{name}", -1))
        if count and first >= 0:
            LOG.warning("%s: %d, the first in period %d", name, count, first)
    return counters


def run_patient_c(fmu: Path, config: RunnerConfig, sock: socket.socket,
                  options: COptions = COptions()) -> PatientRun:
    """Handshake on `sock` (bound by the caller), then the paced loop in C for
    `duration_s`; the same PatientRun as patient_runner.run_patient."""
    instance = FmuInstance(fmu, "patient")
    with _Signals().installed() as signals:
        try:
            run = _handshake_and_loop(instance, config, sock, options, signals)
        finally:
            instance.close()
    LOG.info("C patient run %s after %d periods (%s)", run.ended, run.record.rows,
             run.scheduling)
    return run


def _handshake_and_loop(instance: FmuInstance, config: RunnerConfig, sock: socket.socket,
                        options: COptions, signals: _Signals) -> PatientRun:
    """The handshake in Python, then the C loop."""
    declaration = patient_declaration(instance, config)
    inputs = [name for name, _ in declaration.to_patient]
    runner_binary()  # built (if not cached) before the handshake starts the device's clock
    handshake = Counters()
    peer = accept_peer(sock, declaration, config.handshake_timeout_s, handshake)
    periods = round(config.duration_s * config.rate_hz) + 1
    record = PeriodRecord(periods, list(config.send), inputs)
    arguments = [*_arguments(instance, list(config.send), inputs, periods, options),
                 f"fd={sock.fileno()}", f"peer_host={peer[0]}", f"peer_port={peer[1]}",
                 f"rate={config.rate_hz}", f"lockstep={int(config.lockstep)}",
                 f"watchdog_ns={round(config.watchdog_s * 1e9)}"]
    with tempfile.TemporaryDirectory(prefix="hemofmu-rt-") as scratch:
        table, fields = _run_program(arguments, Path(scratch), len(record.columns), signals,
                                     (sock.fileno(),))
    record.table[:len(table)] = table
    record.rows = len(table)
    return PatientRun(record, _counters(fields, handshake), declaration, fields["ended"],
                      inputs, fields["scheduling"])


def free_run(fmu: Path, inputs: dict[str, np.ndarray], outputs: list[str], rate_hz: int,
             periods: int, options: COptions = COptions(), split: bool = False) -> PeriodRecord:
    """The FMU stepped by the C runner for `periods` periods back to back (no clock, no
    socket), its inputs from `inputs` (one array per input, cycled), recording the compute
    time of every period; with `split`, each period's refresh of the new inputs is timed
    apart from its step (column refresh_ns)."""
    instance = FmuInstance(fmu, "patient")
    names = list(inputs)
    record = PeriodRecord(periods, outputs, names)
    try:
        with tempfile.TemporaryDirectory(prefix="hemofmu-rt-") as scratch:
            folder = Path(scratch)
            np.column_stack([inputs[n] for n in names]).astype("<f8").tofile(folder / "in.f64")
            arguments = [*_arguments(instance, outputs, names, periods, options),
                         f"free={folder / 'in.f64'}", f"rate={rate_hz}", f"split={int(split)}"]
            with _Signals().installed() as signals:
                table, fields = _run_program(arguments, folder, len(record.columns), signals)
    finally:
        instance.close()
    if fields["ended"] != "completed":
        raise RuntimeError(f"the replay of {fmu.name} ended early: {fields['ended']}")
    record.table[:len(table)] = table
    record.rows = len(table)
    return record
