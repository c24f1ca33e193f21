"""The hybrid-mode commands of `hemofmu`: `realtime` (the paced patient) and
`device-emulator` (the POLVAD behind the emulated rig), both on the documented UDP layout."""

from __future__ import annotations

import argparse
import json
import socket
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

from hemofmu.errors import InputError

if TYPE_CHECKING:
    from hemofmu.realtime.patient_runner import PatientRun

T = TypeVar("T")

DEFAULT_PORT = 50523


def _unit_fmu(name: str) -> Path:
    """The cached FMU of a unit of models/units/."""
    from hemofmu.fmu.kernel_fmu import kernel_fmu
    from hemofmu.model import load_model
    from hemofmu.model.scenarios import UNITS, scenario_names

    if name not in scenario_names(folder=UNITS):
        raise InputError("models/units", name, f"no unit {name!r}: choose one of "
                         f"{', '.join(scenario_names(folder=UNITS))}")
    return kernel_fmu(load_model(name, folder=UNITS))


def _address(text: str) -> tuple[str, int]:
    host, _, port = text.rpartition(":")
    if not host or not port.isdigit():
        raise argparse.ArgumentTypeError(f"{text!r}: expected HOST:PORT")
    return host, int(port)


def _on_socket(host: str, port: int, role: Callable[[socket.socket], T]) -> T | None:
    """`role` run on a UDP socket bound to host:port, closed after; None (the reason on
    stderr) when the peer's handshake fails."""
    from hemofmu.realtime.handshake import HandshakeError, open_socket

    sock = open_socket(host, port)
    try:
        return role(sock)
    except HandshakeError as exc:
        print(f"hemofmu: failed: {exc}", file=sys.stderr)
        return None
    finally:
        sock.close()


def cmd_realtime(args: argparse.Namespace) -> int:
    """Run a unit with ports paced against the clock, exchanging with a device over UDP."""
    from hemofmu.realtime.c_runner import COptions, run_patient_c
    from hemofmu.realtime.patient_runner import RunnerConfig, run_patient

    config = RunnerConfig(args.rate, args.duration, tuple(args.send.split(",")), args.watchdog,
                          args.handshake_timeout, args.lockstep)
    options = COptions(args.kernel_realtime == "on", args.spin, args.priority)
    fmu = _unit_fmu(args.unit)

    def patient(sock: socket.socket) -> PatientRun:
        print(f"listening on {args.host}:{sock.getsockname()[1]} for a device at "
              f"{args.rate} Hz ({args.runner} runner)")
        if args.runner == "c":
            return run_patient_c(fmu, config, sock, options)
        return run_patient(fmu, config, sock)

    run = _on_socket(args.host, args.port, patient)
    if run is None:
        return 1
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    run.record.save_csv(out / "periods.csv")
    report = {"ended": run.ended, "rate_hz": args.rate, "runner": args.runner,
              "kernel_realtime": args.runner == "c" and options.realtime_kernel,
              "scheduling": run.scheduling,
              "counters": run.counters.as_dict(),
              "timing": run.record.timing_summary(),
              "declaration": run.declaration.encode().decode()}
    (out / "realtime.json").write_text(json.dumps(report, indent=2) + "\n")
    print(json.dumps(report["counters"]))
    print(f"wrote {out}/periods.csv, realtime.json")
    return 0


def cmd_device_emulator(args: argparse.Namespace) -> int:
    """The POLVAD unit behind the emulated hydraulic interface, answering a runner."""
    from hemofmu.realtime.device_emulator import DeviceConfig, InterfaceModel, run_device
    from hemofmu.realtime.pacing import fifo_priority

    interface = InterfaceModel(args.pressure_lag, args.probe_lag, args.delay, args.jitter,
                               args.seed)
    config = DeviceConfig(args.runner, args.rate, interface, args.watchdog,
                          args.handshake_timeout)
    fmu = _unit_fmu(args.unit)
    if args.priority:
        print(f"device emulator under {fifo_priority(args.priority)}")
    counters = _on_socket(args.host, 0, lambda sock: run_device(fmu, config, sock))
    if counters is None:
        return 1
    print(json.dumps(counters.as_dict()))
    return 0


def add_realtime_commands(sub: argparse._SubParsersAction) -> None:
    """Register `realtime` and `device-emulator` on the `hemofmu` subparsers."""
    from hemofmu.realtime.device_emulator import InterfaceModel

    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--rate", type=int, default=1000, help="exchanges per second, Hz")
    common.add_argument("--handshake-timeout", type=float, default=30.0, metavar="S")
    run = sub.add_parser("realtime", parents=[common], help="run a unit with ports paced "
                         "in real time against a device over UDP (hybrid mode)")
    run.add_argument("unit", nargs="?", default="lhf_vad_ports", help="a unit of models/units/")
    run.add_argument("--duration", type=float, default=10.0, help="seconds")
    run.add_argument("--host", default="127.0.0.1", help="address to listen on (loopback)")
    run.add_argument("--port", type=int, default=DEFAULT_PORT)
    run.add_argument("--send", default="P_la,P_as", help="the outputs sent, in order")
    run.add_argument("--watchdog", type=float, default=0.1, metavar="S",
                     help="silence after which the safe state is taken")
    run.add_argument("--lockstep", action="store_true", help="wait for every answer (up to "
                     "the watchdog): the ideal interface")
    run.add_argument("--runner", choices=("python", "c"), default="python",
                     help="the paced loop in Python or in C (realtime/c_runner.py)")
    run.add_argument("--kernel-realtime", choices=("on", "off"), default="on",
                     help="C runner: the kernel's bounded-cost real-time mode "
                     "(solver.realtime)")
    run.add_argument("--spin", type=float, default=100.0, metavar="US",
                     help="C runner: spin this long before each period's start")
    run.add_argument("--priority", type=int, default=0, help="C runner: SCHED_FIFO "
                     "priority (0: the normal scheduler; needs the right to use it)")
    run.add_argument("--out", default="out/realtime")
    run.set_defaults(func=cmd_realtime)
    rig = InterfaceModel()
    dev = sub.add_parser("device-emulator", parents=[common], help="the POLVAD unit behind "
                         "an emulated hydraulic interface, answering `hemofmu realtime`")
    dev.add_argument("unit", nargs="?", default="polvad", help="a pump unit of models/units/")
    dev.add_argument("--runner", type=_address, default=("127.0.0.1", DEFAULT_PORT),
                     metavar="HOST:PORT")
    dev.add_argument("--host", default="127.0.0.1", help="address to send from")
    dev.add_argument("--pressure-lag", type=float, default=rig.pressure_lag_s, metavar="S")
    dev.add_argument("--probe-lag", type=float, default=rig.probe_lag_s, metavar="S")
    dev.add_argument("--delay", type=float, default=0.0, metavar="S", help="transport delay")
    dev.add_argument("--jitter", type=float, default=0.0, metavar="S",
                     help="uniform extra delay in [0, S]")
    dev.add_argument("--seed", type=int, default=0)
    dev.add_argument("--watchdog", type=float, default=2.0, metavar="S")
    dev.add_argument("--priority", type=int, default=0, help="SCHED_FIFO priority (0: the "
                     "normal scheduler; needs the right to use it)")
    dev.set_defaults(func=cmd_device_emulator)
