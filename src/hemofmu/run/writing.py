"""Writing a finished run: summary.json, timeseries.csv and the PNG figures."""

from __future__ import annotations

from pathlib import Path

from hemofmu.output.files import json_writer, timeseries_columns, write_outputs
from hemofmu.output.plots import plot_pump, plot_pv_loops, plot_waveforms
from hemofmu.run.scenario import Run


def write_run(folder: Path, run: Run) -> list[Path]:
    """summary.json, timeseries.csv and PNG figures of one run into `folder`."""
    name = run.model.scenario.name
    title = f"{name}: {run.model.scenario.description}"
    writers = {
        "summary.json": json_writer({"scenario": name, **run.summary}),
        "timeseries.csv": lambda p: run.result.write_csv(p, timeseries_columns(run.result)),
        "waveforms.png": lambda p: plot_waveforms(run.result, p, title),
        "pv_loops.png": lambda p: plot_pv_loops({name: run.result}, p),
    }
    if "Q_out" in run.result.signals:
        writers["pump.png"] = lambda p: plot_pump(run.result, p, f"{name}: assist device")
    return write_outputs(folder, writers)
