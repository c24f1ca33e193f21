"""The demo's small vad-bench section (issue 22 point 8): runs in the demo's process and
reports the detection table and the stroke-volume error from the run it made."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hemofmu.demo.vad_bench_demo import DEMO_DESIGN, vad_bench_section


@pytest.mark.slow
def test_the_section_reports_its_own_run(tmp_path: Path) -> None:
    text = vad_bench_section(tmp_path)
    report = json.loads((tmp_path / "vad_bench" / "vad_bench.json").read_text())
    counts = report["counts"]
    assert counts["ok"] == DEMO_DESIGN["patients"]
    assert counts["scored_beats_per_noise"] == (DEMO_DESIGN["patients"] * DEMO_DESIGN["settings"]
                                                * DEMO_DESIGN["scored"])
    fill = report["scores"]["1"]["all"]["full_fill"]
    assert f"| full fill | {fill['tp']}/{fill['tn']}/{fill['fp']}/{fill['fn']}" in text
    assert (tmp_path / "vad_bench" / "bland_altman.png").stat().st_size > 0
