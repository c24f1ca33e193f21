"""What the paced-run tests of both runners share: the unit FMUs and the hybrid loop (the
patient paced by a runner here, the emulated device in a thread, over loopback)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from pathlib import Path

import pytest

from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.model import load_model
from hemofmu.model.scenarios import UNITS
from hemofmu.realtime.device_emulator import DeviceConfig, InterfaceModel, run_device
from hemofmu.realtime.handshake import open_socket
from hemofmu.realtime.link import Counters
from hemofmu.realtime.patient_runner import PatientRun, RunnerConfig

Runner = Callable[..., PatientRun]


@pytest.fixture(scope="module")
def fmus() -> tuple[Path, Path]:
    """The patient (lhf_vad_ports) and device (polvad) unit FMUs, cached."""
    return (kernel_fmu(load_model("lhf_vad_ports", folder=UNITS)),
            kernel_fmu(load_model("polvad", folder=UNITS)))


def hybrid_loop(fmus: tuple[Path, Path], runner: RunnerConfig, interface: InterfaceModel,
                run_patient: Runner) -> tuple[PatientRun, Counters]:
    """`run_patient` (the Python or the C runner) against the emulated device in a thread."""
    patient_socket, device_socket = open_socket("127.0.0.1", 0), open_socket("127.0.0.1", 0)
    device: dict[str, Counters] = {}
    config = DeviceConfig(patient_socket.getsockname(), runner.rate_hz, interface)
    thread = threading.Thread(target=lambda: device.setdefault(
        "counters", run_device(fmus[1], config, device_socket)))
    thread.start()
    run = run_patient(fmus[0], runner, patient_socket)
    thread.join(timeout=10.0)
    patient_socket.close()
    device_socket.close()
    return run, device["counters"]


@pytest.fixture
def hybrid() -> Callable[..., tuple[PatientRun, Counters]]:
    """hybrid_loop, for tests (a fixture: test modules do not import each other)."""
    return hybrid_loop
