"""The demo's global sensitivity example: a small Morris screening of `normal` on Dask."""

from __future__ import annotations

import shutil
from pathlib import Path

from hemofmu.model import load_model
from hemofmu.studies.gsa import Study, run_gsa
from hemofmu.studies.ranges import DEFAULT_RELATIVE, default_names, relative_ranges

DEMO_PARAMETER_COUNT = 10  # the first of the netlist's default study parameters
DEMO_INDEX = "cardiac_output_l_min"


def morris_demo(out: Path) -> dict:
    """Morris, 2 trajectories over 10 parameters (+-25 %) of `normal`: 22 kernel runs to
    periodic steady state on a LocalCluster; writes out/ (indices.json, the mu*/sigma bars)."""
    shutil.rmtree(out, ignore_errors=True)
    model = load_model("normal")
    ranges = relative_ranges(model, "demo", default_names(model)[:DEMO_PARAMETER_COUNT],
                             DEFAULT_RELATIVE, "linear")
    study = Study("normal", "morris", 2, tuple(ranges), (DEMO_INDEX,), seed=1)
    return run_gsa(study, out, chunk_size=4)


def morris_markdown(report: dict, figure: str) -> str:
    """The demo report's section on the Morris run: counts, top parameters, figure."""
    s = report["indices"][DEMO_INDEX]
    names = [r["name"] for r in report["ranges"]]
    top = sorted(zip(s["mu_star"], names, strict=True), reverse=True)[:3]
    c = report["counts"]
    return "\n".join([
        "## Global sensitivity (Morris screening)", "",
        f"`hemofmu gsa normal --method morris`: {c['samples']} kernel runs to periodic steady "
        f"state on a Dask LocalCluster ({c['ok']} ok, {c['refused']} refused, {c['failed']} "
        f"failed), {len(names)} parameters +-25 %, 2 trajectories. Largest mu* of cardiac "
        "output: " + ", ".join(f"{n} ({v:.2f} L/min)" for v, n in top) + ".", "",
        f"![Morris mu* and sigma of cardiac output]({figure})", ""])
