"""Writing a run's outputs: summary.json, timeseries.csv and figures, all or nothing."""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

from hemofmu.model.dae import Dae
from hemofmu.solve.result import Result


def timeseries_columns(dae: Dae, result: Result) -> list[str]:
    """timeseries.csv's columns: every output symbol of the netlist ([outputs], in its
    order), then V_total - those the result holds."""
    return [c for c in (*dae.symbols, "V_total") if c in result.signals]


def write_outputs(folder: Path, writers: dict[str, Callable[[Path], None]]) -> list[Path]:
    """Run each writer into a temporary folder, then move all files into `folder` at once.

    If any writer fails nothing is left in `folder`, so no partial output survives.
    """
    folder.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder.parent, prefix=".tmp-") as scratch:
        staged = Path(scratch)
        for name, writer in writers.items():
            writer(staged / name)
        folder.mkdir(parents=True, exist_ok=True)
        written = []
        for name in writers:
            target = folder / name
            shutil.move(str(staged / name), target)
            written.append(target)
    return written


def json_writer(data: dict) -> Callable[[Path], None]:
    """A writer that dumps `data` as indented JSON."""
    def write(path: Path) -> None:
        path.write_text(json.dumps(data, indent=2, sort_keys=False) + "\n")
    return write
