"""The paced patient loop in C (realtime/c_runner.py, realtime/c/): a short paced run against
the emulated POLVAD (completion and counters, no timing asserted), the ideal interface
against the in-process coupling (the kernel's default solver), the link's policies on
bad, out-of-order and foreign datagrams and the watchdog, a stop on SIGINT, and the
clock-free run the kernel benchmark uses."""

from __future__ import annotations

import os
import signal
import struct
import threading

import numpy as np

from hemofmu.fmu.coupling import Fmus, run_coupled
from hemofmu.realtime.c_runner import COptions, free_run, run_patient_c
from hemofmu.realtime.declaration import Declaration
from hemofmu.realtime.device_emulator import (
    IDEAL_INTERFACE,
    DeviceConfig,
    InterfaceModel,
    run_device,
)
from hemofmu.realtime.handshake import open_socket, request
from hemofmu.realtime.link import Counters
from hemofmu.realtime.patient_runner import PatientRun, RunnerConfig
from hemofmu.realtime.protocol import FLAG_SAFE_STATE, HEADER, MAGIC, Header, Kind, unpack

DECLARATION = Declaration(500, (("P_la", "mmHg"), ("P_as", "mmHg")),
                          (("Q_vad_inlet", "ml/s"), ("Q_vad_outlet", "ml/s")))


def test_c_paced_run_against_the_emulator_completes(fmus, hybrid) -> None:
    interface = InterfaceModel(delay_s=0.001, jitter_s=0.003, seed=1)
    config = RunnerConfig(rate_hz=500, duration_s=3.0, watchdog_s=1.0)  # a loaded machine
    run, device = hybrid(fmus, config, interface, run_patient_c)
    periods = 3 * 500 + 1
    assert run.ended == "completed" and run.record.rows == periods
    assert run.counters.sent == periods
    assert device.received > 0 and device.received + device.lost <= periods
    assert device.malformed == device.foreign == 0
    assert run.counters.malformed == run.counters.foreign == 0
    assert run.counters.received > 0
    assert run.counters.received + run.counters.out_of_order <= device.sent
    assert run.counters.watchdog_trips == 0 == device.watchdog_trips
    record = run.record
    assert np.array_equal(record.column("t"), np.arange(periods) / 500)
    flows = record.table[:record.rows, record.received_slice]
    assert np.all(np.isfinite(flows)) and np.max(flows[:, 1]) > 50.0  # the pump ejects, ml/s
    pressures = record.table[:record.rows, record.sent_slice]
    assert 0.0 < np.mean(pressures[:, 0]) < np.mean(pressures[:, 1])  # P_la below P_as
    assert np.all(np.isfinite(record.column("step_ns")[1:]))
    assert np.all(np.isfinite(record.column("bound_hits")))  # the kernel's counter, read


def test_c_loop_with_the_ideal_interface_reproduces_the_in_process_coupling(fmus) -> None:
    duration, rate = 0.6, 1000
    patient_socket, device_socket = open_socket("127.0.0.1", 0), open_socket("127.0.0.1", 0)
    device: dict[str, Counters] = {}
    config = RunnerConfig(rate_hz=rate, duration_s=duration, lockstep=True, watchdog_s=2.0)
    device_config = DeviceConfig(patient_socket.getsockname(), rate, IDEAL_INTERFACE)
    thread = threading.Thread(target=lambda: device.setdefault(
        "counters", run_device(fmus[1], device_config, device_socket)))
    thread.start()
    run = run_patient_c(fmus[0], config, patient_socket, COptions(realtime_kernel=False))
    thread.join(timeout=10.0)
    patient_socket.close()
    device_socket.close()
    periods = round(duration * rate) + 1
    assert run.record.rows == periods and run.counters.held == 0
    assert device["counters"].received == periods and run.counters.received == periods - 1
    coupled = run_coupled(Fmus(fmus[0], fmus[1], monolithic=fmus[0]), duration, 1 / rate, 1)
    for name in ("P_la", "P_as"):
        assert np.allclose(run.record.column(f"sent.{name}"), coupled[name], rtol=1e-9,
                           atol=0.0), name


def datagram(sequence: int, values: tuple[float, ...], echo: int = 0) -> bytes:
    """A DATA datagram as a bridge would write it."""
    return HEADER.pack(MAGIC, 1, Kind.DATA, 0, sequence, 0, echo) + struct.pack(
        f"<{len(values)}d", *values)


def test_c_link_counts_bad_datagrams_and_trips_the_watchdog(fmus) -> None:
    patient_socket, device_socket = open_socket("127.0.0.1", 0), open_socket("127.0.0.1", 0)
    stranger = open_socket("127.0.0.1", 0)
    config = RunnerConfig(rate_hz=500, duration_s=0.8, watchdog_s=0.1)
    result: dict[str, PatientRun] = {}
    thread = threading.Thread(target=lambda: result.setdefault(
        "run", run_patient_c(fmus[0], config, patient_socket)))
    thread.start()
    runner = patient_socket.getsockname()
    request(device_socket, runner, DECLARATION, 10.0)
    device_socket.settimeout(5.0)
    unpack(device_socket.recvfrom(4096)[0])  # the loop runs: its first DATA
    for sequence in range(5):
        device_socket.sendto(datagram(sequence, (-30.0, 30.0)), runner)
    device_socket.sendto(datagram(2, (-30.0, 30.0)), runner)  # out of order
    device_socket.sendto(datagram(9, (-30.0, 30.0)), runner)  # 5 to 8 lost
    device_socket.sendto(b"HMRT", runner)  # shorter than the header
    device_socket.sendto(datagram(10, (-30.0, 30.0))[:-8], runner)  # one value short
    device_socket.sendto(datagram(11, (float("nan"), 30.0)), runner)  # not finite
    device_socket.sendto(b"XXXX" + datagram(12, (-30.0, 30.0))[4:], runner)  # bad magic
    stranger.sendto(datagram(13, (-500.0, 500.0)), runner)  # a foreign sender
    flags = []
    while True:  # what the patient sends, read while it runs, until its BYE
        header: Header = unpack(device_socket.recvfrom(4096)[0])[0]
        if header.kind == Kind.BYE:
            break
        flags.append(header.flags)
    thread.join()
    run = result["run"]
    counters = run.counters
    assert run.ended == "completed"
    assert counters.received == 6 and counters.out_of_order == 1 and counters.lost == 4
    assert counters.malformed == 4 and counters.foreign == 1
    assert counters.watchdog_trips == 1
    safe = run.record.column("safe_state") == 1
    assert safe.any() and safe[-1] and not safe[0]
    assert np.all(run.record.table[:run.record.rows][safe, run.record.received_slice] == 0.0)
    assert flags[-1] == FLAG_SAFE_STATE and flags[0] == 0
    for sock in (patient_socket, device_socket, stranger):
        sock.close()


def test_sigint_stops_the_c_loop_cleanly(fmus, hybrid) -> None:
    before = signal.getsignal(signal.SIGINT)
    timer = threading.Timer(1.5, os.kill, (os.getpid(), signal.SIGINT))
    timer.start()
    run, device = hybrid(fmus, RunnerConfig(rate_hz=500, duration_s=20.0), InterfaceModel(),
                          run_patient_c)
    timer.join()
    assert run.ended == "SIGINT" and 0 < run.record.rows < 20 * 500
    assert device.watchdog_trips == 0  # the device stopped on the runner's BYE
    assert signal.getsignal(signal.SIGINT) is before


def test_free_run_replays_inputs_in_both_kernel_modes(fmus) -> None:
    flows = np.where(np.arange(800) < 300, 300.0 * np.sin(np.pi * np.arange(800) / 300), 0.0)
    inputs = {"Q_vad_inlet": -flows, "Q_vad_outlet": flows}
    records = [free_run(fmus[0], inputs, ["P_la", "P_as"], 1000, 2001, COptions(mode))
               for mode in (False, True)]
    for record in records:
        assert record.rows == 2001
        assert np.array_equal(record.column("received.Q_vad_outlet")[1:801], flows)
    default, bounded = (r.column("sent.P_as") for r in records)
    assert abs(bounded.mean() / default.mean() - 1.0) < 5e-3
    assert records[0].column("bound_hits")[-1] == 0.0
