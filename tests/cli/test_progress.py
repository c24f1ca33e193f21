"""What a user sees while a command runs (issue 20 point 13): bars only on a terminal and
never under --quiet, Ctrl-C on a study as one line with exit code 130 and a resume that says
what it reused, and no IPOPT banner."""

from __future__ import annotations

import io
import signal
import subprocess
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from distributed import Client

from hemofmu.cli import main
from hemofmu.output import progress
from hemofmu.studies import engine

RANGES = '[relative]\nrange = 0.2\nnames = ["HR", "Emax_lv", "blood_volume"]\n'


class Terminal(io.StringIO):
    """A stderr that says it is a terminal."""

    def isatty(self) -> bool:
        return True


def drawn(stream: io.StringIO, quiet: bool) -> str:
    """What a stage line and a bar of 5 steps leave on `stream` as sys.stderr."""
    progress.configure(quiet)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(sys, "stderr", stream)
        progress.stage("a stage")
        for _ in progress.bar(range(5), desc="steps"):
            pass
    return stream.getvalue()


@pytest.fixture(autouse=True)
def progress_settings() -> Iterator[None]:
    """The progress settings (bars, the logger's handlers) as they were before the test."""
    settings, handlers = dict(progress._SETTINGS), list(progress.LOGGER.handlers)
    yield
    progress._SETTINGS.update(settings)
    progress.LOGGER.handlers = handlers


def test_bars_on_a_terminal_only_and_nothing_under_quiet() -> None:
    terminal, pipe, quiet = drawn(Terminal(), False), drawn(io.StringIO(), False), \
        drawn(Terminal(), True)
    assert "hemofmu: a stage" in terminal and "steps:   0%| " in terminal
    assert pipe == "hemofmu: a stage\n"  # a pipe or CI log: the stage line, no bar
    assert quiet == ""


@pytest.mark.parametrize("quiet", [False, True])
def test_the_quiet_flag_of_a_command(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                     quiet: bool) -> None:
    stream = Terminal()
    monkeypatch.setattr(sys, "stderr", stream)
    argv = ["simulate", "rhf", "--duration", "1.7", "--out", str(tmp_path)]
    assert main(argv + ["--quiet"] * quiet) == 0
    assert ("rhf:" in stream.getvalue()) is not quiet  # the run's bar (tqdm: "rhf: 40%|...")


def fake_chunk(job: engine.Job, fmu: bytes, first: int, rows: list[list[float]]) -> list[dict]:
    """A chunk of samples without the FMU: cardiac output linear in the sampled values."""
    return [{"sample": first + k, **dict(zip(job.names, row, strict=True)), "status": "ok",
             "message": "", "cardiac_output_l_min": 0.01 * row[0] + row[1]}
            for k, row in enumerate(rows)]


@contextmanager
def threads_client(scheduler: str | None, workers: int | None) -> Iterator[Client]:
    """An in-process Dask cluster (so the monkeypatched chunk function is the one run)."""
    with Client(processes=False, n_workers=1, threads_per_worker=1,
                dashboard_address=":0") as client:
        yield client


def test_an_interrupted_study_is_one_line_and_the_rerun_says_what_it_reused(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "ranges.toml").write_text(RANGES)
    out = tmp_path / "study"
    argv = ["gsa", "normal", "--method", "morris", "--n", "2", "--ranges",
            str(tmp_path / "ranges.toml"), "--indices", "cardiac_output_l_min", "--out",
            str(out), "--chunk", "3"]  # 8 samples: chunks of 3, 3, 2
    monkeypatch.setattr(engine, "evaluate_chunk", fake_chunk)
    monkeypatch.setattr(engine, "dask_client", threads_client)
    written = engine.write_chunk

    def ctrl_c_after_one(folder: Path, index: int, records: list[dict]) -> None:
        if list(folder.glob("*.csv")):
            raise KeyboardInterrupt
        written(folder, index, records)

    monkeypatch.setattr(engine, "write_chunk", ctrl_c_after_one)
    assert main(argv) == 130
    error = capsys.readouterr().err
    assert "Traceback" not in error
    assert error.splitlines()[-1] == (
        f"hemofmu: interrupted: 1 of 3 chunks kept in {out / 'chunks'}; to resume, run the "
        f"same command again: hemofmu {' '.join(argv)}")
    monkeypatch.setattr(engine, "write_chunk", written)
    assert main(argv) == 0
    assert f"normal: reused 1 of 3 chunks from {out / 'chunks'}; 2 to run" in \
        capsys.readouterr().err
    assert len(list((out / "chunks").glob("*.csv"))) == 3


def test_worker_processes_start_with_sigint_ignored() -> None:
    before = signal.getsignal(signal.SIGINT)
    with engine.sigint_ignored():
        assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
    assert signal.getsignal(signal.SIGINT) == before


SOLVE = ("import casadi as ca, sys; from hemofmu.vad.elastance_fit import IPOPT_OPTIONS as o; "
         "x = ca.SX.sym('x'); o = {{k: v for k, v in o.items() if k != '{drop}'}}; "
         "ca.nlpsol('t', 'ipopt', {{'x': x, 'f': (x - 1) ** 2}}, o)(x0=0)")


@pytest.mark.parametrize(("drop", "banner"), [("none", False), ("ipopt.sb", True)])
def test_the_fit_prints_no_ipopt_banner(drop: str, banner: bool) -> None:
    # a fresh process: IPOPT prints its banner once per process, at the first solve
    printed = subprocess.run([sys.executable, "-c", SOLVE.format(drop=drop)], check=True,
                             capture_output=True, text=True).stdout
    assert ("This program contains Ipopt" in printed) is banner
