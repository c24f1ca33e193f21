"""Writing a finished run: summary.json, timeseries.csv and the PNG figures."""

from __future__ import annotations

from pathlib import Path

from hemofmu.output.files import json_writer, timeseries_columns, write_outputs
from hemofmu.output.plots import plot_panels, plot_pv_loops
from hemofmu.run.scenario import Run


def write_run(folder: Path, run: Run) -> list[Path]:
    """summary.json, timeseries.csv and PNG figures (the netlist's [plots], PV loops) of one
    run into `folder`."""
    name, dae = run.model.scenario.name, run.model.dae
    title = f"{name}: {run.model.scenario.description}"
    writers = {
        "summary.json": json_writer({"scenario": name, **run.summary}),
        "timeseries.csv": lambda p: run.result.write_csv(p, timeseries_columns(dae, run.result)),
        **{f"{figure}.png": lambda p, panels=panels: plot_panels(run.result, panels, p, title)
           for figure, panels in dae.plots.items()},
        "pv_loops.png": lambda p: plot_pv_loops({name: run.result}, p),
    }
    return write_outputs(folder, writers)
