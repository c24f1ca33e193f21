"""The `hemofmu realtime` and `hemofmu device-emulator` commands: a short loop over loopback
through the command line (the Python and the C runner), bad input (exit 2), no device
(exit 1)."""

from __future__ import annotations

import csv
import json
import socket
import threading
from pathlib import Path

import pytest

from hemofmu.cli import main


def free_port() -> int:
    """A UDP port free on loopback a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.mark.parametrize("runner", ["python", "c"])
def test_runner_and_emulator_through_the_command_line(runner: str, tmp_path: Path) -> None:
    port = str(free_port())
    codes: dict[str, int] = {}
    device = threading.Thread(target=lambda: codes.setdefault("device", main(
        ["device-emulator", "--runner", f"127.0.0.1:{port}", "--rate", "500", "--delay",
         "0.001", "--quiet"])))
    device.start()
    codes["runner"] = main(["realtime", "--port", port, "--rate", "500", "--duration", "1",
                            "--runner", runner, "--out", str(tmp_path), "--quiet"])
    device.join(timeout=10.0)
    assert codes == {"runner": 0, "device": 0}
    report = json.loads((tmp_path / "realtime.json").read_text())
    assert report["ended"] == "completed" and report["counters"]["sent"] == 501
    assert report["counters"]["received"] > 0 and report["timing"]["periods"] == 501
    assert report["runner"] == runner and report["kernel_realtime"] == (runner == "c")
    with (tmp_path / "periods.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 501 and {"sent.P_la", "received.Q_vad_outlet", "cpu_ns"} <= set(rows[0])


@pytest.mark.parametrize(("argv", "message"), [
    (["realtime", "no_such_unit"], "no unit 'no_such_unit'"),
    (["realtime", "--send", "P_la,no_such_output"], "['no_such_output'] are not outputs"),
    (["realtime", "--rate", "100"], "--rate: 100 Hz: choose 250 to 2000 Hz"),
    (["realtime", "--watchdog", "0.001"], "--watchdog: 0.001 s: at least two periods"),
])
def test_bad_input_exits_2(argv: list[str], message: str, tmp_path: Path,
                           capsys: pytest.CaptureFixture) -> None:
    assert main([*argv, "--port", str(free_port()), "--out", str(tmp_path), "--quiet"]) == 2
    assert message in capsys.readouterr().err


def test_no_device_exits_1(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["realtime", "--port", str(free_port()), "--handshake-timeout", "0.3",
                 "--out", str(tmp_path), "--quiet"]) == 1
    assert "no device agreed within 0.3 s" in capsys.readouterr().err
