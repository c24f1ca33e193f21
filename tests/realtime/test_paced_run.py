"""Paced runs of the patient FMU (lhf_vad_ports) over loopback: against the emulated POLVAD
(completion and counters, no timing asserted), against a device that goes silent (the
watchdog), and with the ideal interface against the in-process coupling of fmu/coupling.py;
the clock-free delayed coupling against the same."""

from __future__ import annotations

import os
import signal
import threading

import numpy as np

from hemofmu.fmu.coupling import Fmus, run_coupled
from hemofmu.realtime.declaration import Declaration
from hemofmu.realtime.delayed_coupling import run_delayed
from hemofmu.realtime.device_emulator import (
    IDEAL_INTERFACE,
    InterfaceModel,
)
from hemofmu.realtime.handshake import open_socket, request
from hemofmu.realtime.link import Link
from hemofmu.realtime.patient_runner import PatientRun, RunnerConfig, run_patient
from hemofmu.realtime.protocol import FLAG_SAFE_STATE, Header, unpack


def test_paced_run_against_the_emulator_completes(fmus, hybrid) -> None:
    interface = InterfaceModel(delay_s=0.001, jitter_s=0.003, seed=1)
    run, device = hybrid(fmus, RunnerConfig(rate_hz=500, duration_s=2.0), interface,
                          run_patient)
    periods = 2 * 500 + 1
    assert run.ended == "completed" and run.record.rows == periods
    assert run.counters.sent == periods
    # what the device accepted or saw missing, of what the patient sent (a loaded machine
    # may drop a tail from a full socket buffer; loopback neither corrupts nor strays)
    assert device.received > 0 and device.received + device.lost <= periods
    assert device.malformed == device.foreign == 0
    assert run.counters.malformed == run.counters.foreign == 0
    # every answer the device sent was used, dropped as out of order, or still in flight
    assert run.counters.received > 0
    assert run.counters.received + run.counters.out_of_order <= device.sent
    assert run.counters.watchdog_trips == 0 == device.watchdog_trips
    flows = run.record.table[:run.record.rows, run.record.received_slice]
    assert np.all(np.isfinite(flows)) and np.max(flows[:, 1]) > 50.0  # the pump ejects, ml/s


def test_silent_device_trips_the_watchdog_to_the_safe_state(fmus) -> None:
    patient_socket, device_socket = open_socket("127.0.0.1", 0), open_socket("127.0.0.1", 0)
    config = RunnerConfig(rate_hz=500, duration_s=0.6, watchdog_s=0.1)
    declaration = Declaration(500, (("P_la", "mmHg"), ("P_as", "mmHg")),
                              (("Q_vad_inlet", "ml/s"), ("Q_vad_outlet", "ml/s")))
    result: dict[str, PatientRun] = {}
    thread = threading.Thread(target=lambda: result.setdefault(
        "run", run_patient(fmus[0], config, patient_socket)))
    thread.start()
    request(device_socket, patient_socket.getsockname(), declaration, 5.0)
    link = Link(device_socket, patient_socket.getsockname(), 2)
    for _ in range(5):  # five answers of 30 ml/s, one answering a sample not sent, silence
        link.send_values((-30.0, 30.0))
    link.send_values((-30.0, 30.0), echo=10**9)
    device_socket.settimeout(1.0)
    flags = []
    while True:  # what the patient sends, read while it runs, until its BYE
        header: Header = unpack(device_socket.recvfrom(4096)[0])[0]
        if header.kind.name == "BYE":
            break
        flags.append(header.flags)
    thread.join()
    run, record = result["run"], result["run"].record
    assert run.counters.watchdog_trips == 1 and run.ended == "completed"
    assert run.counters.malformed == 1  # the echo from the future, dropped, no crash
    safe = record.column("safe_state") == 1
    assert safe.any() and safe[-1] and not safe[0]
    assert np.all(record.table[:record.rows][safe, record.received_slice] == 0.0)
    assert flags[-1] == FLAG_SAFE_STATE and flags[0] == 0
    patient_socket.close()
    device_socket.close()


def test_ideal_interface_reproduces_the_in_process_coupling(fmus, hybrid) -> None:
    duration, rate = 0.6, 1000
    run, device = hybrid(fmus, RunnerConfig(rate_hz=rate, duration_s=duration, lockstep=True,
                                            watchdog_s=2.0), IDEAL_INTERFACE, run_patient)
    periods = round(duration * rate) + 1
    assert run.record.rows == periods and run.counters.held == 0
    assert device.received == periods and run.counters.received == periods - 1  # exchanges
    coupled = run_coupled(Fmus(fmus[0], fmus[1], monolithic=fmus[0]), duration, 1 / rate, 1)
    for name in ("P_la", "P_as"):
        hybrid_values = run.record.column(f"sent.{name}")
        assert np.allclose(hybrid_values, coupled[name], rtol=1e-9, atol=0.0), name


def test_sigint_stops_the_loop_cleanly(fmus, hybrid) -> None:
    before = signal.getsignal(signal.SIGINT)  # SIG_IGN in a shell's background job
    timer = threading.Timer(0.8, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    run, device = hybrid(fmus, RunnerConfig(rate_hz=500, duration_s=20.0), IDEAL_INTERFACE,
                          run_patient)
    timer.join()
    assert run.ended == "SIGINT" and 0 < run.record.rows < 20 * 500
    assert device.watchdog_trips == 0  # the device stopped on the runner's BYE
    assert signal.getsignal(signal.SIGINT) is before  # the runner put back what it found


def test_delayed_coupling_without_delay_is_the_in_process_coupling(fmus) -> None:
    pair = Fmus(fmus[0], fmus[1], monolithic=fmus[0])
    coupled = run_coupled(pair, 0.3, 1e-3, 1)
    ideal = run_delayed(pair, 0.3, 1000, IDEAL_INTERFACE, 0, 1)
    late = run_delayed(pair, 0.3, 1000, IDEAL_INTERFACE, 5, 1)
    for name in ("P_la", "P_as", "Q_in", "Q_out"):  # relative to each signal's largest value
        scale = np.max(np.abs(coupled[name]))
        assert np.max(np.abs(ideal[name] - coupled[name])) <= 1e-9 * scale, name
    assert not np.allclose(late["P_as"], coupled["P_as"], rtol=1e-6)
