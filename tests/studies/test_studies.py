"""Global sensitivity studies (issue 12): ranges files checked before any run, samples as
data (ok / refused / failed / no cycle), Sobol blocks of a failed sample left out, and the
Dask engine (LocalCluster, resume from chunks, an external scheduler with two workers)."""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from distributed import Client

from hemofmu.cli import main
from hemofmu.errors import InputError
from hemofmu.fmu.instance import FmuInstance
from hemofmu.fmu.kernel_fmu import kernel_fmu
from hemofmu.fmu.run_fmu import parameter_values
from hemofmu.model import load_model
from hemofmu.studies import engine
from hemofmu.studies.gsa import Study, analyse, counts, sampled
from hemofmu.studies.ranges import DEFAULT_RELATIVE, load_ranges, robustness_ranges
from hemofmu.studies.sample_run import run_sample

INDICES = ("cardiac_output_l_min", "aortic_mean_mmhg", "la_mean_mmhg")
SMALL = '[relative]\nrange = 0.2\nnames = ["HR", "Emax_lv", "blood_volume"]\n'


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "ranges.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize(("text", "key", "words"), [
    ('[parameters]\n"LH.ventricle.Emx" = { lower = 1, upper = 2, unit = "mmHg/ml" }\n',
     "LH.ventricle.Emx", "unknown parameter"),
    ('[parameters]\nEmax_lv = { lower = 1, upper = 2, unit = "mmHg/l" }\n', "Emax_lv", "unit"),
    ('[parameters]\nEmax_lv = { lower = 2, upper = 2, unit = "mmHg/ml" }\n', "Emax_lv",
     "must be below"),
    ('[parameters]\nEmax_lv = { lower = 1, upper = 50, unit = "mmHg/ml" }\n', "Emax_lv",
     "declared limits"),
    ('[relative]\nrange = 0.2\nnames = ["LH.ventricle.C"]\n', "LH.ventricle.C", "value is 0"),
    ('[relative]\nrange = 1.5\nnames = ["HR"]\n', "relative.range", "must be in"),
])
def test_bad_ranges_name_file_and_key(tmp_path: Path, text: str, key: str, words: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(InputError) as error:
        load_ranges(load_model("normal"), path)
    assert error.value.source == str(path) and error.value.key == key
    assert words in error.value.message


def test_ranges_file_and_defaults(tmp_path: Path) -> None:
    model = load_model("normal")
    text = SMALL + '[parameters]\n"LH.ventricle.C" = { lower = -2, upper = 2, unit = "mmHg" }\n'
    ranges = {r.name: r for r in load_ranges(model, write(tmp_path, text))}
    assert ranges["pacemaker.HR"].lower == pytest.approx(60.0)
    assert ranges["LH.ventricle.C"].upper == 2.0
    defaults = load_ranges(model, None)
    assert 12 <= len(defaults) <= 17
    hr = next(r for r in defaults if r.name == "pacemaker.HR")
    assert hr.upper == pytest.approx(75.0 * (1 + DEFAULT_RELATIVE))
    lvad = {r.name for r in load_ranges(load_model("lvad"), None)}
    assert {"LVAD.driver.P_max", "LVAD.driver.BPM"} <= lvad
    robust = robustness_ranges(model)
    assert all(r.lower > 0 for r in robust if r.scale == "log")
    assert len(robust) > 50


def test_a_sample_is_ok_refused_or_failed_as_data() -> None:
    model = load_model("normal")
    messages: list[str] = []
    runner = FmuInstance(kernel_fmu(model), start_values=parameter_values(model), messages=messages)
    try:
        ok = run_sample(runner, messages, model, {}, INDICES)
        again = run_sample(runner, messages, model, {}, INDICES)
        bounds = run_sample(runner, messages, model, {"CC.P_venoff": 1e12}, INDICES)
        rule = run_sample(runner, messages, model, {"pacemaker.Tsys0": 1.0}, INDICES)
    finally:
        runner.close()
    assert ok.status == "ok" and ok.indices == again.indices  # fmi2Reset between samples
    assert ok.indices["cardiac_output_l_min"] == pytest.approx(5.17, abs=0.02)
    assert bounds.status == "refused" and "CC.P_venoff" in bounds.message
    assert rule.status == "refused" and "shorter than the beat" in rule.message


def test_failed_samples_drop_their_whole_sobol_block(tmp_path: Path) -> None:
    model = load_model("normal")
    study = Study("normal", "sobol", 8, tuple(load_ranges(model, write(tmp_path, SMALL))),
                  ("cardiac_output_l_min",))
    design = sampled(study)
    assert design.shape == (8 * 5, 3)
    y = design @ np.array([1.0, 0.1, 0.001])  # a known linear response
    status = np.array(["ok"] * len(y), dtype=object)
    status[7] = "failed"  # in block 1 (rows 5-9)
    table = pd.DataFrame({"status": status, "cardiac_output_l_min": np.where(status == "ok", y,
                                                                             np.nan)})
    assert counts(study, table)["blocks_used"] == 7
    assert counts(study, table)["failed"] == 1
    indices = analyse(study, design, table)["cardiac_output_l_min"]
    assert np.all(np.isfinite(indices["ST"]))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_morris_and_sobol_on_the_default_local_cluster(tmp_path: Path) -> None:
    ranges = write(tmp_path, SMALL)
    for method, n in (("morris", 2), ("sobol", 4)):
        out = tmp_path / method
        assert main(["gsa", "normal", "--method", method, "--n", str(n), "--ranges", str(ranges),
                     "--out", str(out), "--chunk", "3"]) == 0
        report = json.loads((out / "indices.json").read_text())
        assert report["counts"]["ok"] == report["counts"]["samples"] > 0
        assert (out / f"{method}_cardiac_output_l_min.png").stat().st_size > 1000
        assert len(pd.read_csv(out / "samples.csv")) == report["counts"]["samples"]
    # resume: a lost chunk is run again, the others are reused as they are
    chunks = sorted((tmp_path / "sobol" / "chunks").glob("*.csv"))
    kept = chunks[0].stat().st_mtime_ns
    chunks[-1].unlink()
    assert main(["gsa", "normal", "--method", "sobol", "--n", "4", "--ranges", str(ranges),
                 "--out", str(tmp_path / "sobol"), "--chunk", "3", "--workers", "1"]) == 0
    assert chunks[-1].exists() and chunks[0].stat().st_mtime_ns == kept
    # a different design in the same folder is refused
    assert main(["gsa", "normal", "--method", "sobol", "--n", "4", "--ranges", str(ranges),
                 "--out", str(tmp_path / "sobol"), "--seed", "7"]) == 2


def test_an_unreachable_scheduler_is_one_line(capsys: pytest.CaptureFixture,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(engine, "CONNECT_TIMEOUT", "1s")
    code = main(["gsa", "normal", "--method", "morris", "--n", "2", "--out", "/tmp/unused-gsa",
                 "--scheduler", f"tcp://127.0.0.1:{free_port()}"])
    error = capsys.readouterr().err.strip()
    assert code == 2 and len(error.splitlines()) == 1 and "--scheduler" in error
    shutil.rmtree("/tmp/unused-gsa", ignore_errors=True)


@pytest.mark.slow
def test_a_scheduler_and_two_workers_started_by_hand(tmp_path: Path) -> None:
    port = free_port()
    dask = Path(sys.executable).with_name("dask")
    scheduler = subprocess.Popen([dask, "scheduler", "--port", str(port), "--no-dashboard"],
                                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = subprocess.Popen([dask, "worker", f"tcp://127.0.0.1:{port}", "--nworkers", "2",
                               "--nthreads", "1", "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        with Client(f"tcp://127.0.0.1:{port}", timeout="60s") as client:
            client.wait_for_workers(2, timeout=60)  # instead of a fixed 8 s sleep
        out = tmp_path / "cluster"
        assert main(["gsa", "normal", "--method", "morris", "--n", "2", "--ranges",
                     str(write(tmp_path, SMALL)), "--out", str(out),
                     "--scheduler", f"tcp://127.0.0.1:{port}"]) == 0
        report = json.loads((out / "indices.json").read_text())
        assert report["counts"]["ok"] == 8
    finally:
        for process in (worker, scheduler):
            process.terminate()
            process.wait(timeout=30)
