"""Writing a run's outputs: summary.json, timeseries.csv and figures, all or nothing."""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path

from hemofmu.solve.result import Result

TIMESERIES_COLUMNS = ("P_lv", "V_lv", "P_rv", "V_rv", "P_la", "P_ra", "P_as", "P_vs", "P_ap",
                      "P_vp", "Q_ao", "Q_mi", "Q_tr", "Q_pu", "V_total",
                      # coronary circulation (when the model has it)
                      "P_lca", "P_lcx", "P_lad", "P_ven", "Q_art", "Q_lcx1", "Q_lad1", "Q_lcx2",
                      "Q_lad2", "Q_ven", "Q_ex", "V_lcx", "V_lad", "V_ven",
                      # assist device (when the model has one)
                      "P_pn", "P_in", "P_out", "Q_in", "Q_out", "V_vad", "fill_vad",
                      "full_fill_vad", "full_empty_vad")


def timeseries_columns(result: Result, extra: tuple[str, ...] = ()) -> list[str]:
    """The standard columns present in this result, then any extra ones."""
    return [c for c in (*TIMESERIES_COLUMNS, *extra) if c in result.signals]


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
