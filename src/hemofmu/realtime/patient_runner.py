"""The numerical side of the hybrid loop: a unit FMU with ports (the patient), paced at a set
rate, exchanging one DATA datagram each way per period with the device.

Period k (scheduled start k / rate after the run's start):
  1. (k > 0) take the newest sample from the device and set it on the FMU's inputs;
     step the FMU from t_{k-1} to t_k = k / rate;
  2. send the outputs named in `send` at t_k (sequence k).
The device answers sample k with its flows (echo k), used in period k + 1: the exchange of
`fmu/coupling.py`'s Jacobi scheme, one step apart.

Policies: a period with no fresh answer (echo k - 1) holds the last value (zero-order hold,
as the in-process coupling does; an extrapolation would overshoot at the pump's valve and
chamber switches, where the flows jump) and counts `held`. With no sample for `watchdog_s`
the watchdog trips: the inputs go to the declared safe state (every input 0: the pump's flows
stopped, the circulation unassisted), a message says so, the state is latched to the end of
the run (samples that arrive later are counted, not used) and every DATA carries the
safe-state flag.
"""

from __future__ import annotations

import socket
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hemofmu.errors import InputError
from hemofmu.fmu.instance import FmuInstance
from hemofmu.realtime.declaration import Declaration
from hemofmu.realtime.handshake import accept_peer
from hemofmu.realtime.link import LOG, Counters, Link, Sample
from hemofmu.realtime.pacing import Pacer, StopFlag, collector_paused
from hemofmu.realtime.protocol import FLAG_SAFE_STATE
from hemofmu.realtime.record import TIMING_COLUMNS, PeriodRecord

SAFE_INPUT = 0.0  # every input in the safe state (ml/s for the pump flows)
RATE_RANGE_HZ = (250, 2000)  # the exchange rates the runner accepts, Hz


@dataclass(frozen=True)
class RunnerConfig:
    """How the patient runs: rate (Hz), duration (s), the outputs sent, the policies."""

    rate_hz: int = 1000
    duration_s: float = 10.0
    send: tuple[str, ...] = ("P_la", "P_as")
    watchdog_s: float = 0.1
    handshake_timeout_s: float = 30.0
    lockstep: bool = False  # wait (up to the watchdog) for each fresh answer: the ideal interface


@dataclass
class PatientRun:
    """What a paced run leaves: the per-period record, the counters, why it ended."""

    record: PeriodRecord
    counters: Counters
    declaration: Declaration
    ended: str = "completed"
    inputs: list[str] = field(default_factory=list)
    scheduling: str = ""  # the scheduler the C loop ran under ("" for the Python loop)


def patient_declaration(instance: FmuInstance, config: RunnerConfig) -> Declaration:
    """The runner's declaration: the sent outputs and every FMU input, with their units."""
    inputs = [v.name for v in instance.description.modelVariables if v.causality == "input"]
    missing = [n for n in config.send if n not in instance.outputs]
    model = str(instance.description.modelName)
    if missing:
        raise InputError(model, "--send", f"{missing} are not outputs of the FMU")
    if not RATE_RANGE_HZ[0] <= config.rate_hz <= RATE_RANGE_HZ[1]:
        raise InputError(model, "--rate", f"{config.rate_hz} Hz: choose {RATE_RANGE_HZ[0]} to "
                         f"{RATE_RANGE_HZ[1]} Hz")
    if config.watchdog_s * config.rate_hz < 2:
        raise InputError(model, "--watchdog", f"{config.watchdog_s} s: at least two periods")
    return Declaration(config.rate_hz, tuple((n, instance.units[n]) for n in config.send),
                       tuple((n, instance.units[n]) for n in inputs))


class _Watchdog:
    """Trips once when no sample has arrived for `timeout_ns`; latched."""

    def __init__(self, timeout_ns: int, counters: Counters) -> None:
        self.timeout_ns, self.counters = timeout_ns, counters
        self.last_ns = time.monotonic_ns()
        self.tripped = False

    def check(self, sample: Sample | None, now_ns: int) -> bool:
        """Note a sample; True once tripped."""
        if sample is not None:
            self.last_ns = sample.received_ns
            if self.tripped:
                self.counters.ignored_after_trip += 1
        if not self.tripped and now_ns - self.last_ns > self.timeout_ns:
            self.tripped = True
            self.counters.count("watchdog_trips", f"no sample from the device for "
                                f"{(now_ns - self.last_ns) / 1e6:.1f} ms: safe state, every "
                                f"input {SAFE_INPUT} (pump flows stopped) to the end of the run")
        return self.tripped


def _fresh_sample(link: Link, k: int, config: RunnerConfig, watchdog: _Watchdog) -> Sample | None:
    """The newest sample; in lockstep, waited for until it answers period k - 1."""
    sample = link.drain()
    while config.lockstep and (sample is None or sample.header.echo < k - 1):
        remaining = watchdog.last_ns + watchdog.timeout_ns - time.monotonic_ns()
        if remaining <= 0 or link.peer_stopped:
            break
        link.wait_readable(remaining * 1e-9)
        sample = link.drain() or sample
    return sample


class _PatientLoop:
    """The per-period work of the runner: take the device's sample, step, send, record."""

    def __init__(self, instance: FmuInstance, link: Link, record: PeriodRecord,
                 config: RunnerConfig, inputs: list[str]) -> None:
        self.instance, self.link, self.record, self.config = instance, link, record, config
        self.input_vrs = [instance.vr[n] for n in inputs]
        self.current, self.used_echo = list(instance.get(inputs)), -1
        self.watchdog = _Watchdog(round(config.watchdog_s * 1e9), link.counters)
        self.pacer = Pacer(round(1e9 / config.rate_hz))

    def _take_sample(self, k: int) -> float:
        """Set the inputs for the step to t_k; the used sample's round trip (ns, nan if none
        arrived)."""
        counters = self.link.counters
        sample = _fresh_sample(self.link, k, self.config, self.watchdog)
        if sample is not None and sample.header.echo >= k:
            counters.count("malformed", f"echo {sample.header.echo} in period {k}: answers a "
                           "sample not sent yet; dropped")
            sample = None
        round_trip = np.nan
        if self.watchdog.check(sample, time.monotonic_ns()):
            self.current = [SAFE_INPUT] * len(self.current)
        elif sample is not None:
            self.current, self.used_echo = list(sample.values), sample.header.echo
            round_trip = (sample.received_ns - self.pacer.start_ns
                          - self.record.table[self.used_echo, self.record.index["sent_ns"]])
        if not self.watchdog.tripped and self.used_echo < k - 1:
            counters.count("held", f"period {k}: no answer to period {k - 1}, the last value "
                           "held")
        self.instance.slave.setReal(self.input_vrs, self.current)
        return round_trip

    def period(self, k: int) -> None:
        """Period k: wait for its start, take the sample and step (k > 0), send, record."""
        pacer, instance = self.pacer, self.instance
        wake = pacer.wait_for(k)
        cpu = time.thread_time_ns()
        round_trip = step_ns = np.nan
        if k > 0:
            round_trip = self._take_sample(k)
            before = time.monotonic_ns()
            instance.step_to(k / self.config.rate_hz)
            step_ns = time.monotonic_ns() - before
        tripped = self.watchdog.tripped
        sent = instance.get(list(self.config.send))
        self.link.send_values(sent, flags=FLAG_SAFE_STATE if tripped else 0)
        finish = time.monotonic_ns()
        missed = finish > pacer.scheduled(k + 1)
        self.link.counters.missed_deadlines += missed
        row = self.record.table[k]
        row[:len(TIMING_COLUMNS)] = (
            instance.time, wake - pacer.scheduled(k), finish - wake, finish - pacer.start_ns,
            missed, self.used_echo >= k - 1 and not tripped, self.used_echo, round_trip,
            tripped, step_ns, np.nan, np.nan, time.thread_time_ns() - cpu)
        row[self.record.sent_slice] = sent
        row[self.record.received_slice] = self.current
        self.record.rows = k + 1


def run_patient(fmu: Path, config: RunnerConfig, sock: socket.socket,
                stop: StopFlag | None = None) -> PatientRun:
    """Handshake on `sock` (bound by the caller), then the paced loop for `duration_s`."""
    stop = stop or StopFlag()
    instance = FmuInstance(fmu, "patient")
    declaration = patient_declaration(instance, config)
    inputs = [name for name, _ in declaration.to_patient]
    counters = Counters()
    link = Link(sock, accept_peer(sock, declaration, config.handshake_timeout_s, counters),
                len(inputs), counters)
    record = PeriodRecord(round(config.duration_s * config.rate_hz) + 1, list(config.send),
                          inputs)
    run = PatientRun(record, counters, declaration, inputs=inputs)
    loop = _PatientLoop(instance, link, record, config, inputs)
    with stop.installed(), collector_paused():
        loop.watchdog.last_ns = loop.pacer.start()
        for k in range(record.table.shape[0]):
            if stop.stopped or link.peer_stopped:
                run.ended = stop.signal_name if stop.stopped else "the device said BYE"
                break
            loop.period(k)
    link.send_bye()
    link.log_totals("patient")
    instance.close()
    LOG.info("patient run %s after %d periods", run.ended, record.rows)
    return run
